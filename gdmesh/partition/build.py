"""Build the exact generalized Delaunay partition of discs (hull or box).

inclusions -> sites -> boundary walks (walk.py) -> vertices -> (assemble.py)
triangles (co-circular polygons fanned) -> channels -> certificate.

The walks are exact for the sites they are given; a cell is complete when
every site that could still reach it was a candidate: a site m borders cell i
only if gap(i, m) <= 2 t at some point of i's boundary, and t along a cell
boundary is largest at its vertices, so "all sites with gap < 2 max t" is
enough. Discs whose nearest discs do not show their cell complete, whose
vertices their neighbours did not find, or whose walk did not close are walked
again with every site that rises above their current envelope (exact: the
current cell holds the true one; see _exact_walks). The certificate then
checks the result globally.
"""

from __future__ import annotations

import logging
import time

import numpy as np
from numba import njit

from gdmesh.cores import cores, on_cores, row_spans
from gdmesh.errors import CertificateError, InputError
from gdmesh.geometry.frame import Frame
from gdmesh.geometry.grid import cell_of, window
from gdmesh.geometry.hull import disc_hull
from gdmesh.geometry.sites import Sites, spatial_order
from gdmesh.partition.assemble import (MAX_SITES, assemble_channels, assemble_triangles, canonical_triples, close_clusters,
                                       group_sort, merge_tolerance, rotation_codes, site_channel_lists,
                                       triple_codes)
from gdmesh.partition.certificate import certify
from gdmesh.partition.model import Partition
from gdmesh.partition.walk import TWO_PI, HullSectors, WalkResult, sinusoid, walk

log = logging.getLogger("gdmesh")


def build_partition(centres, radii, box=None, check: bool = True) -> Partition:
    """The generalized Delaunay partition of discs in ``box`` (a Box) or their hull.

    The work runs on the discs in a space-filling-curve order (neighbours close
    in memory, as CGAL's spatial sort does); the result refers to the input order.
    With ``check``, the result is certified (certify) or refused (CertificateError).
    Its coordinates are local to the data: ``part.frame`` maps them back.
    """
    n_sites = len(np.reshape(radii, -1)) + (4 if box is not None else 0)
    if n_sites > MAX_SITES:
        raise InputError(f"{n_sites} sites: the partition handles at most {MAX_SITES} (its triangle keys "
                         "are 64-bit integers of three site numbers)")
    centres, radii = np.asarray(centres, float).reshape(-1, 2), np.asarray(radii, float).reshape(-1)
    # in coordinates local to the data (gdmesh.geometry.frame): the same combinatorics whatever
    # the units and the origin, no squares that overflow or underflow
    frame = Frame.of_discs(centres, radii, box)
    centres, radii, box = frame.to_local(centres), radii / frame.unit, frame.box_to_local(box)
    order = spatial_order(centres)
    sites = Sites.build(centres[order], radii[order], box)
    label = np.concatenate([order, len(radii) + np.arange(len(sites.offsets))])  # internal -> input site
    hull = None if box is not None else disc_hull(sites.centres, sites.radii)
    events = vertex_events(sites, hull)
    tri = assemble_triangles(sites, events, label)
    ch = assemble_channels(sites, tri, hull, events, label)
    del events
    consistent = ch.pop("consistent")
    part = Partition(sites=sites, **tri, **ch, site_channels_indptr=None, site_channels=None)  # _relabel's
    del tri, ch
    certificate = {}
    if check:
        # before the relabelling, which frees the partition's arrays as it goes (peak memory:
        # a fresh page costs this machine more than the sort that fills it)
        certificate = certify(part, hull, consistent, area_unit=frame.unit ** 2)
        if not certificate["ok"]:
            raise CertificateError("the partition failed its certificate: " + certificate["failures"][0])
    out = _relabel(part, label, Sites.build(centres, radii, box))
    out.certificate, out.frame = certificate, frame
    return out


def _relabel(part, label, sites) -> Partition:
    """The partition in input site numbers, in its documented order: triangles
    rotated to start at their smallest site and sorted by their sites, channels
    sorted by their sites. On ``part``'s own arrays (at 10^6 discs a second
    partition would be 0.7 GB of fresh pages)."""
    v = sites.n_sites
    ts, pts, tch = part.triangle_sites, part.triangle_points, part.triangle_channels
    _relabel_rotate(ts, pts, tch, label)
    triple_codes(ts[:0], v)  # the overflow check: the order is by (ts0, ts1, ts2)
    t_order = group_sort(ts[:, 0], ts[:, 1] * v + ts[:, 2])
    cs = part.channel_sites
    cs[:] = label[cs]
    c_order = group_sort(cs[:, 0], cs[:, 1])
    t_new, c_new = (np.empty(len(o), np.int64) for o in (t_order, c_order))
    t_new[t_order] = np.arange(len(t_order))
    c_new[c_order] = np.arange(len(c_order))
    _renumber(part.channel_triangles, t_new)
    _renumber(tch, c_new)
    del ts, pts, tch
    # each array's rows gathered, two columns at a time, into a scratch buffer and copied
    # back, on every core: new gathered arrays were 0.6 GB of fresh pages (1.3-2.2 s at
    # 10^6), one scratch of the widest array 0.2 GB (0.5 s), cycles in place chain their
    # cache misses (+2.5 s)
    families = ((c_order, (cs, part.channel_triangles, part.channel_range, part.channel_corners)),
                (t_order, (part.triangle_sites, part.triangle_points, part.triangle_center, part.triangle_radius,
                           part.triangle_split, part.triangle_channels)))
    blocks = []
    for order, group in families:
        for a in group if len(order) else ():
            assert a.flags.c_contiguous and a.itemsize == 8  # (else reshape would copy: nothing permuted)
            rows = a.reshape(len(order), -1).view(np.int64)
            blocks += [(rows[:, k:k + 2], order) for k in range(0, rows.shape[1], 2)]
    workers = max(1, min(cores(), len(blocks)))
    scratch = [np.empty((max(len(c_order), len(t_order)), 2), np.int64) for _ in range(workers)]
    on_cores(_permute_blocks, [(blocks[w::workers], scratch[w]) for w in range(workers)])
    del scratch, blocks
    indptr, site_ch = site_channel_lists(cs, v)
    part.sites, part.site_channels_indptr, part.site_channels = sites, indptr, site_ch
    part.split_sites = label[part.split_sites]
    return part


