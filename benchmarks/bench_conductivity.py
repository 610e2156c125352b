#!/usr/bin/env python3
"""Cells and dofs to reach 1 % in the effective conductivity: gdmesh against Gmsh OCC.

    python benchmarks/bench_conductivity.py [--seed 1] [--contrast 100] [--target 0.01,0.001]
                                            [--reference-size 0.014] [--quick] [--json FILE]

The sample: `gdmesh generate -n 200 --radius 0.015:0.038 --gap 0.002 --box 0,0,1,1 --seed S`
(area fraction 0.475 at seed 1, smallest gap 0.002). The same solver
(gdmesh.conductivity: isoparametric order 2, true Jacobians, degree 4p + 4
quadrature, SuperLU) runs on both meshes, with c = 1 in the matrix and c =
--contrast in the discs, and the per-axis conditions of `gdmesh conductivity`.

Reference: gdmesh order 3 with --size --reference-size (0.014: 46630 cells,
265492 dofs at seed 1; --size 0.01 moves it by 6e-6), cross-checked by a fine
Gmsh mesh (--cross-size, order 2, curvature 12, HighOrder optimization).

Rows: every mesh of each family, its cells, dofs (nodes), the relative errors
of kxx and kyy against the reference, the cells with det J <= 0 at a
quadrature point (inverted or folded: gmsh's setOrder(2) bends edges onto the
circles without untangling its neighbours in the narrow gaps; the solver uses
|det J| there and the row is still reported), and the wall time (mesh + solve).
Families:
- gdmesh at --max-angle 30 (the default), 60 and 89: the minimal mesh, then
  --layers 2 and 3, then (at 30) --size 0.05 ... 0.02;
- gmsh-occ as in bench_mesh.py (12 elements per 2 pi of curvature), sizes
  0.05 ... 0.01, with gmsh's default setOrder(2) and with
  gmsh.model.mesh.optimize("HighOrder") after it;
- gmsh-occ with curvature sizing off (MeshSizeFromCurvature 0), Mesh.MinimumCirclePoints
  7 (gmsh's default) or 5, sizes 0.2 ... 0.01, with the HighOrder optimization
  (its coarsest meshes: the fairest peer).
The summary gives, for each --target, per family the smallest mesh with both
errors within it whose finer meshes (in its family) are all within it too;
then the fewest cells and dofs of each side and their ratios, and the ratios
at the two tools' default settings. gmsh's HighOrder optimization is not
bit-reproducible from run to run (its rows at 5 points per circle move by a
few 1e-4).
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import tempfile
import time
from pathlib import Path

import gmsh
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from bench_mesh import generate, occ_mesh  # noqa: E402

from gdmesh.conductivity import effective_conductivity, mesh_conductivity  # noqa: E402
from gdmesh.inclusions import read_inclusions  # noqa: E402
from gdmesh.mesh import build_mesh  # noqa: E402
from gdmesh.partition.build import build_partition  # noqa: E402


def gmsh_arrays(inc, incl, contrast):
    """(nodes, blocks, sides) of the current gmsh model's 2D mesh, for effective_conductivity."""
    tags, xyz, _ = gmsh.model.mesh.getNodes()
    index = np.full(int(tags.max()) + 1, -1, np.int64)
    index[tags.astype(np.int64)] = np.arange(len(tags))
    nodes = xyz.reshape(-1, 3)[:, :2].copy()
    blocks = []
    for _, ent in gmsh.model.getEntities(2):
        for etype, _, ntags in zip(*gmsh.model.mesh.getElements(2, ent)):
            name, _, _, n, _, _ = gmsh.model.mesh.getElementProperties(etype)
            conn = index[ntags.astype(np.int64)].reshape(-1, n)
            kind = "tri" if name.lower().startswith("triangle") else "quad"
            blocks.append((kind, conn, np.full(len(conn), contrast if ent in incl else 1.0)))
    b, tol = inc.box, 1e-9 * inc.box.size
    x, y = nodes.T
    sides = {"left": np.flatnonzero(np.abs(x - b.x0) < tol), "right": np.flatnonzero(np.abs(x - b.x1) < tol),
             "bottom": np.flatnonzero(np.abs(y - b.y0) < tol), "top": np.flatnonzero(np.abs(y - b.y1) < tol)}
    return nodes, blocks, sides


