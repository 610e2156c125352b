"""Random sequential addition (RSA) of non-overlapping discs in a box, vectorized.

The discs' radii are given (drawn beforehand), in priority order: the caller
sorts them large to small, the usual practice for polydisperse RSA (big discs
first, while there is still room; small ones fill the gaps).

Trials are made in rounds. A round gives one uniform trial position to each of
the next ``BATCH`` pending discs, or, when fewer are pending, ``ceil(BATCH /
pending)`` trial positions to each (disc by disc). The round is then decided
exactly as if its trials were made one after the other, in order:

1. every trial is checked against the discs already placed, through a uniform
   grid hash whose cells are at least ``2 rmax + gap`` wide, so all possible
   conflicts lie in the 3x3 cells around the trial's cell;
2. trials that pass are checked against each other (a KD-tree over the round);
   a trial is accepted unless an earlier *accepted* trial of the round
   conflicts with it or already placed the same disc (a disc's later trials
   in the round are then dropped, not counted). That recursive rule is solved
   by a fixed-point iteration that settles one level of the (acyclic,
   earlier-to-later) conflict graph per pass.

So the packing is a true sequential addition, reproducible bit for bit from the
generator's stream: nothing depends on timing or threads. Discs are returned in
acceptance order.

RSA gives up when ``max_attempts`` consecutive trials (counted over rounds,
checked after each round) have all failed: the packing is then jammed for the
discs still pending. Equal discs jam near area fraction 0.547.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from gdmesh.inclusions.model import Box

#: trials per round; large enough to amortize numpy overhead, small enough that
#: a round rarely conflicts with itself much
BATCH = 8192
#: consecutive failed trials after which RSA is declared jammed
MAX_ATTEMPTS = 100_000
#: relative safety margin of search radii, so round-off never hides a conflict
SLACK = 1 + 1e-9
#: far-away coordinate of the empty grid slot (its squared distance stays finite)
_FAR = 1e150


@dataclass
class RsaResult:
    """Placed discs (acceptance order) and the bookkeeping worth reporting.

    centres (M, 2), radii (M,), order (M,) index of each placed disc in the
    input radii; jammed is True when RSA gave up before placing all discs.
    """

    centres: np.ndarray
    radii: np.ndarray
    order: np.ndarray
    jammed: bool


class _Grid:
    """Uniform grid hash of placed discs: slot arrays ``x, y, r [cell, slot]``.

    Cells are numbered row by row with one ring of padding cells that stay
    empty, so the nine neighbours of any cell inside are ``cell + offsets``.
    Coordinates live in the slots themselves (not disc ids), so a trial's
    neighbourhood is three short contiguous runs of memory. An empty slot holds
    a far-away disc of radius 0. The slot capacity doubles when a cell overflows.
    """

    def __init__(self, box: Box, h: float):
        self.x0, self.y0, self.h = box.x0, box.y0, h
        self.nx = max(1, math.ceil((box.x1 - box.x0) / h))
        self.ny = max(1, math.ceil((box.y1 - box.y0) / h))
        w = self.nx + 2
        self.offsets = np.array([dy * w + dx for dy in (-1, 0, 1) for dx in (-1, 0, 1)], np.int64)
        ncells = (self.ny + 2) * w
        self.x, self.y, self.r = np.full((ncells, 4), _FAR), np.full((ncells, 4), _FAR), np.zeros((ncells, 4))
        self.count = np.zeros(ncells, np.int64)

    def cells(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        ix = np.clip(((x - self.x0) / self.h).astype(np.int64), 0, self.nx - 1)
        iy = np.clip(((y - self.y0) / self.h).astype(np.int64), 0, self.ny - 1)
        return (iy + 1) * (self.nx + 2) + ix + 1

    def free(self, x, y, reach, cells) -> np.ndarray:
        """True where a disc at (x, y) keeps distance >= reach + r_j from every placed disc j."""
        nb = cells[:, None] + self.offsets
        n = len(x)
        # in place: this is the hot loop, temporaries cost more than the arithmetic
        d2 = self.x.take(nb, axis=0).reshape(n, -1)
        d2 -= x[:, None]
        d2 *= d2
        dy = self.y.take(nb, axis=0).reshape(n, -1)
        dy -= y[:, None]
        dy *= dy
        d2 += dy
        s = self.r.take(nb, axis=0).reshape(n, -1)
        s += reach[:, None]
        s *= s
        return (d2 >= s).all(axis=1)

    def add(self, x, y, r, cells) -> None:
        k = len(x)
        order = np.argsort(cells, kind="stable")
        c = cells[order]
        run_start = np.flatnonzero(np.r_[True, c[1:] != c[:-1]])
        rank = np.arange(k) - np.repeat(run_start, np.diff(np.r_[run_start, k]))
        slot = self.count[c] + rank
        while slot.max() >= self.x.shape[1]:
            self.x, self.y, self.r = (np.concatenate([a, np.full_like(a, fill)], axis=1)
                                      for a, fill in ((self.x, _FAR), (self.y, _FAR), (self.r, 0.0)))
        self.x[c, slot], self.y[c, slot], self.r[c, slot] = x[order], y[order], r[order]
        self.count += np.bincount(cells, minlength=len(self.count))


def _round_layout(pending: np.ndarray, batch: int) -> np.ndarray:
    """The disc of each trial of a round (disc-major, priority order)."""
    if len(pending) >= batch:
        return pending[:batch]
    return np.repeat(pending, -(-batch // len(pending)))


def _settle(pairs: np.ndarray, disc: np.ndarray) -> np.ndarray:
    """Which of a round's grid-free trials are accepted, sequential semantics.

    ``pairs`` (P, 2) are conflicting trials a < b; ``disc`` the disc of each
    trial (ascending, so a disc's trials are contiguous). Trial b is accepted
    unless an earlier accepted trial conflicts with it or placed its disc.
    """
    n = len(disc)
    seg_start = np.flatnonzero(np.r_[True, disc[1:] != disc[:-1]])
    seg_of = np.repeat(seg_start, np.diff(np.r_[seg_start, n]))
    repeated = len(seg_start) < n
    acc = np.ones(n, bool)
    for _ in range(n + 1):  # one more graph level is final after each pass
        blocked = np.zeros(n, bool)
        blocked[pairs[acc[pairs[:, 0]], 1]] = True
        if repeated:
            before = np.cumsum(acc) - acc  # accepted trials before this one...
            blocked |= before - before[seg_of] > 0  # ...within the same disc
        new = ~blocked
        if np.array_equal(new, acc):
            return acc
        acc = new
    raise AssertionError("fixed point not reached")  # impossible: the graph is acyclic


def rsa(radii: np.ndarray, box: Box, rng: np.random.Generator, gap: float = 0.0, margin: float = 0.0,
        max_attempts: int = MAX_ATTEMPTS, batch: int = BATCH, progress=None) -> RsaResult:
    """Place discs of the given radii (priority order) by RSA; see the module docstring.

    Every disc lies in the box with distance >= ``margin`` to its sides, and
    every pair has surface gap >= ``gap``. ``progress(placed, total)`` is called
    after each round, if given. Each disc must fit in the box (the caller checks).
    """
    radii = np.asarray(radii, dtype=np.float64)
    n = len(radii)
    width, height = box.x1 - box.x0, box.y1 - box.y0
    # cell >= 2 rmax + gap; but not so small that the grid dwarfs the number of discs
    h = max((2 * float(radii.max()) + gap) * SLACK, math.sqrt(width * height / (4 * n + 1024)))
    grid = _Grid(box, h)
    px, py, pr = [], [], []
    lo_x, lo_y = box.x0 + margin + radii, box.y0 + margin + radii
    span_x, span_y = width - 2 * (margin + radii), height - 2 * (margin + radii)

    pending = np.arange(n)
    placed_order = []
    since_accept = 0  # consecutive failed trials
    while len(pending) and since_accept < max_attempts:
        disc = _round_layout(pending, batch)
        u = rng.random((len(disc), 2))
        x = lo_x[disc] + u[:, 0] * span_x[disc]
        y = lo_y[disc] + u[:, 1] * span_y[disc]
        r = radii[disc]
        cells = grid.cells(x, y)
        free = np.flatnonzero(grid.free(x, y, r + gap, cells))
        if len(free):
            pairs = cKDTree(np.column_stack([x[free], y[free]])).query_pairs(
                (2 * float(r[free].max()) + gap) * SLACK, output_type="ndarray")
            a, b = free[pairs[:, 0]], free[pairs[:, 1]]  # a < b
            # the very same arithmetic as _Grid.free, with the earlier trial a as the placed disc
            d2 = (x[a] - x[b]) ** 2 + (y[a] - y[b]) ** 2
            s = r[a] + (r[b] + gap)
            win = free[_settle(pairs[d2 < s * s], disc[free])]
        else:
            win = free
        # trials made: a disc's trials in the round stop once one of them has placed it
        placed = np.zeros(len(disc), bool)
        placed[win] = True
        per = len(disc) // min(len(pending), len(disc))  # trials per disc in this round
        before = np.cumsum(placed.reshape(-1, per), axis=1) - placed.reshape(-1, per)
        made = (before == 0).reshape(-1)
        if len(win):
            since_accept = int(made[win[-1] + 1:].sum())
            grid.add(x[win], y[win], r[win], cells[win])
            px.append(x[win]), py.append(y[win]), pr.append(r[win])
            placed_order.append(disc[win])
            pending = np.setdiff1d(pending, disc[win], assume_unique=True)
        else:
            since_accept += int(made.sum())
        if progress is not None:
            progress(n - len(pending), n)
    cat = lambda parts: np.concatenate(parts) if parts else np.empty(0)  # noqa: E731
    return RsaResult(np.column_stack([cat(px), cat(py)]), cat(pr), cat(placed_order).astype(np.int64),
                     jammed=len(pending) > 0)
