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
envelope can drop to <= 0 (rho = infinity: an unbounded cell). It does so
exactly where disc i is extreme (a_k + b_k.u <= 0 for all k is
c_k.u + r_k <= c_i.u + r_i), i.e. on i's arcs of the disc hull, so the walks
take these sectors from the hull chain (HullSectors): at an arc's start the
edge with the previous hull disc leaves to infinity, at its end the edge with
the next one comes back. One decision per hull side, shared by all its discs
and by the hull: discs on one tangent line to the hull's tolerance (their
tangent circle ~1e10 sizes away) are all on the side (no vertex), the others
are not (a far vertex), never both.

All discs walk in lockstep, vectorized; rows that are done drop out.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from gdmesh.geometry.hull import ANGLE_TOL as HULL_ANGLE_TOL

TWO_PI = 2.0 * np.pi
ANGLE_TOL = 1e-10  # radians: an event this far behind still counts as "here" (co-circular ties)
TIE_TOL = 1e-9  # radians: two takeovers this close are one co-circular vertex
# A takeover this close before the start of a hull sector, from the sector's
# previous disc, is the sector itself: the hull resolves directions to its
# ANGLE_TOL only (discs tied on one tangent line), so it counts as at infinity.
SECTOR_TOL = HULL_ANGLE_TOL
# 1/rho below 64 ulps of the sinusoid's size (|a| + |b|) is its round-off: 1/rho = 0
INF_ULPS = 64 * np.finfo(float).eps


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


@dataclass
class HullSectors:
    """The unbounded directions of every disc's cell: its arcs of the disc hull.

    start, end (N, S): the arc's directions (end >= start; +inf pads);
    prev, next (N, S): the hull discs before and after the arc (-1 pads).
    """

    start: np.ndarray
    end: np.ndarray
    prev: np.ndarray
    next: np.ndarray

    @classmethod
    def from_hull(cls, hull, n) -> "HullSectors":
        s = np.asarray(hull.sites, np.int64)
        if len(s) < 2:
            return cls(np.full((n, 1), np.inf), np.full((n, 1), np.inf), np.full((n, 1), -1), np.full((n, 1), -1))
        order = np.argsort(s, kind="stable")
        counts = np.bincount(s, minlength=n)
        width = int(counts.max())
        slot = np.arange(len(s)) - np.concatenate([[0], np.cumsum(counts)[:-1]])[s[order]]
        out = [np.full((n, width), np.inf), np.full((n, width), np.inf), np.full((n, width), -1), np.full((n, width), -1)]
        for arr, val in zip(out, (hull.theta[:, 0], hull.theta[:, 1], np.roll(s, 1), np.roll(s, -1))):
            arr[s[order], slot] = val[order]
        return cls(*out)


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


def _leave_and_back(out_h, acc, slot, angle, done, i, r_, j, s_end, d_end, d_back, q, q_slot):
    """Rows r_ (discs i): the edge with j leaves to infinity at s_end (d_end ahead), the one
    with q (candidate slot q_slot) comes back d_back later; events past the full turn are dropped."""
    keep_end = acc[r_] + d_end <= TWO_PI
    keep_back = acc[r_] + d_end + d_back <= TWO_PI
    out_h.append((np.concatenate([np.stack([i, j], 1)[keep_end], np.stack([i, q], 1)[keep_back]]),
                  np.concatenate([s_end[keep_end], (s_end + d_back)[keep_back]]),
                  np.concatenate([np.ones(keep_end.sum(), np.int8), -np.ones(keep_back.sum(), np.int8)])))
    acc[r_] += d_end + d_back
    slot[r_] = q_slot
    angle[r_] = s_end + d_back
    done[r_[acc[r_] > TWO_PI]] = True


