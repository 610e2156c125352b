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

import os
from concurrent.futures import ThreadPoolExecutor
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

    @classmethod
    def empty(cls) -> "WalkResult":
        return cls(np.zeros((0, 3), np.int64), np.zeros((0, 2)), np.zeros(0), np.zeros(0, bool),
                   np.zeros((0, 2), np.int64), np.zeros(0), np.zeros(0, np.int8), np.zeros(0, np.int64))

    @classmethod
    def concat(cls, parts) -> "WalkResult":
        return cls(*(np.concatenate([getattr(p, f) for p in parts]) for f in cls.__dataclass_fields__))

    def without(self, discs_mask) -> "WalkResult":
        """The events of the discs not in ``discs_mask`` (a bool per disc)."""
        keep_v, keep_h = ~discs_mask[self.vertex_sites[:, 0]], ~discs_mask[self.hull_sites[:, 0]]
        return WalkResult(self.vertex_sites[keep_v], self.vertex_x[keep_v], self.vertex_t[keep_v],
                          self.vertex_tie[keep_v], self.hull_sites[keep_h], self.hull_angle[keep_h],
                          self.hull_kind[keep_h], self.failed_discs[~discs_mask[self.failed_discs]])


def sinusoids(sites, i, k):
    """(a, b) of site k seen from disc i (broadcast; k may be a box side)."""
    i, k = np.broadcast_arrays(np.asarray(i), np.asarray(k))
    n = sites.n_discs
    shape = k.shape
    i, k = i.reshape(-1), k.reshape(-1)
    a = np.empty(len(k))
    b = np.empty((len(k), 2))
    disc = k < n
    d_ = np.flatnonzero(disc) if len(sites.offsets) else slice(None)
    ci, ri = sites.centres[i[d_]], sites.radii[i[d_]]
    d = sites.centres[k[d_]] - ci
    dr = sites.radii[k[d_]] - ri
    m = d[:, 0] ** 2 + d[:, 1] ** 2 - dr * dr
    a[d_] = 2.0 * dr / m
    b[d_] = (2.0 / m)[:, None] * d
    if len(sites.offsets):
        w = np.flatnonzero(~disc)
        nrm = sites.normals[k[w] - n]
        ci = sites.centres[i[w]]
        h = ci[:, 0] * nrm[:, 0] + ci[:, 1] * nrm[:, 1] - sites.offsets[k[w] - n] + sites.radii[i[w]]
        a[w] = 1.0 / h
        b[w] = -nrm / h[:, None]
    return a.reshape(shape), b.reshape(shape + (2,))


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
    """Walk the cells of ``discs`` (M,) against their ``candidates`` (M, K) (-1 = none).

    Chunks are independent and run on all cores (numpy releases the GIL); the
    result does not depend on the number of threads.
    """
    chunk = max(1, (1 << 16) // max(candidates.shape[1], 1))  # rows x candidates stays cache-sized
    starts = range(0, max(len(discs), 1), chunk)
    job = lambda s: _walk_chunk(sites, discs[s:s + chunk], candidates[s:s + chunk], hull_mode, max_steps)
    workers = min(os.cpu_count() or 1, len(starts))
    if workers > 1:
        with ThreadPoolExecutor(workers) as pool:
            parts = list(pool.map(job, starts))
    else:
        parts = [job(s) for s in starts]
    return WalkResult.concat(parts)


def _walk_chunk(sites, discs, cand, hull_mode, max_steps):
    m, kw = cand.shape
    steps = max_steps or (2 * kw + 8)
    valid = cand >= 0
    with np.errstate(invalid="ignore", divide="ignore"):  # padding rows, masked next
        a, b = sinusoids(sites, discs[:, None], np.where(valid, cand, 0))
    a = np.where(valid, a, -np.inf)  # never on the envelope
    b = np.where(valid[..., None], b, 0.0)
    # start: the direction of the nearest candidate, where its sinusoid is highest
    nb = np.sqrt(b[..., 0] ** 2 + b[..., 1] ** 2)
    slot = np.argmax(np.where(valid, a + nb, -np.inf), axis=1)
    rows_all = np.arange(m)
    angle = np.arctan2(b[rows_all, slot, 1], b[rows_all, slot, 0])
    acc = np.zeros(m)
    done = np.zeros(m, bool)
    failed = ~valid.any(axis=1)
    done |= failed
    out_v, out_h = [], []
    rows = rows_all
    with np.errstate(invalid="ignore", divide="ignore"):  # padding and 'no takeover' entries are masked
        for _ in range(steps):
            rows = rows[~done[rows]]
            if not len(rows):
                break
            nr = len(rows)
            ar = np.arange(nr)
            s, sl = angle[rows], slot[rows]
            A, B = (a, b) if nr == m else (a[rows], b[rows])  # no copy while every row walks
            aj, bj = A[ar, sl], B[ar, sl]
            # in the frame of s' = s - ANGLE_TOL: there the angle ahead is the angle itself
            cs, sn = np.cos(s - ANGLE_TOL), np.sin(s - ANGLE_TOL)
            bjx, bjy = cs * bj[:, 0] + sn * bj[:, 1], cs * bj[:, 1] - sn * bj[:, 0]
            dbx = cs[:, None] * B[..., 0] + sn[:, None] * B[..., 1] - bjx[:, None]
            dby = cs[:, None] * B[..., 1] - sn[:, None] * B[..., 0] - bjy[:, None]
            ndb2 = dbx * dbx + dby * dby
            inv = 1.0 / np.sqrt(ndb2)
            # takeover exists where |a_j - a_k| <= |b_k - b_j| (never for k = j: 0 * inf)
            cosw = (aj[:, None] - A) * inv
            usable = np.abs(cosw) <= 1.0 + 1e-12
            usable[ar, sl] = False
            cosw = np.clip(cosw, -1.0, 1.0)
            sinw = np.sqrt(1.0 - cosw * cosw) * inv
            cosw *= inv
            # u at the takeover: (b_k - b_j) / |.| rotated clockwise by w
            ux, uy = cosw * dbx + sinw * dby, cosw * dby - sinw * dbx
            inv_rho = aj[:, None] + bjx[:, None] * ux + bjy[:, None] * uy
            # 1/rho at round-off level is a vertex at infinity (collinear equal discs), not a vertex
            usable &= inv_rho > 1e-10 * np.sqrt(bjx * bjx + bjy * bjy)[:, None]
            # the first takeover ahead: ordered by a pseudo-angle (monotone in the angle,
            # no arctan2 per candidate), the two first measured exactly. The diamond angle
            # (1 - x / (|x| + |y|) above the axis, 3 + x / (|x| + |y|) below) has slope >= 1/2
            # everywhere; uy itself is flat at 90 degrees, where two takeovers 1e-9 apart
            # (a near co-circular lattice cell, seen from a corner disc) rounded to one value
            q = ux / (np.abs(ux) + np.abs(uy))
            pseudo = np.where(usable, np.where(uy >= 0, 1.0 - q, 3.0 + q), np.inf)
            kk = np.argmin(pseudo, axis=1)
            ukx, uky = ux[ar, kk], uy[ar, kk]
            d_best = np.where(np.isfinite(pseudo[ar, kk]), np.mod(np.arctan2(uky, ukx), TWO_PI) - ANGLE_TOL, np.inf)
            if pseudo.shape[1] > 1:
                pseudo[ar, kk] = np.inf
                k2 = np.argmin(pseudo, axis=1)
                d_two = np.where(np.isfinite(pseudo[ar, k2]),
                                 np.mod(np.arctan2(uy[ar, k2], ux[ar, k2]), TWO_PI) - ANGLE_TOL, np.inf)
                tie = d_two - d_best < TIE_TOL  # inf - inf: nothing ahead
            else:
                tie = np.zeros(nr, bool)
            if hull_mode:
                phi, w = positive_arc(aj, bj)
                d_end = _ahead(phi + w, s)
                to_inf = d_best > d_end
            else:
                to_inf = np.zeros(nr, bool)
            # a takeover at the very point of the previous one ends a co-circular chain
            tie |= (np.abs(d_best) < TIE_TOL) & (acc[rows] > 0)
            finite = np.isfinite(d_best)
            vtx = ~to_inf & finite & (acc[rows] + d_best <= TWO_PI)
            sel = np.flatnonzero(vtx)
            if len(sel):
                c_, s_ = cs[sel], sn[sel]  # back from the frame of s'
                u = np.stack([c_ * ukx[sel] - s_ * uky[sel], s_ * ukx[sel] + c_ * uky[sel]], 1)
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
                # ties (discs on one tangent line): the one rising fastest comes first
                first = d_start.min(axis=1)
                s_b = s_end + np.maximum(first, 0.0)
                rise = B[sel, :, 0] * -np.sin(s_b)[:, None] + B[sel, :, 1] * np.cos(s_b)[:, None]
                back = np.argmax(np.where(d_start <= first[:, None] + TIE_TOL, rise, -np.inf), axis=1)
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
    e = WalkResult.empty()
    vs, vx, vt, vtie = (np.concatenate(p) for p in zip(*out_v)) if out_v else \
        (e.vertex_sites, e.vertex_x, e.vertex_t, e.vertex_tie)
    hs, ha, hk = (np.concatenate(p) for p in zip(*out_h)) if out_h else (e.hull_sites, e.hull_angle, e.hull_kind)
    return WalkResult(vs.astype(np.int64), vx, vt, vtie, hs.astype(np.int64), ha, hk, discs[failed])
