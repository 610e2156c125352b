"""A bucket grid over points (about one per cell), for searches in small squares;
a count per square in O(1) lets a caller send large squares elsewhere (a KD-tree)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit


class BucketGrid(NamedTuple):
    """Cells of size h from (x0, y0), nx by ny (at most 3 N + 1 of them); the points of
    cell c are items[start[c]:start[c + 1]]; prefix[iy, ix]: the points in cells [0, ix) x [0, iy)."""

    x0: float
    y0: float
    h: float
    nx: int
    ny: int
    start: np.ndarray
    items: np.ndarray
    prefix: np.ndarray


def bucket_grid(points) -> BucketGrid:
    lo, hi = points.min(axis=0), points.max(axis=0)
    w, hgt = hi - lo
    n = len(points)
    h = max(np.sqrt(w * hgt / n), max(w, hgt) / n) or 1.0
    nx, ny = int(w / h) + 1, int(hgt / h) + 1
    start, items, prefix = _bucket(points, lo[0], lo[1], h, nx, ny)
    return BucketGrid(float(lo[0]), float(lo[1]), float(h), nx, ny, start, items, prefix)


@njit(cache=True, nogil=True)
def _bucket(points, x0, y0, h, nx, ny):
    # one compiled call: with the cells array handed back to Python in between, the 10^6
    # partition's peak was 1.51-1.63 GB instead of 1.37-1.40 GB (the heap's layout)
    cells = np.empty(len(points), np.int64)
    for m in range(len(points)):
        ix, iy = cell_of(points[m, 0], points[m, 1], x0, y0, h, nx, ny)
        cells[m] = iy * nx + ix
    start, items = counting_index(cells, nx * ny)
    return start, items, _prefix(start, nx, ny)


@njit(cache=True, nogil=True)
def counting_index(keys, v):
    """CSR of the positions of each key 0..v-1 in ``keys``: (indptr, positions), positions
    in increasing order (a stable counting sort)."""
    indptr = np.zeros(v + 1, np.int64)
    for x in keys:
        indptr[x + 1] += 1
    for k in range(v):
        indptr[k + 1] += indptr[k]
    fill = indptr[:-1].copy()
    at = np.empty(len(keys), np.int64)
    for pos in range(len(keys)):
        x = keys[pos]
        at[fill[x]] = pos
        fill[x] += 1
    return indptr, at


@njit(cache=True, nogil=True, inline="always")
def cell_of(x, y, x0, y0, h, nx, ny):
    """The column and row of the cell holding (x, y) (the grid's own points: in range)."""
    return min(int((x - x0) / h), nx - 1), min(int((y - y0) / h), ny - 1)


@njit(cache=True, nogil=True)
def _prefix(start, nx, ny):
    prefix = np.zeros((ny + 1, nx + 1), np.int64)
    for iy in range(ny):
        for ix in range(nx):
            c = iy * nx + ix
            prefix[iy + 1, ix + 1] = prefix[iy, ix + 1] + prefix[iy + 1, ix] - prefix[iy, ix] + start[c + 1] - start[c]
    return prefix


@njit(cache=True, nogil=True, inline="always")
def window(x, y, reach, grid):
    """The cells (ix0, ix1, iy0, iy1, inclusive) of the square of half-side ``reach``
    around (x, y), and how many points they hold (-1: not a finite square)."""
    fx0, fx1 = (x - reach - grid.x0) / grid.h, (x + reach - grid.x0) / grid.h
    fy0, fy1 = (y - reach - grid.y0) / grid.h, (y + reach - grid.y0) / grid.h
    if not (np.isfinite(fx0) and np.isfinite(fx1) and np.isfinite(fy0) and np.isfinite(fy1)):
        return 0, 0, 0, 0, -1
    ix0, ix1 = int(min(max(fx0, 0.0), grid.nx - 1)), int(min(max(fx1, 0.0), grid.nx - 1))
    iy0, iy1 = int(min(max(fy0, 0.0), grid.ny - 1)), int(min(max(fy1, 0.0), grid.ny - 1))
    p = grid.prefix
    return ix0, ix1, iy0, iy1, p[iy1 + 1, ix1 + 1] - p[iy0, ix1 + 1] - p[iy1 + 1, ix0] + p[iy0, ix0]


@njit(cache=True, nogil=True)
def grid_balls(centres, points, reach, grid):
    """CSR (indptr, indices) of the grid's points (``centres``) within ``reach[k]`` of
    ``points[k]``, as cKDTree.query_ball_point (distance <= reach); a ball that is not
    finite holds them all. Counted, then filled: the lists can be long, and a ball is a
    window of whole cells."""
    m = len(points)
    indptr = np.zeros(m + 1, np.int64)
    items = np.empty(0, np.int64)
    for fill in (False, True):
        if fill:
            for k in range(m):
                indptr[k + 1] += indptr[k]
            items = np.empty(indptr[m], np.int64)
        for k in range(m):
            x, y, r = points[k, 0], points[k, 1], reach[k]
            ix0, ix1, iy0, iy1, count = window(x, y, r, grid)
            every = count < 0 or not np.isfinite(r)
            if every:
                ix0, ix1, iy0, iy1 = 0, grid.nx - 1, 0, grid.ny - 1
            q = indptr[k]
            for iy in range(iy0, iy1 + 1):
                for p in range(grid.start[iy * grid.nx + ix0], grid.start[iy * grid.nx + ix1 + 1]):
                    j = grid.items[p]
                    dx, dy = centres[j, 0] - x, centres[j, 1] - y
                    if every or np.sqrt(dx * dx + dy * dy) <= r:
                        if fill:
                            items[q] = j
                        q += 1
            if not fill:
                indptr[k + 1] = q - indptr[k]
    return indptr, items