@njit(cache=True, nogil=True)
def _relabel_rotate(ts, pts, tch, label):
    """Triangles' sites relabelled, each triangle rotated to start at its smallest one."""
    for t in range(len(ts)):
        a, b, c = label[ts[t, 0]], label[ts[t, 1]], label[ts[t, 2]]
        r = 0 if a <= b and a <= c else (1 if b <= c else 2)  # as argmin: the first smallest
        ts[t, 0], ts[t, 1], ts[t, 2] = a, b, c
        for x in (ts, tch):
            x[t, 0], x[t, 1], x[t, 2] = x[t, r], x[t, (r + 1) % 3], x[t, (r + 2) % 3]
        for k in range(2):
            pts[t, 0, k], pts[t, 1, k], pts[t, 2, k] = pts[t, r, k], pts[t, (r + 1) % 3, k], pts[t, (r + 2) % 3, k]


def _permute_blocks(work):
    blocks, scratch = work
    for x, order in blocks:
        _permute_rows(x, order, scratch)


@njit(cache=True, nogil=True)
def _permute_rows(x, order, scratch):
    """x[:] = x[order], through ``scratch`` (at least x's width)."""
    w = x.shape[1]
    for i in range(len(order)):
        src = order[i]
        for k in range(w):
            scratch[i, k] = x[src, k]
    for i in range(len(order)):
        for k in range(w):
            x[i, k] = scratch[i, k]


@njit(cache=True, nogil=True)
def _renumber(x, new):
    """Indices renumbered in place (-1 stays -1)."""
    for p in range(len(x)):
        for k in range(x.shape[1]):
            if x[p, k] >= 0:
                x[p, k] = new[x[p, k]]


# ---------------------------------------------------------------- vertices

def _hull_neighbours(hull, n):
    """(n, w) array: each disc's neighbours along the hull chain (-1 padded)."""
    s = hull.sites
    if len(s) < 2:
        return np.full((n, 0), -1)
    pairs = np.concatenate([np.stack([s, np.roll(s, 1)], 1), np.stack([s, np.roll(s, -1)], 1)])
    pairs = np.unique(pairs[pairs[:, 0] != pairs[:, 1]], axis=0)
    counts = np.bincount(pairs[:, 0], minlength=n)
    width = int(counts.max())
    out = np.full((n, width), -1)
    start = np.concatenate([[0], np.cumsum(counts)[:-1]])
    slot = np.arange(len(pairs)) - start[pairs[:, 0]]
    out[pairs[:, 0], slot] = pairs[:, 1]
    return out


class _Neighbours:
    """Nearest-disc queries: a bucket grid answers the k nearest where a block of cells
    around the disc holds them (5 x 5 for k <= 12, about 2 (sqrt(k / pi) + 1) wide beyond:
    on a jittered lattice nearly everywhere; then blocks twice as wide, up to 33 x 33), a
    KD-tree (built on first use) the rest."""

    def __init__(self, sites):
        self.sites = sites
        self.grid = sites.grid
        self._tree = None

    @property
    def tree(self):
        if self._tree is None:
            from scipy.spatial import cKDTree  # here: 0.2 s of start-up, and the grid answers most

            self._tree = cKDTree(self.sites.centres)
        return self._tree

    def nearest(self, discs, k):
        """The k nearest other discs of each disc (by centre), and the distance of the k-th (k >= 1)."""
        assert k >= 1
        ring = 2 if k <= 12 else int(np.ceil(np.sqrt(k / np.pi))) + 1
        idx, dist, ok = np.empty((len(discs), k), np.int64), np.empty(len(discs)), np.zeros(len(discs), np.bool_)
        rest = np.arange(len(discs))
        while True:  # a few discs in a sparse spot: blocks twice as wide, then the tree
            on_cores(lambda span: _grid_nearest(self.sites.centres, discs, rest[span[0]:span[1]], k, ring, self.grid,
                                                idx, dist, ok), row_spans(len(rest)))
            rest = rest[~ok[rest]]
            if not len(rest) or ring >= WIDEST_RING:  # (at 10^6, 660 discs built a 0.3 s KD-tree)
                break
            ring = min(2 * ring, WIDEST_RING)
        if len(rest):
            d, i = self.tree.query(self.sites.centres[discs[rest]], k + 1, workers=-1)
            idx[rest], dist[rest] = i[:, 1:], d[:, -1]
        return idx, dist


WIDEST_RING = 16  # a block of 33 x 33 cells at most; beyond, the KD-tree


@njit(cache=True, nogil=True)
def _grid_nearest(centres, discs, rows, k, ring, grid, idx, dist, ok):
    """For the discs[rows]: the k nearest (by centre; ties either way) from the cells up
    to ``ring`` away from each disc's, into idx[row], dist[row] (the k-th's), where the
    k-th is nearer than every cell outside them (ok[row])."""
    best_d = np.empty(k)
    best_i = np.empty(k, np.int64)
    for r in rows:
        i = discs[r]
        x, y = centres[i, 0], centres[i, 1]
        x0, y0, h, nx, ny = grid.x0, grid.y0, grid.h, grid.nx, grid.ny
        ix, iy = cell_of(x, y, x0, y0, h, nx, ny)
        ix0, ix1, iy0, iy1 = max(ix - ring, 0), min(ix + ring, nx - 1), max(iy - ring, 0), min(iy + ring, ny - 1)
        found = 0
        for cy in range(iy0, iy1 + 1):
            for c in range(cy * nx + ix0, cy * nx + ix1 + 1):
                for j in grid.items[grid.start[c]:grid.start[c + 1]]:
                    if j == i:
                        continue
                    dx, dy = x - centres[j, 0], y - centres[j, 1]
                    d = np.sqrt(dx * dx + dy * dy)
                    if found == k and d >= best_d[k - 1]:
                        continue
                    p = min(found, k - 1)  # insertion into the sorted best k
                    while p > 0 and best_d[p - 1] > d:
                        best_d[p], best_i[p] = best_d[p - 1], best_i[p - 1]
                        p -= 1
                    best_d[p], best_i[p] = d, j
                    found = min(found + 1, k)
        if found < k:
            continue
        # every disc outside the block is at least this far (the grid's own edges have nothing beyond)
        edge = np.inf
        if ix0 > 0:
            edge = min(edge, x - (x0 + ix0 * h))
        if ix1 < nx - 1:
            edge = min(edge, x0 + (ix1 + 1) * h - x)
        if iy0 > 0:
            edge = min(edge, y - (y0 + iy0 * h))
        if iy1 < ny - 1:
            edge = min(edge, y0 + (iy1 + 1) * h - y)
        if best_d[k - 1] < edge * (1 - 1e-9):
            ok[r] = True
            idx[r] = best_i
            dist[r] = best_d[k - 1]


