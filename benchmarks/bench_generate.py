#!/usr/bin/env python3
"""Benchmark of `gdmesh generate`: 10^5 discs at 45 % area fraction.

    python benchmarks/bench_generate.py [--n 100000] [--peer-n N] [--repeat 3] [--peer-repeat 1]

Setting: radii uniform in [0.8, 1.2], RSA (``--fraction 0.45``) in a square
box sized so that the fraction takes about N discs:
side = sqrt(N * pi * E[r^2] / 0.45), E[r^2] = 1 + 0.4^2 / 12.

Figures printed:

* gdmesh, library call (``gdmesh.generate.generate``): best of ``--repeat``;
* gdmesh, the command line end to end (a fresh interpreter, CSV written);
* a naive peer: the textbook sequential RSA in pure Python with a dict grid
  hash (one trial at a time, same radii sorted large to small, same box), at
  ``--peer-n`` discs (default: N; it takes several seconds at 10^5), and the
  ratio to gdmesh at the same N. Not extrapolated: the peer scales worse than
  linearly (about 0.2 s at 10^4, 5 s at 10^5 on the development machine).

The target of issue 5 is < 10 s for 10^5 discs at 45 %.
"""

from __future__ import annotations

import argparse
import math
import random
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from gdmesh.generate import RadiusDistribution, achieved_fraction, generate
from gdmesh.inclusions import Box, validate

RMIN, RMAX, FRACTION = 0.8, 1.2, 0.45


def box_for(n: int) -> Box:
    side = math.sqrt(n * math.pi * (1 + (RMAX - RMIN) ** 2 / 12) / FRACTION)
    return Box(0.0, 0.0, side, side)


def peer_rsa(radii, box: Box, seed: int, max_trials: int = 100_000):
    """Sequential RSA, one Python trial at a time, grid hash in a dict (cell 2 rmax)."""
    rng = random.Random(seed)
    h = 2 * max(radii)
    grid: dict[tuple[int, int], list[int]] = {}
    xs, ys, rs = [], [], []
    trials = 0
    for r in radii:
        lo_x, lo_y = box.x0 + r, box.y0 + r
        wx, wy = box.x1 - box.x0 - 2 * r, box.y1 - box.y0 - 2 * r
        for _ in range(max_trials):
            trials += 1
            x, y = lo_x + rng.random() * wx, lo_y + rng.random() * wy
            cx, cy = int((x - box.x0) / h), int((y - box.y0) / h)
            ok = True
            for key in ((cx + dx, cy + dy) for dx in (-1, 0, 1) for dy in (-1, 0, 1)):
                for j in grid.get(key, ()):
                    s = rs[j] + r
                    if (xs[j] - x) ** 2 + (ys[j] - y) ** 2 < s * s:
                        ok = False
                        break
                if not ok:
                    break
            if ok:
                grid.setdefault((cx, cy), []).append(len(xs))
                xs.append(x), ys.append(y), rs.append(r)
                break
        else:
            raise RuntimeError("peer RSA jammed")
    return len(xs), trials


def time_gdmesh(n: int, repeat: int):
    box, dist = box_for(n), RadiusDistribution("uniform", RMIN, RMAX)
    best, inc = math.inf, None
    for _ in range(repeat):
        t = time.perf_counter()
        inc = generate(box, dist, seed=1, fraction=FRACTION)
        best = min(best, time.perf_counter() - t)
    validate(inc)
    return best, inc, box


def time_peer(n: int, box: Box, repeat: int):
    # the same kind of radii: drawn until the fraction is reached, sorted large to small
    rng = np.random.default_rng(1)
    target = FRACTION * box.area
    r = rng.uniform(RMIN, RMAX, int(1.2 * n) + 100)
    r = np.sort(r[: int(np.searchsorted(np.cumsum(np.pi * r**2), target)) + 1])[::-1].tolist()
    best = math.inf
    for _ in range(repeat):
        t = time.perf_counter()
        placed, trials = peer_rsa(r, box, seed=1)
        best = min(best, time.perf_counter() - t)
    return best, placed, trials


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=float, default=1e5, help="discs (about) for the main figure")
    ap.add_argument("--peer-n", type=float, default=None, help="discs for the naive peer (default: --n)")
    ap.add_argument("--repeat", type=int, default=3, help="best of this many gdmesh runs")
    ap.add_argument("--peer-repeat", type=int, default=1, help="best of this many peer runs")
    a = ap.parse_args(argv)
    n = int(a.n)
    peer_n = n if a.peer_n is None else int(a.peer_n)
    print(f"# python {sys.version.split()[0]}, numpy {np.__version__}")

    t, inc, box = time_gdmesh(n, a.repeat)
    print(f"gdmesh library: {len(inc)} discs, area fraction {achieved_fraction(inc):.4f}, "
          f"box side {box.x1:.1f}: {t:.3f} s (best of {a.repeat}), {len(inc) / t:,.0f} discs/s")

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "discs.csv"
        cmd = ["gdmesh", "generate", "--fraction", str(FRACTION), "--radius", f"{RMIN}:{RMAX}",
               "--box", f"0,0,{box.x1!r},{box.y1!r}", "--seed", "1", "-o", str(out)]
        exe = Path(sys.executable).with_name("gdmesh")
        t0 = time.perf_counter()
        subprocess.run([str(exe), *cmd[1:]], check=True, capture_output=True)
        t_cli = time.perf_counter() - t0
        print(f"gdmesh CLI end to end (start-up, generate, write): {t_cli:.3f} s "
              f"({out.stat().st_size / 1e6:.1f} MB CSV)")
        print(f"  command: {' '.join(cmd[:-1])} discs.csv")

    t_same, inc_same, peer_box = (t, inc, box) if peer_n == n else time_gdmesh(peer_n, a.repeat)
    t_peer, placed, trials = time_peer(peer_n, peer_box, a.peer_repeat)
    print(f"naive peer (pure-Python sequential RSA, dict grid): {placed} discs, {trials} trials: "
          f"{t_peer:.3f} s (best of {a.peer_repeat})")
    print(f"gdmesh at the same N ({len(inc_same)} discs): {t_same:.3f} s  ->  speed-up x{t_peer / t_same:.1f}")
    print(f"target: < 10 s for 1e5 discs at 45 %: {'met' if t < 10 else 'NOT met'} ({t:.2f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
