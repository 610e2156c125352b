"""Denser packings than RSA: growth with overlap relaxation (``--method grow``).

RSA cannot pass its jamming limit (0.547 for equal discs). ``grow`` starts
from an RSA packing of the same discs shrunk to area fraction ``START`` (the
gap counted in), then grows all radii together towards their drawn values in
steps. After each step the overlaps it made are relaxed away by minimizing the
soft-disc energy ``1/2 sum max(0, r_i + r_j + gap - d_ij)^2`` with FIRE
(Bitzek et al. 2006, the usual minimizer of jamming studies); the box sides
are hard walls (centres are clipped to the allowed range). A step that cannot
be relaxed within ``FIRE_ITERS`` iterations is retried at half the size; when
the step falls below ``STEP_MIN`` the packing is jammed. Random packings of
discs jam near area fraction 0.84 this way (equal discs partly crystallize).

Everything is deterministic: the RSA start draws from the positions' random
stream, the relaxation draws nothing, pair lists are sorted, and sums are
numpy's (no threaded BLAS). The discs keep their RSA order (large to small).
The result obeys the same exact predicates as RSA: every gap >= ``gap``, every
distance to a side >= ``margin``, checked without the energy's inflation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from gdmesh.generate.rsa import MAX_ATTEMPTS, rsa
from gdmesh.inclusions.model import Box

#: area fraction of the RSA start (comfortably below RSA jamming)
START = 0.40
#: radius growth per step (relative): first, largest, and the smallest before declaring a jam
STEP, STEP_MAX, STEP_MIN = 0.02, 0.1, 1e-3
#: FIRE: iterations per growth step, time steps, steering; radii inflation of the soft energy
FIRE_ITERS = 3000
DT0, DT_MAX, ALPHA0 = 0.1, 0.5, 0.1
INFLATE = 1e-3
#: a relaxation whose energy fell by less than this factor over STALL_ITERS iterations is jammed
STALL_ITERS, STALL_RATIO = 500, 0.8


class _Pairs:
    """Verlet list: pairs within ``2 rmax + gap + skin``, rebuilt when a disc has moved skin / 2."""

    def __init__(self, reach, skin):
        self.reach, self.skin, self.at = reach, skin, None

    def get(self, p):
        moved = None if self.at is None else p - self.at
        if moved is None or np.max(np.sum(moved * moved, axis=1)) > (0.5 * self.skin) ** 2:
            pairs = cKDTree(p).query_pairs(self.reach + self.skin, output_type="ndarray")
            self.pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))] if len(pairs) else pairs.reshape(0, 2)
            self.at = p.copy()
        return self.pairs


def _overlap(p, r, gap, pairs):
    """Per pair: overlap ``r_i + r_j + gap - d`` (> 0: too close), d and the vector i -> j."""
    i, j = pairs[:, 0], pairs[:, 1]
    v = p[j] - p[i]
    d = np.sqrt(v[:, 0] * v[:, 0] + v[:, 1] * v[:, 1])  # correctly rounded, unlike libm hypot
    return r[i] + r[j] + gap - d, d, v


def _relax(p, r, gap, lo, hi, iters=FIRE_ITERS):
    """Remove overlaps by minimizing the soft energy 1/2 sum overlap^2 with FIRE.

    The energy uses radii inflated by INFLATE so the minimizer aims a little
    beyond contact and the true radii clear in finitely many steps; the walls
    are hard (positions are clipped to the box). Returns the positions, or None
    if overlaps remain after the iteration budget.
    """
    n = len(r)
    p = np.clip(p, lo, hi)
    v = np.zeros_like(p)
    nbr = _Pairs(2 * float(r.max()) * (1 + INFLATE) + gap, skin=0.5 * float(r.min()))
    dt, alpha, since_neg = DT0, ALPHA0, 0
    last_energy = math.inf
    for it in range(iters):
        pairs = nbr.get(p)
        over, d, vec = _overlap(p, r, gap, pairs)
        if it % 10 == 0 and not np.any(over > 0):  # the true criterion, without inflation
            return p
        over += INFLATE * (r[pairs[:, 0]] + r[pairs[:, 1]])
        hit = over > 0
        if it % STALL_ITERS == 0:  # a jammed packing keeps a positive energy: stop early
            energy = float(np.sum(over[hit] ** 2))
            if it and energy > STALL_RATIO * last_energy:
                return None
            last_energy = energy
        push = (over[hit] / np.maximum(d[hit], 1e-300))[:, None] * vec[hit]
        i, j = pairs[hit, 0], pairs[hit, 1]
        f = np.empty_like(p)
        for k in (0, 1):
            f[:, k] = np.bincount(j, push[:, k], n) - np.bincount(i, push[:, k], n)
        # FIRE (Bitzek et al. 2006): inertial descent, velocity steered along the force
        power = float(np.sum(f * v))
        if power > 0:
            fn, vn = math.sqrt(float(np.sum(f * f))), math.sqrt(float(np.sum(v * v)))
            v = (1 - alpha) * v + (alpha * vn / max(fn, 1e-300)) * f
            since_neg += 1
            if since_neg > 5:
                dt, alpha = min(dt * 1.1, DT_MAX), alpha * 0.99
        else:
            v[:] = 0
            dt, alpha, since_neg = dt * 0.5, ALPHA0, 0
        v += dt * f
        p += dt * v
        out = (p < lo) | (p > hi)
        if out.any():  # hard walls: stop there
            np.clip(p, lo, hi, out=p)
            v[out] = 0
    over = _overlap(p, r, gap, nbr.get(p))[0]
    return p if not np.any(over > 0) else None


@dataclass
class GrowResult:
    """centres (N, 2) and radii (N,) in placement order; on a jam, the last
    feasible packing with its radii scaled by ``scale`` < 1."""

    centres: np.ndarray
    radii: np.ndarray
    order: np.ndarray
    scale: float
    jammed: bool


def _bounds(lo_side, hi_side, margin, r):
    """Centre range [lo, hi] per disc such that (c - r) - lo_side >= margin holds
    in floating point too (the validator computes exactly that), likewise hi."""
    lo, hi = lo_side + margin + r, hi_side - margin - r
    for _ in range(4):
        bad = (lo - r) - lo_side < margin
        lo[bad] = np.nextafter(lo[bad], np.inf)
        bad = (hi_side - hi) - r < margin
        hi[bad] = np.nextafter(hi[bad], -np.inf)
    return lo, hi


def _start_scale(radii, gap, area):
    """Scale s of the radii such that discs of radius s r + gap / 2 cover START of ``area``."""
    g = 0.5 * gap
    a, b, c = float(np.sum(radii**2)), 2 * g * float(np.sum(radii)), len(radii) * g * g - START * area / np.pi
    if c >= 0:
        return 0.0
    return min(1.0, (-b + math.sqrt(b * b - 4 * a * c)) / (2 * a))


def grow(radii, box: Box, rng: np.random.Generator, gap: float = 0.0, margin: float = 0.0,
         max_attempts: int = MAX_ATTEMPTS, progress=None) -> GrowResult:
    """Place discs of the given radii (priority order) densely; see the module docstring.

    ``progress(fraction, target)`` is called after each accepted growth step.
    """
    radii = np.asarray(radii, dtype=np.float64)
    inner = (box.x1 - box.x0 - 2 * margin) * (box.y1 - box.y0 - 2 * margin)
    full = float(np.sum(np.pi * radii**2)) / box.area
    scale = _start_scale(radii, gap, inner)
    for _ in range(4):  # a large gap can still jam the start: start smaller
        if scale == 0.0:
            return GrowResult(np.empty((0, 2)), np.empty(0), np.empty(0, np.int64), 0.0, True)
        start = rsa(radii * scale, box, rng, gap, margin, max_attempts=max_attempts)
        if not start.jammed:
            break
        scale *= 0.7
    else:
        return GrowResult(start.centres, start.radii, start.order, 0.0, True)
    r0 = radii[start.order]  # the final radii, in placement order
    p = start.centres
    step = STEP
    while scale < 1.0:
        trial = min(1.0, scale * (1 + step))
        r = trial * r0
        # the walls keep the energy's inflation too, so discs pressed to a side do not end up touching it
        r_wall = np.minimum(r * (1 + INFLATE), 0.5 * min(box.x1 - box.x0, box.y1 - box.y0) - margin)
        lo_x, hi_x = _bounds(box.x0, box.x1, margin, r_wall)
        lo_y, hi_y = _bounds(box.y0, box.y1, margin, r_wall)
        q = _relax(p, r, gap, np.column_stack([lo_x, lo_y]), np.column_stack([hi_x, hi_y]))
        if q is None:
            step /= 2
            if step < STEP_MIN:
                return GrowResult(p, scale * r0, start.order, scale, True)
            continue
        p, scale, step = q, trial, min(STEP_MAX, step * 1.5)
        if progress is not None:
            progress(scale * scale * full, full)
    return GrowResult(p, r0, start.order, 1.0, False)