def _candidates(near, sites, discs, k, extra):
    """The k nearest discs of each of ``discs`` (by centre), plus the extra columns
    (``extra[discs]``; in box mode the box sides that can matter).

    Returns (candidates (M, K) with -1 for none, bound (M,)): every disc that is
    not a candidate has a surface gap of at least ``bound``.
    """
    n = sites.n_discs
    k = min(k, n - 1)
    if k > 0:
        cand, dist = near.nearest(discs, k)
        bound = dist - sites.radii[discs] - sites.radii.max()
        if k == n - 1:
            bound = np.full(len(discs), np.inf)
    else:
        cand, bound = np.zeros((len(discs), 0), np.int64), np.full(len(discs), np.inf)
    if sites.box is not None:
        # the box sides; one farther than any disc left out cannot matter (its gap >= bound >= 2 reach)
        return _with_sides(cand, discs, bound, sites.centres, sites.radii, sites.normals, sites.offsets, n), bound
    return np.concatenate([cand, extra[discs]], axis=1), bound


@njit(cache=True, nogil=True)
def _with_sides(cand, discs, bound, centres, radii, normals, offsets, n):
    """The candidates, then a column per box side: the side where its gap is below bound, else -1."""
    m, k = cand.shape
    out = np.empty((m, k + len(offsets)), np.int64)
    for r in range(m):
        out[r, :k] = cand[r]
        i = discs[r]
        for w in range(len(offsets)):
            gap = centres[i, 0] * normals[w, 0] + centres[i, 1] * normals[w, 1] - offsets[w] - radii[i]
            out[r, k + w] = n + w if gap < bound[r] else -1
    return out


def _walk_compact(sites, discs, cand, sectors, far=None):
    """Walk rows with their candidates first, each with a step budget for its own number
    of them (``sectors``: the hull's, in hull mode; None in a box; ``far``: see walk).
    ``cand`` may be overwritten (the rows are packed in its memory: no fresh pages)."""
    cand = np.ascontiguousarray(cand, np.int64) if cand.shape[1] else np.full((len(cand), 1), -1)
    width = np.empty(len(cand), np.int64)
    on_cores(lambda span: _valid_first(cand[span[0]:span[1]], width[span[0]:span[1]]), row_spans(len(cand)))
    widest = max(int(width.max(initial=0)), 1)
    _pack_rows(cand.reshape(-1), cand.shape[1], widest)
    cand = cand.reshape(-1)[:len(cand) * widest].reshape(len(cand), widest)
    return walk(sites, discs, cand, sectors is not None, max_steps=2 * width + 16, sectors=sectors, far=far)


@njit(cache=True, nogil=True)
def _valid_first(cand, width):
    """Each row's candidates in decreasing order, each once, -1 padding last, in place;
    ``width``: their number. (A site twice takes over twice at one angle: a false
    co-circular tie, and at 10^6 discs ties by the hundred thousand where the required
    sites repeat nearest ones.)"""
    m, k = cand.shape
    for r in range(m):
        row = cand[r]
        for c in range(1, k):  # insertion sort, decreasing (-1 padding sinks to the end)
            x, p = row[c], c
            while p > 0 and row[p - 1] < x:
                row[p] = row[p - 1]
                p -= 1
            row[p] = x
        q = 0
        for c in range(k):
            if row[c] < 0:
                break
            if q == 0 or row[c] != row[q - 1]:
                row[q] = row[c]
                q += 1
        row[q:] = -1
        width[r] = q


