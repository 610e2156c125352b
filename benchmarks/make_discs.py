#!/usr/bin/env python3
"""Write N non-overlapping discs on a jittered square lattice to a CSV `x,y,r`.

    python benchmarks/make_discs.py N OUT.csv [--seed S] [--spacing H] [--no-shuffle]

Construction (vectorized, deterministic for a given seed):

* lattice of ``m = ceil(sqrt(N))`` columns and ``ceil(N / m)`` rows, spacing H;
  the first N cells in row-major order get one disc each;
* radius ``r`` uniform in ``[0.2, 0.45] * H``;
* centre = cell centre + jitter, each coordinate uniform in
  ``[-(H/2 - r), H/2 - r] * (1 - 1e-6)``, so every disc lies strictly inside
  its own open cell: no two discs overlap or touch, and no disc is hidden;
* rows are shuffled (unless ``--no-shuffle``) so the file order carries no
  spatial coherence, like a particle list from elsewhere.

Numbers are written with 17 significant digits, so every reader that rounds
correctly (CGAL's strtod, numpy, Python) gets the same doubles.

The CSV holds only the header and the rows; the bounding box of the lattice
is printed to stderr as ``# box x0,y0,x1,y1``.
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np


def make_discs(n: int, seed: int = 0, spacing: float = 1.0, shuffle: bool = True):
    """Return (xyr array of shape (n, 3), box (x0, y0, x1, y1))."""
    if n < 1:
        raise ValueError("N must be >= 1")
    rng = np.random.default_rng(seed)
    m = math.ceil(math.sqrt(n))
    rows = math.ceil(n / m)
    k = np.arange(n)
    cx = (k % m + 0.5) * spacing
    cy = (k // m + 0.5) * spacing
    r = rng.uniform(0.2, 0.45, n) * spacing
    slack = (0.5 * spacing - r) * (1.0 - 1e-6)
    x = cx + rng.uniform(-1.0, 1.0, n) * slack
    y = cy + rng.uniform(-1.0, 1.0, n) * slack
    xyr = np.column_stack([x, y, r])
    if shuffle:
        xyr = xyr[rng.permutation(n)]
    return xyr, (0.0, 0.0, m * spacing, rows * spacing)


def write_csv(path: str, xyr: np.ndarray, box=None) -> None:
    """The rows under an x,y,r header; with ``box``, a ``# box:`` line first (gdmesh reads it)."""
    with open(path, "w", newline="\n") as f:
        if box is not None:
            f.write(f"# box: {box[0]!r},{box[1]!r},{box[2]!r},{box[3]!r}\n")
        f.write("x,y,r\n")
        np.savetxt(f, xyr, fmt="%.17g", delimiter=",")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("n", type=float, help="number of discs (1e6 is accepted)")
    ap.add_argument("out", help="output CSV path")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--spacing", type=float, default=1.0)
    ap.add_argument("--no-shuffle", action="store_true", help="keep row-major lattice order")
    a = ap.parse_args(argv)
    n = int(a.n)
    if n != a.n or n < 1:
        ap.error("N must be a positive integer")
    xyr, box = make_discs(n, seed=a.seed, spacing=a.spacing, shuffle=not a.no_shuffle)
    write_csv(a.out, xyr)
    print("# box %r,%r,%r,%r" % box, file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
