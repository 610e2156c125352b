#!/usr/bin/env python3
"""Benchmark `gdmesh partition` against CGAL's Apollonius_graph_2 in one run.

    python benchmarks/bench_partition.py [--sizes 1e5,1e6] [--seed 0] [--cgal-only]
    python benchmarks/bench_partition.py --compare-triples FILE.csv

Size mode (default): for each N, writes N jittered lattice discs
(benchmarks/make_discs.py, cached in benchmarks/data/), runs the CGAL peer
(benchmarks/cgal/apollonius, built with build.sh when missing or stale) and
then ``gdmesh partition IN.csv -o OUT.npz --check`` as a subprocess, and prints
a table.  Both programs are timed as whole processes (wall clock) and their
peak RSS is taken from ``os.wait4`` (the rusage of that one child, so one run
does not leak into the next; with child processes of its own, a program's
peak is the largest single process, not the sum).  CGAL also reports its own
read / sort / build times; "CGAL build" in the table is sort + insertions,
i.e. the work that corresponds to computing the partition.

Counts: gdmesh's NPZ (hull mode, no --box) has ``triangle_sites`` (T, 3);
T is compared with CGAL's finite faces.  With ``--triples`` the sets of
(unordered) site triples are compared as well.

Compare mode: ``--compare-triples FILE.csv`` runs both on FILE.csv, writes the
sorted unordered triples of each (one ``i j k`` line, i < j < k, lines sorted)
next to the data as ``<stem>.cgal.triples.txt`` / ``<stem>.gdmesh.triples.txt``
(or into --out-dir), and reports the symmetric difference and whether the
orientations of the common triples agree.  Exit status 1 if the sets differ.

Exit status 2 with a clear message if the ``gdmesh`` command is missing
(use --cgal-only to run the CGAL half alone, --gdmesh to name another
command, e.g. --gdmesh "python -m gdmesh").
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
CGAL_DIR = HERE / "cgal"
CGAL_BIN = CGAL_DIR / "apollonius"
DEFAULT_DATA = HERE / "data"

sys.path.insert(0, str(HERE))
import make_discs  # noqa: E402


class BenchError(Exception):
    def __init__(self, msg: str, code: int = 2):
        super().__init__(msg)
        self.code = code


# ----------------------------------------------------------------- processes


def run_measured(cmd, log_prefix: Path):
    """Run cmd; return (returncode, wall_s, cpu_s, peak_rss_MB, stdout, stderr).

    stdout/stderr go to files (no pipe deadlock), kept as <log_prefix>.out/.err.
    Peak RSS and CPU time (user + sys) come from wait4() on this child only.
    """
    out_p = log_prefix.with_suffix(log_prefix.suffix + ".out")
    err_p = log_prefix.with_suffix(log_prefix.suffix + ".err")
    with open(out_p, "wb") as fo, open(err_p, "wb") as fe:
        t0 = time.perf_counter()
        try:
            p = subprocess.Popen(cmd, stdout=fo, stderr=fe)
        except FileNotFoundError as e:
            raise BenchError(f"cannot run {cmd[0]!r}: {e}") from e
        _, status, ru = os.wait4(p.pid, 0)
        wall = time.perf_counter() - t0
        p.returncode = os.waitstatus_to_exitcode(status)
    rss_mb = ru.ru_maxrss / 1024.0  # Linux: kilobytes
    cpu = ru.ru_utime + ru.ru_stime
    return p.returncode, wall, cpu, rss_mb, out_p.read_text(errors="replace"), err_p.read_text(
        errors="replace"
    )


def tail(text: str, n: int = 15) -> str:
    lines = text.rstrip().splitlines()
    return "\n".join("    " + s for s in lines[-n:])


# ---------------------------------------------------------------------- CGAL


def ensure_cgal(rebuild: bool = False) -> Path:
    src = CGAL_DIR / "apollonius.cpp"
    stale = not CGAL_BIN.exists() or CGAL_BIN.stat().st_mtime < src.stat().st_mtime
    if rebuild or stale:
        if shutil.which(os.environ.get("CXX", "g++")) is None:
            raise BenchError("no C++ compiler (g++) to build the CGAL peer")
        print(f"building {CGAL_BIN.relative_to(HERE.parent)} ...", file=sys.stderr, flush=True)
        r = subprocess.run(["sh", str(CGAL_DIR / "build.sh")], capture_output=True, text=True)
        if r.returncode != 0:
            raise BenchError("building the CGAL peer failed:\n" + tail(r.stderr + r.stdout, 30))
    return CGAL_BIN


def run_cgal(csv: Path, work: Path, triples_out: Path | None, extra=(), repeat: int = 1):
    """Best of `repeat` runs (by build time); returns the JSON dict + wall/rss."""
    best = None
    for _ in range(max(1, repeat)):
        cmd = [str(CGAL_BIN), str(csv)]
        if triples_out is not None:
            cmd.append(str(triples_out))
        cmd += list(extra)
        rc, wall, cpu, rss, out, err = run_measured(cmd, work / (csv.stem + ".cgal"))
        if rc != 0:
            raise BenchError(f"CGAL peer failed (exit {rc}) on {csv}:\n" + tail(err + out), 1)
        info = json.loads(out.strip().splitlines()[-1])
        info["wall_s"] = wall
        info["cpu_s"] = cpu
        info["rss_mb"] = rss
        info["sortbuild_s"] = info["sort_s"] + info["build_s"]
        if best is None or info["sortbuild_s"] < best["sortbuild_s"]:
            best = info
    return best


def read_triples_txt(path: Path) -> np.ndarray:
    if path.stat().st_size == 0:
        return np.zeros((0, 3), dtype=np.int64)
    return np.loadtxt(path, dtype=np.int64, ndmin=2)


# -------------------------------------------------------------------- gdmesh


def gdmesh_command(spec: str | None):
    """Return the argv prefix for gdmesh, or raise BenchError if missing."""
    if spec:
        argv = shlex.split(spec)
    else:
        argv = ["gdmesh"]
    exe = shutil.which(argv[0])
    if exe is None:
        # also look next to this Python (a venv's bin/ is often not on PATH)
        cand = Path(sys.executable).parent / argv[0]
        if cand.exists():
            exe = str(cand)
    if exe is None:
        raise BenchError(
            f"the `{argv[0]}` command was not found (PATH and {Path(sys.executable).parent}).\n"
            "  Install gdmesh first (e.g. `pip install -e .` in the repository), or pass\n"
            '  --gdmesh "python -m gdmesh", or run the CGAL half alone with --cgal-only.'
        )
    gd = [exe] + argv[1:]
    # probe the subcommand now, before minutes of CGAL runs
    try:
        r = subprocess.run(gd + ["partition", "--help"], capture_output=True, text=True,
                           timeout=120)
    except (OSError, subprocess.TimeoutExpired) as e:
        raise BenchError(f"`{' '.join(gd)} partition --help` did not run: {e}") from e
    if r.returncode != 0:
        raise BenchError(
            f"`{' '.join(gd)} partition --help` failed (exit {r.returncode}); this gdmesh "
            "has no working `partition` command yet:\n" + tail(r.stderr + r.stdout)
            + "\n  (run the CGAL half alone with --cgal-only)"
        )
    return gd


def run_gdmesh(gd, csv: Path, npz: Path, work: Path, extra=()):
    if npz.exists():
        npz.unlink()
    cmd = gd + ["partition", str(csv), "-o", str(npz), "--check"] + list(extra)
    rc, wall, cpu, rss, out, err = run_measured(cmd, work / (csv.stem + ".gdmesh"))
    if rc != 0:
        raise BenchError(
            f"`{' '.join(cmd)}` failed (exit {rc}):\n" + tail(err + out), 1
        )
    if not npz.exists():
        raise BenchError(f"gdmesh exited 0 but wrote no {npz}", 1)
    with np.load(npz) as z:
        if "triangle_sites" not in z.files:
            raise BenchError(
                f"{npz} has no array `triangle_sites` (arrays: {', '.join(z.files)})", 1
            )
        tri = np.asarray(z["triangle_sites"], dtype=np.int64)
    if tri.ndim != 2 or tri.shape[1] != 3:
        raise BenchError(f"{npz}: triangle_sites has shape {tri.shape}, expected (T, 3)", 1)
    return {"wall_s": wall, "cpu_s": cpu, "rss_mb": rss, "triangles": tri, "stdout": out, "stderr": err}


# ------------------------------------------------------------------- triples


def encode_sorted(tri: np.ndarray, n: int) -> np.ndarray:
    """Unordered triples -> sorted unique keys (int64 if it fits, else void)."""
    s = np.sort(tri, axis=1)
    if n < (1 << 21):
        key = (s[:, 0] * n + s[:, 1]) * n + s[:, 2]
    else:
        s = np.ascontiguousarray(s)
        key = s.view(np.dtype((np.void, s.dtype.itemsize * 3))).ravel()
    return key


def canonical_oriented(tri: np.ndarray) -> np.ndarray:
    """Rotate each row so its smallest index is first (keeps orientation)."""
    m = np.argmin(tri, axis=1)
    idx = (m[:, None] + np.arange(3)[None, :]) % 3
    return np.take_along_axis(tri, idx, axis=1)


def compare_triples(cgal_tri: np.ndarray, gd_tri: np.ndarray, n: int):
    """Symmetric difference of unordered triples + orientation of the common ones."""
    kc = encode_sorted(cgal_tri, n)
    kg = encode_sorted(gd_tri, n)
    res = {
        "cgal": len(kc),
        "gdmesh": len(kg),
        "cgal_dups": len(kc) - len(np.unique(kc)),
        "gdmesh_dups": len(kg) - len(np.unique(kg)),
    }
    only_c = np.setdiff1d(kc, kg)
    only_g = np.setdiff1d(kg, kc)
    res["only_cgal"] = len(only_c)
    res["only_gdmesh"] = len(only_g)

    def rows(tri, keys, sel):
        s = np.sort(tri, axis=1)
        mask = np.isin(keys, sel)
        return s[mask]

    res["only_cgal_rows"] = rows(cgal_tri, kc, only_c)
    res["only_gdmesh_rows"] = rows(gd_tri, kg, only_g)

    # orientation: same cyclic order as CGAL (CCW) or reversed?
    common = np.intersect1d(kc, kg)
    oc = canonical_oriented(cgal_tri)
    og = canonical_oriented(gd_tri)
    ic = np.isin(kc, common)
    ig = np.isin(kg, common)
    ordc = np.argsort(kc[ic], kind="stable")
    ordg = np.argsort(kg[ig], kind="stable")
    a = oc[ic][ordc]
    b = og[ig][ordg]
    if len(a) == len(b):  # no duplicates
        same = np.all(a == b, axis=1)
        res["orient_same"] = int(same.sum())
        res["orient_reversed"] = int((~same).sum())
    return res


def write_sorted_triples(path: Path, tri: np.ndarray) -> None:
    s = np.sort(tri, axis=1)
    s = s[np.lexsort((s[:, 2], s[:, 1], s[:, 0]))]
    np.savetxt(path, s, fmt="%d")


def centre_orientation(csv: Path, tri: np.ndarray):
    """Counts of CCW / CW / collinear centre triangles (float orient2d)."""
    xyr = np.loadtxt(csv, delimiter=",", comments="#", skiprows=1, ndmin=2)
    p = xyr[tri[:, 0], :2]
    q = xyr[tri[:, 1], :2]
    r = xyr[tri[:, 2], :2]
    o = (q[:, 0] - p[:, 0]) * (r[:, 1] - p[:, 1]) - (q[:, 1] - p[:, 1]) * (r[:, 0] - p[:, 0])
    return int((o > 0).sum()), int((o < 0).sum()), int((o == 0).sum())


# ---------------------------------------------------------------------- modes


def fmt_n(n: int) -> str:
    e = len(str(n)) - 1
    return f"1e{e}" if n == 10**e else str(n)


def size_mode(a, gd) -> int:
    data = Path(a.data_dir)
    data.mkdir(parents=True, exist_ok=True)
    rows = []
    mismatch = False
    for n in a.sizes:
        csv = data / f"discs_{fmt_n(n)}_s{a.seed}.csv"
        if a.regen or not csv.exists():
            print(f"writing {csv} ...", file=sys.stderr, flush=True)
            xyr, box = make_discs.make_discs(n, seed=a.seed)
            make_discs.write_csv(str(csv), xyr)
        ctxt = data / f"{csv.stem}.cgal.txt" if (a.triples and gd) else None
        print(f"N={n}: CGAL ...", file=sys.stderr, flush=True)
        c = run_cgal(csv, data, ctxt, extra=a.cgal_args, repeat=a.repeat)
        row = {"n": n, "cgal": {k: v for k, v in c.items()}}
        if gd:
            print(f"N={n}: gdmesh partition ...", file=sys.stderr, flush=True)
            extra = list(a.gdmesh_args)
            if a.box:  # the lattice's own box: what users mesh (counts then differ from CGAL's plane)
                _, box = make_discs.make_discs(n, seed=a.seed)
                extra += ["--box", ",".join(repr(float(v)) for v in box)]
            g = run_gdmesh(gd, csv, data / f"{csv.stem}.npz", data, extra=extra)
            t = len(g["triangles"])
            row["gdmesh"] = {"wall_s": g["wall_s"], "cpu_s": g["cpu_s"], "rss_mb": g["rss_mb"],
                             "T": t}
            row["count_ok"] = a.box or t == c["finite_faces"]
            if ctxt is not None and not a.box:
                cmp = compare_triples(read_triples_txt(ctxt), g["triangles"], n)
                row["triples_ok"] = cmp["only_cgal"] == 0 and cmp["only_gdmesh"] == 0
                row["triples"] = {k: v for k, v in cmp.items() if not k.endswith("_rows")}
            mismatch |= not row["count_ok"] or not row.get("triples_ok", True)
        rows.append(row)

    hdr = (
        f"{'N':>9} {'CGAL read':>9} {'CGAL build':>10} {'CGAL wall':>9} {'CGAL MB':>8} "
        f"{'faces F':>9} {'gdmesh wall':>11} {'gdmesh cpu':>10} {'ratio':>6} {'gdmesh MB':>9} "
        f"{'T':>9} {'agree':>6}"
    )
    print(hdr)
    print("-" * len(hdr))
    for r in rows:
        c = r["cgal"]
        line = (
            f"{r['n']:>9} {c['read_s']:>9.3f} {c['sortbuild_s']:>10.3f} {c['wall_s']:>9.3f} "
            f"{c['rss_mb']:>8.1f} {c['finite_faces']:>9}"
        )
        if "gdmesh" in r:
            g = r["gdmesh"]
            agree = ("box" if a.box else "yes") if r["count_ok"] else "NO"
            if "triples_ok" in r:
                agree += "+set" if r["triples_ok"] else " set-NO"
            line += (
                f" {g['wall_s']:>11.3f} {g['cpu_s']:>10.3f} {g['wall_s'] / c['sortbuild_s']:>6.2f} "
                f"{g['rss_mb']:>9.1f} {g['T']:>9} {agree:>6}"
            )
        else:
            line += f" {'-':>11} {'-':>10} {'-':>6} {'-':>9} {'-':>9} {'-':>6}"
        print(line)
    print(
        "\nCGAL build = spatial sort + insertions (filtered exact traits, single thread);"
        "\nratio = gdmesh wall (whole process: start-up, read, partition, --check, write)"
        " / CGAL build;\ncpu = user+sys of the whole process (> wall if it uses several cores);"
        "\nagree = T == CGAL finite faces (+set: same unordered triples)."
    )
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=1, default=float))
        print(f"results written to {a.json}", file=sys.stderr)
    return 1 if mismatch else 0


def compare_mode(a, gd) -> int:
    csv = Path(a.compare_triples)
    if not csv.exists():
        raise BenchError(f"no such file: {csv}")
    out_dir = Path(a.out_dir) if a.out_dir else csv.parent
    out_dir.mkdir(parents=True, exist_ok=True)
    stem = csv.stem
    raw = out_dir / f"{stem}.cgal.raw.txt"
    c = run_cgal(csv, out_dir, raw, extra=a.cgal_args)
    n = c["n"]
    ctri = read_triples_txt(raw)
    cpath = out_dir / f"{stem}.cgal.triples.txt"
    write_sorted_triples(cpath, ctri)
    raw.unlink()
    print(
        f"CGAL:   {len(ctri)} finite faces, {c['edges']} finite edges, "
        f"{c['hidden']} hidden, build {c['sortbuild_s']:.3f} s -> {cpath}"
    )
    ccw, cw, col = centre_orientation(csv, ctri)
    print(f"        centre triangles of CGAL faces: {ccw} CCW, {cw} CW, {col} collinear")
    g = run_gdmesh(gd, csv, out_dir / f"{stem}.npz", out_dir, extra=a.gdmesh_args)
    gtri = g["triangles"]
    if len(gtri) and (gtri.min() < 0 or gtri.max() >= n):
        raise BenchError(f"gdmesh triangle_sites has indices outside [0, {n})", 1)
    gpath = out_dir / f"{stem}.gdmesh.triples.txt"
    write_sorted_triples(gpath, gtri)
    print(f"gdmesh: {len(gtri)} triangles, wall {g['wall_s']:.3f} s -> {gpath}")
    r = compare_triples(ctri, gtri, n)
    print(
        f"symmetric difference: {r['only_cgal']} only in CGAL, {r['only_gdmesh']} only in gdmesh"
        f" (duplicates: CGAL {r['cgal_dups']}, gdmesh {r['gdmesh_dups']})"
    )
    for name in ("only_cgal", "only_gdmesh"):
        rows = r[name + "_rows"]
        if len(rows):
            show = "\n".join("    %d %d %d" % tuple(t) for t in rows[: a.show])
            more = f"\n    ... {len(rows) - a.show} more" if len(rows) > a.show else ""
            print(f"  {name} (first {min(len(rows), a.show)}):\n{show}{more}")
    if "orient_same" in r:
        print(
            f"orientation of the common triples: {r['orient_same']} as CGAL (CCW), "
            f"{r['orient_reversed']} reversed"
        )
    return 0 if (r["only_cgal"] == 0 and r["only_gdmesh"] == 0) else 1


def parse_sizes(s: str):
    out = []
    for tok in s.split(","):
        v = float(tok)
        if v != int(v) or v < 1:
            raise argparse.ArgumentTypeError(f"bad size {tok!r}")
        out.append(int(v))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        description="gdmesh partition vs CGAL Apollonius_graph_2",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=__doc__.split("\n\n", 1)[1],
    )
    ap.add_argument("--sizes", type=parse_sizes, default=[100_000, 1_000_000],
                    help="comma-separated N (default 1e5,1e6)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--data-dir", default=str(DEFAULT_DATA),
                    help="inputs, outputs and logs (default benchmarks/data, git-ignored)")
    ap.add_argument("--regen", action="store_true", help="rewrite cached inputs")
    ap.add_argument("--repeat", type=int, default=1, help="CGAL runs per size (best taken)")
    ap.add_argument("--cgal-only", action="store_true", help="skip gdmesh")
    ap.add_argument("--gdmesh", default=None, help='gdmesh command (default "gdmesh")')
    ap.add_argument("--gdmesh-args", type=shlex.split, default=[],
                    help="extra arguments for gdmesh partition (one quoted string)")
    ap.add_argument("--cgal-args", type=shlex.split, default=[],
                    help='extra arguments for the CGAL peer, e.g. "--hierarchy"')
    ap.add_argument("--box", action="store_true",
                    help="run gdmesh in box mode on the lattice's box (no count comparison then)")
    ap.add_argument("--triples", action="store_true",
                    help="size mode: also compare the sets of triples")
    ap.add_argument("--compare-triples", metavar="FILE.csv",
                    help="compare CGAL's and gdmesh's triples on FILE.csv")
    ap.add_argument("--out-dir", help="compare mode: where to write (default: next to FILE)")
    ap.add_argument("--show", type=int, default=10, help="differing triples to print")
    ap.add_argument("--rebuild", action="store_true", help="rebuild the CGAL peer")
    ap.add_argument("--json", help="size mode: also write the results as JSON")
    a = ap.parse_args(argv)

    try:
        if a.compare_triples and a.cgal_only:
            raise BenchError("--compare-triples needs gdmesh; drop --cgal-only")
        # find gdmesh first: fail before spending minutes on CGAL
        gd = None if a.cgal_only else gdmesh_command(a.gdmesh)
        ensure_cgal(a.rebuild)
        if a.compare_triples:
            return compare_mode(a, gd)
        return size_mode(a, gd)
    except BenchError as e:
        print(f"bench_partition: {e}", file=sys.stderr)
        return e.code


if __name__ == "__main__":
    sys.exit(main())