@njit(cache=True, nogil=True)
def _pack_rows(flat, k, widest):
    """Rows of k columns (flat) packed in place to their first ``widest`` columns. Row r
    moves down from r k to r widest, never onto a row still unread (in order, one thread)."""
    for r in range(len(flat) // k):
        for c in range(widest):
            flat[r * widest + c] = flat[r * k + c]


def _padded_groups(indptr, items, rows, budget=1 << 22):
    """The lists ``rows`` of a CSR as (rows, padded lists) groups of similar width, each of
    at most ``budget`` entries where it can, so that a few long lists do not pad every row."""
    size = np.diff(indptr)
    order = rows[np.argsort(size[rows], kind="stable")]
    groups, start = [], 0
    while start < len(order):
        stop = start + 1
        while stop < len(order) and (stop - start + 1) * size[order[stop]] <= budget:
            stop += 1
        group = order[start:stop]
        groups.append((group, _csr_rows(indptr, items, group, max(int(size[group].max()), 1))))
        start = stop
    return groups


def _walk_groups(sites, cells, groups, required, sectors, far):
    """The walks of cells[rows] with candidates ``cand``, for each (rows, cand) of ``groups``,
    each with the sites ``required`` gives it too (disc -> sites)."""
    parts = []
    for rows, cand in groups:
        if required:
            cand = np.concatenate([cand, _pad([sorted(required.get(int(d), ())) for d in cells[rows]])], axis=1)
        parts.append(_walk_compact(sites, cells[rows], cand, sectors, far))
    return WalkResult.concat(parts) if parts else WalkResult.empty()


EXACT_CAP = 64  # envelope conflicts walked with at once; a cell with more is cut down by them first
EXACT_STEPS = 16  # ... at most this many times, then walked with all


def _exact_walks(sites, near, cur, cells, extra, required, sectors, far):
    """The exact round: each cell walked with its envelope conflicts (_envelope_conflicts)
    in ``cur``, its current walks. A cell with more than EXACT_CAP of them is first walked
    with the EXACT_CAP that rise most and the sites of its boundary: that cell is smaller
    and still holds the true one, and its own conflicts are fewer. A far hull cell (a wedge
    1e4-1e6 spacings long) cut by thousands of discs along the hull is so cut down in a few
    steps, instead of walked with all of them. A cell whose walk did not close has no
    envelope to judge by (a ball from its unfinished walk missed neighbours): it is walked
    with its EXACT_CAP nearest discs, 4 times as many at each step, until it closes
    (polydisperse discs, 100:1: 861 of 10^5 cells did not close with their 10 nearest).

    The reach of a cell the hull says is bounded whose walk went to infinity counts its
    finite vertices only: its ball can miss a neighbour, which the confirmation finds in a
    later round (an infinite reach made the round 4.7 s instead of 0.7 s at 10^6)."""
    parts = []
    for step in range(EXACT_STEPS):
        last = step == EXACT_STEPS - 1
        lost = np.isin(cells, cur.failed_discs)
        judged, lost = cells[~lost], cells[lost]
        reach = np.zeros(sites.n_discs)
        np.maximum.at(reach, cur.vertex_sites[:, 0], cur.vertex_t)
        indptr, items, capped = _envelope_conflicts(sites, cur, judged, reach[judged], extra, -1 if last else EXACT_CAP)
        parts.append(_walk_groups(sites, judged, _padded_groups(indptr, items, np.flatnonzero(~capped)),
                                  required, sectors, far))
        if len(lost):
            cand, _ = _candidates(near, sites, lost, min(EXACT_CAP << 2 * step, sites.n_discs - 1), extra)
            lost_walks = _walk_groups(sites, lost, [(np.arange(len(lost)), cand)], required, sectors, far)
            if last:
                parts.append(lost_walks)  # (still open: walked again next round)
        if not capped.any() and (last or not len(lost)):
            break
        cur = WalkResult.concat([_walk_groups(sites, judged, _padded_groups(indptr, items, np.flatnonzero(capped)),
                                              required, sectors, far)] + ([lost_walks] if len(lost) else []))
        cells = np.concatenate([judged[capped], lost])
    return WalkResult.concat(parts)


@njit(cache=True, nogil=True)
def _csr_rows(indptr, items, rows, width):
    """The lists ``rows`` of a CSR as rows of ``width`` columns, -1 padded."""
    out = np.full((len(rows), width), -1, np.int64)
    for q in range(len(rows)):
        a, b = indptr[rows[q]], indptr[rows[q] + 1]
        out[q, :b - a] = items[a:b][::-1]  # (decreasing, as _valid_first wants them: its sort is then linear)
    return out


EXACT_ROUNDS = 6  # rounds after the nearest discs' (hull and box lattices settle in 1-3)


def _walk_rounds(sites, hull, tiers=(10,)):
    """Walk every cell with its nearest discs (a round per count in ``tiers``), then walk
    again, in exact rounds, the cells that cannot yet be shown complete or that disagree
    with their neighbours: each with every disc within twice its reach that rises above its
    current envelope (_exact_walks). A cell so walked is the true one; its neighbours that
    did not find its new vertices are walked again in the next round."""
    n = sites.n_discs
    near = _Neighbours(sites)
    if hull is None:
        extra = np.tile(n + np.arange(4), (n, 1))  # the box sides
    else:
        extra = _hull_neighbours(hull, n)
    sectors = None if hull is None else HullSectors.from_hull(hull, n)
    far = np.zeros(n, bool)  # bounded cells (per the hull) that walked off to infinity
    todo = np.arange(n)
    events = _Events()
    required: dict = {}
    rounds = list(tiers) + [None] * EXACT_ROUNDS
    for round_, tier in enumerate(rounds):
        started = time.perf_counter()
        if tier is None:
            mine = np.zeros(n, bool)
            mine[todo] = True
            new = _exact_walks(sites, near, events.focused(None, sites.n_sites, finders=mine), todo, extra, required,
                               sectors, far)
            bound = np.full(len(todo), np.inf)
        else:
            cand, bound = _candidates(near, sites, todo, tier, extra)
            new = _walk_groups(sites, todo, [(np.arange(len(todo)), cand)], required, sectors, far)
        redo = np.zeros(n, bool)
        redo[todo] = True
        events.replace(redo, new)
        if sectors is not None and len(new.hull_sites):
            # a cell the hull says is bounded went to infinity: candidates are missing, or its
            # far vertex (a side disc within ~1e-10 of a straight hull side, t ~ 1e10) was
            # taken for infinity; from now on its far vertices count, as on the hull
            astray = np.unique(new.hull_sites[:, 0])
            far[astray[~np.isfinite(sectors.start[astray, 0])]] = True
        reach = np.zeros(n)
        np.maximum.at(reach, new.vertex_sites[:, 0], new.vertex_t)
        # complete: no site left out can come within twice the largest vertex circle
        unsure = bound < 2 * reach[todo] * (1 + 1e-9) + 1e-12 * sites.scale
        if hull is not None:  # unbounded cells rest on the hull neighbours and the certificate
            unsure &= np.isin(todo, hull.sites, invert=True)
        again = np.zeros(n, bool)
        again[todo[unsure]] = True
        again[new.failed_discs] = True
        required = _unconfirmed(sites, events.focused(None if round_ == 0 else todo, sites.n_sites), hull)
        again[list(required)] = True
        log.debug("partition: round %d (%.2f s): %d unsure, %d failed, %d unconfirmed", round_,
                  time.perf_counter() - started, int(unsure.sum()), len(new.failed_discs), len(required))
        if not again.any():
            return events.settled()
        todo = np.flatnonzero(again)
        if round_ + 1 < len(rounds):
            nxt = rounds[round_ + 1]
            log.debug("partition: %d cells walked again with %s", len(todo),
                      f"their {nxt} nearest discs" if nxt else "the discs that rise above their envelope")
    raise CertificateError("the boundary walks did not settle (inconsistent vertices remain)")


def _envelope_conflicts(sites, cur, todo, reach, extra, cap=-1):
    """The exact round's candidates of each of ``todo`` (CSR: indptr, items): every disc
    within twice the cell's ``reach`` whose sinusoid rises above its current envelope (its
    walks in ``cur``) somewhere (to a relative 1e-9), the sites of its current boundary, and
    its extra columns (hull neighbours, box sides). Exact: the current cell holds the true
    one, so a site of the true boundary not on the current one is above the current envelope
    where it borders, or ties with it. The cells' walks must have closed (else there is no
    envelope: _exact_walks gives those their nearest discs). With ``cap`` >= 0, a cell with
    more rising discs keeps the ``cap`` that rise most (``capped``, the third output).

    The discs are found through the bucket grid, tile by tile (_conflict_lists): a tile none
    of whose discs can rise above the envelope is passed over whole. The ball of a far hull
    vertex's cell is every disc, but its envelope rises above the data in a thin strip only."""
    n = sites.n_discs
    assert not np.isin(todo, cur.failed_discs).any()
    ang, after, lo, hi = _boundaries(sites, cur, todo)
    radius = sites.radii[todo] + 2 * reach * (1 + 1e-9) + sites.radii.max() + 1e-9 * sites.scale
    todo = np.asarray(todo, np.int64)
    extra = np.ascontiguousarray(extra, np.int64)
    r_lo, r_hi = float(sites.radii.min()), float(sites.radii.max())
    capped = np.zeros(len(todo), np.bool_)
    parts = on_cores(lambda span: _conflict_lists(
        sites.centres, sites.radii, sites.normals, sites.offsets, n, sites.grid, r_lo, r_hi,
        todo[span[0]:span[1]], radius[span[0]:span[1]], lo[span[0]:span[1]], hi[span[0]:span[1]], ang, after,
        extra, cap, capped[span[0]:span[1]]), row_spans(len(todo), least=256, per_core=4))
    indptr, base = [np.zeros(1, np.int64)], 0
    for ptr, items in parts:
        indptr.append(ptr[1:] + base)
        base += len(items)
    return np.concatenate(indptr), np.concatenate([items for _, items in parts]), capped


def _boundaries(sites, cur, todo):
    """Each cell's current boundary, from its walks in ``cur``: (angle, the site after it or -1
    where the cell is unbounded), sorted by disc and angle; cell todo[r]'s are [lo[r], hi[r])."""
    d_v = cur.vertex_sites[:, 0]
    u = cur.vertex_x - sites.centres[d_v]
    disc = np.concatenate([d_v, cur.hull_sites[:, 0]])
    ang = np.concatenate([np.arctan2(u[:, 1], u[:, 0]), np.angle(np.exp(1j * cur.hull_angle))])
    after = np.concatenate([cur.vertex_sites[:, 2], np.where(cur.hull_kind > 0, -1, cur.hull_sites[:, 1])])
    o = np.lexsort((ang, disc))
    disc, ang, after = disc[o], ang[o], after[o]
    return ang, after, np.searchsorted(disc, todo), np.searchsorted(disc, todo, side="right")


TILES = (64, 8)  # buckets a side of the tiles judged whole before their smaller tiles and buckets
DIRECT = 64  # a ball of at most this many discs: each judged, no tiles


@njit(cache=True, nogil=True, error_model="numpy")
def _conflict_lists(centres, radii, normals, offsets, n, grid, r_lo, r_hi, cells, radius, lo, hi, ang, after,
                    extra, cap, capped):
    """_envelope_conflicts for a span of cells: (indptr, items), each list sorted and unique."""
    items = np.empty(1024, np.int64)
    rise = np.empty(1024)  # (how far each rises: the largest are kept under a cap)
    indptr = np.zeros(len(cells) + 1, np.int64)
    q = 0
    h = grid.h
    pad = 1e-6 * h + 1e-14 * (abs(grid.x0) + abs(grid.y0) + (grid.nx + grid.ny) * h)  # cells' round-off
    for r in range(len(cells)):
        d = cells[r]
        a = indptr[r]
        x, y = centres[d, 0], centres[d, 1]
        pieces = _envelope_pieces(centres, radii, normals, offsets, n, d, ang[lo[r]:hi[r]], after[lo[r]:hi[r]])
        dr_lo, dr_hi = r_lo - radii[d], r_hi - radii[d]
        ix0, ix1, iy0, iy1, count = window(x, y, radius[r], grid)
        if count < 0 or not np.isfinite(radius[r]):
            ix0, ix1, iy0, iy1 = 0, grid.nx - 1, 0, grid.ny - 1
        tiles = not 0 <= count <= DIRECT  # (a few discs: judged one by one, faster)
        for ty in range(iy0 // TILES[0], iy1 // TILES[0] + 1):
            for tx in range(ix0 // TILES[0], ix1 // TILES[0] + 1):
                (ax0, ax1), (ay0, ay1) = _tile_span(tx, TILES[0], ix0, ix1), _tile_span(ty, TILES[0], iy0, iy1)
                if tiles and not _tile_rises(pieces, grid, ax0, ax1, ay0, ay1, x, y, pad, dr_lo, dr_hi):
                    continue
                for sy in range(ay0 // TILES[1], ay1 // TILES[1] + 1):
                    for sx in range(ax0 // TILES[1], ax1 // TILES[1] + 1):
                        (bx0, bx1), (by0, by1) = _tile_span(sx, TILES[1], ax0, ax1), _tile_span(sy, TILES[1], ay0, ay1)
                        if tiles and not _tile_rises(pieces, grid, bx0, bx1, by0, by1, x, y, pad, dr_lo, dr_hi):
                            continue
                        for iy in range(by0, by1 + 1):
                            for ix in range(bx0, bx1 + 1):
                                if tiles and not _tile_rises(pieces, grid, ix, ix, iy, iy, x, y, pad, dr_lo, dr_hi):
                                    continue
                                c = iy * grid.nx + ix
                                for p in range(grid.start[c], grid.start[c + 1]):
                                    j = grid.items[p]
                                    dx, dy = centres[j, 0] - x, centres[j, 1] - y
                                    if j == d or np.sqrt(dx * dx + dy * dy) > radius[r]:
                                        continue
                                    am, bmx, bmy = sinusoid(centres, radii, normals, offsets, n, d, j)
                                    above = _rise(pieces, am, bmx, bmy)
                                    if above < 0:
                                        continue
                                    items = _push(items, q, j)
                                    rise = _push(rise, q, above)
                                    q += 1
        if 0 <= cap < q - a:
            keep = a + np.argsort(-rise[a:q], kind="mergesort")[:cap]
            items[a:a + cap] = items[keep]
            q = a + cap
            capped[r] = True
        for e in range(lo[r], hi[r]):
            if after[e] >= 0:
                items = _push(items, q, after[e])
                q += 1
        for k in range(extra.shape[1]):
            if extra[d, k] >= 0:
                items = _push(items, q, extra[d, k])
                q += 1
        # sorted and unique (a boundary site or an extra column may also rise above)
        items[a:q].sort()
        w = a
        for p in range(a, q):
            if p == a or items[p] != items[w - 1]:
                items[w] = items[p]
                w += 1
        q = w
        indptr[r + 1] = q
    return indptr, items[:q].copy()


@njit(cache=True, nogil=True, inline="always")
def _tile_span(t, size, lo, hi):
    """The cells of tile t (of ``size`` cells) within [lo, hi], inclusive."""
    return max(t * size, lo), min(t * size + size - 1, hi)


@njit(cache=True, nogil=True, inline="always")
def _push(buffer, q, value):
    """buffer[q] = value, the buffer doubled when too short."""
    if q >= len(buffer):
        grown = np.empty(max(2 * len(buffer), q + 1), buffer.dtype)
        grown[:len(buffer)] = buffer
        buffer = grown
    buffer[q] = value
    return buffer


@njit(cache=True, nogil=True, error_model="numpy")
def _envelope_pieces(centres, radii, normals, offsets, n, d, s0, after):
    """Disc d's envelope as pieces of at most pi (rows: the ends' unit vectors, the
    envelope's sinusoid a, bx, by, its size |a| + |b| and its lowest value on the piece):
    piece e runs from s0[e] to the next angle on the sinusoid of site after[e] (-1:
    unbounded, 1/rho = 0). On at most pi a sinusoid's extremes are at the ends or its crest."""
    m = len(s0)
    count = 0
    for e in range(m):
        s1 = s0[e + 1] if e + 1 < m else s0[0] + TWO_PI
        count += 1 if s1 - s0[e] <= np.pi else 2
    pieces = np.empty((count, 9))
    q = 0
    for e in range(m):
        s1 = s0[e + 1] if e + 1 < m else s0[0] + TWO_PI
        aj, bjx, bjy = 0.0, 0.0, 0.0
        if after[e] >= 0:
            aj, bjx, bjy = sinusoid(centres, radii, normals, offsets, n, d, after[e])
        halves = 1 if s1 - s0[e] <= np.pi else 2
        step = (s1 - s0[e]) / halves  # (as np.linspace)
        for h in range(halves):
            lo_ = s0[e] + h * step
            hi_ = s1 if h == halves - 1 else s0[e] + (h + 1) * step
            u1x, u1y, u2x, u2y = np.cos(lo_), np.sin(lo_), np.cos(hi_), np.sin(hi_)
            low = min(aj + bjx * u1x + bjy * u1y, aj + bjx * u2x + bjy * u2y)
            if u1x * -bjy - u1y * -bjx >= 0 and -bjx * u2y - -bjy * u2x >= 0:
                low = aj - np.hypot(bjx, bjy)
            row = pieces[q]
            row[0], row[1], row[2], row[3], row[4], row[5], row[6] = u1x, u1y, u2x, u2y, aj, bjx, bjy
            row[7], row[8] = abs(aj) + np.hypot(bjx, bjy), low
            q += 1
    return pieces


@njit(cache=True, nogil=True, inline="always")
def _rise(pieces, am, bmx, bmy):
    """How far the sinusoid (am, bmx, bmy) rises above the envelope ``pieces``, past a margin
    of a relative 1e-9 (>= 0: it rises above; < 0: it does not)."""
    nb = np.hypot(bmx, bmy)
    size_m, top_m = abs(am) + nb, am + nb  # the scale of 1/rho (for the margin); the highest value
    best = -1.0
    for e in range(len(pieces)):
        u1x, u1y, u2x, u2y, aj, bjx, bjy, size_j, low = pieces[e]
        margin = 1e-9 * (size_m + size_j)
        if top_m - low < -margin:
            continue
        dbx, dby, da = bmx - bjx, bmy - bjy, am - aj
        high = max(da + dbx * u1x + dby * u1y, da + dbx * u2x + dby * u2y)
        if u1x * dby - u1y * dbx >= 0 and dbx * u2y - dby * u2x >= 0:  # the crest is on the piece
            high = da + np.hypot(dbx, dby)
        if high >= -margin:
            best = max(best, high + margin)
    return best


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _tile_rises(pieces, grid, ix0, ix1, iy0, iy1, x, y, pad, dr_lo, dr_hi):
    """Whether a disc centred in the grid cells [ix0, ix1] x [iy0, iy1], of a radius r_d +
    [dr_lo, dr_hi], may rise above the envelope of disc d at (x, y) (``pieces``): _rise
    for bounds of its sinusoid. With delta = its centre - d's and m = |delta|^2 - dr^2, the
    sinusoid is 2 (dr + delta.u) / m; over the tile dr, delta and m lie in intervals, so a
    and b lie in a box, whose corners bound (b - b_j).u on a piece. The margin is twice the
    discs' own, for their largest size 2 / (|delta| - |dr|): a disc the bounds rule out
    fails _rise with room to spare."""
    qx0, qx1 = grid.x0 + ix0 * grid.h - x - pad, grid.x0 + (ix1 + 1) * grid.h - x + pad
    qy0, qy1 = grid.y0 + iy0 * grid.h - y - pad, grid.y0 + (iy1 + 1) * grid.h - y + pad
    ex = qx0 if qx0 > 0 else (-qx1 if qx1 < 0 else 0.0)
    ey = qy0 if qy0 > 0 else (-qy1 if qy1 < 0 else 0.0)
    near, far = np.hypot(ex, ey), np.hypot(max(abs(qx0), abs(qx1)), max(abs(qy0), abs(qy1)))
    dr = max(abs(dr_lo), abs(dr_hi))
    gap = near - dr
    if gap <= 1e-9 * far:  # a disc here may touch d: no bound
        return True
    m_lo, m_hi = gap * (near + dr), far * far
    a_hi = 2 * dr_hi / (m_lo if dr_hi > 0 else m_hi)
    bx_lo, bx_hi = 2 * qx0 / (m_hi if qx0 > 0 else m_lo), 2 * qx1 / (m_lo if qx1 > 0 else m_hi)
    by_lo, by_hi = 2 * qy0 / (m_hi if qy0 > 0 else m_lo), 2 * qy1 / (m_lo if qy1 > 0 else m_hi)
    size = 2 / gap
    for e in range(len(pieces)):
        u1x, u1y, u2x, u2y, aj, bjx, bjy, size_j, low = pieces[e]
        tol = 2e-9 * (size + size_j)
        for bx in (bx_lo, bx_hi):
            for by in (by_lo, by_hi):
                dbx, dby = bx - bjx, by - bjy
                high = max(dbx * u1x + dby * u1y, dbx * u2x + dby * u2y)
                if u1x * dby - u1y * dbx >= 0 and dbx * u2y - dby * u2x >= 0:
                    high = np.hypot(dbx, dby)
                if a_hi - aj + high >= -tol:
                    return True
    return False


class _Events:
    """The walks' events so far: each round's result, less the rows of the discs walked
    again since. Rounds after the first redo a few cells: their rows are masked out,
    not copied out of the first round's millions."""

    def __init__(self):
        self.parts, self.live, self.ties = [], [], []  # WalkResult; (vertex, hull, failed) masks; tie rows

    def replace(self, redo, new: WalkResult) -> None:
        """``new`` holds the events of the discs ``redo`` (a bool per disc) from now on."""
        for p, (lv, lh, lf) in zip(self.parts, self.live):
            lv[redo[p.vertex_sites[:, 0]]] = False
            lh &= ~redo[p.hull_sites[:, 0]]
            lf &= ~redo[p.failed_discs]
        self.parts.append(new)
        self.ties.append(np.flatnonzero(new.vertex_tie))
        self.live.append(tuple(np.ones(len(x), bool) for x in (new.vertex_t, new.hull_angle, new.failed_discs)))

    def settled(self) -> WalkResult:
        """The live hull events and the live vertex rows triangles are assembled from (found
        by the vertex's smallest site, or at a co-circular tie: assemble_triangles), a third of
        them, in one compiled pass. (Packed into the first round's own rows instead, they kept
        its 0.3 GB alive through the assembly, for no time measured.)"""
        total = sum(_owned_rows(lv, p.vertex_sites, p.vertex_tie) for p, (lv, _, _) in zip(self.parts, self.live))
        out = (np.empty((total, 3), np.int64), np.empty((total, 2)), np.empty(total), np.empty(total, bool))
        q = 0
        for p, (lv, _, _) in zip(self.parts, self.live):
            q = _pack_owned(lv, p.vertex_sites, p.vertex_x, p.vertex_t, p.vertex_tie, *out, q)
        hull = [(p.hull_sites[lh], p.hull_angle[lh], p.hull_kind[lh], p.failed_discs[lf])
                for p, (_, lh, lf) in zip(self.parts, self.live)]
        return WalkResult(*out, *(np.concatenate([h[k] for h in hull]) for k in range(4)))

    def focused(self, focus, v, finders=None) -> WalkResult:
        """The live events; with ``focus`` (discs) only the vertices with one of them (and all hull
        events), the focus grown along co-circular vertices (a polygon is judged whole); with
        ``finders`` (a bool per disc) only the events those discs found."""
        keep = [lv for lv, _, _ in self.live]
        live_h = [lh for _, lh, _ in self.live]
        live_f = [lf for _, _, lf in self.live]
        if finders is not None:
            keep = [k & finders[p.vertex_sites[:, 0]] for k, p in zip(keep, self.parts)]
            live_h = [k & finders[p.hull_sites[:, 0]] for k, p in zip(live_h, self.parts)]
            live_f = [k & finders[p.failed_discs] for k, p in zip(live_f, self.parts)]
        if focus is not None:
            mark = np.zeros(v, bool)
            mark[focus] = True
            ties = np.concatenate([p.vertex_sites[at[lv[at]]]
                                   for p, at, (lv, _, _) in zip(self.parts, self.ties, self.live)])
            while True:
                grow = ties[mark[ties].any(axis=1)].reshape(-1)
                grow = grow[~mark[grow]]
                if not len(grow):
                    break
                mark[grow] = True
            keep = [(lambda at: at[k[at]])(_rows_with(p.vertex_sites, mark)) for p, k in zip(self.parts, keep)]
        whole = lambda k: k.dtype == bool and k.all()  # noqa: E731  (a part left whole is not copied)
        return WalkResult.concat([
            p if whole(k) and whole(lh) and whole(lf) else
            WalkResult(*(_compact_rows(k, p.vertex_sites, p.vertex_x, p.vertex_t, p.vertex_tie) if k.dtype == bool else
                         (p.vertex_sites[k], p.vertex_x[k], p.vertex_t[k], p.vertex_tie[k])),
                       p.hull_sites[lh], p.hull_angle[lh], p.hull_kind[lh], p.failed_discs[lf])
            for p, k, lh, lf in zip(self.parts, keep, live_h, live_f)])


@njit(cache=True, nogil=True)
def _rows_with(vertex_sites, mark):
    """The rows with a marked site (one pass: a round with a few cells to judge)."""
    out = np.empty(len(vertex_sites), np.int64)
    count = 0
    for r in range(len(vertex_sites)):
        if mark[vertex_sites[r, 0]] or mark[vertex_sites[r, 1]] or mark[vertex_sites[r, 2]]:
            out[count] = r
            count += 1
    return out[:count].copy()


@njit(cache=True, nogil=True)
def _owned_rows(live, sites, tie):
    """How many live rows are owned (_owned)."""
    count = 0
    for r in range(len(live)):
        count += live[r] and _owned(sites, tie, r)
    return count


@njit(cache=True, nogil=True, inline="always")
def _owned(sites, tie, r):
    """Row r is the one triangles are assembled from: found by the vertex's smallest site,
    or at a co-circular tie (assemble_triangles)."""
    return tie[r] or (sites[r, 0] < sites[r, 1] and sites[r, 0] < sites[r, 2])


@njit(cache=True, nogil=True)
def _pack_owned(live, sites, x, t, tie, o_sites, o_x, o_t, o_tie, q):
    """The owned live rows copied to rows q, q + 1, ... of the outputs; returns the next free row."""
    for r in range(len(live)):
        if live[r] and _owned(sites, tie, r):
            for k in range(3):
                o_sites[q, k] = sites[r, k]
            o_x[q, 0], o_x[q, 1], o_t[q], o_tie[q] = x[r, 0], x[r, 1], t[r], tie[r]
            q += 1
    return q


@njit(cache=True, nogil=True)
def _compact_rows(keep, sites, x, t, tie):
    """The vertex rows kept, in one pass."""
    m = np.count_nonzero(keep)
    out = (np.empty((m, 3), sites.dtype), np.empty((m, 2)), np.empty(m), np.empty(m, np.bool_))
    q = 0
    for r in range(len(keep)):
        if keep[r]:
            out[0][q] = sites[r]
            out[1][q] = x[r]
            out[2][q] = t[r]
            out[3][q] = tie[r]
            q += 1
    return out


def _pad(lists, width=None):
    width = width or max((len(x) for x in lists), default=0)
    out = np.full((len(lists), width), -1)
    for r, x in enumerate(lists):
        out[r, :len(x)] = x
    return out


def vertex_events(sites, hull) -> WalkResult:
    """The settled walks' hull events and the vertex rows triangles are assembled from."""
    if sites.n_discs == 1 and hull is not None:
        return WalkResult.empty()
    return _walk_rounds(sites, hull)


def _unconfirmed(sites, res, hull) -> dict:
    """Discs whose vertices (or hull edges) their neighbours do not confirm: disc -> sites to add.

    ``res``: the events to judge (see _Events.focused: after the first round only those
    around the cells walked again, which include every disc of a vertex then unconfirmed;
    the others' rows did not change)."""
    n, v = sites.n_discs, sites.n_sites
    vs, vx, vtie = res.vertex_sites, res.vertex_x, res.vertex_tie
    # each disc corner of a vertex must find it (once or more)
    keys = _unfound_codes(vs, n, v)
    need: dict = {}
    if vtie.any():
        # co-circular sites: the discs find different triples at one point; it is
        # confirmed when every disc of the polygon found some triple there. (The rows of
        # those triples are found by their sites: codes of those rows only, not of all 6e6.)
        mark = np.zeros(v, bool)
        mark[vs[vtie]] = True
        near = np.flatnonzero(mark[vs[:, 0]])
        codes = rotation_codes(vs[near], v)[0]
        hit = np.isin(codes, np.unique(codes[vtie[near]]))
        at = near[hit]
        ok_keys = _confirmed_polygons(sites, canonical_triples(vs[at]), vx[at], vs[at, 0], codes[hit])
        keys = keys[~np.isin(keys, ok_keys)]
    # a vertex not found by all its discs is wrong or missed: walk all of them again
    for key in keys.tolist():
        members = [key // (v * v), (key // v) % v, key % v]
        for m in members:
            if m < n:
                need.setdefault(m, set()).update(x for x in members if x != m)
    if hull is not None and len(res.hull_sites):
        # an edge (i, j) leaving to infinity on i comes back from infinity on j
        lv = res.hull_sites[res.hull_kind > 0]
        bk = res.hull_sites[res.hull_kind < 0][:, ::-1]
        for i, j in set(map(tuple, lv.tolist())) ^ set(map(tuple, bk.tolist())):
            need.setdefault(i, set()).add(j)
            need.setdefault(j, set()).add(i)
    return need


def _unfound_codes(vs, n, v):
    """The codes (sorted, unique) of the vertices a disc of theirs did not find, from each
    row (i, j, k) found by i: j must have found (j, k, i), and k (k, i, j). By lookups in
    the finders' own rows, which the walks give together (no sort of the 6e6 rows' codes:
    at 10^6, 0.35-0.6 s of it fresh pages); rows given otherwise are put together first."""
    triple_codes(vs[:0], v)  # the overflow check
    vs = np.ascontiguousarray(vs, np.int64)
    first, last, grouped = _finder_runs(vs, n)
    if not grouped:
        vs = vs[np.argsort(vs[:, 0], kind="stable")]
        first, last, grouped = _finder_runs(vs, n)
    parts = on_cores(lambda span: _lookup_unfound(vs, n, v, first, last, span[0], span[1]), row_spans(len(vs)))
    return np.unique(np.concatenate(parts))


@njit(cache=True, nogil=True)
def _finder_runs(vs, n):
    """Each disc's rows [first, last] (-1: none), and whether each disc's rows are together."""
    first = np.full(n, -1, np.int64)
    last = np.full(n, -1, np.int64)
    for r in range(len(vs)):
        d = vs[r, 0]
        if first[d] < 0:
            first[d] = r
        elif last[d] != r - 1:
            return first, last, False
        last[d] = r
    return first, last, True


@njit(cache=True, nogil=True)
def _lookup_unfound(vs, n, v, first, last, start, stop):
    out = np.empty(stop - start, np.int64)
    q = 0
    for r in range(start, stop):
        a, b, c = vs[r, 0], vs[r, 1], vs[r, 2]
        found = True
        for x, y, z in ((b, c, a), (c, a, b)):  # the rows the other two would have found
            if x >= n:
                continue  # (a box side finds nothing)
            found = False
            for s in range(max(first[x], 0), last[x] + 1):  # (none: first = last = -1)
                if vs[s, 1] == y and vs[s, 2] == z:
                    found = True
                    break
            if not found:
                break
        if not found:
            out[q] = min(min((a * v + b) * v + c, (b * v + c) * v + a), (c * v + a) * v + b)
            q += 1
    return out[:q].copy()


def _confirmed_polygons(sites, triples, xs, finder, codes):
    """Codes of co-circular vertices whose polygon every member disc visited."""
    label = close_clusters(xs, merge_tolerance(sites))
    n = sites.n_discs
    members = np.unique(np.stack([np.repeat(label, 3), triples.reshape(-1)], 1), axis=0)
    members = members[members[:, 1] < n]
    visited = np.unique(np.stack([label, finder], 1), axis=0)
    need = np.bincount(members[:, 0], minlength=label.max() + 1)
    have = np.bincount(visited[:, 0], minlength=label.max() + 1)
    # visited is a subset of members (a finder is a site of its triple), so counts decide
    good = np.flatnonzero(need == have)
    return np.unique(codes[np.isin(label, good)])


