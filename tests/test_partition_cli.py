"""gdmesh partition through the CLI: files, formats, determinism, --check."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from gdmesh.cli import cli

SAMPLES = Path(__file__).resolve().parent.parent / "samples"


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


def test_json_and_npz_hold_the_same_partition(tmp_path):
    j, z = tmp_path / "p.json", tmp_path / "p.npz"
    assert run("partition", SAMPLES / "fig4_bimodal.json", "-o", j).exit_code == 0
    assert run("partition", SAMPLES / "fig4_bimodal.json", "-o", z).exit_code == 0
    doc = json.loads(j.read_text())
    arr = np.load(z)
    assert [t["sites"] for t in doc["triangles"]] == arr["triangle_sites"].tolist()
    assert [c["sites"] for c in doc["channels"]] == arr["channel_sites"].tolist()
    assert [c["triangles"] for c in doc["channels"]] == arr["channel_triangles"].tolist()
    assert np.array_equal(np.array([c["corners"] for c in doc["channels"]]), arr["channel_corners"])
    assert doc["certificate"] == json.loads(str(arr["certificate"]))
    # sites: the inclusions in input order, then the four box sides
    inc = json.loads((SAMPLES / "fig4_bimodal.json").read_text())["inclusions"]
    assert [s["center"] for s in doc["sites"][:len(inc)]] == [i["center"] for i in inc]
    assert [s.get("name") for s in doc["sites"][len(inc):]] == ["bottom", "right", "top", "left"]
    assert doc["certificate"]["ok"] and doc["certificate"]["euler"]["V-E+T"] == 1


def test_npz_holds_every_array_with_int32_indices(tmp_path):
    """Every array of the partition, the indices as int32 (converted in slices while written)."""
    from gdmesh.inclusions import read_inclusions
    from gdmesh.io.partition_io import partition_arrays
    from gdmesh.partition.build import build_partition

    z = tmp_path / "p.npz"
    assert run("partition", SAMPLES / "fig1_700.csv", "-o", z).exit_code == 0
    inc = read_inclusions(str(SAMPLES / "fig1_700.csv"))
    want = partition_arrays(build_partition(inc.centres, inc.radii, inc.box), materials=inc.materials)
    arr = np.load(z)
    assert sorted(arr.files) == sorted(want)
    for name, value in want.items():
        assert arr[name].dtype == (np.int32 if value.dtype.kind == "i" else value.dtype), name
        assert np.array_equal(arr[name], value), name
    assert arr["site_channels"].size > 1000  # (a real partition, not a few rows)


def test_same_input_gives_byte_identical_files(tmp_path):
    for suffix in ("json", "npz"):
        a, b = tmp_path / f"a.{suffix}", tmp_path / f"b.{suffix}"
        for out in (a, b):
            assert run("partition", SAMPLES / "square_lattice.csv", "-o", out).exit_code == 0
        assert a.read_bytes() == b.read_bytes()


def test_check_prints_the_certificate_and_stdout_is_json(tmp_path):
    out = tmp_path / "p.npz"
    result = run("partition", SAMPLES / "square_lattice.csv", "-o", out, "--check")
    cert = json.loads(result.output)
    assert cert["ok"] and cert["co_circular_splits"] == 25  # the 5 x 5 interior grid nodes of a 6 x 6 lattice
    result = CliRunner().invoke(cli, ["partition", str(SAMPLES / "unit_cell.json")])
    doc = json.loads(result.stdout)  # stdout carries the partition only
    assert len(doc["sites"]) == 5 and doc["certificate"]["ok"]


def test_bad_suffix_is_refused_before_any_work(tmp_path, monkeypatch):
    import gdmesh.partition.build as B

    monkeypatch.setattr(B, "vertex_events", lambda *a, **k: pytest.fail("partitioned before refusing the suffix"))
    out = tmp_path / "p.txt"
    result = CliRunner().invoke(cli, ["partition", str(SAMPLES / "unit_cell.json"), "-o", str(out)])
    assert result.exit_code == 2 and not out.exists()


def test_bad_input_leaves_no_partition_file(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("x,y,r\n0,0,1\n0.5,0,1\n")
    out = tmp_path / "p.npz"
    result = CliRunner().invoke(cli, ["partition", str(bad), "-o", str(out)])
    assert result.exit_code == 2 and "overlap" in result.output and not out.exists()
    assert list(tmp_path.iterdir()) == [bad]  # no temporary file either


def _samples():
    return sorted(p for p in SAMPLES.iterdir() if p.suffix in (".csv", ".json"))


@pytest.mark.parametrize("path", _samples(), ids=lambda p: p.name)
def test_every_sample_partitions_with_a_certificate(path, tmp_path):
    """Each bundled sample, in its own box, gives a certified partition whose
    Euler counts match its size (V = N + 4 in a box)."""
    out = tmp_path / "p.npz"
    result = run("partition", path, "-o", out, "--check")
    cert = json.loads(result.output)
    arr = np.load(out)
    n = len(arr["site_radii"])
    assert cert["ok"] and cert["sites"] == n + 4
    assert cert["sites"] - cert["channels"] + cert["triangles"] == 1
    assert cert["area"]["relative_error"] < 1e-12


def test_triangle_neighbors_follow_the_channels(tmp_path):
    """neighbors[t, k] is the other end of the channel across side k: symmetric,
    and -1 exactly where that channel ends at a hull end or box corner."""
    out = tmp_path / "p.npz"
    assert run("partition", SAMPLES / "fig4_bimodal.json", "-o", out).exit_code == 0
    a = np.load(out)
    nb, tc, ct = a["triangle_neighbors"], a["triangle_channels"], a["channel_triangles"]
    for t in range(len(nb)):
        for k in range(3):
            c = tc[t, k]
            assert t in ct[c]
            other = ct[c][1] if ct[c][0] == t else ct[c][0]
            assert nb[t, k] == other
            if other >= 0:
                assert t in nb[other]
