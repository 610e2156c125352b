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

Each cell is one compiled loop (numba); the cells run in chunks on every core.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from gdmesh.cores import on_cores, row_spans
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
        if len(parts) == 1:
            return parts[0]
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
    a, b = _sinusoids(sites.centres, sites.radii, sites.normals, sites.offsets, sites.n_discs,
                      np.ascontiguousarray(i.reshape(-1), np.int64), np.ascontiguousarray(k.reshape(-1), np.int64))
    return a.reshape(k.shape), b.reshape(k.shape + (2,))


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def sinusoid(centres, radii, normals, offsets, n, i, k):
    """(a, bx, by) of site k seen from disc i (the module doc's closed forms)."""
    if k < n:
        dx = centres[k, 0] - centres[i, 0]
        dy = centres[k, 1] - centres[i, 1]
        dr = radii[k] - radii[i]
        m = dx * dx + dy * dy - dr * dr
        t = 2.0 / m
        return 2.0 * dr / m, t * dx, t * dy
    w = k - n
    nx, ny = normals[w, 0], normals[w, 1]
    h = centres[i, 0] * nx + centres[i, 1] * ny - offsets[w] + radii[i]
    return 1.0 / h, -nx / h, -ny / h


@njit(cache=True, nogil=True, error_model="numpy")
def _sinusoids(centres, radii, normals, offsets, n, i, k):
    a = np.empty(len(k))
    b = np.empty((len(k), 2))
    for r in range(len(k)):
        a[r], b[r, 0], b[r, 1] = sinusoid(centres, radii, normals, offsets, n, i[r], k[r])
    return a, b


