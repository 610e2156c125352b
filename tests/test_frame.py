"""Coordinates local to the data (gdmesh.geometry.frame): the same partition and mesh
whatever the units and the origin, and a plain refusal where doubles cannot hold them."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
from click.testing import CliRunner

from conftest import SAMPLES
from gdmesh.cli import cli
from gdmesh.errors import InputError
from gdmesh.geometry.frame import Frame
from gdmesh.inclusions import read_inclusions
from gdmesh.inclusions.model import Box
from gdmesh.mesh import build_mesh
from gdmesh.mesh.quality import cell_areas, mesh_report
from gdmesh.partition.build import build_partition
from test_partition import check_structure


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args], prog_name="gdmesh")


def combinatorics(p):
    """Triangles (rotated to their smallest site) and channels, as sorted lists."""
    t = [tuple(np.roll(x, -int(np.argmin(x))).tolist()) for x in p.triangle_sites]
    return sorted(t), sorted(map(tuple, p.channel_sites.tolist()))


def moved(box, f, off):
    return None if box is None else Box(box.x0 * f + off, box.y0 * f + off, box.x1 * f + off, box.y1 * f + off)


def test_frame_of_ordinary_data_is_the_identity():
    assert Frame.of((0, 0), (1, 1)).is_identity
    assert Frame.of((0, 0), (12, 12)).is_identity
    assert Frame.of((-3, -3), (3e5, 2.0)).is_identity


def test_frame_unit_is_a_power_of_two_and_origin_a_multiple_of_it():
    for lo, hi in [((0, 0), (1e-9, 2e-9)), ((1e5, 1e5), (1e5 + 1, 1e5 + 1)), ((-7e30, 3e30), (-6e30, 4e30))]:
        f = Frame.of(lo, hi)
        m, e = np.frexp(f.unit)
        assert m == 0.5, f
        size = max(np.subtract(hi, lo))
        assert 0.5 <= size / f.unit <= 2
        assert all(o / f.unit == round(o / f.unit) for o in f.origin)
        x = np.array([lo, hi], float)
        np.testing.assert_allclose(f.to_world(f.to_local(x)), x, rtol=1e-15)


def test_local_coordinates_of_offset_data_are_exact():
    """Far from the origin, the subtraction is exact (Sterbenz): the input's digits are kept."""
    c = np.array([[1e9, 1e9], [1e9 + 3, 1e9], [1e9 + 1.5, 1e9 + 2]])
    f = Frame.of_discs(c, np.array([1.0, 1.0, 0.5]))
    local = f.to_local(c)
    np.testing.assert_array_equal(f.to_world(local), c)
    np.testing.assert_array_equal(np.diff(local, axis=0) * f.unit, np.diff(c, axis=0))


@pytest.mark.parametrize("size", [1e154, 1e-200, 3e151, 1e-151])
def test_sizes_beyond_the_supported_range_are_refused_plainly(tmp_path, size):
    f = tmp_path / "far.csv"
    f.write_text(f"x,y,r\n0,0,{size!r}\n{3 * size!r},0,{size!r}\n")
    for cmd in ("partition", "info", "mesh"):
        res = run(cmd, f, *(["-o", tmp_path / "out.msh"] if cmd == "mesh" else []))
        assert res.exit_code == 2, (cmd, res.output)
        assert "supports sizes from 1e-150 to 1e+150" in res.output
        assert "Traceback" not in res.output
    assert not (tmp_path / "out.msh").exists()


@pytest.mark.parametrize("size", [1e-150, 1e150 / 8])  # (the data spans 5 sizes)
def test_sizes_at_the_edges_of_the_range_partition(size):
    p = build_partition(np.array([[0.0, 0.0], [3 * size, 0.0]]), np.array([size, size]))
    assert p.certificate["ok"]
    # the hull of two equal discs 3 r apart: two half discs and the 3 r x 2 r rectangle between them
    np.testing.assert_allclose(p.certificate["area"]["domain"], (np.pi + 6) * size ** 2, rtol=1e-12)
    w = p.in_world()
    np.testing.assert_allclose(w.sites.centres, [[0.0, 0.0], [3 * size, 0.0]], rtol=0, atol=1e-15 * size)


