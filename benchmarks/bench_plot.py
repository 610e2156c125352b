#!/usr/bin/env python3
"""Benchmark `gdmesh plot` on 10^4 and 10^5 discs against the cheapest picture of them.

    python benchmarks/bench_plot.py [--sizes 1e4,1e5] [--dpi 150] [--repeat 1]

Inputs: ``gdmesh generate -n N --radius 0.004:0.02 --box 0,0,S,S --seed 3``
with S = 12 at 10^5 (the issue's setting) and S = 12 sqrt(N / 10^5) otherwise
(same density), cached in benchmarks/data/.

Figures, each a whole process (wall clock, best of --repeat), same picture
size (8 inches at --dpi, PNG):
* ``gdmesh -v plot IN.csv -o OUT.png`` (read, partition, draw, write), and with
  ``--voronoi``; the partition and the draw+write seconds come from its -v log;
* the peer: matplotlib drawing just the circles (one EllipseCollection, the
  minimum any picture of the discs costs: read the CSV, draw, write the PNG),
  with its own draw+write seconds.
Ratios: gdmesh draw+write / peer draw+write, and whole process / whole process.
"""

from __future__ import annotations

import argparse
import math
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "benchmarks" / "data"

PEER = r"""
import sys, time
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import EllipseCollection
from matplotlib.figure import Figure
path, out, side, dpi = sys.argv[1], sys.argv[2], float(sys.argv[3]), int(sys.argv[4])
xyr = np.loadtxt([l for l in open(path) if not l.startswith("#")][1:], delimiter=",")
t0 = time.perf_counter()
fig = Figure(figsize=(8, 8), dpi=dpi)
FigureCanvasAgg(fig)
ax = fig.add_axes((0, 0, 1, 1))
ax.set_axis_off()
ax.set_xlim(0, side)
ax.set_ylim(0, side)
d = 2 * xyr[:, 2]
ax.add_collection(EllipseCollection(d, d, 0, units="xy", offsets=xyr[:, :2], offset_transform=ax.transData,
                                    facecolors="#3c64a0", edgecolors="none"))
fig.savefig(out, format="png", dpi=dpi)
print(f"draw {time.perf_counter() - t0:.3f}")
"""


def gdmesh_cmd() -> list[str]:
    exe = shutil.which("gdmesh")
    return [exe] if exe else [sys.executable, "-m", "gdmesh"]


def make_input(n: int) -> tuple[Path, float]:
    side = 12.0 * math.sqrt(n / 1e5)
    path = DATA / f"plot_{n}_s3.csv"
    if not path.exists():
        DATA.mkdir(parents=True, exist_ok=True)
        subprocess.run(gdmesh_cmd() + ["generate", "-n", str(n), "--radius", "0.004:0.02",
                                       "--box", f"0,0,{side!r},{side!r}", "--seed", "3", "-o", str(path)],
                       check=True)
    return path, side


def timed(cmd) -> tuple[float, str]:
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if p.returncode:
        sys.exit(f"failed ({p.returncode}): {' '.join(map(str, cmd))}\n{p.stderr}")
    return wall, p.stdout + p.stderr


def best(cmd, repeat):
    runs = [timed(cmd) for _ in range(repeat)]
    return min(runs, key=lambda r: r[0])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="1e4,1e5")
    ap.add_argument("--dpi", type=int, default=150)
    ap.add_argument("--repeat", type=int, default=1)
    args = ap.parse_args(argv)
    rows = []
    for n in [int(float(s)) for s in args.sizes.split(",")]:
        path, side = make_input(n)
        out = DATA / f"plot_{n}.png"
        peer_wall, peer_out = best([sys.executable, "-c", PEER, str(path), str(out.with_suffix(".peer.png")),
                                    repr(side), str(args.dpi)], args.repeat)
        peer_draw = float(re.search(r"draw ([\d.]+)", peer_out).group(1))
        for extra in ([], ["--voronoi"]):
            wall, log = best(gdmesh_cmd() + ["-v", "plot", str(path), "--dpi", str(args.dpi), "-o", str(out)]
                             + extra, args.repeat)
            m = re.search(r"partition ([\d.]+) s, mesh [\d.]+ s, draw and write ([\d.]+) s", log)
            part, draw = float(m.group(1)), float(m.group(2))
            rows.append((n, " ".join(["plot"] + extra), wall, part, draw, peer_wall, peer_draw))
    print(f"{'N':>7} {'command':<14} {'wall s':>7} {'partition s':>11} {'draw+write s':>12} "
          f"{'peer wall s':>11} {'peer draw s':>11} {'draw ratio':>10} {'wall ratio':>10}")
    for n, what, wall, part, draw, pw, pd in rows:
        print(f"{n:>7} {what:<14} {wall:7.2f} {part:11.2f} {draw:12.2f} {pw:11.2f} {pd:11.2f} "
              f"{draw / pd:10.2f} {wall / pw:10.2f}")


if __name__ == "__main__":
    main()