def run_gdmesh(inc, part, contrast, order=2, size=None, layers=1, max_angle=30.0):
    t0 = time.perf_counter()
    mesh = build_mesh(part, order=order, size=size, layers=layers, max_angle=np.radians(max_angle))
    res = mesh_conductivity(mesh, inc.box, contrast)
    return res, time.perf_counter() - t0


def run_gmsh(inc, contrast, size, curvature=12, circle_points=7, optimize=None):
    t0 = time.perf_counter()
    incl = occ_mesh(inc, 2, size, curvature, circle_points, optimize)
    res = effective_conductivity(*gmsh_arrays(inc, incl, contrast), inc.box)
    return res, time.perf_counter() - t0


def families(quick):
    """(family, label, thunk args) of every mesh of the table."""
    g_sizes = (0.05, 0.02) if quick else (0.05, 0.03, 0.02, 0.015, 0.012, 0.01)
    out = []
    for a in (30, 60, 89):
        fam = f"gdmesh --max-angle {a:g}"
        out += [(fam, "minimal", dict(max_angle=a))]
        out += [(fam, f"--layers {k}", dict(max_angle=a, layers=k)) for k in ((2,) if quick else (2, 3))]
        if a == 30:
            out += [(fam, f"--size {h:g}", dict(size=h)) for h in ((0.05,) if quick else (0.05, 0.03, 0.02))]
    peer = []
    for opt in (None, "HighOrder"):
        tag = "setOrder" if opt is None else "+HighOrder"
        peer += [(f"gmsh curv 12 {tag}", f"size {h:g}", dict(size=h, optimize=opt)) for h in g_sizes]
    for pts in (7, 5):
        sizes = (0.2, 0.05, 0.02) if quick else (0.2, 0.1, 0.05, 0.03, 0.02, 0.015, 0.012, 0.01)
        peer += [(f"gmsh curv off, {pts} pts/circle +HighOrder", f"size {h:g}",
                  dict(size=h, curvature=0, circle_points=pts, optimize="HighOrder")) for h in sizes]
    return out, peer


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("-n", type=int, default=200)
    ap.add_argument("--contrast", type=float, default=100.0)
    ap.add_argument("--target", default="0.01,0.001", help="relative errors to reach (comma list)")
    ap.add_argument("--reference-size", type=float, default=0.014)
    ap.add_argument("--cross-size", type=float, default=0.005, help="the gmsh mesh that cross-checks the reference")
    ap.add_argument("--quick", action="store_true", help="fewer meshes and a coarser reference (a smoke run)")
    ap.add_argument("--json", metavar="FILE", help="also write every row as JSON")
    args = ap.parse_args(argv)
    logging.getLogger("gdmesh").setLevel(logging.ERROR)  # inverted cells: the 'inv' column says it
    gmsh.initialize()
    gmsh.option.setNumber("General.Terminal", 0)
    with tempfile.TemporaryDirectory() as tmp:
        path = generate(Path(tmp) / "sample.csv", args.n, "0.015:0.038", "0,0,1,1", args.seed, "--gap", "0.002")
        inc = read_inclusions(str(path))
    f = float(np.pi * np.sum(inc.radii ** 2) / inc.box.area)
    print(f"sample: {len(inc)} discs, area fraction {f:.4f}, seed {args.seed}, contrast {args.contrast:g}")
    part = build_partition(inc.centres, inc.radii, inc.box)
    href = 0.03 if args.quick else args.reference_size
    ref, dt = run_gdmesh(inc, part, args.contrast, order=3, size=href)
    print(f"reference: gdmesh order 3 --size {href:g}: {ref.cells} cells, {ref.dofs} dofs, "
          f"kxx {ref.kxx:.8f}, kyy {ref.kyy:.8f} ({dt:.0f} s)")
    ours, peer = families(args.quick)
    rows = []
    head = f"{'family':<36} {'mesh':<26} {'cells':>7} {'dofs':>7} {'err kxx':>9} {'err kyy':>9} {'inv':>4} {'s':>5}"
    print(head)
    for fam, label, kw in ours + peer:
        if fam.startswith("gdmesh"):
            res, dt = run_gdmesh(inc, part, args.contrast, **kw)
        else:
            res, dt = run_gmsh(inc, args.contrast, **kw)
        ex, ey = res.kxx / ref.kxx - 1, res.kyy / ref.kyy - 1
        rows.append(dict(family=fam, mesh=label, cells=res.cells, dofs=res.dofs, kxx=res.kxx, kyy=res.kyy,
                         err_kxx=ex, err_kyy=ey, inverted=res.bad_cells, seconds=dt))
        print(f"{fam:<36} {label:<26} {res.cells:>7d} {res.dofs:>7d} {ex:>+9.2e} {ey:>+9.2e} "
              f"{res.bad_cells:>4d} {dt:>5.1f}", flush=True)
    hx = 0.01 if args.quick else args.cross_size
    cross, dt = run_gmsh(inc, args.contrast, hx, optimize="HighOrder")
    gmsh.finalize()
    print(f"cross-check: gmsh curv 12 +HighOrder size {hx:g} ({cross.cells} cells, {cross.dofs} dofs, "
          f"{cross.bad_cells} inverted, {dt:.0f} s) differs from the reference by "
          f"{cross.kxx / ref.kxx - 1:+.1e} (kxx), "
          f"{cross.kyy / ref.kyy - 1:+.1e} (kyy)")
    for target in (float(t) for t in args.target.split(",")):
        summary(rows, target)
    if args.json:
        Path(args.json).write_text(json.dumps(dict(seed=args.seed, contrast=args.contrast, fraction=f,
                                                   reference=dict(kxx=ref.kxx, kyy=ref.kyy, cells=ref.cells,
                                                                  dofs=ref.dofs, size=href),
                                                   cross_check=dict(kxx=cross.kxx, kyy=cross.kyy, dofs=cross.dofs,
                                                                    size=hx), rows=rows), indent=1))


