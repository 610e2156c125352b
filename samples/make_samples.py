#!/usr/bin/env python3
"""Write every sample of this directory (deterministic; see README.md).

    python samples/make_samples.py [OUTDIR]      (default: this directory)

Random samples are made by ``gdmesh generate`` with the arguments in GENERATED
(the exact command lines are in README.md); the others are constructed here.
Hand-made coordinates are chosen so that the special configurations are exact
in binary floating point where that is possible (lattice coordinates and radii
are dyadic, touching pairs use 3-4-5 triangles); where it is not (hexagonal
rows, near-contact triangles) the text says what holds to round-off.

Running it again gives byte-identical files; tests/test_samples.py checks that
the committed files are exactly what this script writes.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

from gdmesh.cli import cli
from gdmesh.inclusions import Box, InclusionSet, write_inclusions

HERE = Path(__file__).resolve().parent

#: name -> arguments of `gdmesh generate` (without -o)
GENERATED = {
    # the paper's Fig. 1: 700 discs in the unit square, radii varying 5:1
    "fig1_700.csv": "-n 700 --radius 0.004:0.02 --box 0,0,1,1 --seed 1",
    # a bimodal mix with a minimum gap and a margin, in JSON
    "bimodal_300.json": "-n 300 --radius 0.01:0.04 --distribution bimodal:0.01,0.04,0.8 --gap 0.002 "
                        "--margin 0.01 --box 0,0,1,1 --seed 5",
    # dense (70 %) beyond the RSA limit: narrow channels everywhere
    "dense_grow.csv": "--fraction 0.7 --radius 0.02:0.05 --method grow --box 0,0,1,1 --seed 2",
}


def square_lattice() -> InclusionSet:
    """6 x 6 equal discs at the cell centres of a unit grid: co-circular quadruples
    around every interior grid node (exactly, all numbers are dyadic)."""
    i, j = np.meshgrid(np.arange(6), np.arange(6), indexing="xy")
    centres = np.column_stack([i.ravel() + 0.5, j.ravel() + 0.5])
    return InclusionSet.discs(centres, np.full(36, 0.375), box=Box(0.0, 0.0, 6.0, 6.0))


def hex_lattice() -> InclusionSet:
    """6 rows of 6 equal discs on a hexagonal lattice (spacing 1, odd rows shifted
    by 1/2): every empty circle touches three discs, equilateral to round-off."""
    i, j = np.meshgrid(np.arange(6), np.arange(6), indexing="xy")
    x = 0.5 + i + 0.5 * (j % 2)
    y = 0.5 + j * (math.sqrt(3) / 2)
    top = 0.5 + 5 * (math.sqrt(3) / 2) + 0.5
    return InclusionSet.discs(np.column_stack([x.ravel(), y.ravel()]), np.full(36, 0.4),
                              box=Box(0.0, 0.0, 6.5, top))


def fig4_bimodal() -> InclusionSet:
    """The paper's Fig. 4: a small disc (r 0.15) in the gap of two large ones (r 1),
    whose cell touches only those two, so the large pair has two Voronoi edges and
    the triple two Voronoi vertices; plus four large and four small discs far away."""
    large = [(-1.25, 0.0), (1.25, 0.0), (-3.0, -2.0), (3.0, -2.0), (-3.0, 2.0), (3.0, 2.0)]
    small = [(0.0, 0.0), (0.0, -2.4), (0.0, 2.4), (-3.0, 0.0), (3.0, 0.0)]
    radii = [1.0, 1.0] + [0.8] * 4 + [0.15] * 5
    materials = ["large"] * 6 + ["small"] * 5
    return InclusionSet.discs(np.array(large + small), radii, materials, box=Box(-4.0, -3.0, 4.0, 3.0))


def near_contact() -> InclusionSet:
    """Gaps of 1e-4 r (r the smaller radius of the pair): an equal pair, an unequal
    pair, a near-equilateral triple, a near-co-circular quadruple and a disc near
    the left side of the box."""
    g = 1e-4
    h = (2 + g) * math.sqrt(3) / 2
    discs = [
        (2.0, 2.0, 1.0), (4.0 + g, 2.0, 1.0),  # equal pair, gap 1e-4
        (2.0, 6.0, 1.0), (3.5 + 0.5 * g, 6.0, 0.5),  # unequal pair, gap 0.5e-4 = 1e-4 * 0.5
        (7.0, 2.0, 1.0), (9.0 + g, 2.0, 1.0), (8.0 + 0.5 * g, 2.0 + h, 1.0),  # triple, gaps 1e-4
        (6.0, 6.0, 1.0), (8.0 + g, 6.0, 1.0), (6.0, 8.0 + g, 1.0), (8.0 + g, 8.0 + g, 1.0),  # quadruple
        (1.0 + g, 9.5, 1.0),  # gap 1e-4 to the left side
    ]
    xyr = np.array(discs)
    return InclusionSet.discs(xyr[:, :2], xyr[:, 2], box=Box(0.0, 0.0, 11.0, 11.0))


def touching() -> InclusionSet:
    """Exact contacts (all numbers dyadic, so the gaps are exactly 0): an equal pair,
    an unequal pair on a 3-4-5 diagonal, a chain of three along the right side (the
    first also on the bottom: a corner), and a disc on the left side."""
    discs = [
        (1.0, 1.0, 0.5), (2.0, 1.0, 0.5),  # equal pair
        (4.0, 1.0, 0.75), (4.75, 2.0, 0.5),  # |(0.75, 1)| = 1.25 = 0.75 + 0.5
        (6.5, 0.5, 0.5), (6.5, 1.5, 0.5), (6.5, 2.5, 0.5),  # chain on the right side x = 7
        (0.5, 3.0, 0.5),  # on the left side x = 0
    ]
    xyr = np.array(discs)
    return InclusionSet.discs(xyr[:, :2], xyr[:, 2], box=Box(0.0, 0.0, 7.0, 4.0))


def unit_cell() -> InclusionSet:
    """One disc of area 0.3 centred in the unit square: the cell of the square array
    of discs, for effective-conductivity checks."""
    return InclusionSet.discs([[0.5, 0.5]], [math.sqrt(0.3 / math.pi)], ["filler"], box=Box(0.0, 0.0, 1.0, 1.0))


CONSTRUCTED = {
    "square_lattice.csv": square_lattice,
    "hex_lattice.csv": hex_lattice,
    "fig4_bimodal.json": fig4_bimodal,
    "near_contact.csv": near_contact,
    "touching.csv": touching,
    "unit_cell.json": unit_cell,
    "unit_cell.csv": unit_cell,
}


def make_samples(outdir: Path) -> list[Path]:
    outdir.mkdir(parents=True, exist_ok=True)
    written = []
    for name, make in CONSTRUCTED.items():
        write_inclusions(make(), str(outdir / name))
        written.append(outdir / name)
    for name, args in GENERATED.items():
        cli.main(["-q", "generate", *args.split(), "-o", str(outdir / name)], prog_name="gdmesh",
                 standalone_mode=False)
        written.append(outdir / name)
    return written


if __name__ == "__main__":
    for path in make_samples(Path(sys.argv[1]) if len(sys.argv) > 1 else HERE):
        print(path)