def positive_arc(a, b):
    """Centre angle and half-width of the arc where a + b.u > 0 (where rho is finite)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    phi, w = _positive_arcs(np.ascontiguousarray(a.reshape(-1)), np.ascontiguousarray(b.reshape(-1, 2)))
    return phi.reshape(a.shape), w.reshape(a.shape)


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _positive_arc(a, bx, by):
    nb = math.hypot(bx, by)
    c = min(max(-a / max(nb, 1e-300), -1.0), 1.0)
    return math.atan2(by, bx), math.acos(c)


@njit(cache=True, nogil=True, error_model="numpy")
def _positive_arcs(a, b):
    phi, w = np.empty(len(a)), np.empty(len(a))
    for r in range(len(a)):
        phi[r], w[r] = _positive_arc(a[r], b[r, 0], b[r, 1])
    return phi, w


def walk(sites, discs, candidates, hull_mode: bool, max_steps=None,
         sectors: HullSectors | None = None, far=None, whole=False) -> WalkResult:
    """Walk the cells of ``discs`` (M,) against their ``candidates`` (M, K) (-1 = none),
    each for at most ``max_steps`` (one for all, or one per row; default 2 K + 8).

    In hull mode the cells are unbounded on their ``sectors`` (default: those of
    disc_hull(sites)); a sector's previous and next discs must be candidates.
    ``far`` (a bool per disc): cells the hull says are bounded whose far vertices
    count all the same (only round-off is at infinity, as on the hull).
    Chunks are independent and run on all cores; the result does not depend on
    the number of threads. ``whole``: room for every step of every walk (else for
    the usual number of vertices; discs beyond it are walked again with ``whole``).
    """
    if hull_mode and sectors is None:
        from gdmesh.geometry.hull import disc_hull
        sectors = HullSectors.from_hull(disc_hull(sites.centres, sites.radii), sites.n_discs)
    far = np.zeros(sites.n_discs, bool) if far is None else far
    steps = np.broadcast_to(np.asarray(2 * candidates.shape[1] + 8 if max_steps is None else max_steps, np.int64),
                            (len(discs),))
    # a few chunks per core (cells differ in work), each a compiled loop that holds no GIL
    spans = row_spans(len(discs), least=1 << 12, per_core=4)
    # one set of outputs for all chunks, allocated here: a region per chunk, sized for the
    # rows a cell has on average (6) and its largest walk; the regions are then closed up
    # in place. (Buffers of each chunk's step budget, made in the threads and then joined,
    # were 0.3 GB of fresh pages at 10^6 that the main thread could not reuse.)
    budget = [int(steps[a:b].sum()) for a, b in spans]
    cap_v = budget if whole else [min(n, ROWS_PER_CELL * (b - a) + int(steps[a:b].max(initial=0)))
                                  for n, (a, b) in zip(budget, spans)]
    cap_h = [2 * n if whole else min(2 * n, (b - a) // 8 + 2 * int(steps[a:b].max(initial=0)))
             for n, (a, b) in zip(budget, spans)] if hull_mode else [0] * len(spans)
    out = _Rows(sum(cap_v), sum(cap_h), len(discs))
    first_v, first_h = np.cumsum([0] + cap_v), np.cumsum([0] + cap_h)
    # the chunks' inputs, gathered here too (a thread's gathers stay in its own arena)
    m = len(discs)
    discs, cand, steps = np.asarray(discs, np.int64), np.ascontiguousarray(candidates, np.int64), np.array(steps)
    if hull_mode:
        sec = tuple(np.ascontiguousarray(x[discs]) for x in (sectors.start, sectors.end, sectors.prev, sectors.next))
    else:
        sec = (np.full((m, 1), np.inf),) * 2 + (np.full((m, 1), -1, np.int64),) * 2
    far_d = np.ascontiguousarray(far[discs], np.bool_)

    def job(c):
        a, b = spans[c]
        return _walk_rows(sites.centres, sites.radii, sites.normals, np.asarray(sites.offsets, float), sites.n_discs,
                          discs[a:b], cand[a:b], hull_mode, *(x[a:b] for x in sec), far_d[a:b], steps[a:b],
                          out.v_sites[first_v[c]:first_v[c + 1]], out.v_x[first_v[c]:first_v[c + 1]],
                          out.v_t[first_v[c]:first_v[c + 1]], out.v_tie[first_v[c]:first_v[c + 1]],
                          out.h_sites[first_h[c]:first_h[c + 1]], out.h_angle[first_h[c]:first_h[c + 1]],
                          out.h_kind[first_h[c]:first_h[c + 1]], out.failed[a:b])

    done = on_cores(job, range(len(spans)))
    if all(a + stop == b for (a, b), (_, _, stop) in zip(spans, done)):
        return out.closed_up([(first_v[c], first_h[c], nv, nh) for c, (nv, nh, _) in enumerate(done)], discs)
    # a region too small (cells with many vertices): the rest of its discs walked with their
    # whole step budget, their rows right after the region's (rows in disc order, whatever
    # the chunks: triangles average repeated rows in row order)
    parts = []
    for c, (nv, nh, stop) in enumerate(done):
        a, b = spans[c]
        parts.append(out.region(first_v[c], nv, first_h[c], nh, discs[a:a + stop], a))
        if a + stop < b:
            parts.append(walk(sites, discs[a + stop:b], cand[a + stop:b], hull_mode, steps[a + stop:b], sectors, far,
                              whole=True))
    return WalkResult.concat(parts)


ROWS_PER_CELL = 8  # a region's vertex rows per cell (6 on average: three cells find each of 2 N vertices)


class _Rows:
    """The walk's output buffers (vertex rows, hull rows, failed flags)."""

    def __init__(self, nv, nh, m):
        self.v_sites, self.v_x, self.v_t = np.empty((nv, 3), np.int64), np.empty((nv, 2)), np.empty(nv)
        self.v_tie = np.empty(nv, np.bool_)
        self.h_sites, self.h_angle, self.h_kind = np.empty((nh, 2), np.int64), np.empty(nh), np.empty(nh, np.int8)
        self.failed = np.zeros(m, np.bool_)

    def region(self, v0, nv, h0, nh, discs, first) -> "WalkResult":
        """The rows of one region (views), for the walked ``discs`` (flags from ``first``)."""
        return WalkResult(self.v_sites[v0:v0 + nv], self.v_x[v0:v0 + nv], self.v_t[v0:v0 + nv],
                          self.v_tie[v0:v0 + nv], self.h_sites[h0:h0 + nh], self.h_angle[h0:h0 + nh],
                          self.h_kind[h0:h0 + nh], discs[self.failed[first:first + len(discs)]])

    def closed_up(self, used, discs) -> "WalkResult":
        """The rows of each region (start_v, start_h, nv, nh), moved down to follow each other."""
        at_v = at_h = 0
        for v0, h0, nv, nh in used:
            for x in (self.v_sites, self.v_x, self.v_t, self.v_tie):
                if v0 != at_v:
                    x[at_v:at_v + nv] = x[v0:v0 + nv]  # (overlapping downwards: numpy copies right)
            for x in (self.h_sites, self.h_angle, self.h_kind):
                if h0 != at_h:
                    x[at_h:at_h + nh] = x[h0:h0 + nh]
            at_v, at_h = at_v + nv, at_h + nh
        return self.region(0, at_v, 0, at_h, discs, 0)


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _ahead(angle, start):
    """Counterclockwise advance from start to angle, in (-ANGLE_TOL, 2 pi - ANGLE_TOL]
    (float % takes the divisor's sign, as np.mod)."""
    return (angle - start + ANGLE_TOL) % TWO_PI - ANGLE_TOL