def walk(sites, discs, candidates, hull_mode: bool, max_steps: int | None = None,
         sectors: HullSectors | None = None, far=None) -> WalkResult:
    """Walk the cells of ``discs`` (M,) against their ``candidates`` (M, K) (-1 = none).

    In hull mode the cells are unbounded on their ``sectors`` (default: those of
    disc_hull(sites)); a sector's previous and next discs must be candidates.
    ``far`` (a bool per disc): cells the hull says are bounded whose far vertices
    count all the same (only round-off is at infinity, as on the hull).
    Chunks are independent and run on all cores (numpy releases the GIL); the
    result does not depend on the number of threads.
    """
    if hull_mode and sectors is None:
        from gdmesh.geometry.hull import disc_hull
        sectors = HullSectors.from_hull(disc_hull(sites.centres, sites.radii), sites.n_discs)
    chunk = max(1, (1 << 16) // max(candidates.shape[1], 1))  # rows x candidates stays cache-sized
    starts = range(0, max(len(discs), 1), chunk)
    far = np.zeros(sites.n_discs, bool) if far is None else far
    job = lambda s: _walk_chunk(sites, discs[s:s + chunk], candidates[s:s + chunk], sectors if hull_mode else None,
                                max_steps, far[discs[s:s + chunk]])
    workers = min(os.cpu_count() or 1, len(starts))
    if workers > 1:
        with ThreadPoolExecutor(workers) as pool:
            parts = list(pool.map(job, starts))
    else:
        parts = [job(s) for s in starts]
    return WalkResult.concat(parts)


def _walk_chunk(sites, discs, cand, sectors, max_steps, far):
    m, kw = cand.shape
    hull_mode = sectors is not None
    if hull_mode:
        sec_s, sec_e, sec_p, sec_q = (x[discs] for x in (sectors.start, sectors.end, sectors.prev, sectors.next))
        has_sec = np.isfinite(sec_s[:, 0])  # (padding is last)
        far_ok = has_sec | far
        last_sec = np.full(m, -1)  # the sector the walk came back from: not again within the turn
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
            # 1/rho at round-off level is a vertex at infinity (collinear equal discs), not a
            # vertex. On a hull disc the hull decides what is at infinity (its sectors), so
            # only round-off is; a cell the hull says is bounded keeps 1e-10 (far vertices
            # there are missing candidates; their huge circles would make every disc one)
            nbj = np.sqrt(bjx * bjx + bjy * bjy)
            far = 1e-10 * nbj if not hull_mode else \
                np.where(far_ok[rows], INF_ULPS * (np.abs(aj) + nbj), 1e-10 * nbj)
            usable &= inv_rho > far[:, None]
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
            to_inf = np.zeros(nr, bool)
            if hull_mode:
                # bounded per the hull: an end of j's positive arc (missing candidates) is
                # followed as before; its unmatched events send the cell back
                fr = np.flatnonzero(~has_sec[rows])
                if len(fr):
                    phi, w = positive_arc(aj[fr], bj[fr])
                    d_end = _ahead(phi + w, s[fr])
                    go = d_best[fr] > d_end
                    to_inf[fr[go]] = True
                    fr, d_end = fr[go], d_end[go]
                hs = np.flatnonzero(has_sec[rows])
                if len(hs):
                    r_ = rows[hs]
                    d_sec = np.where(np.isfinite(sec_s[r_]), _ahead(sec_s[r_], s[hs, None]), np.inf)
                    # the sector just left (possibly of zero length) is next a full turn later
                    came = np.flatnonzero(last_sec[r_] >= 0)
                    k_ = last_sec[r_[came]]
                    # (measured with _ahead: back 1e-16 before a zero-length sector's start is not 2 pi after it)
                    d_sec[came, k_] = TWO_PI - _ahead(s[hs[came]], sec_s[r_[came], k_])
                    k_sec = np.argmin(d_sec, axis=1)
                    d_sec = d_sec[np.arange(len(hs)), k_sec]
                    from_prev = cand[r_, sl[hs]] == sec_p[r_, k_sec]
                    go = np.isfinite(d_sec) & ((d_best[hs] >= d_sec) | (from_prev & (d_best[hs] > d_sec - SECTOR_TOL)))
                    to_inf[hs[go]] = True
                    hs, k_sec, d_sec = hs[go], k_sec[go], d_sec[go]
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
            if hull_mode and len(fr):
                sel = fr
                r_ = rows[sel]
                s_end = s[sel] + d_end
                phi_k, w_k = positive_arc(A[sel], B[sel])
                d_start = np.where(np.isfinite(A[sel]), _ahead(phi_k - w_k, s_end[:, None]), np.inf)
                # ties (discs on one tangent line): the one rising fastest comes first
                first = d_start.min(axis=1)
                s_b = s_end + np.maximum(first, 0.0)
                rise = B[sel, :, 0] * -np.sin(s_b)[:, None] + B[sel, :, 1] * np.cos(s_b)[:, None]
                back = np.argmax(np.where(d_start <= first[:, None] + TIE_TOL, rise, -np.inf), axis=1)
                _leave_and_back(out_h, acc, slot, angle, done, discs[r_], r_, cand[r_, sl[sel]], s_end, d_end,
                                d_start[np.arange(len(sel)), back], cand[r_, back], back)
            if hull_mode and len(hs):
                # the edge with the current site leaves to infinity at the sector's start
                # and the one with the sector's next disc comes back at its end
                r_ = rows[hs]
                q = sec_q[r_, k_sec]
                is_q = cand[r_] == q[:, None]
                missing = ~is_q.any(axis=1)  # (hull neighbours are candidates: not expected)
                failed[r_[missing]] = True
                done[r_[missing]] = True
                last_sec[r_] = k_sec
                _leave_and_back(out_h, acc, slot, angle, done, discs[r_], r_, cand[r_, sl[hs]], s[hs] + d_sec, d_sec,
                                sec_e[r_, k_sec] - sec_s[r_, k_sec], q, np.argmax(is_q, axis=1))
    failed |= ~done
    e = WalkResult.empty()
    vs, vx, vt, vtie = (np.concatenate(p) for p in zip(*out_v)) if out_v else \
        (e.vertex_sites, e.vertex_x, e.vertex_t, e.vertex_tie)
    hs, ha, hk = (np.concatenate(p) for p in zip(*out_h)) if out_h else (e.hull_sites, e.hull_angle, e.hull_kind)
    return WalkResult(vs.astype(np.int64), vx, vt, vtie, hs.astype(np.int64), ha, hk, discs[failed])