def summary(rows, target):
    """Per family: the smallest mesh within the target whose finer meshes (of the family) all are
    too; then the best of each side and the ratios."""
    ok = [max(abs(r["err_kxx"]), abs(r["err_kyy"])) <= target for r in rows]
    best = {}
    for r, good in zip(rows, ok):
        finer = [g for q, g in zip(rows, ok) if q["family"] == r["family"] and q["dofs"] >= r["dofs"]]
        if good and all(finer) and (r["family"] not in best or r["dofs"] < best[r["family"]]["dofs"]):
            best[r["family"]] = r
    print(f"\nsmallest mesh within {100 * target:g} % in kxx and kyy (and every finer one of its family):")
    for fam, r in best.items():
        inv = f" ({r['inverted']} inverted)" if r["inverted"] else ""
        print(f"  {fam:<38} {r['mesh']:<12} {r['cells']:>7d} cells {r['dofs']:>7d} dofs{inv}")
    for key in ("cells", "dofs"):
        side = {s: min((r for f, r in best.items() if f.startswith(s)), key=lambda r: r[key], default=None)
                for s in ("gdmesh", "gmsh")}
        if side["gdmesh"] and side["gmsh"]:
            g, p = side["gdmesh"], side["gmsh"]
            print(f"  fewest {key}: gdmesh {g[key]} ({g['family']}, {g['mesh']}), gmsh {p[key]} ({p['family']}, "
                  f"{p['mesh']}): ratio {g[key] / p[key]:.2f}")
    g, p = best.get("gdmesh --max-angle 30"), best.get("gmsh curv 12 +HighOrder")
    if g and p:
        print(f"  default settings (gdmesh --max-angle 30, gmsh curv 12 +HighOrder): "
              f"cells {g['cells'] / p['cells']:.2f}, "
              f"dofs {g['dofs'] / p['dofs']:.2f}")


if __name__ == "__main__":
    main()
