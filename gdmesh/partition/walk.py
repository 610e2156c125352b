"""The boundary walk: each disc's Voronoi cell as an upper envelope of sinusoids.

Seen from its centre c_i, the cell of disc i is star-shaped: the ray at angle
s leaves it at distance rho(s) = min_k rho_k(s), where rho_k is where the ray
meets the bisector of i and site k (gdp.md). In inverse form every site is a
sinusoid,
    1 / rho_k(s) = a_k + b_k . u(s),      u(s) = (cos s, sin s),
  disc k:  a_k = 2 (r_k - r_i) / m_k,  b_k = 2 (c_k - c_i) / m_k,
           m_k = |c_k - c_i|^2 - (r_k - r_i)^2  (> 0 for disjoint discs)
  side k:  a_k = 1 / (h_k + r_i),      b_k = -n_k / (h_k + r_i),  h_k = n_k.c_i - b_k
so the cell boundary is the upper envelope max_k (a_k + b_k.u). Site k beats
the current site j on the arc where (b_k - b_j).u > a_j - a_k; it takes over at
the arc's counterclockwise start phi - w, phi = arg(b_k - b_j),
cos w = (a_j - a_k) / |b_k - b_j|. That point is the Voronoi vertex (i, j, k):
x = c_i + u / (a_j + b_j.u). One step of the walk is this closed form for all
candidates k at once, and the first takeover ahead wins.

The walk starts at the gap to the nearest site (a point of the cell boundary,
by the triangle inequality) and stops after a full turn. In hull mode the
envelope can drop to <= 0 (rho = infinity: an unbounded cell): the edge with j
leaves to infinity at the end of j's positive arc, and the envelope comes back
with the site whose positive arc starts first after that.

All discs walk in lockstep, vectorized; rows that are done drop out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

TWO_PI = 2.0 * np.pi
ANGLE_TOL = 1e-10  # radians: an event this far behind still counts as "here" (co-circular ties)
TIE_TOL = 1e-9  # radians: two takeovers this close are one co-circular vertex


@dataclass
class WalkResult:
    """Events of the walks, one row each.

    vertex_sites (V, 3)  (i, j, k): disc i, its neighbour before and after the vertex
                         (counterclockwise around the vertex's circle)
    vertex_x (V, 2), vertex_t (V,): the tangent circle
    vertex_tie (V,) bool: another site took over at the same angle (co-circular sites)
    hull_sites (H, 2), hull_angle (H,), hull_kind (H,): +1 the edge (i, j) leaves
        to infinity at that angle of disc i, -1 it comes back from infinity
    failed_discs (F,) discs whose walk did not close within its step budget
    """

    vertex_sites: np.ndarray
    vertex_x: np.ndarray
    vertex_t: np.ndarray
    vertex_tie: np.ndarray
    hull_sites: np.ndarray
    hull_angle: np.ndarray
    hull_kind: np.ndarray
    failed_discs: np.ndarray


def sinusoids(sites, i, k):
    """(a, b) of site k seen from disc i (broadcast; k may be a box side)."""
    i, k = np.broadcast_arrays(np.asarray(i), np.asarray(k))
    n = sites.n_discs
    dk = np.where(k < n, k, 0)
    ci, ri = sites.centres[i], sites.radii[i]
    d = sites.centres[dk] - ci
    dr = sites.radii[dk] - ri
    m = np.einsum("...k,...k->...", d, d) - dr * dr
    m = np.where(k < n, m, 1.0)
    a = 2.0 * dr / m
    b = 2.0 * d / m[..., None]
    if len(sites.offsets):
        wk = np.where(k < n, 0, k - n)
        nrm = sites.normals[wk]
        h = np.einsum("...k,...k->...", nrm, ci) - sites.offsets[wk] + ri
        side = k >= n
        a = np.where(side, 1.0 / np.where(side, h, 1.0), a)
        b = np.where(side[..., None], -nrm / np.where(side, h, 1.0)[..., None], b)
    return a, b


def positive_arc(a, b):
    """Centre angle and half-width of the arc where a + b.u > 0 (where rho is finite)."""
    nb = np.hypot(b[..., 0], b[..., 1])
    phi = np.arctan2(b[..., 1], b[..., 0])
    w = np.arccos(np.clip(-a / np.maximum(nb, 1e-300), -1.0, 1.0))
    return phi, w


def _ahead(angle, start):
    """Counterclockwise advance from start to angle, in (-ANGLE_TOL, 2 pi - ANGLE_TOL]."""
    return np.mod(angle - start + ANGLE_TOL, TWO_PI) - ANGLE_TOL


def walk(sites, discs, candidates, hull_mode: bool, max_steps: int | None = None) -> WalkResult:
    """Walk the cells of ``discs`` (M,) against their ``candidates`` (M, K) (-1 = none)."""
    chunk = max(1, (1 << 17) // max(candidates.shape[1], 1))  # rows x candidates stays cache-sized
    parts = [_walk_chunk(sites, discs[s:s + chunk], candidates[s:s + chunk], hull_mode, max_steps)
             for s in range(0, max(len(discs), 1), chunk)]
    return WalkResult(*(np.concatenate([getattr(p, f) for p in parts]) for f in WalkResult.__dataclass_fields__))


def _walk_chunk(sites, discs, cand, hull_mode, max_steps):
    m, kw = cand.shape
    steps = max_steps or (2 * kw + 8)
    valid = cand >= 0
    with np.errstate(invalid="ignore", divide="ignore"):  # padding rows, masked next
        a, b = sinusoids(sites, discs[:, None], np.where(valid, cand, 0))
    a = np.where(valid, a, -np.inf)  # never on the envelope
    b = np.where(valid[..., None], b, 0.0)
    # start: the direction of the nearest candidate, where its sinusoid is highest
    nb = np.hypot(b[..., 0], b[..., 1])
    slot = np.argmax(np.where(valid, a + nb, -np.inf), axis=1)
    rows_all = np.arange(m)
    angle = np.arctan2(b[rows_all, slot, 1], b[rows_all, slot, 0])
    acc = np.zeros(m)
    done = np.zeros(m, bool)
    failed = ~valid.any(axis=1)
    done |= failed
    out_v, out_h = [], []
    rows = rows_all
    for _ in range(steps):
        rows = rows[~done[rows]]
        if not len(rows):
            break
        nr = len(rows)
        ar = np.arange(nr)
        s, sl = angle[rows], slot[rows]
        A, B = a[rows], b[rows]
        aj, bj = A[ar, sl], B[ar, sl]
        db = B - bj[:, None, :]
        ndb = np.hypot(db[..., 0], db[..., 1])
        with np.errstate(invalid="ignore", divide="ignore"):
            cosw = (aj[:, None] - A) / ndb
        usable = (np.abs(cosw) <= 1.0 + 1e-12) & (ndb > 0)
        usable[ar, sl] = False
        cosw = np.clip(np.where(usable, cosw, 1.0), -1.0, 1.0)
        sinw = np.sqrt(1.0 - cosw * cosw)
        ex, ey = db[..., 0] / np.where(ndb > 0, ndb, 1.0), db[..., 1] / np.where(ndb > 0, ndb, 1.0)
        # u at the takeover: e rotated clockwise by w
        ux, uy = cosw * ex + sinw * ey, cosw * ey - sinw * ex
        inv_rho = aj[:, None] + bj[:, None, 0] * ux + bj[:, None, 1] * uy
        usable &= inv_rho > 0
        delta = np.where(usable, _ahead(np.arctan2(uy, ux), s[:, None]), np.inf)
        if delta.shape[1] > 1:
            two = np.argpartition(delta, 1, axis=1)[:, :2]
            kk = two[:, 0]
            d_best = delta[ar, kk]
            with np.errstate(invalid="ignore"):  # inf - inf where nothing is ahead
                tie = delta[ar, two[:, 1]] - d_best < TIE_TOL
        else:
            kk = np.zeros(nr, np.int64)
            d_best = delta[:, 0]
            tie = np.zeros(nr, bool)
        if hull_mode:
            phi, w = positive_arc(aj, bj)
            d_end = _ahead(phi + w, s)
            to_inf = d_best > d_end
        else:
            to_inf = np.zeros(nr, bool)
        finite = np.isfinite(d_best)
        vtx = ~to_inf & finite & (acc[rows] + d_best <= TWO_PI)
        sel = np.flatnonzero(vtx)
        if len(sel):
            u = np.stack([ux[sel, kk[sel]], uy[sel, kk[sel]]], 1)
            rho = 1.0 / inv_rho[sel, kk[sel]]
            i = discs[rows[sel]]
            out_v.append((np.stack([i, cand[rows[sel], sl[sel]], cand[rows[sel], kk[sel]]], 1),
                          sites.centres[i] + rho[:, None] * u, rho - sites.radii[i], tie[sel]))
        closed = ~to_inf & finite & (acc[rows] + d_best > TWO_PI)
        slot[rows[vtx]] = kk[vtx]
        angle[rows[vtx]] = s[vtx] + d_best[vtx]
        acc[rows[vtx]] += d_best[vtx]
        stuck = ~to_inf & ~finite  # no event at all: the candidates cannot close the cell
        failed[rows[stuck]] = True
        done[rows[closed | stuck]] = True
        if hull_mode and to_inf.any():
            sel = np.flatnonzero(to_inf)
            r_ = rows[sel]
            s_end = s[sel] + d_end[sel]
            phi_k, w_k = positive_arc(A[sel], B[sel])
            d_start = np.where(np.isfinite(A[sel]), _ahead(phi_k - w_k, s_end[:, None]), np.inf)
            back = np.argmin(d_start, axis=1)
            d_back = d_start[np.arange(len(sel)), back]
            i = discs[r_]
            keep_end = acc[r_] + d_end[sel] <= TWO_PI
            keep_back = acc[r_] + d_end[sel] + d_back <= TWO_PI
            out_h.append((np.concatenate([np.stack([i, cand[r_, sl[sel]]], 1)[keep_end],
                                          np.stack([i, cand[r_, back]], 1)[keep_back]]),
                          np.concatenate([s_end[keep_end], (s_end + d_back)[keep_back]]),
                          np.concatenate([np.ones(keep_end.sum(), np.int8), -np.ones(keep_back.sum(), np.int8)])))
            acc[r_] += d_end[sel] + d_back
            slot[r_] = back
            angle[r_] = s_end + d_back
            done[r_[acc[r_] > TWO_PI]] = True
    failed |= ~done
    if out_v:
        vs, vx, vt, vtie = (np.concatenate(p) for p in zip(*out_v))
    else:
        vs, vx, vt, vtie = np.zeros((0, 3), np.int64), np.zeros((0, 2)), np.zeros(0), np.zeros(0, bool)
    if out_h:
        hs, ha, hk = (np.concatenate(p) for p in zip(*out_h))
    else:
        hs, ha, hk = np.zeros((0, 2), np.int64), np.zeros(0), np.zeros(0, np.int8)
    return WalkResult(vs.astype(np.int64), vx, vt, vtie, hs.astype(np.int64), ha, hk, discs[failed])
