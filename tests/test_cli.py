"""The command line: the click group through CliRunner, and the installed entry
point and ``python -m gdmesh`` in subprocesses. ``info --json`` is checked
against independent computations (by hand, brute force, closed forms)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from importlib.metadata import version
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import SAMPLES, sample_files
from test_inclusions import reference_read
from test_validate import BAD_INPUTS, write_bad

from gdmesh.cli import cli

ENTRY_POINT = Path(sys.executable).parent / "gdmesh"


def run(*args, input=None):
    result = CliRunner().invoke(cli, [str(a) for a in args], input=input, prog_name="gdmesh")
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception  # an escaped exception is a traceback for the user: fail loudly
    return result


def info_json(*args, input=None) -> dict:
    result = run("info", "--json", *args, input=input)
    assert result.exit_code == 0, result.stderr
    return json.loads(result.stdout)


def brute_gaps(c, r):
    d = np.hypot(*(c[:, None, :] - c[None, :, :]).transpose(2, 0, 1))
    g = d - r[:, None] - r[None, :]
    g[np.tril_indices(len(r))] = np.inf
    return g


def write_csv(path, c, r, box=None):
    lines = ([f"# box: {box[0]!r},{box[1]!r},{box[2]!r},{box[3]!r}"] if box else []) + ["x,y,r"]
    lines += [f"{x!r},{y!r},{rr!r}" for (x, y), rr in zip(np.asarray(c).tolist(), np.asarray(r).tolist())]
    path.write_text("\n".join(lines) + "\n")
    return path


# ---------------------------------------------------------------- the group


def test_version_and_help():
    result = run("--version")
    assert result.exit_code == 0 and result.stdout == f"gdmesh, version {version('gdmesh')}\n"
    result = run("--help")
    assert result.exit_code == 0 and "info" in result.stdout and result.stderr == ""
    assert run("info", "-h").exit_code == 0


def test_command_line_mistakes_exit_2_with_stdout_empty(tmp_path):
    for args in (["nonsense"], ["info"], ["info", "--no-such-option", "x.csv"],
                 ["info", "--box", "0,0,1", str(SAMPLES / "unit_cell.csv")],
                 ["info", "--box", "0,0,1,one", str(SAMPLES / "unit_cell.csv")]):
        result = run(*args)
        assert result.exit_code == 2, args
        assert result.stdout == "" and "error" in result.stderr.lower(), args
    assert "--box" in run("info", "--box", "0,0,1", str(SAMPLES / "unit_cell.csv")).stderr


# ---------------------------------------------------------------- info --json against independent computations


@pytest.mark.parametrize("path", sample_files(), ids=lambda p: p.name)
def test_info_json_on_every_sample(path):
    s = info_json(path)
    c, r, materials, box = reference_read(path)
    n = len(r)
    assert s["inclusions"] == n and s["source"] == str(path)
    assert s["radius"] == {"min": float(r.min()), "max": float(r.max())}
    assert s["materials"] == {m: materials.count(m) for m in dict.fromkeys(materials)}
    if box is not None:
        assert s["domain"]["kind"] == "box" and s["domain"]["box"] == [[box[0], box[1]], [box[2], box[3]]]
        by_hand = sum(math.pi * x * x for x in r.tolist()) / ((box[2] - box[0]) * (box[3] - box[1]))
        assert s["area_fraction"] == pytest.approx(by_hand, rel=1e-12)
        side = np.column_stack([c[:, 1] - r - box[1], box[2] - c[:, 0] - r, box[3] - c[:, 1] - r, c[:, 0] - r - box[0]])
        assert s["touching_box"] == np.flatnonzero(np.abs(side).min(axis=1) <= 1e-9 * r).tolist()
    if n >= 2:
        g = brute_gaps(c, r)
        i, j = np.unravel_index(np.argmin(g), g.shape)
        assert s["smallest_gap"]["pair"] == [i, j]
        assert s["smallest_gap"]["gap"] == pytest.approx(g[i, j], abs=1e-15 * (1 + np.abs(c).max()))
        touching = np.argwhere(np.abs(g) <= 1e-9 * (r[:, None] + r[None, :]))
        assert s["touching_pairs"] == touching.tolist()
    else:
        assert s["smallest_gap"] is None and s["touching_pairs"] == []


def test_info_touching_sample_counts():
    # the sample's README promises 4 touching pairs and 4 discs on the box
    s = info_json(SAMPLES / "touching.csv")
    assert len(s["touching_pairs"]) == 4 and len(s["touching_box"]) == 4
    assert s["smallest_gap"]["gap"] == 0.0


@pytest.mark.parametrize("seed", range(3))
def test_info_smallest_gap_against_brute_force(tmp_path, seed):
    rng = np.random.default_rng(seed)
    c, r = [], []
    while len(r) < 80:  # radii 10:1, no overlap, no box (hull domain)
        ci, ri = rng.random(2) * 3, 0.01 * 10 ** rng.random()
        if all(math.dist(ci, cj) > ri + rj for cj, rj in zip(c, r)):
            c.append(ci)
            r.append(ri)
    c, r = np.array(c), np.array(r)
    s = info_json(write_csv(tmp_path / "g.csv", c, r))
    g = brute_gaps(c, r)
    i, j = np.unravel_index(np.argmin(g), g.shape)
    assert s["smallest_gap"]["pair"] == [i, j]
    assert s["smallest_gap"]["gap"] == pytest.approx(g[i, j], rel=1e-12)
    assert s["touching_pairs"] == [] and s["domain"]["kind"] == "hull"


def test_info_hull_of_three_equal_discs(tmp_path):
    r = 0.25
    tri = [(0.0, 0.0), (3.0, 0.0), (1.0, 2.0)]
    doc = {"inclusions": [{"shape": "disc", "center": list(p), "radius": r} for p in tri]}
    (tmp_path / "three.json").write_text(json.dumps(doc))
    s = info_json(tmp_path / "three.json")
    area = 0.5 * 3.0 * 2.0
    perimeter = 3.0 + math.dist(tri[1], tri[2]) + math.dist(tri[2], tri[0])
    hull = area + perimeter * r + math.pi * r * r
    assert s["domain"]["kind"] == "hull" and s["domain"]["area"] == pytest.approx(hull, rel=1e-13)
    assert s["area_fraction"] == pytest.approx(3 * math.pi * r * r / hull, rel=1e-13)
    assert s["domain"]["hull_arcs"] == 3


def test_info_hull_of_two_unequal_discs(tmp_path):
    r1, r2, d = 1.0, 0.25, 2.0
    write_csv(tmp_path / "two.csv", [[0.0, 0.0], [0.0, d]], [r1, r2])
    s = info_json(tmp_path / "two.csv")
    alpha = math.asin((r1 - r2) / d)
    hull = (0.5 * r1**2 * (math.pi + 2 * alpha) + 0.5 * r2**2 * (math.pi - 2 * alpha)
            + (r1 + r2) * math.sqrt(d * d - (r1 - r2) ** 2))
    assert s["domain"]["area"] == pytest.approx(hull, rel=1e-13)
    assert s["area_fraction"] == pytest.approx(math.pi * (r1**2 + r2**2) / hull, rel=1e-13)
    assert s["smallest_gap"] == {"gap": 0.75, "pair": [0, 1]}


def test_info_single_disc(tmp_path):
    write_csv(tmp_path / "one.csv", [[1.0, 2.0]], [0.5])
    s = info_json(tmp_path / "one.csv")
    assert s["area_fraction"] == pytest.approx(1.0, rel=1e-14)
    assert s["smallest_gap"] is None and s["touching_pairs"] == []


def test_box_option_gives_or_overrides_the_box(tmp_path):
    c, r = [[1.0, 1.0], [3.0, 1.0]], [0.5, 1.0]
    with_box = write_csv(tmp_path / "b.csv", c, r, box=(0.0, 0.0, 5.0, 4.0))
    no_box = write_csv(tmp_path / "n.csv", c, r)
    mass = math.pi * (0.25 + 1.0)
    assert info_json(with_box)["area_fraction"] == pytest.approx(mass / 20.0, rel=1e-14)
    for path in (with_box, no_box):
        s = info_json(path, "--box", "-1,0,9,2")
        assert s["domain"] == {"kind": "box", "box": [[-1.0, 0.0], [9.0, 2.0]], "area": 20.0}
        assert s["touching_box"] == [1]  # the r = 1 disc touches y = 0 and y = 2
    result = run("info", with_box, "--box", "0,0,3.5,4")  # the file's box is fine, the option's is not
    assert result.exit_code == 2 and "leaves the box" in result.stderr and result.stdout == ""


def test_info_text_agrees_with_json():
    path = SAMPLES / "touching.csv"
    s = info_json(path)
    result = run("info", path)
    assert result.exit_code == 0 and result.stderr == ""
    lines = dict(line.split(":", 1) for line in result.stdout.splitlines())
    assert int(lines["inclusions"]) == s["inclusions"]
    assert float(lines["area fraction"]) == pytest.approx(s["area_fraction"], abs=1e-6)
    assert lines["touching pairs"].split() == [f"{len(s['touching_pairs'])}:",
                                               *(f"{i}-{j}" for i, j in s["touching_pairs"])]
    gi, gj = s["smallest_gap"]["pair"]
    assert lines["smallest gap"].split()[-3:] == [str(gi), "and", str(gj)]


def test_stdin_dash_csv_and_json():
    for name in ("unit_cell.csv", "unit_cell.json"):
        path = SAMPLES / name
        from_file = info_json(path)
        from_stdin = info_json("-", input=path.read_bytes())
        assert from_stdin.pop("source") == "<stdin>"
        from_file.pop("source")
        assert from_stdin == from_file
    result = run("info", "-", input=b"")
    assert result.exit_code == 2 and result.stderr == "gdmesh: error: <stdin>: the file is empty\n"
    result = run("info", "--input-format", "json", "-", input=(SAMPLES / "unit_cell.csv").read_bytes())
    assert result.exit_code == 2 and "<stdin>:1:1: invalid JSON" in result.stderr


# ---------------------------------------------------------------- every bad input through the CLI


@pytest.mark.parametrize("name", list(BAD_INPUTS))
def test_bad_input_exit_2_message_on_stderr_stdout_empty_no_file(tmp_path, name):
    path, bad = write_bad(tmp_path, name)
    box = ["--box", bad.box] if bad.box else []
    result = run("info", path, *box)
    assert result.exit_code == 2
    assert result.stdout == ""
    assert result.stderr.startswith("gdmesh: error: ") and result.stderr.count("\n") == 1, result.stderr
    assert bad.where in result.stderr and bad.what in result.stderr, result.stderr
    assert "Traceback" not in result.stderr
    # a command that writes a file leaves none behind
    before = sorted(tmp_path.iterdir())
    result = run("partition", path, *box, "-o", tmp_path / "out.json")
    assert result.exit_code == 2 and result.stdout == "" and bad.where in result.stderr
    assert sorted(tmp_path.iterdir()) == before


# ---------------------------------------------------------------- logging: stderr only, -v / -q


def test_verbosity_and_stdout_carries_data_only():
    path = SAMPLES / "touching.csv"
    plain = run("info", "--json", path)
    loud = run("-v", "info", "--json", path)
    debug = run("-vv", "info", "--json", path)
    quiet = run("-q", "info", "--json", path)
    cancelled = run("-v", "-q", "info", "--json", path)
    assert plain.stdout == loud.stdout == debug.stdout == quiet.stdout == cancelled.stdout
    json.loads(loud.stdout)  # no message mixed into the data
    assert "gdmesh: 4 touching pair(s)" in loud.stderr and "4 inclusion(s) touch the box" in loud.stderr
    assert "read 8 inclusions" not in loud.stderr and "read 8 inclusions" in debug.stderr
    assert quiet.stderr == "" and cancelled.stderr == "" and plain.stderr == ""
    # -q does not silence errors
    result = run("-q", "info", "missing.csv")
    assert result.exit_code == 2 and result.stderr == "gdmesh: error: missing.csv: no such file\n"


# ---------------------------------------------------------------- the installed entry point, python -m gdmesh


def sh(*args, input=None, cwd=None):
    return subprocess.run([str(a) for a in args], input=input, capture_output=True, timeout=60, cwd=cwd)


def test_installed_entry_point(tmp_path):
    assert ENTRY_POINT.exists(), "gdmesh is not installed in this environment"
    path = SAMPLES / "touching.csv"
    done = sh(ENTRY_POINT, "-v", "info", "--json", "-", input=path.read_bytes())
    assert done.returncode == 0
    s = json.loads(done.stdout)
    assert s["source"] == "<stdin>" and s["inclusions"] == len(reference_read(path)[1])
    assert b"touching pair(s)" in done.stderr
    quiet = sh(ENTRY_POINT, "-q", "info", "--json", "-", input=path.read_bytes())
    assert quiet.returncode == 0 and quiet.stderr == b"" and quiet.stdout == done.stdout
    path, bad = write_bad(tmp_path, "overlap_csv")
    done = sh(ENTRY_POINT, "info", path)
    assert done.returncode == 2 and done.stdout == b""
    assert done.stderr.decode().startswith("gdmesh: error: " + bad.where)
    assert b"Traceback" not in done.stderr


def test_python_dash_m(tmp_path):
    done = sh(sys.executable, "-m", "gdmesh", "--version")
    assert done.returncode == 0 and done.stdout.decode() == f"gdmesh, version {version('gdmesh')}\n"
    path, bad = write_bad(tmp_path, "broken_json")
    done = sh(sys.executable, "-m", "gdmesh", "info", "-", input=path.read_bytes())
    assert done.returncode == 2 and done.stdout == b""
    assert done.stderr.decode() == "gdmesh: error: <stdin>:3:20: invalid JSON: Expecting ',' delimiter\n"


@pytest.mark.parametrize("args", [
    ["partition", SAMPLES / "fig4_bimodal.json"],
    ["mesh", SAMPLES / "fig4_bimodal.json"],
    ["plot", SAMPLES / "fig4_bimodal.json"],
    ["generate", "-n", "5", "--radius", "0.01:0.02", "--box", "0,0,1,1", "--seed", "1"],
])
def test_output_in_a_missing_directory_is_refused_before_the_work(tmp_path, args, monkeypatch):
    """-o into a directory that does not exist: exit 2, one line naming it, no traceback, and
    the input is not even partitioned (the check comes before the work)."""
    import gdmesh.cli.generate as G
    import gdmesh.partition.build as B

    worked = lambda *a, **k: pytest.fail("worked before refusing")  # noqa: E731
    monkeypatch.setattr(B, "vertex_events", worked)
    monkeypatch.setattr(G, "generate", worked)
    suffix = {"partition": ".npz", "mesh": ".msh", "plot": ".png", "generate": ".csv"}[args[0]]
    target = tmp_path / "missing" / ("out" + suffix)
    r = run(*args, "-o", target)
    assert r.exit_code == 2, r.output
    assert "does not exist" in r.stderr and "Traceback" not in r.stderr and r.stdout == ""
    assert not (tmp_path / "missing").exists()


def test_atomic_output_into_a_missing_directory_is_an_input_error(tmp_path):
    from gdmesh.errors import InputError
    from gdmesh.io.atomic import atomic_output

    with pytest.raises(InputError, match="does not exist"):
        with atomic_output(str(tmp_path / "missing" / "x.csv")) as f:
            f.write(b"never")
    assert list(tmp_path.iterdir()) == []
