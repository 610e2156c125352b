#!/usr/bin/env python3
"""Reading and validating 10^6 discs: gdmesh against peers in the same run.

    python benchmarks/bench_read.py [-n 1000000] [--repeat 3] [--seed 0]

Writes N non-overlapping discs (a jittered square lattice, rows shuffled, with
a ``# box:`` line) to a temporary CSV, then times, best of --repeat:

* ``read_inclusions`` and ``validate`` in-process (what every command does
  before its real work);
* ``gdmesh info`` on the file as a subprocess (wall clock, Python start-up and
  imports included; ``gdmesh --version`` is timed too, to show that part);
* the peers, on the same file: the csv module with a float() per field (the
  naive reader) and ``numpy.loadtxt`` alone (the parser gdmesh's fast path is
  built on, with none of the checks); for validation, ``cKDTree.query_pairs``
  at twice the largest radius plus an exact gap test on the pairs it returns
  (the textbook overlap check, right for a narrow radius range only).

Each figure is wall clock and CPU time (user + system; for the subprocess,
of the child), best of the repeats: on a shared machine the CPU time is the
steadier one. Ratios are gdmesh / peer in CPU time (below 1: gdmesh is
faster). Not part of the tests.
"""

from __future__ import annotations

import argparse
import csv
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from gdmesh.inclusions import read_inclusions, validate

sys.path.insert(0, str(Path(__file__).resolve().parent))
import make_discs  # noqa: E402


def _child_cpu() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def best(fn, repeat: int, child: bool = False):
    """((wall, cpu) best of ``repeat``, the last result); cpu of the children if ``child``."""
    walls, cpus, out = [], [], None
    for _ in range(repeat):
        t, c = time.perf_counter(), (_child_cpu() if child else time.process_time())
        out = fn()
        walls.append(time.perf_counter() - t)
        cpus.append((_child_cpu() if child else time.process_time()) - c)
    return (min(walls), min(cpus)), out


def peer_csv_module(path: Path):
    """The naive reader: csv module, float() per field, lists to arrays."""
    xs, ys, rs = [], [], []
    with open(path, newline="", encoding="utf-8") as f:
        rows = (line for line in f if line.strip() and not line.lstrip().startswith("#"))
        reader = csv.reader(rows)
        header = [h.strip().lower() for h in next(reader)]
        ix, iy, ir = header.index("x"), header.index("y"), header.index("r")
        for row in reader:
            xs.append(float(row[ix]))
            ys.append(float(row[iy]))
            rs.append(float(row[ir]))
    return np.column_stack([xs, ys]), np.array(rs)


def peer_loadtxt(path: Path):
    xyr = np.loadtxt(path, delimiter=",", comments="#", skiprows=2, ndmin=2)  # the box line, the header
    return xyr[:, :2], xyr[:, 2]


def peer_validate(c, r):
    """query_pairs at 2 r_max, then the exact gap of each returned pair."""
    pairs = cKDTree(c).query_pairs(2 * r.max(), output_type="ndarray")
    gaps = np.hypot(*(c[pairs[:, 0]] - c[pairs[:, 1]]).T) - r[pairs].sum(axis=1)
    return int((gaps < 0).sum())


def run_cli(args, repeat: int) -> float:
    exe = Path(sys.executable).parent / "gdmesh"
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "gdmesh"]

    def once():
        done = subprocess.run(cmd + args, capture_output=True)
        if done.returncode != 0:
            raise SystemExit(f"{' '.join(cmd + args)} failed:\n{done.stderr.decode()}")
        return done.stdout

    return best(once, repeat, child=True)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("-n", type=int, default=1_000_000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    xyr, box = make_discs.make_discs(args.n, seed=args.seed)  # the partition benchmark's lattice
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"discs_{args.n}.csv"
        t_write = time.perf_counter()
        make_discs.write_csv(str(path), xyr, box)
        t_write = time.perf_counter() - t_write
        size = path.stat().st_size
        print(f"{args.n} discs, {size / 1e6:.1f} MB CSV (written in {t_write:.2f} s), best of {args.repeat}, "
              f"numpy {np.__version__}, {os.cpu_count()} CPUs")

        t_read, inc = best(lambda: read_inclusions(str(path)), args.repeat)
        t_val, check = best(lambda: validate(inc), args.repeat)
        t_csv, (c1, r1) = best(lambda: peer_csv_module(path), args.repeat)
        t_np, (c2, r2) = best(lambda: peer_loadtxt(path), args.repeat)
        t_pv, overlaps = best(lambda: peer_validate(c2, r2), args.repeat)
        for cc, rr in ((c1, r1), (c2, r2)):  # the peers read the same numbers
            assert np.array_equal(cc, inc.centres) and np.array_equal(rr, inc.radii)
        assert overlaps == 0 and len(check.touching_pairs) == 0
        t_start, _ = run_cli(["--version"], args.repeat)
        t_info, out = run_cli(["info", str(path)], args.repeat)
        assert f"inclusions:      {args.n}" in out.decode()

    add = lambda a, b: (a[0] + b[0], a[1] + b[1])
    rows = [
        ("read_inclusions", t_read, [("csv module + float()", t_csv), ("numpy.loadtxt alone", t_np)]),
        ("validate", t_val, [("cKDTree.query_pairs(2 r_max)", t_pv)]),
        ("read + validate", add(t_read, t_val), [("csv module + query_pairs", add(t_csv, t_pv)),
                                                  ("loadtxt + query_pairs", add(t_np, t_pv))]),
        ("gdmesh info (subprocess)", t_info, [("gdmesh --version (start-up)", t_start)]),
    ]
    print(f"{'gdmesh':26s} {'wall s':>7s} {'cpu s':>7s}   {'peer':30s} {'wall s':>7s} {'cpu s':>7s}  {'ratio':>5s}")
    for name, t, peers in rows:
        for k, (peer, tp) in enumerate(peers):
            mine = f"{t[0]:7.3f} {t[1]:7.3f}" if k == 0 else " " * 15
            print(f"{name if k == 0 else '':26s} {mine}   {peer:30s} {tp[0]:7.3f} {tp[1]:7.3f}  {t[1] / tp[1]:5.2f}")
    print(f"CPU throughput: read {args.n / t_read[1] / 1e6:.2f} M discs/s, "
          f"validate {args.n / t_val[1] / 1e6:.2f} M discs/s")


if __name__ == "__main__":
    main()