def test_issue_cases_certify_with_the_right_areas():
    """From issue 20: each failed its certificate or crashed."""
    # tiny: the area came out 9.1e-40 for 6.1e-40
    p = build_partition(np.array([[0.0, 0.0], [3e-20, 0.0]]), np.array([1e-20, 1e-20]))
    hull_area = np.pi * 1e-40 + 3e-20 * 2e-20  # two half discs + the rectangle between the tangents
    assert p.certificate["ok"]
    np.testing.assert_allclose(p.certificate["area"]["domain"], hull_area, rtol=1e-12)
    np.testing.assert_allclose(p.certificate["area"]["elements"], hull_area, rtol=1e-9)
    # offset 1e9, three discs (the same at offset 1e8 passed)
    c = np.array([[1e9, 1e9], [1e9 + 3, 1e9], [1e9 + 1.5, 1e9 + 2]])
    r = np.array([1.0, 1.0, 0.5])
    far, near = build_partition(c, r), build_partition(c - 1e9, r)
    assert far.certificate["ok"] and combinatorics(far) == combinatorics(near)
    np.testing.assert_allclose(far.certificate["area"]["elements"], near.certificate["area"]["elements"], rtol=1e-12)


@pytest.mark.parametrize("mode", ["box", "hull"])
@pytest.mark.parametrize("f", [1e-12, 1e-3, 1e12, 1e-13])
@pytest.mark.parametrize("off", [0.0, 1e9])
def test_sample_scaled_and_offset_has_the_same_partition(mode, f, off):
    """The Fig. 1 sample scaled by 1e-12..1e12 and moved by 1e9 of its size, in both modes:
    the same triangles and channels, certified, its geometry moved with it."""
    inc = read_inclusions(str(SAMPLES / "fig1_700.csv"))
    box = inc.box if mode == "box" else None
    ref = build_partition(inc.centres, inc.radii, box)
    size = 1.0  # (the sample's box is the unit square)
    p = build_partition(inc.centres * f + off * f * size, inc.radii * f, moved(box, f, off * f * size))
    assert p.certificate["ok"]
    assert combinatorics(p) == combinatorics(ref)
    # the geometry fits the input as given, judged in the frame (the input moved there exactly:
    # the checks' own arithmetic at 1e9 sizes out would not resolve it)
    fr = p.frame
    centres, radii = fr.to_local(inc.centres * f + off * f * size), inc.radii * f / fr.unit
    check_structure(replace(p, frame=Frame.identity()), centres, radii, fr.box_to_local(moved(box, f, off * f * size)))
    if off == 0:  # and is the reference's, scaled (to the conditioning of far hull circles, t ~ 600)
        w = p.in_world()
        k, q = np.lexsort(ref.triangle_sites.T[::-1]), np.lexsort(w.triangle_sites.T[::-1])
        tol = 1e-10 * f * (np.abs(ref.triangle_center[k]).max(axis=1) + ref.triangle_radius[k])
        assert np.all(np.abs(w.triangle_center[q] - ref.triangle_center[k] * f).max(axis=1) <= tol)
        assert np.all(np.abs(w.triangle_radius[q] - ref.triangle_radius[k] * f) <= tol)
    np.testing.assert_allclose(p.certificate["area"]["relative_error"], ref.certificate["area"]["relative_error"],
                               atol=1e-11)


