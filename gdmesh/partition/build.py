"""Build the exact generalized Delaunay partition of discs (hull or box).

inclusions -> sites -> boundary walks (walk.py) -> vertices -> (assemble.py)
triangles (co-circular polygons fanned) -> channels -> certificate.

The walks are exact for the sites they are given; a cell is complete when
every site that could still reach it was a candidate: a site m borders cell i
only if gap(i, m) <= 2 t at some point of i's boundary, and t along a cell
boundary is largest at its vertices, so "all sites with gap < 2 max t" is
enough. Discs whose candidate list may have missed such a site, whose vertices
their neighbours did not find, or whose walk did not close are walked again:
first with the sites that reach into their vertices' circles (fast; see
_walk_rounds), at last with the exact neighbourhood. The certificate then
checks the result globally, and a fast result it refuses is redone exactly.
"""

from __future__ import annotations

import logging

import numpy as np
from numba import njit

from gdmesh.cores import cores, on_cores, row_spans
from gdmesh.errors import CertificateError, InputError
from gdmesh.geometry.grid import cell_of, counting_index, grid_balls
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
    First with the fast completeness test for far-reaching cells (their vertices'
    circles, see _walk_rounds); if that result fails its certificate, again with
    the exact one (every disc within twice a cell's reach).
    """
    n_sites = len(np.reshape(radii, -1)) + (4 if box is not None else 0)
    if n_sites > MAX_SITES:
        raise InputError(f"{n_sites} sites: the partition handles at most {MAX_SITES} (its triangle keys "
                         "are 64-bit integers of three site numbers)")
    if not check:
        return _build(centres, radii, box, check, fast=False)
    try:
        return _build(centres, radii, box, check, fast=True)
    except CertificateError as exc:
        log.debug("partition: %s; again with the exact completeness test", exc)
        return _build(centres, radii, box, check, fast=False)


def _build(centres, radii, box, check, fast) -> Partition:
    centres, radii = np.asarray(centres, float).reshape(-1, 2), np.asarray(radii, float).reshape(-1)
    order = spatial_order(centres)
    sites = Sites.build(centres[order], radii[order], box)
    label = np.concatenate([order, len(radii) + np.arange(len(sites.offsets))])  # internal -> input site
    hull = None if box is not None else disc_hull(sites.centres, sites.radii)
    events = vertex_events(sites, hull, fast)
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
        certificate = certify(part, hull, consistent)
        if not certificate["ok"]:
            raise CertificateError("the partition failed its certificate: " + certificate["failures"][0])
    out = _relabel(part, label, Sites.build(centres, radii, box))
    out.certificate = certificate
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
    of them (``sectors``: the hull's, in hull mode; None in a box; ``far``: see walk)."""
    cand = np.ascontiguousarray(cand, np.int64)
    width = _row_widths(cand)
    out = np.empty((len(cand), max(int(width.max(initial=0)), 1)), np.int64)
    on_cores(lambda span: _valid_first(cand[span[0]:span[1]], width[span[0]:span[1]], out[span[0]:span[1]]),
             row_spans(len(cand)))
    cand = out
    return walk(sites, discs, cand, sectors is not None, max_steps=2 * width + 16, sectors=sectors, far=far)


@njit(cache=True, nogil=True)
def _row_widths(cand):
    """Each row's number of candidates (not -1)."""
    width = np.zeros(len(cand), np.int64)
    for r in range(len(cand)):
        for c in range(cand.shape[1]):
            width[r] += cand[r, c] >= 0
    return width


@njit(cache=True, nogil=True)
def _valid_first(cand, width, out):
    """Each row's candidates in decreasing order, -1 padding last, into ``out`` (as
    wide as the widest row, at least one column)."""
    k = cand.shape[1]
    out[:] = -1
    row = np.empty(k, np.int64)
    for r in range(len(cand)):
        row[:] = cand[r]
        row.sort()
        for c in range(width[r]):
            out[r, c] = row[k - 1 - c]


def _ball_candidates(grid, sites, discs, reach, chunk=1 << 12):
    """Every disc whose surface gap to each of ``discs`` is below twice its reach (exact),
    as a list per disc; it may hold the disc itself (``grid``: the discs'). Where the ball
    holds the whole data (a far hull vertex's cell) the list is one shared array of every
    disc: no query, no copy."""
    radius = sites.radii[discs] + 2 * reach * (1 + 1e-9) + sites.radii.max() + 1e-9 * sites.scale
    lo, hi = sites.centres.min(axis=0), sites.centres.max(axis=0)
    gap = np.maximum(np.abs(sites.centres[discs] - lo), np.abs(hi - sites.centres[discs]))
    every = np.hypot(gap[:, 0], gap[:, 1]) * (1 + 1e-12) < radius
    lists = [np.arange(sites.n_discs)] * len(discs)
    ask = np.flatnonzero(~every)
    for start in range(0, len(ask), chunk):
        rows = ask[start:start + chunk]
        indptr, near = grid_balls(sites.centres, sites.centres[discs[rows]], radius[rows], grid)
        for q, r in enumerate(rows):
            lists[r] = near[indptr[q]:indptr[q + 1]]
    return lists


def _padded_groups(lists, budget=1 << 22):
    """Candidate lists as (rows, padded candidates) groups of similar width, each of at
    most ``budget`` entries where it can, so that a few long lists do not pad every row."""
    size = np.array([len(x) for x in lists], np.int64)
    order = np.argsort(size, kind="stable")
    groups, start = [], 0
    while start < len(order):
        stop = start + 1
        while stop < len(order) and (stop - start + 1) * size[order[stop]] <= budget:
            stop += 1
        rows = order[start:stop]
        groups.append((rows, _pad([lists[r] for r in rows], max(int(size[rows].max()), 1))))
        start = stop
    return groups


def _walk_rounds(sites, hull, tiers=(10, 32, 128), fast=False, circle_rounds=30):
    """Walk every cell, then walk again (with more candidates) the cells that
    cannot yet be shown complete or that disagree with their neighbours.
    The last round takes, for each cell left, every disc within twice its reach
    that rises above its current envelope (_envelope_conflicts).

    ``fast``: before that, a cell that the nearest discs cannot show complete is
    taken as complete when no site reaches into the circle of any of its
    vertices (and walked again with those that do). A site bordering the true
    cell at x meets the circle C(x), and C(x) lies in C(y) for y farther out on
    the same ray, so it meets a circle of the walked boundary; but between two
    vertices it may reach an edge's interior only (Karavelas and Yvinec's
    interior conflict), so this is not a proof: the certificate decides, and
    build_partition falls back to the exact rounds. On lattices in hull mode
    twice the reach of cells whose vertices are 1e4 spacings out is every disc;
    the circles of those vertices meet the data in a thin strip only."""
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
    reach_all = np.zeros(n)
    violators: dict = {}  # disc -> sites that reach into its vertices' circles (kept as candidates)
    rounds = list(tiers) + [tiers[-1]] * (circle_rounds if fast else 0) + [None] * 4
    first_exact = rounds.index(None)
    best, stalled = np.inf, 0  # circle rounds that left no fewer cells to redo than the best yet
    round_ = -1
    while round_ + 1 < len(rounds):
        round_ += 1
        tier = rounds[round_]
        if tier is None:
            ball = _ball_candidates(near.grid, sites, todo, reach_all[todo])
            groups, bound = _padded_groups(_envelope_conflicts(sites, events, todo, ball, extra)), np.full(len(todo), np.inf)
        else:
            cand, bound = _candidates(near, sites, todo, tier, extra)
            groups = [(np.arange(len(todo)), cand)]
        parts = []
        for rows, cand in groups:
            if required:
                cand = np.concatenate([cand, _pad([sorted(required.get(int(d), ())) for d in todo[rows]])], axis=1)
            parts.append(_walk_compact(sites, todo[rows], cand, sectors, far))
        new = WalkResult.concat(parts)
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
        reach_all[todo] = reach[todo]
        reach = reach[todo]
        # complete: no site left out can come within twice the largest vertex circle
        unsure = bound < 2 * reach * (1 + 1e-9) + 1e-12 * sites.scale
        if fast and tier is not None and round_ >= len(tiers) - 1 and unsure.any():
            # (hull cells too: their far vertices are where the walks disagree most)
            found = _circle_violators(near.grid, sites, new, todo[unsure])
            for d, vs in found.items():
                violators.setdefault(d, set()).update(vs)
            unsure[unsure] = np.isin(todo[unsure], list(found))  # no site reaches in: taken as complete
        if hull is not None:  # unbounded cells rest on the hull neighbours and the certificate
            unsure &= np.isin(todo, hull.sites, invert=True)
        again = np.zeros(n, bool)
        again[todo[unsure]] = True
        again[new.failed_discs] = True
        required = _unconfirmed(sites, events.focused(None if round_ == 0 else todo, sites.n_sites), hull)
        again[list(required)] = True
        log.debug("partition: round %d: %d unsure, %d failed, %d unconfirmed", round_, int(unsure.sum()),
                  len(new.failed_discs), len(required))
        for d, vs in violators.items():
            required.setdefault(d, set()).update(vs)
        if not again.any():
            return events.focused(None, sites.n_sites, owned=True)
        if round_ == len(rounds) - 1:
            break
        todo = np.flatnonzero(again)
        if len(tiers) <= round_ < first_exact:
            # the circle rounds can cycle where far vertices are computed differently by
            # their discs (near-collinear hull sides): the exact rounds settle those
            stalled = stalled + 1 if len(todo) >= best else 0
            best = min(best, len(todo))
            if stalled >= 3:
                round_ = first_exact - 1
        nxt = rounds[round_ + 1]
        log.debug("partition: %d cells walked again with %s", len(todo),
                  f"their {nxt} nearest discs" if nxt else "every disc within twice their reach")
    raise CertificateError("the boundary walks did not settle (inconsistent vertices remain)")


def _envelope_conflicts(sites, events, todo, lists, extra):
    """The exact round's candidates of each of ``todo`` (``lists``: every disc within twice
    the cell's reach), cut to those that matter: the sites of the cell's current boundary,
    and those whose sinusoid rises above its current envelope somewhere (to a relative
    1e-9). Exact: the current cell holds the true one, so a site of the true boundary not
    on the current one is above the current envelope where it borders, or ties with it. A
    cell whose walk did not close keeps them all; the extra columns (hull neighbours, box
    sides) stay. On every core (the lists of far cells are every disc)."""
    n = sites.n_discs
    mine = np.zeros(n, bool)
    mine[todo] = True
    cur = events.focused(None, sites.n_sites, finders=mine)
    failed = np.zeros(n, bool)
    failed[cur.failed_discs] = True
    # each cell's boundary: (angle, the site after it or -1 where the cell is unbounded)
    d_v = cur.vertex_sites[:, 0]
    u = cur.vertex_x - sites.centres[d_v]
    disc = np.concatenate([d_v, cur.hull_sites[:, 0]])
    ang = np.concatenate([np.arctan2(u[:, 1], u[:, 0]), np.angle(np.exp(1j * cur.hull_angle))])
    after = np.concatenate([cur.vertex_sites[:, 2], np.where(cur.hull_kind > 0, -1, cur.hull_sites[:, 1])])
    o = np.lexsort((ang, disc))
    disc, ang, after = disc[o], ang[o], after[o]
    lo = np.searchsorted(disc, todo)
    hi = np.searchsorted(disc, todo, side="right")
    hits = [np.zeros(len(c), np.bool_) for c in lists]  # (made here, not in the threads)

    def judge(r):
        d = int(todo[r])
        own = extra[d][extra[d] >= 0]
        if failed[d] or hi[r] == lo[r]:  # (as a set: a hull neighbour twice made false ties)
            return np.union1d(lists[r][lists[r] != d], own)
        s0, site = ang[lo[r]:hi[r]], after[lo[r]:hi[r]]
        _rises_above(sites.centres, sites.radii, sites.normals, sites.offsets, n, d, lists[r], s0,
                     np.r_[s0[1:], s0[0] + TWO_PI], site, hits[r])
        return np.union1d(np.union1d(lists[r][hits[r]], site[site >= 0]), own)

    return on_cores(judge, range(len(todo)))


@njit(cache=True, nogil=True, error_model="numpy")
def _rises_above(centres, radii, normals, offsets, n, d, cand, s0, s1, after, hit):
    """Which candidates' sinusoids (seen from disc d; d itself is none) rise above the
    envelope whose piece e runs from s0[e] to s1[e] on the sinusoid of site after[e]
    (-1: unbounded, 1/rho = 0), to a relative 1e-9, into ``hit``. Pieces of more than pi
    are halved: on at most pi a sinusoid's extremes are at the ends or at its crest."""
    m = len(cand)
    # the pieces: (ends, the envelope's sinusoid, its lowest value on the piece)
    pieces = []
    for e in range(len(s0)):
        aj, bjx, bjy = 0.0, 0.0, 0.0
        if after[e] >= 0:
            aj, bjx, bjy = sinusoid(centres, radii, normals, offsets, n, d, after[e])
        halves = 1 if s1[e] - s0[e] <= np.pi else 2
        step = (s1[e] - s0[e]) / halves  # (as np.linspace)
        for h in range(halves):
            lo_ = s0[e] + h * step
            hi_ = s1[e] if h == halves - 1 else s0[e] + (h + 1) * step
            u1x, u1y, u2x, u2y = np.cos(lo_), np.sin(lo_), np.cos(hi_), np.sin(hi_)
            # the envelope's lowest value on the piece: no candidate below it can rise above it
            low = min(aj + bjx * u1x + bjy * u1y, aj + bjx * u2x + bjy * u2y)
            if u1x * -bjy - u1y * -bjx >= 0 and -bjx * u2y - -bjy * u2x >= 0:
                low = aj - np.hypot(bjx, bjy)
            pieces.append((u1x, u1y, u2x, u2y, aj, bjx, bjy, abs(aj) + np.hypot(bjx, bjy), low))
    for k in range(m):
        hit[k] = False
        if cand[k] == d:
            continue
        am, bmx, bmy = sinusoid(centres, radii, normals, offsets, n, d, cand[k])
        nb = np.hypot(bmx, bmy)
        size_m, top_m = abs(am) + nb, am + nb  # the scale of 1/rho (for the margin); the highest value
        for u1x, u1y, u2x, u2y, aj, bjx, bjy, size_j, low in pieces:
            if top_m - low < -1e-9 * (size_m + size_j):
                continue
            dbx, dby, da = bmx - bjx, bmy - bjy, am - aj
            high = max(da + dbx * u1x + dby * u1y, da + dbx * u2x + dby * u2y)
            if u1x * dby - u1y * dbx >= 0 and dbx * u2y - dby * u2x >= 0:  # the crest is on the piece
                high = da + np.hypot(dbx, dby)
            if high >= -1e-9 * (size_m + size_j):
                hit[k] = True
                break


class _Events:
    """The walks' events so far: each round's result, less the rows of the discs walked
    again since. Rounds after the first redo a few cells: their rows are masked out,
    not copied out of the first round's millions."""

    def __init__(self):
        self.parts, self.live, self.rows = [], [], []  # WalkResult; (vertex, hull, failed) masks; _PartRows

    def replace(self, redo, new: WalkResult) -> None:
        """``new`` holds the events of the discs ``redo`` (a bool per disc) from now on."""
        if len(self.parts) >= INDEXED_ROUNDS:
            self.rows[0].index_by_site()  # (the first round's millions: many rounds look into them)
        for p, rows, (lv, lh, lf) in zip(self.parts, self.rows, self.live):
            lv[rows.found_by(redo)] = False
            lh &= ~redo[p.hull_sites[:, 0]]
            lf &= ~redo[p.failed_discs]
        self.parts.append(new)
        self.rows.append(_PartRows(new))
        self.live.append(tuple(np.ones(len(x), bool) for x in (new.vertex_t, new.hull_angle, new.failed_discs)))

    def focused(self, focus, v, finders=None, owned=False) -> WalkResult:
        """The live events; with ``focus`` (discs) only the vertices with one of them (and all hull
        events), the focus grown along co-circular vertices (a polygon is judged whole); with
        ``finders`` (a bool per disc) only the events those discs found; with ``owned`` only the
        vertex rows triangles are assembled from (found by the vertex's smallest site, or at a
        co-circular tie: assemble_triangles), a third of them."""
        keep = [lv for lv, _, _ in self.live]
        if owned:
            keep = [k & (p.vertex_tie | ((p.vertex_sites[:, 0] < p.vertex_sites[:, 1]) &
                                         (p.vertex_sites[:, 0] < p.vertex_sites[:, 2])))
                    for k, p in zip(keep, self.parts)]
        live_h = [lh for _, lh, _ in self.live]
        live_f = [lf for _, _, lf in self.live]
        if finders is not None:
            keep = [k & finders[p.vertex_sites[:, 0]] for k, p in zip(keep, self.parts)]
            live_h = [k & finders[p.hull_sites[:, 0]] for k, p in zip(live_h, self.parts)]
            live_f = [k & finders[p.failed_discs] for k, p in zip(live_f, self.parts)]
        if focus is not None:
            mark = np.zeros(v, bool)
            mark[focus] = True
            ties = np.concatenate([p.vertex_sites[rows.ties[lv[rows.ties]]]
                                   for p, rows, (lv, _, _) in zip(self.parts, self.rows, self.live)])
            while True:
                grow = ties[mark[ties].any(axis=1)].reshape(-1)
                grow = grow[~mark[grow]]
                if not len(grow):
                    break
                mark[grow] = True
            keep = [(lambda at: at[k[at]])(rows.with_sites(mark)) for rows, k in zip(self.rows, keep)]
        whole = lambda k: k.dtype == bool and k.all()  # noqa: E731  (a part left whole is not copied)
        return WalkResult.concat([
            p if whole(k) and whole(lh) and whole(lf) else
            WalkResult(*(_compact_rows(k, p.vertex_sites, p.vertex_x, p.vertex_t, p.vertex_tie) if k.dtype == bool else
                         (p.vertex_sites[k], p.vertex_x[k], p.vertex_t[k], p.vertex_tie[k])),
                       p.hull_sites[lh], p.hull_angle[lh], p.hull_kind[lh], p.failed_discs[lf])
            for p, k, lh, lf in zip(self.parts, keep, live_h, live_f)])


INDEXED_ROUNDS = 3  # rounds after which the first round's rows are indexed by site (hull mode: ~20 rounds)


class _PartRows:
    """A round's vertex rows by site: by a scan of them, or (index_by_site) from an index
    of each row under its three sites, for the first round's millions that later rounds
    look into (50 ms a round by scans; the index's int32 entries: 72 MB at 10^6)."""

    def __init__(self, part):
        self.part = part
        self.ties = np.flatnonzero(part.vertex_tie)
        self.indptr = self.entries = None

    def index_by_site(self) -> None:
        if self.indptr is None:
            sites = self.part.vertex_sites.reshape(-1)
            self.indptr, self.entries = counting_index(sites, int(sites.max(initial=0)) + 1, np.int32)

    def with_sites(self, mark):
        """The rows (increasing) with a site marked (a bool per site) at any corner."""
        if self.indptr is None:
            return _rows_with(self.part.vertex_sites, mark)
        return self._indexed(mark, finders=False)

    def found_by(self, mark):
        """The rows (increasing) found by a marked disc."""
        if self.indptr is None:
            return np.flatnonzero(mark[self.part.vertex_sites[:, 0]])
        return self._indexed(mark, finders=True)

    def _indexed(self, mark, finders):
        sites = np.flatnonzero(mark[:len(self.indptr) - 1])
        return _indexed_rows(self.indptr, self.entries, sites, finders)


@njit(cache=True, nogil=True)
def _indexed_rows(indptr, entries, sites, finders):
    count = 0
    for s in sites:
        count += indptr[s + 1] - indptr[s]
    out = np.empty(count, np.int64)
    q = 0
    for s in sites:
        for e in entries[indptr[s]:indptr[s + 1]]:
            if not finders or e % 3 == 0:
                out[q] = e // 3
                q += 1
    return np.unique(out[:q])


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


def _circle_violators(grid, sites, res, cells) -> dict:
    """Disc -> the sites (not its vertex's own) that reach into the circle of one of the
    vertices the walk found for it, for the discs ``cells`` (``grid``: the discs')."""
    n = sites.n_discs
    sel = np.flatnonzero(np.isin(res.vertex_sites[:, 0], cells))
    v, t, trip = res.vertex_x[sel], res.vertex_t[sel], res.vertex_sites[sel]
    tol = 1e-9 * t + 1e-12 * sites.scale
    indptr, m = grid_balls(sites.centres, v, t + sites.radii.max(), grid)
    k = np.repeat(np.arange(len(v)), np.diff(indptr))  # (vertex, disc) pairs, flat
    inside = np.linalg.norm(sites.centres[m] - v[k], axis=1) - sites.radii[m] < t[k] - tol[k]
    if len(sites.offsets):  # box sides: distance of the circle's centre to each
        kw, w = np.nonzero(v @ sites.normals.T - sites.offsets < (t - tol)[:, None])
        k, m = np.concatenate([k[inside], kw]), np.concatenate([m[inside], n + w])
    else:
        k, m = k[inside], m[inside]
    own = (m[:, None] == trip[k]).any(axis=1)
    disc, m = trip[k[~own], 0], m[~own]
    out: dict = {}
    for d, site in zip(disc.tolist(), m.tolist()):  # the violations only (few)
        out.setdefault(d, set()).add(site)
    return out


def _pad(lists, width=None):
    width = width or max((len(x) for x in lists), default=0)
    out = np.full((len(lists), width), -1)
    for r, x in enumerate(lists):
        out[r, :len(x)] = x
    return out


def vertex_events(sites, hull, fast=False) -> WalkResult:
    """The settled walks' hull events and the vertex rows triangles are assembled from."""
    if sites.n_discs == 1 and hull is not None:
        return WalkResult.empty()
    return _walk_rounds(sites, hull, fast=fast)


def _sorted_pairs(codes, corner, v):
    """(codes, corner) pairs in sorted order; one packed sort (no permutation) where code * 4 + corner fits."""
    if 4 * v ** 3 < 2 ** 63:
        packed = np.sort(codes * 4 + corner)
        return packed >> 2, packed & 3
    o = np.lexsort((corner, codes))
    return codes[o], corner[o]


def _unconfirmed(sites, res, hull) -> dict:
    """Discs whose vertices (or hull edges) their neighbours do not confirm: disc -> sites to add.

    ``res``: the events to judge (see _Events.focused: after the first round only those
    around the cells walked again, which include every disc of a vertex then unconfirmed;
    the others' rows did not change)."""
    n, v = sites.n_discs, sites.n_sites
    vs, vx, vtie = res.vertex_sites, res.vertex_x, res.vertex_tie
    codes, corner = rotation_codes(vs, v)
    # each disc corner of a vertex must find it (once or more)
    keys = _short_codes(*_sorted_pairs(codes, corner, v), v, n)
    need: dict = {}
    tie_keys = np.unique(codes[vtie])
    if len(tie_keys):
        # co-circular sites: the discs find different triples at one point; it is
        # confirmed when every disc of the polygon found some triple there
        at = np.flatnonzero(np.isin(codes, tie_keys))
        ok_keys = _confirmed_polygons(sites, canonical_triples(vs[at]), vx[at], vs[at, 0], codes[at])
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


@njit(cache=True, nogil=True)
def _short_codes(codes, corner, v, n):
    """The codes, in sorted (code, corner) pairs, that fewer corners found than the
    triple has discs."""
    out = np.empty(len(codes), np.int64)
    found = 0
    start = 0
    while start < len(codes):
        stop, corners = start + 1, 1
        while stop < len(codes) and codes[stop] == codes[start]:
            corners += corner[stop] != corner[stop - 1]
            stop += 1
        key = codes[start]
        discs = (key // (v * v) < n) + ((key // v) % v < n) + (key % v < n)
        if corners < discs:
            out[found] = key
            found += 1
        start = stop
    return out[:found].copy()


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


