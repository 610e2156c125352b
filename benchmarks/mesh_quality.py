#!/usr/bin/env python3
"""How many cells of a gdmesh mesh gmsh's quality measures reject, per order.

    python benchmarks/mesh_quality.py INPUT [--hull] [--orders 1,2,3]

Meshes INPUT (its box, or with --hull the convex hull of its discs), writes
each order's .msh to a temporary directory, reads it back with gmsh and
prints the number of cells, those with minSICN <= 0 or NaN (gmsh's signed
inverse condition number: a shape measure, which reads 0 below its
resolution on slivers), and those with minDetJac <= 0 (gmsh's Bernstein
lower bound of det J over the cell: the rigorous validity test).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import gmsh
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from gdmesh.inclusions import read_inclusions  # noqa: E402
from gdmesh.io.mesh_io import write_mesh  # noqa: E402
from gdmesh.mesh import build_mesh  # noqa: E402
from gdmesh.partition.build import build_partition  # noqa: E402


def rejected(path):
    """(cells, minSICN <= 0 or NaN, minDetJac <= 0) of the 2D cells of a .msh file."""
    gmsh.open(str(path))
    n = sicn = det = 0
    for t in gmsh.model.mesh.getElementTypes(2):
        tags, _ = gmsh.model.mesh.getElementsByType(t)
        q = np.asarray(gmsh.model.mesh.getElementQualities(tags, "minSICN"))
        d = np.asarray(gmsh.model.mesh.getElementQualities(tags, "minDetJac"))
        n, sicn, det = n + len(tags), sicn + int(np.sum(~(q > 0))), det + int(np.sum(~(d > 0)))
    return n, sicn, det


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("input")
    ap.add_argument("--hull", action="store_true", help="mesh the convex hull (ignore the file's box)")
    ap.add_argument("--orders", default="1,2,3")
    args = ap.parse_args(argv)
    inc = read_inclusions(args.input)
    box = None if args.hull else inc.box
    part = build_partition(inc.centres, inc.radii, box)
    gmsh.initialize()
    gmsh.option.setNumber("General.Terminal", 0)
    print(f"{'order':>5} {'cells':>9} {'minSICN<=0':>11} {'minDetJac<=0':>13}   ({'hull' if box is None else 'box'})")
    with tempfile.TemporaryDirectory() as tmp:
        for order in map(int, args.orders.split(",")):
            path = Path(tmp) / f"o{order}.msh"
            write_mesh(build_mesh(part, order=order, material_ids=inc.material_ids,
                                  material_names=inc.material_names), str(path))
            n, sicn, det = rejected(path)
            print(f"{order:>5} {n:>9} {sicn:>11} {det:>13}")
    gmsh.finalize()
    return 0


if __name__ == "__main__":
    sys.exit(main())