def test_partition_file_is_in_the_input_coordinates(tmp_path):
    """gdmesh partition writes the input's coordinates, also where it computed in a frame: box-side
    ranges (tau . p) included."""
    inc = read_inclusions(str(SAMPLES / "unit_cell.csv"))
    doc = {}
    for name, f, off in (("plain", 1.0, 0.0), ("moved", 1e-9, 1e-9 * 3e6)):
        src = tmp_path / f"{name}.csv"
        b = moved(inc.box, f, off)
        rows = [f"# box: {b.x0!r},{b.y0!r},{b.x1!r},{b.y1!r}", "x,y,r"]
        rows += [f"{x * f + off!r},{y * f + off!r},{r * f!r}" for (x, y), r in zip(inc.centres.tolist(),
                                                                                  inc.radii.tolist())]
        src.write_text("\n".join(rows) + "\n")
        res = run("partition", src, "-o", tmp_path / f"{name}.json")
        assert res.exit_code == 0, res.output
        doc[name] = json.loads((tmp_path / f"{name}.json").read_text())
    a, b = doc["plain"], doc["moved"]
    f, off = 1e-9, 3e-3
    assert [t["sites"] for t in a["triangles"]] == [t["sites"] for t in b["triangles"]]
    for ta, tb in zip(a["triangles"], b["triangles"]):
        np.testing.assert_allclose(np.array(tb["points"]), np.array(ta["points"]) * f + off, rtol=0, atol=1e-18)
    for ca, cb in zip(a["channels"], b["channels"]):
        assert ca["sites"] == cb["sites"]
        np.testing.assert_allclose(np.array(cb["corners"]), np.array(ca["corners"]) * f + off, rtol=0, atol=1e-18)
        if ca["sites"][0] >= len(inc):  # a box side's parameter tau . p moves with tau . offset
            continue
        np.testing.assert_allclose(cb["range"], ca["range"], rtol=0, atol=1e-9)
    side = [(ca, cb) for ca, cb in zip(a["channels"], b["channels"]) if ca["sites"][0] >= len(inc)]
    assert side
    for ca, cb in side:
        # s = tau . p: recompute it from the corners (on side a: corners 0 and 1)
        n = {0: (0, 1), 1: (-1, 0), 2: (0, -1), 3: (1, 0)}[ca["sites"][0] - len(inc)]
        tau = np.array([-n[1], n[0]])
        np.testing.assert_allclose(cb["range"], np.array(cb["corners"])[:2] @ tau, rtol=0, atol=1e-18)


def test_mesh_far_from_the_origin_is_the_mesh_moved():
    """A mesh of data 1e5 sizes from the origin: the same cells as the unmoved one, its nodes moved
    (as the file holds them: the frame snaps the nodes to their world doubles before the checks)."""
    inc = read_inclusions(str(SAMPLES / "fig4_bimodal.json"))
    off = 1e5
    ref = build_partition(inc.centres, inc.radii, inc.box)
    p = build_partition(inc.centres + off, inc.radii, moved(inc.box, 1.0, off))
    m0, m1 = build_mesh(ref, order=2), build_mesh(p, order=2)
    assert [b.conn.tolist() for b in m0.blocks] == [b.conn.tolist() for b in m1.blocks]
    np.testing.assert_allclose(m1.world_nodes(), m0.nodes + off, rtol=0, atol=1e-10)
    np.testing.assert_array_equal(m1.frame.to_world(m1.nodes), m1.world_nodes())
    r0, r1 = mesh_report(m0, ref), mesh_report(m1, p)
    assert abs(r1["area_error"]) <= 1e-12
    np.testing.assert_allclose(r1["inclusion_area"], r0["inclusion_area"], rtol=1e-9)
    for b in m1.blocks:
        assert np.all(cell_areas(m1.nodes, b.kind, b.conn) > 0)


def test_info_on_tiny_data_reports_gaps_and_fraction(tmp_path):
    """Squared gaps of 1e-100 data underflow in plain coordinates; info works in the frame."""
    src = tmp_path / "tiny.csv"
    src.write_text("# box: 0,0,1e-100,1e-100\nx,y,r\n3e-101,5e-101,1e-101\n7e-101,5e-101,1e-101\n")
    res = run("info", src, "--json")
    assert res.exit_code == 0, res.output
    s = json.loads(res.output)
    np.testing.assert_allclose(s["smallest_gap"]["gap"], 2e-101, rtol=1e-12)
    np.testing.assert_allclose(s["area_fraction"], 2 * np.pi * 1e-2, rtol=1e-12)
    res = run("partition", src, "--check", "-o", tmp_path / "p.json")
    assert res.exit_code == 0, res.output
    np.testing.assert_allclose(json.loads(res.output)["area"]["domain"], 1e-200, rtol=1e-12)


def test_input_error_names_the_range_in_the_library():
    with pytest.raises(InputError, match="supports sizes"):
        build_partition(np.array([[0.0, 0.0]]), np.array([1e-160]), Box(0, 0, 1e-155, 1e-155))
