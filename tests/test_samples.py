"""The sample set: every file reads and validates, is documented, is exactly what
samples/make_samples.py writes, and has the special configuration it claims."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
from conftest import SAMPLES, sample_files

from gdmesh.inclusions import Box, close_pairs, read_inclusions, validate

README = (SAMPLES / "README.md").read_text()


def load(name):
    inc = read_inclusions(str(SAMPLES / name))
    return inc, validate(inc)


@pytest.mark.parametrize("path", sample_files(), ids=lambda p: p.name)
def test_sample_reads_validates_and_is_documented(path):
    inc = read_inclusions(str(path))
    validate(inc)
    assert len(inc) > 0 and inc.box is not None
    assert f"`{path.name}`" in README


def test_the_set_has_both_forms_and_the_listed_samples():
    names = {p.name for p in sample_files()}
    assert {".csv", ".json"} <= {p.suffix for p in sample_files()}
    assert {"fig1_700.csv", "square_lattice.csv", "hex_lattice.csv", "fig4_bimodal.json", "near_contact.csv",
            "touching.csv", "unit_cell.json"} <= names


def test_make_samples_writes_exactly_the_committed_files(tmp_path):
    subprocess.run([sys.executable, str(SAMPLES / "make_samples.py"), str(tmp_path)], check=True,
                   capture_output=True)
    made = sorted(p.name for p in tmp_path.iterdir())
    assert made == [p.name for p in sample_files()]
    for name in made:
        assert (tmp_path / name).read_bytes() == (SAMPLES / name).read_bytes(), name


def test_fig1_setting():
    inc, check = load("fig1_700.csv")
    assert len(inc) == 700 and inc.box == Box(0.0, 0.0, 1.0, 1.0)
    assert 0.004 <= inc.radii.min() and inc.radii.max() <= 0.02
    assert inc.radii.max() / inc.radii.min() > 4.5  # radii vary 5:1
    assert len(check.touching_pairs) == 0


def test_square_lattice_has_exactly_cocircular_quadruples():
    inc, _ = load("square_lattice.csv")
    assert len(inc) == 36
    for node in [(i, j) for i in range(1, 6) for j in range(1, 6)]:
        dist = np.hypot(*(inc.centres - node).T) - inc.radii  # distance from the node to each disc
        nearest = np.flatnonzero(dist == dist.min())
        assert len(nearest) == 4  # exactly equal, not to round-off
        assert np.sort(dist)[4] > dist.min() + 0.1


def test_hex_lattice_empty_circles_touch_three_discs():
    inc, _ = load("hex_lattice.csv")
    c = inc.centres
    pairs, gaps = close_pairs(c, inc.radii, max_gap=0.25)
    assert len(pairs) == 6 * 5 + 5 * 11  # rows: 5 neighbours each; between rows: 11 per pair of rows
    np.testing.assert_allclose(gaps, 0.2, rtol=0, atol=1e-14)


def test_fig4_small_disc_has_two_voronoi_vertices_with_the_large_pair():
    inc, _ = load("fig4_bimodal.json")
    assert list(inc.material_names) == ["large", "small"]
    big1, big2 = inc.centres[0], inc.centres[1]
    small = int(np.flatnonzero((inc.centres == 0).all(axis=1))[0])
    assert inc.radii[0] == inc.radii[1] == 1.0 and inc.radii[small] == 0.15
    assert tuple(big1) == (-1.25, 0.0) and tuple(big2) == (1.25, 0.0)
    # on the bisector x = 0 of the large pair, the points equidistant from all three:
    # |y| - 0.15 = sqrt(1.25^2 + y^2) - 1  =>  y = +-0.84 / 1.7
    y = 0.84 / 1.7
    b = inc.box
    for point in ((0.0, y), (0.0, -y)):
        t = np.hypot(*(inc.centres - point).T) - inc.radii
        sides = [point[1] - b.y0, b.x1 - point[0], b.y1 - point[1], point[0] - b.x0]
        three = sorted(np.argsort(t)[:3].tolist())
        assert three == sorted([0, 1, small])
        np.testing.assert_allclose(t[three], t[small], rtol=1e-12)
        assert np.sort(t)[3] > t[small] + 0.5 and min(sides) > t[small] + 0.5  # an empty circle of these three
    # between the two vertices, along x = 0, the small disc is the nearest: the large pair's edge is split
    for yy in np.linspace(-y * 0.99, y * 0.99, 11):
        t = np.hypot(*(inc.centres - (0.0, yy)).T) - inc.radii
        assert int(np.argmin(t)) == small


def test_near_contact_gaps_are_1e_4_r():
    inc, check = load("near_contact.csv")
    assert len(check.touching_pairs) == 0
    pairs, gaps = close_pairs(inc.centres, inc.radii, max_gap=1e-3)
    assert len(pairs) == 1 + 1 + 3 + 4  # pair, unequal pair, triple, quadruple (sides only)
    r_small = inc.radii[pairs].min(axis=1)
    np.testing.assert_allclose(gaps / r_small, 1e-4, rtol=1e-9)
    b, c, r = inc.box, inc.centres, inc.radii
    side = np.min([c[:, 0] - r - b.x0, b.x1 - c[:, 0] - r, c[:, 1] - r - b.y0, b.y1 - c[:, 1] - r], axis=0)
    near = np.flatnonzero(side < 1e-3)
    assert len(near) == 1 and abs(side[near[0]] / r[near[0]] - 1e-4) < 1e-9


def test_touching_pairs_and_box_contacts_are_exact():
    inc, check = load("touching.csv")
    assert check.touching_pairs.tolist() == [[0, 1], [2, 3], [4, 5], [5, 6]]
    assert check.touching_box.tolist() == [4, 5, 6, 7]
    pairs, gaps = close_pairs(inc.centres, inc.radii, max_gap=0.0)
    assert gaps.tolist() == [0.0] * 4  # exactly zero, no round-off


def test_unit_cell_forms_agree():
    a, _ = load("unit_cell.json")
    b, _ = load("unit_cell.csv")
    for inc in (a, b):
        assert inc.box == Box(0.0, 0.0, 1.0, 1.0) and inc.centres.tolist() == [[0.5, 0.5]]
        assert list(inc.materials) == ["filler"]
        assert math.pi * inc.radii[0] ** 2 == pytest.approx(0.3, rel=1e-15)
    assert a.radii[0] == b.radii[0]


def test_generated_bimodal_and_dense():
    inc, _ = load("bimodal_300.json")
    assert set(np.unique(inc.radii).tolist()) == {0.01, 0.04}
    _, gaps = close_pairs(inc.centres, inc.radii, max_gap=0.01)
    assert gaps.min() >= 0.002 * (1 - 1e-12)
    c, r, box = inc.centres, inc.radii, inc.box
    assert (np.min([c[:, 0] - r - box.x0, box.x1 - c[:, 0] - r, c[:, 1] - r - box.y0, box.y1 - c[:, 1] - r])
            >= 0.01 * (1 - 1e-12))
    dense, check = load("dense_grow.csv")
    assert np.sum(np.pi * dense.radii**2) >= 0.7 and len(check.touching_pairs) == 0
