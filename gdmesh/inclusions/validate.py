"""Geometric validation of an inclusion set: finite values, radii, box, overlaps.

Overlaps are found in O(N log N): discs are bucketed by radius (factor-2
classes) and each pair of buckets is searched with a KD-tree at the largest
distance that can still be a contact, so a wide spread of radii does not turn
the search quadratic.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from gdmesh.errors import InputError
from gdmesh.geometry.frame import Frame
from gdmesh.geometry.grid import bucket_grid, grid_balls, window
from gdmesh.inclusions.model import Box, InclusionSet

#: touching is allowed: a gap down to -TOUCH_RTOL * (r_i + r_j) is a contact, not an overlap
TOUCH_RTOL = 1e-9


@dataclass
class Validation:
    """What validation found that is worth reporting (not an error)."""

    touching_pairs: np.ndarray  # (M, 2) int, i < j, input indices
    touching_box: np.ndarray  # (K,) int, discs touching a box side


def coordinate_scale(centres, radii) -> float:
    """The size of the coordinates that gap_tolerance's round-off term scales with."""
    return float(np.abs(centres).max() + radii.max())


def gap_tolerance(radii_sum, scale):
    """Gap below which two surfaces count as touching: relative to the radii,
    plus the round-off of coordinates of size ``scale``."""
    return TOUCH_RTOL * radii_sum + 16 * np.finfo(float).eps * scale


def close_pairs(centres: np.ndarray, radii: np.ndarray, max_gap: float):
    """All pairs i < j whose surface gap |c_i - c_j| - r_i - r_j <= max_gap.

    Returns (pairs (M, 2) int64, gaps (M,)), pairs sorted lexicographically.
    Exact (no pair is missed), O(N log N) for bounded radius ratios per bucket.
    """
    n = len(radii)
    if n < 2:
        return np.empty((0, 2), np.int64), np.empty(0)
    # a bucket grid answers the discs whose search square holds few others; if many do
    # not (radii spread widely, clusters), the radius-bucketed KD-trees answer all
    reach = radii + radii.max() + max_gap
    grid = bucket_grid(centres)
    counts = _window_counts(centres, reach, grid)
    few = (counts >= 0) & (counts <= GRID_LIMIT)  # (-1: a square that is not finite)
    if np.count_nonzero(~few) <= n // 100:
        pairs, gaps = _grid_pairs(centres, radii, reach, few, max_gap, grid)
        rest = np.flatnonzero(~few)
        if len(rest):
            # the rest's balls (every disc within reach), their partners after them: a pair
            # before is found from its first disc, by the grid or by its own ball
            indptr, near = grid_balls(centres, centres[rest], reach[rest], grid)
            other = np.stack([np.repeat(rest, np.diff(indptr)), near], 1)
            other = other[other[:, 0] < other[:, 1]]
            g = np.linalg.norm(centres[other[:, 0]] - centres[other[:, 1]], axis=1) - radii[other].sum(axis=1)
            pairs, gaps = np.concatenate([pairs, other[g <= max_gap]]), np.concatenate([gaps, g[g <= max_gap]])
        order = np.lexsort((pairs[:, 1], pairs[:, 0]))
        return pairs[order], gaps[order]
    from scipy.spatial import cKDTree

    rmin = radii.min()
    level = np.floor(np.log2(radii / rmin)).astype(np.int64)
    levels = np.unique(level)
    members = [np.flatnonzero(level == lv) for lv in levels]
    trees = [cKDTree(centres[m]) for m in members]
    rmax = [radii[m].max() for m in members]
    found = []
    for a in range(len(levels)):
        for b in range(a, len(levels)):
            reach = max_gap + rmax[a] + rmax[b]
            if reach <= 0:
                continue
            sp = trees[a].sparse_distance_matrix(trees[b], reach, output_type="ndarray")
            i, j = members[a][sp["i"]], members[b][sp["j"]]
            keep = i < j if a == b else np.ones(len(i), bool)
            found.append(np.stack([i[keep], j[keep]], axis=1))
    pairs = np.concatenate(found) if found else np.empty((0, 2), np.int64)
    pairs = np.sort(pairs, axis=1)
    gaps = np.linalg.norm(centres[pairs[:, 0]] - centres[pairs[:, 1]], axis=1) - radii[pairs].sum(axis=1)
    keep = gaps <= max_gap
    pairs, gaps = pairs[keep], gaps[keep]
    order = np.lexsort((pairs[:, 1], pairs[:, 0]))
    return pairs[order].astype(np.int64), gaps[order]


GRID_LIMIT = 64  # discs in a search square beyond which a disc is not answered from the grid


@njit(cache=True, nogil=True)
def _window_counts(centres, reach, grid):
    counts = np.empty(len(centres), np.int64)
    for i in range(len(centres)):
        counts[i] = window(centres[i, 0], centres[i, 1], reach[i], grid)[4]
    return counts


