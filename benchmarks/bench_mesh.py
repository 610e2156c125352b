#!/usr/bin/env python3
"""Benchmark `gdmesh mesh` against Gmsh with OpenCASCADE booleans on the same discs.

    python benchmarks/bench_mesh.py [FILES...] [--order 2] [--peer-max 2000] [--sizes 700,5000]

For each input (default: samples/fig1_700.csv plus random sets of --sizes discs
from `gdmesh generate`), prints for both meshers: wall time, number of 2D
cells, the smallest gmsh minSICN, how many cells have minSICN <= 0, and the
relative error of the inclusion area against sum(pi r^2).

gdmesh: partition + mesh + .msh write, in process, then the file is read back
by gmsh for the quality figures (not timed). Peer: rectangle and disks in OCC,
``occ.fragment``, 2D mesh with Mesh.MeshSizeMax 1.5 sqrt(box area / gdmesh's
cell count) (the edge of a gdmesh-sized cell, roughly) and curvature sizes (12
per 2 pi), setOrder(order) (gmsh's default high-order treatment, no optimization),
timed from the first OCC call to the end of setOrder. The peer is skipped for
more than --peer-max discs (it gets slow).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import gmsh
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from gdmesh.inclusions import read_inclusions  # noqa: E402
from gdmesh.io.mesh_io import write_mesh  # noqa: E402
from gdmesh.mesh import build_mesh  # noqa: E402
from gdmesh.partition.build import build_partition  # noqa: E402


def gmsh_quality(inclusion_groups=None):
    """(cells, min minSICN, cells with minSICN <= 0 or NaN, inclusion area) of the current gmsh model
    (gmsh gives NaN on some degenerate cells: counted, as in mesh_quality.py)."""
    n, qmin, bad, incl = 0, np.inf, 0, 0.0
    for dim, pid in gmsh.model.getPhysicalGroups(2) or [(2, -1)]:
        if pid >= 0:
            ents = gmsh.model.getEntitiesForPhysicalGroup(dim, pid)
        else:
            ents = [e for _, e in gmsh.model.getEntities(2)]
        name = gmsh.model.getPhysicalName(dim, pid) if pid >= 0 else ""
        for ent in ents:
            types, tags, _ = gmsh.model.mesh.getElements(2, ent)
            for t, tg in zip(types, tags):
                q = gmsh.model.mesh.getElementQualities(tg, "minSICN")
                n += len(tg)
                qmin = min(qmin, float(np.nanmin(q)) if np.isfinite(q).any() else np.nan)
                bad += int(np.sum(~(q > 0)))
                if (inclusion_groups is None and name != "matrix") or (inclusion_groups and ent in inclusion_groups):
                    o = gmsh.model.mesh.getElementProperties(t)[2]
                    pts, w = gmsh.model.mesh.getIntegrationPoints(t, "Gauss%d" % (2 * o + 2))
                    _, det, _ = gmsh.model.mesh.getJacobians(t, pts, tag=ent)
                    incl += float((det.reshape(len(tg), -1) @ w).sum())
    return n, qmin, bad, incl


def run_gdmesh(inc, order, tmp):
    t0 = time.perf_counter()
    part = build_partition(inc.centres, inc.radii, inc.box)
    mesh = build_mesh(part, order=order, material_ids=inc.material_ids, material_names=inc.material_names)
    out = Path(tmp) / "gdmesh.msh"
    write_mesh(mesh, str(out))
    dt = time.perf_counter() - t0
    gmsh.clear()
    gmsh.open(str(out))
    n, qmin, bad, incl = gmsh_quality()
    edge = np.sqrt(inc.box.area / max(n, 1)) * 1.5
    return dict(time=dt, cells=n, qmin=qmin, bad=bad, incl=incl, edge=edge)


def generate(path, n, radius, box, seed, *extra):
    """A random sample from `gdmesh generate` (the same arguments give the same file)."""
    subprocess.run([sys.executable, "-m", "gdmesh", "generate", "-n", str(n), "--radius", radius, "--box", box,
                    "--seed", str(seed), *extra, "-o", str(path)], check=True, cwd=ROOT)
    return path


def occ_mesh(inc, order, size, curvature=12, circle_points=7, optimize=None):
    """The peer's mesh in the current gmsh model: box and disks in OCC, ``occ.fragment``, 2D mesh
    with Mesh.MeshSizeMax ``size``, ``curvature`` elements per 2 pi (Mesh.MeshSizeFromCurvature,
    0: off) and at least ``circle_points`` per circle (Mesh.MinimumCirclePoints, gmsh's default
    7), setOrder(order); ``optimize`` a gmsh.model.mesh.optimize method run after it (e.g.
    "HighOrder"; None: gmsh's default, no high-order optimization). Returns the set of the
    inclusion surfaces' tags."""
    gmsh.clear()
    occ = gmsh.model.occ
    b = inc.box
    rect = occ.addRectangle(b.x0, b.y0, 0, b.x1 - b.x0, b.y1 - b.y0)
    disks = [occ.addDisk(float(x), float(y), 0, float(r), float(r)) for (x, y), r in zip(inc.centres, inc.radii)]
    _, pieces = occ.fragment([(2, rect)], [(2, d) for d in disks])
    occ.synchronize()
    # inclusion surfaces: the pieces of the disks (pieces[0] is the rectangle's: matrix and disks;
    # a centre-of-mass test would also take the matrix of a symmetric cell for an inclusion)
    incl = {tag for piece in pieces[1:] for _, tag in piece}
    gmsh.option.setNumber("Mesh.MeshSizeMax", size)
    gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", curvature)
    gmsh.option.setNumber("Mesh.MinimumCirclePoints", circle_points)
    gmsh.model.mesh.generate(2)
    gmsh.model.mesh.setOrder(order)
    if optimize:
        gmsh.model.mesh.optimize(optimize)
    return incl


def run_peer(inc, order, size):
    t0 = time.perf_counter()
    incl = occ_mesh(inc, order, size)
    dt = time.perf_counter() - t0
    n, qmin, bad, a = gmsh_quality(incl)
    return dict(time=dt, cells=n, qmin=qmin, bad=bad, incl=a)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="*")
    ap.add_argument("--order", type=int, default=2)
    ap.add_argument("--sizes", default="")
    ap.add_argument("--peer-max", type=int, default=2000)
    args = ap.parse_args(argv)
    files = [Path(f) for f in args.files] or [ROOT / "samples" / "fig1_700.csv"]
    gmsh.initialize()
    gmsh.option.setNumber("General.Terminal", 0)
    with tempfile.TemporaryDirectory() as tmp:
        for n in [int(float(x)) for x in args.sizes.split(",") if x]:
            side = f"{np.sqrt(n / 700):.6g}"
            files.append(generate(Path(tmp) / f"rsa_{n}.csv", n, "0.004:0.02", f"0,0,{side},{side}", 1))
        print(f"{'input':<18} {'mesher':<10} {'time s':>8} {'cells':>8} {'min SICN':>10} {'<=0':>6} {'incl err':>9}")
        for f in files:
            inc = read_inclusions(str(f))
            exact = float(np.pi * np.sum(inc.radii ** 2))
            g = run_gdmesh(inc, args.order, tmp)
            rows = [("gdmesh", g)]
            if len(inc) <= args.peer_max:
                rows.append(("gmsh-occ", run_peer(inc, args.order, g["edge"])))
            for name, r in rows:
                print(f"{f.name:<18} {name:<10} {r['time']:>8.2f} {r['cells']:>8d} {r['qmin']:>10.3g} "
                      f"{r['bad']:>6d} {abs(r['incl'] - exact) / exact:>9.2g}")
    gmsh.finalize()


if __name__ == "__main__":
    main()
