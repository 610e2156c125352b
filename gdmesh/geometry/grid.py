"""A bucket grid over points (about one per cell), for searches in small squares;
a count per square in O(1) lets a caller send large squares elsewhere (a KD-tree)."""

from __future__ import annotations

import numpy as np
from numba import njit


def bucket_grid(centres):
    """A bucket grid over the centres, about one per cell (at most 3 N + 1 cells):
    (x0, y0, cell size, nx, ny, CSR start of each cell, centres by cell, count prefix sums)."""
    lo, hi = centres.min(axis=0), centres.max(axis=0)
    w, hgt = hi - lo
    n = len(centres)
    h = max(np.sqrt(w * hgt / n), max(w, hgt) / n) or 1.0
    nx, ny = int(w / h) + 1, int(hgt / h) + 1
    return (lo[0], lo[1], h, nx, ny) + _bucket(centres, lo[0], lo[1], h, nx, ny)


@njit(cache=True, nogil=True)
def _bucket(centres, x0, y0, h, nx, ny):
    cell = np.empty(len(centres), np.int64)
    for m in range(len(centres)):
        cell[m] = min(int((centres[m, 1] - y0) / h), ny - 1) * nx + min(int((centres[m, 0] - x0) / h), nx - 1)
    start = np.zeros(nx * ny + 1, np.int64)
    for c in cell:
        start[c + 1] += 1
    prefix = np.zeros((ny + 1, nx + 1), np.int64)  # discs in cells [0, ix) x [0, iy)
    for iy in range(ny):
        for ix in range(nx):
            prefix[iy + 1, ix + 1] = prefix[iy, ix + 1] + prefix[iy + 1, ix] - prefix[iy, ix] + start[iy * nx + ix + 1]
    for c in range(nx * ny):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    items = np.empty(len(centres), np.int64)
    for m in range(len(centres)):
        items[fill[cell[m]]] = m
        fill[cell[m]] += 1
    return start, items, prefix


@njit(cache=True, nogil=True, inline="always")
def window(x, y, reach, x0, y0, h, nx, ny, prefix):
    """The cells (ix0, ix1, iy0, iy1, inclusive) of the square of half-side ``reach``
    around (x, y), and how many points they hold (-1: not a finite square)."""
    fx0, fx1 = (x - reach - x0) / h, (x + reach - x0) / h
    fy0, fy1 = (y - reach - y0) / h, (y + reach - y0) / h
    if not (np.isfinite(fx0) and np.isfinite(fx1) and np.isfinite(fy0) and np.isfinite(fy1)):
        return 0, 0, 0, 0, -1
    ix0, ix1 = int(min(max(fx0, 0.0), nx - 1)), int(min(max(fx1, 0.0), nx - 1))
    iy0, iy1 = int(min(max(fy0, 0.0), ny - 1)), int(min(max(fy1, 0.0), ny - 1))
    count = prefix[iy1 + 1, ix1 + 1] - prefix[iy0, ix1 + 1] - prefix[iy1 + 1, ix0] + prefix[iy0, ix0]
    return ix0, ix1, iy0, iy1, count