def _grid_pairs(centres, radii, reach, few, max_gap, grid):
    """The pairs i < j with gap <= max_gap, from the discs i marked ``few``: one pass into
    room for N pairs (touching pairs are few), a second one only if they did not fit."""
    pairs, gaps, total = _grid_pair_pass(centres, radii, reach, few, max_gap, grid, len(centres))
    if total > len(pairs):
        pairs, gaps, total = _grid_pair_pass(centres, radii, reach, few, max_gap, grid, total)
    return pairs[:total], gaps[:total]


@njit(cache=True, nogil=True, error_model="numpy")
def _grid_pair_pass(centres, radii, reach, few, max_gap, grid, room):
    # cell by cell, on copies in cell order: a cell's neighbours are then near in memory
    # (in input order every neighbour is a cache miss: 3x slower at 10^6)
    order = grid.items
    xy, rad = centres[order], radii[order]
    pairs, gaps = np.empty((room, 2), np.int64), np.empty(room)
    k = 0
    for p in range(len(order)):
        i = order[p]
        if not few[i]:
            continue
        ix0, ix1, iy0, iy1, _ = window(xy[p, 0], xy[p, 1], reach[i], grid)
        for iy in range(iy0, iy1 + 1):
            for q in range(grid.start[iy * grid.nx + ix0], grid.start[iy * grid.nx + ix1 + 1]):
                dx, dy = xy[p, 0] - xy[q, 0], xy[p, 1] - xy[q, 1]
                gap = np.sqrt(dx * dx + dy * dy) - (rad[p] + rad[q])
                j = order[q]
                if gap <= max_gap and j > i:  # the rare test first: no branch to mispredict
                    if k < room:
                        pairs[k, 0], pairs[k, 1], gaps[k] = i, j, gap
                    k += 1
    return pairs, gaps, k


def validate_box(box: Box, where: str) -> None:
    values = np.array([box.x0, box.y0, box.x1, box.y1])
    if not np.all(np.isfinite(values)):
        raise InputError(f"{where}: the box has a value that is not a finite number")
    if box.x1 <= box.x0:
        raise InputError(f"{where}: the box needs x1 > x0 (got x0={box.x0:g}, x1={box.x1:g})")
    if box.y1 <= box.y0:
        raise InputError(f"{where}: the box needs y1 > y0 (got y0={box.y0:g}, y1={box.y1:g})")


def validate(inc: InclusionSet) -> Validation:
    """Refuse an invalid inclusion set with an InputError naming the place.

    Checks: finite numbers, radius > 0, the box, inclusions inside the box,
    no overlapping pair (touching within TOUCH_RTOL is allowed and reported).
    """
    c, r = inc.centres, inc.radii
    bad = np.flatnonzero(~(np.isfinite(c).all(axis=1) & np.isfinite(r)))
    if len(bad):
        raise InputError(f"{inc.locate(int(bad[0]))}: NaN or Inf in centre or radius")
    bad = np.flatnonzero(r <= 0)
    if len(bad):
        raise InputError(f"{inc.locate(int(bad[0]))}: radius must be > 0 (got {r[bad[0]]:g})")
    if inc.box is not None:
        validate_box(inc.box, inc.box_where or f"{inc.source}: box")
    # gaps in coordinates local to the data: squared distances of 1e-200 or 1e154 would not be doubles
    frame = Frame.of_discs(c, r, inc.box, where=inc.source)
    scale = coordinate_scale(c, r)
    touching_box = np.empty(0, np.int64)
    if inc.box is not None:
        b = inc.box
        tol = gap_tolerance(r, scale)
        # gaps to the four sides, in the site order bottom, right, top, left
        side_gap = np.stack([c[:, 1] - r - b.y0, b.x1 - c[:, 0] - r, b.y1 - c[:, 1] - r, c[:, 0] - r - b.x0], axis=1)
        out = np.flatnonzero((side_gap < -tol[:, None]).any(axis=1))
        if len(out):
            i = int(out[0])
            raise InputError(f"{inc.locate(i)}: the disc (centre {c[i, 0]:g},{c[i, 1]:g}, radius {r[i]:g}) "
                             f"leaves the box [{b.x0:g},{b.x1:g}]x[{b.y0:g},{b.y1:g}]")
        touching_box = np.flatnonzero((side_gap <= tol[:, None]).any(axis=1))
    c, r, scale = frame.to_local(c), r / frame.unit, scale / frame.unit
    pairs, gaps = close_pairs(c, r, max_gap=float(gap_tolerance(2 * r.max(), scale)))
    tol = gap_tolerance(r[pairs].sum(axis=1), scale)
    overlap = gaps < -tol
    if overlap.any():
        k = int(np.flatnonzero(overlap)[np.argmin(gaps[overlap])])
        i, j = pairs[k]
        raise InputError(f"{inc.locate(int(i))} and {inc.locate(int(j)).split(': ')[-1]}: inclusions {i} and {j} "
                         f"overlap by {-gaps[k] * frame.unit:.6g}")
    return Validation(touching_pairs=pairs[gaps <= tol], touching_box=touching_box)
