"""The certificate every partition carries: checked, not assumed.

- empty circles: no site is closer to a triangle's centre than its radius
  (a bucket grid over the discs, a KD-tree for circles whose search square
  holds many; the box sides directly), to a relative tolerance;
- Euler: V - E + T = 1 and 3T + h = 2E (h = open channel ends: hull or corner);
- area: discs + triangles + channels (exact boundary integrals of their
  curved sides) add up to the domain's area, to round-off;
- consistency: both sites of every channel agree on it, and every triangle
  side is the end of exactly one channel.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np
from numba import njit

from gdmesh.geometry.grid import window

EMPTY_RTOL = 1e-8  # of the input size: round-off plus the co-circular merge tolerance
AREA_RTOL = 1e-9


def _cross(p, q):
    return p[..., 0] * q[..., 1] - p[..., 1] * q[..., 0]


def channel_areas(part) -> np.ndarray:
    """Exact area of every channel, from its boundary: the arc on a, the end
    segments, and the side on b (an arc of b, or straight)."""
    s = part.sites
    # the boundary integral is translation invariant: take it about a point near
    # the data, or coordinates far from the origin (1e5) cancel away the area
    return _channel_areas(part.channel_sites, part.channel_range, part.channel_corners, s.centres, s.radii,
                          s.n_discs, origin(s))


@njit(cache=True, nogil=True, inline="always")
def _arc(cx, cy, r, a, b):
    """Integral of (x dy - y dx) along the circle (c, r) from angle a to b (b >= a)."""
    return r * r * (b - a) + r * cx * (np.sin(b) - np.sin(a)) - r * cy * (np.cos(b) - np.cos(a))


@njit(cache=True, nogil=True)
def _channel_areas(sites, rng, corners, centres, radii, n, o):
    area = np.empty(len(sites))
    p = np.empty((4, 2))
    for c in range(len(sites)):
        for k in range(4):
            p[k, 0] = corners[c, k, 0] - o[0]
            p[k, 1] = corners[c, k, 1] - o[1]
        a, b = sites[c, 0], sites[c, 1]
        if a >= n:  # two box sides: the corner polygon
            tot = 0.0
            for k in range(4):
                q = (k + 1) % 4
                tot += p[k, 0] * p[q, 1] - p[k, 1] * p[q, 0]
            area[c] = 0.5 * abs(tot)
            continue
        # corners A0, A1, B1, B0
        total = (_arc(centres[a, 0] - o[0], centres[a, 1] - o[1], radii[a], rng[c, 0], rng[c, 1])
                 + (p[1, 0] * p[2, 1] - p[1, 1] * p[2, 0]) + (p[3, 0] * p[0, 1] - p[3, 1] * p[0, 0]))
        if b < n:
            cx, cy = centres[b, 0] - o[0], centres[b, 1] - o[1]
            psi1 = np.arctan2(p[2, 1] - cy, p[2, 0] - cx)
            # a zero-length channel has psi0 == psi1; a real one never wraps b fully
            psi0 = psi1 + (np.arctan2(p[3, 1] - cy, p[3, 0] - cx) - psi1) % (2 * np.pi)
            side_b = _arc(cx, cy, radii[b], psi1, psi0)
        else:
            side_b = p[2, 0] * p[3, 1] - p[2, 1] * p[3, 0]
        area[c] = -0.5 * (total + side_b)
    return area


def origin(sites) -> np.ndarray:
    """A point near the data, about which areas are integrated."""
    if sites.box is not None:
        b = sites.box
        return np.array([0.5 * (b.x0 + b.x1), 0.5 * (b.y0 + b.y1)])
    return sites.centres.mean(axis=0)


def triangle_areas(part) -> np.ndarray:
    p = part.triangle_points
    return 0.5 * _cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])


def worst_empty_violation(part) -> float:
    """max over triangles of (t - distance of the nearest site) / input size; <= 0 is empty."""
    s = part.sites
    if part.n_triangles == 0:
        return 0.0
    v, t = part.triangle_center, part.triangle_radius
    # a circle's centre and radius are floats: its distances are known to a few ulps
    # of |v| + t, which is far above the input size's 1e-8 for a far circle (t ~ 1e9
    # behind a near-collinear hull side); below it a violation is not measurable
    t = t - 8 * np.spacing(np.abs(v).max(axis=1) + np.abs(t))
    worst = -np.inf
    if s.n_discs:
        rmax = s.radii.max()
        # most circles are small: a bucket grid over the centres answers them; the few
        # whose search square holds many discs (far hull circles) go to a KD-tree
        worst, rest = _grid_worst(s.centres, s.radii, v, t, rmax, s.grid, GRID_LIMIT)
        if len(rest):
            worst = max(worst, _kd_worst(s, v[rest], t[rest], rmax))
    if len(s.offsets):
        walls = v @ s.normals.T - s.offsets
        worst = max(worst, float(np.max(t[:, None] - walls)))
    return float(worst) / s.scale


def _kd_worst(s, v, t, rmax) -> float:
    """max over the circles (v, t) of (t - the least gap of a disc to v), by a KD-tree."""
    from scipy.spatial import cKDTree  # here: 0.2 s of start-up, and the grid answers most

    tree = cKDTree(s.centres)
    k = min(s.n_discs, 8)
    d, idx = tree.query(v, k=k, workers=-1)
    d, idx = d.reshape(len(t), k), idx.reshape(len(t), k)
    worst = np.max(t - (d - s.radii[idx]).min(axis=1))
    unsure = np.flatnonzero(d[:, -1] - rmax < t)  # a farther disc might still reach the circle
    if len(unsure) and k < s.n_discs:
        near = tree.query_ball_point(v[unsure], t[unsure] + rmax)
        for row, members in zip(unsure, near):
            m = np.asarray(members, int)
            worst = max(worst, t[row] - np.min(np.linalg.norm(s.centres[m] - v[row], axis=1) - s.radii[m]))
    return worst


GRID_LIMIT = 128  # discs in a circle's search square beyond which the KD-tree answers it


@njit(cache=True, nogil=True)
def _grid_worst(centres, radii, v, t, rmax, grid, limit):
    """max over the circles of (t - the least gap of a disc to their centre), over those whose
    search square (every disc that can reach the circle: centre within t + rmax) holds at
    most ``limit`` discs; and the rows of the others."""
    worst = -np.inf
    rest = np.zeros(len(t), np.bool_)
    for p in range(len(t)):
        ix0, ix1, iy0, iy1, count = window(v[p, 0], v[p, 1], t[p] + rmax, grid)
        if count < 0 or count > limit:
            rest[p] = True
            continue
        least = np.inf
        for iy in range(iy0, iy1 + 1):
            for c in range(iy * grid.nx + ix0, iy * grid.nx + ix1 + 1):
                for m in grid.items[grid.start[c]:grid.start[c + 1]]:
                    dx, dy = centres[m, 0] - v[p, 0], centres[m, 1] - v[p, 1]
                    least = min(least, np.sqrt(dx * dx + dy * dy) - radii[m])
        worst = max(worst, t[p] - least)
    return worst, np.flatnonzero(rest)


def domain_area(part, hull) -> float:
    s = part.sites
    return s.box.area if s.box is not None else hull.area(s.centres, s.radii)


def certify(part, hull, consistent: bool, area_unit: float = 1.0) -> dict:
    """The certificate of ``part``; its areas are reported times ``area_unit`` (the frame's
    unit squared: in the input's units)."""
    failures = []
    V, E, T = part.n_sites, part.n_channels, part.n_triangles
    h = int(np.sum(part.channel_triangles < 0))
    if V - E + T != 1:
        failures.append(f"Euler: V - E + T = {V - E + T}, expected 1")
    if 3 * T + h != 2 * E:
        failures.append(f"Euler: 3T + h = {3 * T + h} but 2E = {2 * E}")
    with ThreadPoolExecutor(1) as pool:  # independent checks; the compiled grid search releases the GIL
        job = pool.submit(worst_empty_violation, part)
        ch_area = channel_areas(part)
        worst = job.result()
    if worst > EMPTY_RTOL:
        failures.append(f"a triangle's circle is not empty (a site reaches {worst:.3g} of the input size inside)")
    tri_area = triangle_areas(part)
    total = float(np.pi * np.sum(part.sites.radii ** 2) + tri_area.sum() + ch_area.sum())
    dom = domain_area(part, hull)
    rel = abs(total - dom) / dom
    if rel > AREA_RTOL:
        failures.append(f"areas: the elements cover {total * area_unit:.12g}, the domain is {dom * area_unit:.12g}")
    if np.any(ch_area < -AREA_RTOL * dom) or np.any(tri_area < -AREA_RTOL * dom):
        failures.append("an element has negative area")
    if not consistent:
        failures.append("channels: the two sites of a channel disagree about it")
    if T and np.any(part.triangle_channels < 0):
        failures.append("a triangle side is the end of no channel")
    return {
        "ok": not failures,
        "failures": failures,
        "sites": V, "channels": E, "triangles": T, "open_ends": h,
        "euler": {"V-E+T": V - E + T, "3T+h": 3 * T + h, "2E": 2 * E},
        "empty_circles": {"worst_violation": worst, "tolerance": EMPTY_RTOL,
                          "note": "max (t - nearest site distance) / input size"},
        "area": {"domain": dom * area_unit, "elements": total * area_unit, "relative_error": rel},
        "co_circular_splits": int(len(part.split_sites_indptr) - 1),
    }