@njit(cache=True, nogil=True, error_model="numpy")
def _walk_rows(centres, radii, normals, offsets, n_discs, discs, cand, hull_mode, sec_s, sec_e, sec_p, sec_q,
              far, steps, v_sites, v_x, v_t, v_tie, h_sites, h_angle, h_kind, failed):
    """The walks, into the given rows: (vertex rows, hull rows, discs walked). A walk
    that might not fit is not started: the discs from it on are left to the caller."""
    m, kw = cand.shape
    n_sec = sec_s.shape[1]
    cap_v, cap_h = len(v_t), len(h_angle)
    A = np.empty(kw)
    Bx = np.empty(kw)
    By = np.empty(kw)
    ux = np.empty(kw)
    uy = np.empty(kw)
    inv_rho = np.empty(kw)
    pseudo = np.empty(kw)
    d_sec_row = np.empty(max(n_sec, 1))
    nv = 0
    nh = 0
    for r in range(m):
        if nv + steps[r] > cap_v or (hull_mode and nh + 2 * steps[r] > cap_h):
            return nv, nh, r  # (a walk makes at most one vertex row and two hull rows a step)
        i = discs[r]
        cx, cy, ri = centres[i, 0], centres[i, 1], radii[i]
        ext = 0  # the columns up to the last candidate (padding after it is never a takeover)
        for k in range(kw):
            c = cand[r, k]
            if c < 0:
                A[k] = -np.inf
                Bx[k] = 0.0
                By[k] = 0.0
                continue
            ext = k + 1
            A[k], Bx[k], By[k] = sinusoid(centres, radii, normals, offsets, n_discs, i, c)
        if ext == 0:
            failed[r] = True
            continue
        # start: the direction of the nearest candidate, where its sinusoid is highest
        slot = 0
        best = -np.inf
        for k in range(ext):
            if cand[r, k] >= 0:
                val = A[k] + math.sqrt(Bx[k] * Bx[k] + By[k] * By[k])
                if val > best:
                    best = val
                    slot = k
        angle = math.atan2(By[slot], Bx[slot])
        acc = 0.0
        done = False
        has_sec = hull_mode and np.isfinite(sec_s[r, 0])
        far_ok = has_sec or far[r]
        last_sec = -1
        for _step in range(steps[r]):
            if done:
                break
            s = angle
            sl = slot
            aj = A[sl]
            # in the frame of s' = s - ANGLE_TOL: there the angle ahead is the angle itself
            cs = math.cos(s - ANGLE_TOL)
            sn = math.sin(s - ANGLE_TOL)
            bjx = cs * Bx[sl] + sn * By[sl]
            bjy = cs * By[sl] - sn * Bx[sl]
            nbj = math.sqrt(bjx * bjx + bjy * bjy)
            # 1/rho at round-off level is a vertex at infinity (collinear equal discs), not a
            # vertex. On a hull disc the hull decides what is at infinity (its sectors), so
            # only round-off is; a cell the hull says is bounded keeps 1e-10 (far vertices
            # there are missing candidates; their huge circles would make every disc one)
            if hull_mode and far_ok:
                far_thr = INF_ULPS * (abs(aj) + nbj)
            else:
                far_thr = 1e-10 * nbj
            kk = -1
            k2 = -1
            for k in range(ext):
                if cand[r, k] < 0:  # padding: never a takeover
                    pseudo[k] = np.inf
                    continue
                dbx = cs * Bx[k] + sn * By[k] - bjx
                dby = cs * By[k] - sn * Bx[k] - bjy
                ndb2 = dbx * dbx + dby * dby
                inv = 1.0 / math.sqrt(ndb2)
                # site k takes over where (b_k - b_j).u > a_j - a_k: an arc exists where
                # |a_j - a_k| <= |b_k - b_j|; its start is u = (b_k - b_j) / |.| turned clockwise by w
                cosw = (aj - A[k]) * inv
                usable = abs(cosw) <= 1.0 + 1e-12 and k != sl
                cosw = min(max(cosw, -1.0), 1.0)
                sinw = math.sqrt(1.0 - cosw * cosw) * inv
                cosw *= inv
                x_ = cosw * dbx + sinw * dby
                y_ = cosw * dby - sinw * dbx
                ux[k] = x_
                uy[k] = y_
                ir = aj + bjx * x_ + bjy * y_
                inv_rho[k] = ir
                usable = usable and ir > far_thr
                # the first takeover ahead by a pseudo-angle (monotone in the angle, no atan2 per
                # candidate), the two first measured exactly. The diamond angle (1 - x / (|x| + |y|)
                # above the axis, 3 + x / (|x| + |y|) below) has slope >= 1/2 everywhere; uy itself
                # is flat at 90 degrees, where two takeovers 1e-9 apart rounded to one value
                if usable:
                    q = x_ / (abs(x_) + abs(y_))
                    p = 1.0 - q if y_ >= 0 else 3.0 + q
                else:
                    p = np.inf
                pseudo[k] = p
                # the two first (argmin order: first index wins ties)
                if kk < 0 or p < pseudo[kk]:
                    k2 = kk
                    kk = k
                elif k2 < 0 or p < pseudo[k2]:
                    k2 = k
            ukx, uky = ux[kk], uy[kk]
            if kk >= 0 and np.isfinite(pseudo[kk]):
                d_best = math.atan2(uky, ukx) % TWO_PI - ANGLE_TOL
            else:
                d_best = np.inf
            tie = False
            if kw > 1:
                if k2 >= 0 and np.isfinite(pseudo[k2]):
                    d_two = math.atan2(uy[k2], ux[k2]) % TWO_PI - ANGLE_TOL
                else:
                    d_two = np.inf
                tie = d_two - d_best < TIE_TOL
            to_inf = False
            go_fr = False
            go_hs = False
            d_end = 0.0
            k_sec = -1
            d_sec = 0.0
            if hull_mode:
                # (j's 1/rho, aj + bjx at s', changes by at most |b_j| a radian: a takeover nearer
                # than that is before j's positive arc ends, with no atan2 and acos a step)
                if not has_sec:
                    if not d_best + ANGLE_TOL + 1e-12 < (aj + bjx) / nbj * (1 - 1e-9):
                        phi, w = _positive_arc(aj, Bx[sl], By[sl])
                        d_end = _ahead(phi + w, s)
                        if d_best > d_end:
                            to_inf = True
                            go_fr = True
                else:
                    for q_ in range(n_sec):
                        if np.isfinite(sec_s[r, q_]):
                            d_sec_row[q_] = _ahead(sec_s[r, q_], s)
                        else:
                            d_sec_row[q_] = np.inf
                    if last_sec >= 0:
                        # the sector just left (possibly of zero length) is next a full turn later
                        # (measured with _ahead: back 1e-16 before its start is not 2 pi after it)
                        d_sec_row[last_sec] = TWO_PI - _ahead(s, sec_s[r, last_sec])
                    k_sec = 0
                    for q_ in range(1, n_sec):
                        if d_sec_row[q_] < d_sec_row[k_sec]:
                            k_sec = q_
                    d_sec = d_sec_row[k_sec]
                    # a takeover just before the sector's start, from its previous disc, is the
                    # sector itself (the hull resolves directions to its ANGLE_TOL only)
                    from_prev = cand[r, sl] == sec_p[r, k_sec]
                    if np.isfinite(d_sec) and (d_best >= d_sec or (from_prev and d_best > d_sec - SECTOR_TOL)):
                        to_inf = True
                        go_hs = True
            if abs(d_best) < TIE_TOL and acc > 0:  # a takeover at the previous one's point: co-circular
                tie = True
            finite = np.isfinite(d_best)
            if not to_inf and finite and acc + d_best <= TWO_PI:
                rho = 1.0 / inv_rho[kk]
                v_sites[nv, 0] = i
                v_sites[nv, 1] = cand[r, sl]
                v_sites[nv, 2] = cand[r, kk]
                v_x[nv, 0] = cx + rho * (cs * ukx - sn * uky)
                v_x[nv, 1] = cy + rho * (sn * ukx + cs * uky)
                v_t[nv] = rho - ri
                v_tie[nv] = tie
                nv += 1
                slot = kk
                angle = s + d_best
                acc += d_best
            elif not to_inf and finite:  # closed: the next takeover is past the full turn
                done = True
            elif not to_inf:  # no event at all: the candidates cannot close the cell
                failed[r] = True
                done = True
            if go_fr or go_hs:
                j = cand[r, sl]
                if go_fr:
                    # bounded per the hull: the edge with j leaves where j's positive arc ends; ties
                    # (discs on one tangent line) come back in the order they rise, fastest first
                    d_leave = d_end
                    s_end = s + d_end
                    first = np.inf
                    for k in range(kw):
                        if np.isfinite(A[k]):
                            phi_k, w_k = _positive_arc(A[k], Bx[k], By[k])
                            pseudo[k] = _ahead(phi_k - w_k, s_end)  # (reused: d_start)
                        else:
                            pseudo[k] = np.inf
                        first = min(first, pseudo[k])
                    s_b = s_end + max(first, 0.0)
                    sb_s, sb_c = math.sin(s_b), math.cos(s_b)
                    q_slot = 0
                    best = -np.inf
                    for k in range(kw):
                        val = Bx[k] * -sb_s + By[k] * sb_c if pseudo[k] <= first + TIE_TOL else -np.inf
                        if val > best:
                            best = val
                            q_slot = k
                    q = cand[r, q_slot]
                    d_back = pseudo[q_slot]
                else:
                    # the sector's start and end: the edge with the sector's next disc comes back
                    q = sec_q[r, k_sec]
                    q_slot = -1
                    for k in range(kw):
                        if cand[r, k] == q:
                            q_slot = k
                            break
                    if q_slot < 0:  # (hull neighbours are candidates: not expected)
                        failed[r] = True
                        done = True
                        q_slot = 0
                    last_sec = k_sec
                    d_leave = d_sec
                    s_end = s + d_sec
                    d_back = sec_e[r, k_sec] - sec_s[r, k_sec]
                # the edge (i, j) leaves to infinity at s_end, (i, q) comes back d_back later;
                # events past the full turn are dropped
                if acc + d_leave <= TWO_PI:
                    h_sites[nh, 0], h_sites[nh, 1], h_angle[nh], h_kind[nh] = i, j, s_end, 1
                    nh += 1
                if acc + d_leave + d_back <= TWO_PI:
                    h_sites[nh, 0], h_sites[nh, 1], h_angle[nh], h_kind[nh] = i, q, s_end + d_back, -1
                    nh += 1
                acc += d_leave + d_back
                slot = q_slot
                angle = s_end + d_back
                if acc > TWO_PI:
                    done = True
        if not done:
            failed[r] = True
    return nv, nh, m
