"""Special and degenerate configurations of the generalized Delaunay partition,
one test per configuration, by name.

Each test states the combinatorics that geometry forces (derived in the test:
symmetry, closed-form tangent circles, Euler), then runs the shared
structural checks and, where the input is small, the brute-force oracle.
"""

from __future__ import annotations

import math
import os
import sys
from collections import Counter

import numpy as np
import pytest
from scipy.spatial import Delaunay

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from test_partition import (  # noqa: E402
    _rot_min,
    channel_keys,
    check_structure,
    full_check,
    random_discs,
    vertex_groups,
)

from gdmesh.geometry.bisector import channel_points  # noqa: E402
from gdmesh.geometry.hull import disc_hull  # noqa: E402
from gdmesh.inclusions.model import Box  # noqa: E402
from gdmesh.partition.build import build_partition  # noqa: E402
from gdmesh.partition.certificate import channel_areas  # noqa: E402

SQ2, SQ3 = math.sqrt(2.0), math.sqrt(3.0)


# --------------------------------------------------------------------------
# small helpers
# --------------------------------------------------------------------------

def tri_sets(p):
    """Counter of the triangles' site sets."""
    return Counter(tuple(sorted(t)) for t in p.triangle_sites.tolist())


def pair_counts(p):
    return Counter(tuple(sorted(c)) for c in p.channel_sites.tolist())


def channels_of(p, site):
    ind = p.site_channels_indptr
    return sorted(p.site_channels[ind[site]:ind[site + 1]].tolist())


def neighbours(p, site):
    out = []
    for e in channels_of(p, site):
        a, b = p.channel_sites[e]
        out.append(int(b if a == site else a))
    return sorted(out)


def assert_angle(x, want, tol=1e-12):
    d = (x - want + math.pi) % (2 * math.pi) - math.pi
    assert abs(d) <= tol, (x, want)


def find_triangle(p, sites, centre, tol=1e-12):
    for t in range(p.n_triangles):
        if sorted(p.triangle_sites[t]) == sorted(sites) and np.allclose(p.triangle_center[t], centre, atol=tol):
            return t
    raise AssertionError(f"no triangle {sites} at {centre}")


def zero_width_at(p, a, b, s, point, tol=1e-12):
    """The channel (a, b) covers parameter s, and at s its two sides meet at point."""
    rows = [e for e in range(p.n_channels) if tuple(p.channel_sites[e]) == (a, b)]
    assert rows, f"no channel between {a} and {b}"
    hit = False
    for e in rows:
        al, be = p.channel_range[e]
        k = math.floor((s - al) / (2 * math.pi))  # s up to 2 pi on a disc
        for ss in (s - 2 * math.pi * k, s - 2 * math.pi * (k + 1), s - 2 * math.pi * (k - 1)):
            if al - 1e-12 <= ss <= be + 1e-12:
                hit = True
                pa, pb = channel_points(p.sites, a, b, ss)
                assert np.max(np.abs(pa - pb)) <= tol, (pa, pb)
                assert np.max(np.abs(pa - np.asarray(point))) <= tol, (pa, point)
    assert hit, f"parameter {s} is in no channel ({a}, {b})"


def square_lattice(m, r=0.3, spacing=1.0):
    """Disc k = m i + j at (i, j) * spacing."""
    c = np.array([(i, j) for i in range(m) for j in range(m)], float) * spacing
    return c, np.full(m * m, r)


def expected_square_polygons(m):
    """Each unit cell's four discs, CCW around the cell centre from the smallest
    index: (i, j), (i+1, j), (i+1, j+1), (i, j+1) are CCW and (i, j) is the
    smallest index of the four."""
    out = {}
    for i in range(m - 1):
        for j in range(m - 1):
            out[(m * i + j, m * (i + 1) + j, m * (i + 1) + j + 1, m * i + j + 1)] = (i + 0.5, j + 0.5)
    return out


def check_square_lattice(p, m, r, box):
    polys = expected_square_polygons(m)
    ind, ss = p.split_sites_indptr, p.split_sites
    got = {}
    for g in range(len(ind) - 1):
        poly = tuple(ss[ind[g]:ind[g + 1]].tolist())
        tri = np.flatnonzero(p.triangle_split == g)
        got[poly] = (p.triangle_center[tri[0]], p.triangle_radius[tri[0]], tri)
    assert set(got) == set(polys)
    for poly, (cen, rad, tri) in got.items():
        assert np.allclose(cen, polys[poly], atol=1e-12)
        assert rad == pytest.approx(SQ2 / 2 - r, abs=1e-12)
        # fan from the smallest index: (p0, p1, p2), (p0, p2, p3)
        assert Counter(_rot_min(t) for t in p.triangle_sites[tri].tolist()) == Counter(
            [(poly[0], poly[1], poly[2]), (poly[0], poly[2], poly[3])])
    # everything else is generic: triangles with three sites not in a split
    n_split = 2 * (m - 1) ** 2
    assert np.sum(p.triangle_split >= 0) == n_split
    if box is None:
        assert p.n_triangles == n_split
        # lattice edges, and one zero-length diagonal per polygon
        pairs = pair_counts(p)
        edges = Counter()
        for i in range(m):
            for j in range(m):
                if i + 1 < m:
                    edges[(m * i + j, m * (i + 1) + j)] += 1
                if j + 1 < m:
                    edges[(m * i + j, m * i + j + 1)] += 1
        diagonals = Counter((poly[0], poly[2]) for poly in polys)
        assert pairs == edges + diagonals
        assert int(np.sum(p.channel_triangles < 0)) == 4 * (m - 1)  # hull ends
    else:
        # + one vertex per pair of neighbouring boundary discs and side, + 4 corners
        assert p.n_triangles == n_split + 4 * (m - 1) + 4
    for poly in polys:
        e = [k for k in range(p.n_channels) if tuple(p.channel_sites[k]) == (poly[0], poly[2])]
        assert len(e) == 1 and p.channel_range[e[0], 1] == pytest.approx(p.channel_range[e[0], 0], abs=1e-12)


# --------------------------------------------------------------------------
# Paper Fig. 4: a small disc in the gap between two large ones
# --------------------------------------------------------------------------

FIG4_C = np.array([[-1.2, 0.0], [1.2, 0.0], [0.0, 0.0]])
FIG4_R = np.array([1.0, 1.0, 0.1])
# by symmetry x = 0; sqrt(1.44 + y^2) - 1 = |y| - 0.1 = t  =>  |y| = 0.35, t = 0.25
FIG4_Y, FIG4_T = 0.35, 0.25


def _check_fig4_gap(p):
    # two triangles on the one triple, at (0, +-0.35), radius 0.25
    assert tri_sets(p)[(0, 1, 2)] == 2
    lo = find_triangle(p, (0, 1, 2), (0.0, -FIG4_Y))
    up = find_triangle(p, (0, 1, 2), (0.0, FIG4_Y))
    assert p.triangle_radius[lo] == pytest.approx(FIG4_T, abs=1e-12)
    assert p.triangle_radius[up] == pytest.approx(FIG4_T, abs=1e-12)
    # counterclockwise around each circle: lower (1, 2, 0), upper (2, 1, 0)
    assert _rot_min(p.triangle_sites[lo]) == (0, 1, 2)
    assert _rot_min(p.triangle_sites[up]) == (0, 2, 1)
    # the small disc has exactly two neighbours, the large ones
    assert neighbours(p, 2) == [0, 1]
    # two channels between the large pair
    assert pair_counts(p)[(0, 1)] == 2
    # the small disc's channels run from the lower to the upper vertex
    phi = math.atan2(FIG4_Y, 1.2)
    for (a, b), (t0, t1), (al, be) in zip(p.channel_sites.tolist(), p.channel_triangles.tolist(),
                                          p.channel_range.tolist()):
        if (a, b) == (0, 2):
            assert (t0, t1) == (lo, up)
            assert_angle(al, -phi)
            assert_angle(be, phi)
        if (a, b) == (1, 2):
            assert (t0, t1) == (up, lo)
            assert_angle(al, math.pi - phi)
            assert_angle(be, math.pi + phi)
    return lo, up


def test_fig4_small_disc_in_gap_hull():
    p = full_check(FIG4_C, FIG4_R, None)
    lo, up = _check_fig4_gap(p)
    # V - E + T = 3 - 4 + 2; the two large-pair channels are hull channels
    assert p.n_triangles == 2 and p.n_channels == 4
    phi = math.atan2(FIG4_Y, 1.2)
    big = [e for e in range(p.n_channels) if tuple(p.channel_sites[e]) == (0, 1)]
    ends = sorted(tuple(p.channel_triangles[e]) for e in big)
    assert ends == sorted([(up, -1), (-1, lo)])
    for e in big:
        al, be = p.channel_range[e]
        if p.channel_triangles[e, 0] == up:  # upper piece: from the vertex to the top tangent y = 1
            assert_angle(al, phi)
            assert_angle(be, math.pi / 2)
        else:
            assert_angle(al, -math.pi / 2)
            assert_angle(be, -phi)
    # hull area: two unit discs 2.4 apart: pi + 2 * 2.4
    e1 = p.triangle_points[:, 1] - p.triangle_points[:, 0]
    e2 = p.triangle_points[:, 2] - p.triangle_points[:, 0]
    tri_area = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]).sum()
    total = math.pi * np.sum(FIG4_R ** 2) + channel_areas(p).sum() + tri_area
    assert total == pytest.approx(math.pi + 4.8, rel=1e-12)


def test_fig4_small_disc_in_gap_box():
    box = Box(-3.0, -2.0, 3.0, 2.0)
    p = full_check(FIG4_C, FIG4_R, box)
    lo, up = _check_fig4_gap(p)
    # the large pair's two channels now end at the vertices with the top and
    # bottom sides: x = 0, sqrt(1.44 + y^2) - 1 = 2 - y  =>  y = 1.26, t = 0.74
    top, bottom = 3 + 2, 3 + 0
    t_top = find_triangle(p, (0, 1, top), (0.0, 1.26))
    t_bot = find_triangle(p, (0, 1, bottom), (0.0, -1.26))
    assert p.triangle_radius[t_top] == pytest.approx(0.74, abs=1e-12)
    big = sorted(tuple(p.channel_triangles[e]) for e in range(p.n_channels) if tuple(p.channel_sites[e]) == (0, 1))
    assert big == sorted([(up, t_top), (t_bot, lo)])
    # 2 gap vertices + 2 with top/bottom + 4 corner vertices; E = V + T - 1
    assert p.n_triangles == 8 and p.n_channels == 7 + 8 - 1


def test_fig4_sample_file_box():
    """samples/fig4_bimodal.json: the gap disc's cell borders exactly the two large discs."""
    import json
    path = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "samples", "fig4_bimodal.json")
    data = json.load(open(path))
    (x0, y0), (x1, y1) = data["domain"]["box"]
    items = data["inclusions"]
    c = np.array([it["center"] for it in items], float)
    r = np.array([it["radius"] for it in items], float)
    p = full_check(c, r, Box(x0, y0, x1, y1))
    two_nb = [s for s in range(len(r)) if len(neighbours(p, s)) == 2]
    assert len(two_nb) == 1
    a, b = neighbours(p, two_nb[0])
    assert pair_counts(p)[(a, b)] == 2 and tri_sets(p)[tuple(sorted((a, b, two_nb[0])))] == 2


# --------------------------------------------------------------------------
# Co-circular sites
# --------------------------------------------------------------------------

@pytest.mark.parametrize("mode", ["hull", "box"])
def test_cocircular_square_2x2_fan_from_smallest_index(mode):
    # input order scrambled: disc 0 at (1, 1), 1 at (0, 0), 2 at (1, 0), 3 at (0, 1).
    # Around the centre (0.5, 0.5) the angles are 1: -135, 2: -45, 0: 45, 3: 135
    # degrees, so CCW from the smallest index the polygon is (0, 3, 1, 2) and its
    # fan is (0, 3, 1), (0, 1, 2); the diagonal (0, 1) is a zero-length channel.
    c = np.array([[1.0, 1.0], [0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    r = np.full(4, 0.3)
    box = Box(-0.5, -0.5, 1.5, 1.5) if mode == "box" else None
    p = full_check(c, r, box)
    assert len(p.split_sites_indptr) == 2
    assert p.split_sites.tolist() == [0, 3, 1, 2]
    tri = np.flatnonzero(p.triangle_split == 0)
    assert Counter(_rot_min(t) for t in p.triangle_sites[tri].tolist()) == Counter([(0, 3, 1), (0, 1, 2)])
    assert np.all(p.triangle_center[tri] == p.triangle_center[tri[0]])
    assert np.allclose(p.triangle_center[tri[0]], [0.5, 0.5], atol=1e-12)
    assert p.triangle_radius[tri[0]] == pytest.approx(SQ2 / 2 - 0.3, abs=1e-12)
    diag = [e for e in range(p.n_channels) if tuple(p.channel_sites[e]) == (0, 1)]
    assert len(diag) == 1 and set(p.channel_triangles[diag[0]]) == set(tri)
    if mode == "hull":
        assert p.n_triangles == 2 and p.n_channels == 5
        assert np.all(p.triangle_split == 0)
    else:
        # + (k, l, side) for each of the 4 sides' disc pairs, + 4 corner vertices
        assert p.n_triangles == 2 + 4 + 4 and np.sum(p.triangle_split >= 0) == 2


@pytest.mark.parametrize("mode", ["hull", "box"])
def test_cocircular_square_lattice_5x5(mode):
    m, r = 5, 0.3
    c, rr = square_lattice(m, r)
    box = Box(-0.5, -0.5, m - 0.5, m - 0.5) if mode == "box" else None
    p = full_check(c, rr, box)
    check_square_lattice(p, m, r, box)


@pytest.mark.parametrize("mode", ["hull", "box"])
def test_cocircular_square_lattice_10x10(mode):
    m, r = 10, 0.375  # the sample's radius: every number dyadic
    c, rr = square_lattice(m, r)
    box = Box(-0.5, -0.5, m - 0.5, m - 0.5) if mode == "box" else None
    p = build_partition(c, rr, box)
    check_structure(p, c, rr, box)
    check_square_lattice(p, m, r, box)


def test_cocircular_square_lattice_3x3_hull_minimal():
    """The smallest hull-mode lattice with three discs on one hull side."""
    m, r = 3, 0.3
    c, rr = square_lattice(m, r)
    p = full_check(c, rr, None)
    check_square_lattice(p, m, r, None)


def test_cocircular_rectangular_lattice_7x3_box_minimal():
    """The smallest failing unit lattice found (7 x 3, in a box half a spacing
    out): every cell a co-circular quadruple."""
    c = np.array([(i, j) for i in range(7) for j in range(3)], float)
    r = np.full(21, 0.3)
    box = Box(-0.5, -0.5, 6.5, 2.5)
    p = full_check(c, r, box)
    assert len(p.split_sites_indptr) - 1 == 6 * 2
    assert p.n_triangles == 2 * 12 + 2 * (6 + 2) + 4


@pytest.mark.parametrize("mode,eps", [
    pytest.param(m, e, id=f"{m}-{e:g}")
    for m, e in (("hull", 1e-13), ("hull", 1e-11), ("hull", 1e-9), ("box", 1e-13), ("box", 1e-9))])
def test_near_cocircular_square_lattice_3x3(mode, eps):
    """The 3x3 lattice with every centre moved by ~eps (normal, seed 0): the
    quadruples are co-circular only to ~eps, below or near the merge
    tolerance. Whether each is one polygon or two triangles, the result must
    be certified, and conforming to the documented channel map."""
    rng = np.random.default_rng(0)
    m, r = 3, 0.3
    c, rr = square_lattice(m, r)
    c = c + rng.normal(0.0, eps, c.shape)
    box = Box(-0.5, -0.5, m - 0.5, m - 0.5) if mode == "box" else None
    p = build_partition(c, rr, box)
    check_structure(p, c, rr, box)
    # each cell: one polygon, or two triangles 'almost' at the cell centre
    cells = np.zeros((m - 1, m - 1), int)
    for cen in p.triangle_center:
        i, j = np.floor(cen).astype(int)
        if 0 <= i < m - 1 and 0 <= j < m - 1 and np.allclose(cen, (i + 0.5, j + 0.5), atol=1e-6):
            cells[i, j] += 1
    assert np.all(cells == 2)


@pytest.mark.parametrize("slope", [(1, 1), (1, -1), (1, 2), (3, 4)])
@pytest.mark.parametrize("n", [16, 30])
def test_collinear_sloped_chain_in_a_box(n, slope):
    """Equal discs with collinear centres on a sloped line, in their box: the walks of the
    discs next to the corners, with only their nearest discs, do not close; walked again
    with a ball taken from their unfinished walk they missed neighbours (the certificate
    then failed: V - E + T = -2 at 16 discs, -44 at 30). The brute-force answer, both modes."""
    c = np.arange(n)[:, None] * np.array(slope, float) / math.hypot(*slope)
    r = np.full(n, 0.3)
    lo, hi = c.min(axis=0) - 0.4, c.max(axis=0) + 0.4
    full_check(c, r, Box(lo[0], lo[1], hi[0], hi[1]))
    full_check(c, r, None)


@pytest.mark.parametrize("delta", [0.0, 1e-12, 1e-10, 1e-9, 3e-9])
@pytest.mark.parametrize("mode", ["hull", "box"])
def test_near_cocircular_2x2_channel_map_conforms(mode, delta):
    """Four equal discs, the fourth moved up by delta: within the merge
    tolerance the two vertices become one polygon. The channel corners must
    still be the channel map at the range ends (model.py: J(alpha, 0), ...)
    and the end triangles' corners, to round-off."""
    c = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0 + delta]])
    box = Box(-0.5, -0.5, 1.5, 1.5) if mode == "box" else None
    p = build_partition(c, np.full(4, 0.3), box)
    check_structure(p, c, np.full(4, 0.3), box)


@pytest.mark.parametrize("delta", [1e-11, 1e-10, 1e-9, -1e-9])
@pytest.mark.parametrize("mode", ["hull", "box"])
def test_near_cocircular_2x3_lattice_middle_disc_moved(mode, delta):
    """Discs on the 2 x 3 lattice, the middle left one moved up by delta: its
    two cells are co-circular only to ~delta, so their vertices are ~delta apart
    and not merged. From the moved disc the next takeover after the lower
    cell's vertex is 90 degrees ahead, where two candidates' takeovers differ
    by ~delta: the walk must order them (a pseudo-angle flat at 90 degrees did
    not, and the walks never settled)."""
    c = np.array([(i, j) for j in range(3) for i in range(2)], float)
    c[2, 1] += delta
    box = Box(-0.5, -0.5, 1.5, 2.5) if mode == "box" else None
    p = build_partition(c, np.full(6, 0.3), box)
    check_structure(p, c, np.full(6, 0.3), box)  # (the oracle's own merge tolerance is 1e-7)
    assert len(p.split_sites_indptr) - 1 == 0 and np.sum(p.triangle_split >= 0) == 0
    # each cell: two triangles at its centre, to ~delta
    for cen in ((0.5, 0.5), (0.5, 1.5)):
        assert sum(np.allclose(x, cen, atol=1e-8) for x in p.triangle_center) == 2


def test_cocircular_square_lattice_3x3_rotated_hull():
    """The same lattice turned by 30 degrees: no hull side is vertical."""
    m, r = 3, 0.3
    c, rr = square_lattice(m, r)
    th = math.radians(30)
    rot = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
    p = full_check(c @ rot.T, rr, None)
    assert len(p.split_sites_indptr) - 1 == (m - 1) ** 2
    assert p.n_triangles == 2 * (m - 1) ** 2


@pytest.mark.parametrize("k", [5, 6, 8])
def test_cocircular_regular_ring(k):
    """k equal discs on a regular k-gon around an empty centre: one vertex with
    k sites (k - 2 fanned triangles, k - 3 zero-length diagonals)."""
    R, r = 1.0, 0.2
    ang = 2 * math.pi * np.arange(k) / k + 0.1
    c = R * np.stack([np.cos(ang), np.sin(ang)], 1)
    p = full_check(c, np.full(k, r), None)
    assert p.n_triangles == k - 2 and np.all(p.triangle_split == 0)
    assert p.split_sites.tolist() == list(range(k))  # input order is CCW from 0
    assert np.allclose(p.triangle_center, 0.0, atol=1e-12)
    assert np.allclose(p.triangle_radius, R - r, atol=1e-12)
    assert p.n_channels == k + (k - 3)


def test_cocircular_unequal_radii():
    """Four discs of different radii all tangent to the unit circle (centres at
    distance 1 + r): co-circular without lattice symmetry."""
    r = np.array([0.2, 0.5, 0.3, 0.4])
    ang = np.radians([0.0, 100.0, 190.0, 280.0])
    c = (1 + r)[:, None] * np.stack([np.cos(ang), np.sin(ang)], 1)
    for box in (None, Box(-3, -3, 3, 3)):
        p = full_check(c, r, box)
        assert p.split_sites.tolist() == [0, 1, 2, 3]
        tri = np.flatnonzero(p.triangle_split == 0)
        assert np.allclose(p.triangle_center[tri], 0.0, atol=1e-12)
        assert np.allclose(p.triangle_radius[tri], 1.0, atol=1e-12)


def test_cocircular_with_box_sides():
    """Box [0, 2.5] x [0, 1], one disc r 0.25 at (1.25, 0.5). The circle of
    radius 0.5 at (0.5, 0.5) touches left, bottom, top and the disc
    (|(1.25, .5) - (.5, .5)| - .25 = .5); mirrored at (2, 0.5). Sites: disc 0,
    bottom 1, right 2, top 3, left 4. Angles of the touching points around
    (0.5, 0.5): disc 0, top 90, left 180, bottom 270 -> polygon (0, 3, 4, 1);
    around (2, 0.5): disc 180, bottom 270, right 360, top 450 -> (0, 1, 2, 3).
    Then T = 4, and E = V + T - 1 = 8: disc-bottom, disc-top, 4 corners, 2
    zero-length diagonals."""
    c, r = np.array([[1.25, 0.5]]), np.array([0.25])
    p = full_check(c, r, Box(0.0, 0.0, 2.5, 1.0))
    ind, ss = p.split_sites_indptr, p.split_sites
    polys = {tuple(ss[ind[g]:ind[g + 1]].tolist()) for g in range(len(ind) - 1)}
    assert polys == {(0, 3, 4, 1), (0, 1, 2, 3)}
    assert p.n_triangles == 4 and p.n_channels == 8
    assert pair_counts(p) == Counter({(0, 1): 1, (0, 3): 1, (1, 4): 1, (3, 4): 1, (1, 2): 1, (2, 3): 1,
                                      (0, 4): 1, (0, 2): 1})
    for cen in ((0.5, 0.5), (2.0, 0.5)):
        assert sum(np.allclose(x, cen, atol=1e-12) for x in p.triangle_center) == 2


# --------------------------------------------------------------------------
# Touching sites: zero-width channels
# --------------------------------------------------------------------------

def test_touching_pair_zero_width_hull():
    # |c1 - c0| = 1.5 = 1 + 0.5: contact at (1, 0), direction 0 on disc 0
    c, r = np.array([[0.0, 0.0], [1.5, 0.0]]), np.array([1.0, 0.5])
    p = full_check(c, r, None)
    assert p.n_triangles == 0 and p.n_channels == 1
    assert p.channel_triangles.tolist() == [[-1, -1]]
    zero_width_at(p, 0, 1, 0.0, (1.0, 0.0))
    # the range: between the outer tangents, cos(theta) = (r0 - r1) / d = 1/3
    th = math.acos(1.0 / 3.0)
    al, be = p.channel_range[0]
    assert_angle(al, -th)
    assert_angle(be, th)
    # channel area = hull - discs = (r0 + r1) L - r0^2 th - r1^2 (pi - th), L = sqrt(d^2 - dr^2)
    L = math.sqrt(1.5 ** 2 - 0.25)
    want = 1.5 * L - th - 0.25 * (math.pi - th)
    assert channel_areas(p)[0] == pytest.approx(want, rel=1e-12)


def test_touching_unequal_pair_345_diagonal():
    # r 2 at the origin, r 3 at (3, 4): |d| = 5 = 2 + 3, contact (1.2, 1.6)
    c, r = np.array([[0.0, 0.0], [3.0, 4.0], [6.0, -1.0]]), np.array([2.0, 3.0, 1.0])
    for box in (None, Box(-3.0, -3.0, 8.0, 8.0)):
        p = full_check(c, r, box)
        zero_width_at(p, 0, 1, math.atan2(4.0, 3.0), (1.2, 1.6))
        assert np.all(channel_areas(p) > -1e-12)


def test_touching_three_mutually():
    # side 2, r 1: the vertex at the centroid, t = 2 / sqrt(3) - 1
    c = np.array([[0.0, 0.0], [2.0, 0.0], [1.0, SQ3]])
    r = np.ones(3)
    for box in (None, Box(-2.0, -2.0, 4.0, 4.0)):
        p = full_check(c, r, box)
        t = find_triangle(p, (0, 1, 2), (1.0, SQ3 / 3), tol=1e-12)
        assert p.triangle_radius[t] == pytest.approx(2 / SQ3 - 1, abs=1e-12)
        zero_width_at(p, 0, 1, 0.0, (1.0, 0.0))
        zero_width_at(p, 0, 2, math.pi / 3, (0.5, SQ3 / 2))
        zero_width_at(p, 1, 2, 2 * math.pi / 3, (1.5, SQ3 / 2))


def test_touching_chain_in_box():
    # five equal discs in a row, each touching the next
    c = np.array([[k, 0.0] for k in range(5)], float)
    r = np.full(5, 0.5)
    p = full_check(c, r, Box(-1.0, -1.0, 5.0, 1.0))
    for k in range(4):
        zero_width_at(p, k, k + 1, 0.0, (k + 0.5, 0.0))


def test_discs_touching_the_box():
    """Unit box; sites 0..3 discs, 4 bottom, 5 right, 6 top, 7 left.
    Disc 0 touches the left side at (0, .5); disc 1 the right and bottom sides
    (a corner); discs 2, 3 touch each other at (.5, .9) and both the top."""
    c = np.array([[0.2, 0.5], [0.85, 0.15], [0.4, 0.9], [0.6, 0.9]])
    r = np.array([0.2, 0.15, 0.1, 0.1])
    p = full_check(c, r, Box(0.0, 0.0, 1.0, 1.0))
    zero_width_at(p, 0, 7, math.pi, (0.0, 0.5))
    zero_width_at(p, 1, 5, 0.0, (1.0, 0.15))
    zero_width_at(p, 1, 4, -math.pi / 2, (0.85, 0.0))
    zero_width_at(p, 2, 3, 0.0, (0.5, 0.9))
    zero_width_at(p, 2, 6, math.pi / 2, (0.4, 1.0))
    zero_width_at(p, 3, 6, math.pi / 2, (0.6, 1.0))


def test_disc_touching_all_four_sides():
    """r 0.5 centred in the unit box: four contacts, four corner vertices on
    the diagonals (|x - c| - .5 = x_corner distance: t = (3 - 2 sqrt 2) / 2)."""
    p = full_check([[0.5, 0.5]], [0.5], Box(0.0, 0.0, 1.0, 1.0))
    assert p.n_triangles == 4 and p.n_channels == 8
    t = (3 - 2 * SQ2) / 2
    assert np.allclose(p.triangle_radius, t, atol=1e-12)
    for s, ang, pt in ((1, -math.pi / 2, (0.5, 0.0)), (2, 0.0, (1.0, 0.5)),
                       (3, math.pi / 2, (0.5, 1.0)), (4, math.pi, (0.0, 0.5))):
        zero_width_at(p, 0, s, ang, pt)


def test_touching_sample_file():
    from test_partition import read_csv_sample
    """samples/touching.csv: exact contacts between discs and with the box (see
    samples/README.md): every contact is a zero-width point of its channel."""
    c, r, box = read_csv_sample("touching.csv")
    p = full_check(c, r, box)
    n = len(r)
    contacts = 0
    for i in range(n):
        for j in range(i + 1, n):
            d = c[j] - c[i]
            if abs(math.hypot(*d) - r[i] - r[j]) <= 1e-12:
                contacts += 1
                zero_width_at(p, i, j, math.atan2(d[1], d[0]), c[i] + r[i] * d / math.hypot(*d))
        for s, (ang, gap) in enumerate(((-math.pi / 2, c[i, 1] - box.y0), (0.0, box.x1 - c[i, 0]),
                                        (math.pi / 2, box.y1 - c[i, 1]), (math.pi, c[i, 0] - box.x0))):
            if abs(gap - r[i]) <= 1e-12:
                contacts += 1
                zero_width_at(p, i, n + s, ang, c[i] + r[i] * np.array([math.cos(ang), math.sin(ang)]))
    assert contacts == 4 + 5  # README: 4 touching pairs; the box contacts of 4 discs (one in a corner)


# --------------------------------------------------------------------------
# Collinear centres
# --------------------------------------------------------------------------

def _collinear_hull(c, r):
    """No triangle (three equal discs on a line share both tangent lines: no
    finite tangent circle), N - 1 channels between neighbours, both ends open."""
    n = len(r)
    p = full_check(c, r, None)
    assert p.n_triangles == 0 and p.n_channels == n - 1
    assert np.all(p.channel_triangles == -1)
    return p


NEAR_COLLINEAR = [(o, d, m) for o in ("horizontal", "vertical") for d in (1e-12, -1e-12, 1e-10, -1e-9, 1e-8, -1e-7)
                  for m in ("hull", "box")]


@pytest.mark.parametrize("orientation,delta,mode", [
    pytest.param(o, d, m, id=f"{o}-{d:g}-{m}") for o, d, m in NEAR_COLLINEAR])
def test_nearly_collinear_three_discs(orientation, delta, mode):
    """Equal discs at (0, 0), (1, delta), (2, 0): the tangent circle on the far
    side is the centres' circumcircle shrunk by r, centre (1, (delta^2 - 1) /
    (2 delta)), t ~ 1 / (2 |delta|). Its position is lost to rounding when t
    grows like 1/delta, so for tiny delta 'no triangle' (collinear) is as right
    as one triangle; but the result must be certified and consistent."""
    c = np.array([[0.0, 0.0], [1.0, delta], [2.0, 0.0]])
    box = Box(-1.0, -1.0, 3.0, 1.0)
    if orientation == "vertical":
        c = c[:, ::-1].copy()
        box = Box(-1.0, -1.0, 1.0, 3.0)
    r = np.full(3, 0.3)
    if mode == "box":
        full_check(c, r, box)
        return
    p = build_partition(c, r, None)
    check_structure(p, c, r, None)
    assert p.n_triangles in (0, 1)
    if p.n_triangles == 1:
        y0 = (delta * delta - 1) / (2 * delta)
        want = np.array([1.0, y0]) if orientation == "horizontal" else np.array([y0, 1.0])
        R = math.hypot(1.0, y0)
        assert p.triangle_radius[0] == pytest.approx(R - 0.3, rel=1e-6)
        assert np.allclose(p.triangle_center[0], want, rtol=1e-6, atol=1e-6 * R)


NEAR_COLLINEAR_SWEEP = [s * m * 10.0 ** e for e in range(-16, -8) for m in (1, 3) for s in (1, -1)]


def _near_collinear_case(kind, delta):
    """Three (four) discs that share a tangent line of the hull to ~delta."""
    if kind == "unequal":  # r .3, .5, .3: the bottom tangent y = -0.3, the middle one off by delta
        return np.array([[0.0, 0.0], [1.0, 0.2 + delta], [2.0, 0.0]]), np.array([0.3, 0.5, 0.3])
    if kind == "rotated":  # equal discs on a line at 30 degrees, the middle one off it by delta
        u = np.array([math.cos(math.radians(30)), math.sin(math.radians(30))])
        nrm = np.array([-u[1], u[0]])
        return np.array([0.0 * u, u + delta * nrm, 2.0 * u]) + [0.25, -0.5], np.full(3, 0.3)
    if kind == "four":  # the two middle ones off by delta and 0.6 delta (no far co-circular quadruple)
        return np.array([[0.0, 0.0], [1.0, delta], [2.0, 0.6 * delta], [3.0, 0.0]]), np.full(4, 0.3)
    # the 3 x 3 lattice, the middle disc of its bottom side moved down (out) or up (in) by delta:
    # moved in, its cell is bounded (not on the hull) and has the far vertex
    c, r = square_lattice(3)
    c[3, 1] -= delta
    return c, r


@pytest.mark.parametrize("delta", NEAR_COLLINEAR_SWEEP, ids=lambda d: f"{d:g}")
@pytest.mark.parametrize("kind", ["unequal", "rotated", "four", "lattice-side"])
def test_nearly_collinear_hull_sweep(kind, delta):
    """Hull sides shared to delta = 1e-16 .. 3e-9: whether the hull takes the middle disc on
    the side (no vertex) or not (a tangent circle ~1 / delta away), the hull and the three
    walks must make the same decision (the walks take their unbounded sectors from the
    hull chain): certified, and consistent."""
    c, r = _near_collinear_case(kind, delta)
    p = build_partition(c, r, None)
    check_structure(p, c, r, None)


def test_collinear_horizontal_equal_discs_hull():
    c = np.array([[k, 0.0] for k in range(6)], float)
    p = _collinear_hull(c, np.full(6, 0.3))
    assert sorted(map(tuple, p.channel_sites.tolist())) == [(k, k + 1) for k in range(5)]


def test_collinear_vertical_equal_discs_hull():
    c = np.array([[0.0, k] for k in range(6)], float)
    p = _collinear_hull(c, np.full(6, 0.3))
    assert sorted(map(tuple, p.channel_sites.tolist())) == [(k, k + 1) for k in range(5)]


def test_collinear_vertical_three_discs_hull_minimal():
    _collinear_hull(np.array([[1.0, 0.0], [1.0, 1.0], [1.0, 2.0]]), np.full(3, 0.3))


def test_collinear_diagonal_shuffled_hull():
    rng = np.random.default_rng(3)
    perm = rng.permutation(7)
    c = np.array([[k, 2.0 * k] for k in range(7)], float)[perm]
    p = _collinear_hull(c, np.full(7, 0.4))
    order = np.argsort(perm)  # line position -> input index
    want = sorted(tuple(sorted((int(order[k]), int(order[k + 1])))) for k in range(6))
    assert sorted(map(tuple, p.channel_sites.tolist())) == want


def test_collinear_concave_radii_hull():
    # radii concave along the line: every disc sticks out of its neighbours'
    # outer tangents, so each is on the hull on both sides: no tangent circle
    c = np.array([[k, 0.0] for k in range(5)], float)
    _collinear_hull(c, np.array([0.3, 0.45, 0.5, 0.45, 0.3]))


@pytest.mark.parametrize("n", [1, 2, 5])
@pytest.mark.parametrize("vertical", [False, True])
def test_collinear_equal_discs_box(n, vertical):
    """n discs r 0.3 at (k + 1, 0.5) in [0, n + 1] x [0, 1] (or transposed).
    Vertices: (k, k+1, bottom), (k, k+1, top) for neighbours, and the two
    corner vertices at each end disc (a circle touching both long sides and an
    end side has radius 0.5 and contains the end disc: no three-side vertex).
    T = 2 (n - 1) + 4, E = V + T - 1 = 3 n + 5."""
    c = np.array([[k + 1.0, 0.5] for k in range(n)])
    box = Box(0.0, 0.0, n + 1.0, 1.0)
    if vertical:
        c = c[:, ::-1].copy()
        box = Box(0.0, 0.0, 1.0, n + 1.0)
    p = full_check(c, np.full(n, 0.3), box)
    assert p.n_triangles == 2 * (n - 1) + 4 and p.n_channels == 3 * n + 5
    bottom, right, top, left = n, n + 1, n + 2, n + 3
    long_a, long_b, end_a, end_b = (bottom, top, left, right) if not vertical else (left, right, bottom, top)
    want = Counter()
    for k in range(n - 1):
        want[tuple(sorted((k, k + 1, long_a)))] += 1
        want[tuple(sorted((k, k + 1, long_b)))] += 1
    for s in (long_a, long_b):
        want[tuple(sorted((0, end_a, s)))] += 1
        want[tuple(sorted((n - 1, end_b, s)))] += 1
    assert tri_sets(p) == want


# --------------------------------------------------------------------------
# N = 1, 2, 3
# --------------------------------------------------------------------------

def test_one_disc_hull():
    p = full_check([[0.3, -0.2]], [0.7], None)
    assert p.n_triangles == 0 and p.n_channels == 0 and p.n_sites == 1
    assert p.site_channels_indptr.tolist() == [0, 0]


def test_one_disc_centred_box():
    # by symmetry the four vertices are on the diagonals, one per corner
    p = full_check([[0.5, 0.5]], [0.2], Box(0.0, 0.0, 1.0, 1.0))
    assert tri_sets(p) == Counter([(0, 1, 4), (0, 1, 2), (0, 2, 3), (0, 3, 4)])
    # x = (a, a): a - 0 = t and sqrt(2) (0.5 - a) - 0.2 = t  =>  a = (0.5 sqrt2 - 0.2) / (1 + sqrt2)
    a = (0.5 * SQ2 - 0.2) / (1 + SQ2)
    t0 = find_triangle(p, (0, 1, 4), (a, a))
    assert p.triangle_radius[t0] == pytest.approx(a, abs=1e-12)
    assert p.n_channels == 8
    assert pair_counts(p) == Counter({(0, 1): 1, (0, 2): 1, (0, 3): 1, (0, 4): 1,
                                      (1, 2): 1, (2, 3): 1, (3, 4): 1, (1, 4): 1})


def test_one_disc_elongated_box_three_side_vertex():
    """[0, 4] x [0, 1], disc r 0.2 at (0.5, 0.5). Sites: 0 disc, 1 bottom,
    2 right, 3 top, 4 left. The circle r 0.5 at (3.5, 0.5) touches bottom,
    right, top and is empty (disc 2.8 away); (disc, bottom, top) at
    (1.2, 0.5) (|x - .5| - .2 = .5); and the two corner vertices at the left.
    The bottom-top channel runs between the two middle vertices: a rectangle
    [1.2, 3.5] x [0, 1]."""
    p = full_check([[0.5, 0.5]], [0.2], Box(0.0, 0.0, 4.0, 1.0))
    assert tri_sets(p) == Counter([(1, 2, 3), (0, 1, 3), (0, 1, 4), (0, 3, 4)])
    t3 = find_triangle(p, (1, 2, 3), (3.5, 0.5))
    tm = find_triangle(p, (0, 1, 3), (1.2, 0.5))
    assert p.triangle_radius[t3] == pytest.approx(0.5) and p.triangle_radius[tm] == pytest.approx(0.5)
    e = [k for k in range(p.n_channels) if tuple(p.channel_sites[k]) == (1, 3)]
    assert len(e) == 1
    assert set(p.channel_triangles[e[0]].tolist()) == {t3, tm}
    assert channel_areas(p)[e[0]] == pytest.approx(2.3, rel=1e-12)
    assert p.n_channels == 8


def test_two_discs_hull():
    c, r = np.array([[0.0, 0.0], [2.0, 1.0]]), np.array([0.4, 0.7])
    p = full_check(c, r, None)
    assert p.n_triangles == 0 and p.channel_sites.tolist() == [[0, 1]]
    assert p.channel_triangles.tolist() == [[-1, -1]]
    d = math.hypot(2.0, 1.0)
    th = math.acos((0.4 - 0.7) / d)  # tangent points at +-th from the direction to disc 1
    phi = math.atan2(1.0, 2.0)
    assert_angle(p.channel_range[0, 0], phi - th)
    assert_angle(p.channel_range[0, 1], phi + th)
    L = math.sqrt(d * d - 0.09)
    want = 1.1 * L - 0.16 * th - 0.49 * (math.pi - th)
    assert channel_areas(p)[0] == pytest.approx(want, rel=1e-12)


def test_two_discs_box():
    """[0, 2] x [0, 1], r .25 at (.5, .5), (1.5, .5): corner vertices of each
    disc (4), (0, 1, bottom), (0, 1, top) at x = 1; V = 6, T = 6, E = 11."""
    c, r = np.array([[0.5, 0.5], [1.5, 0.5]]), np.array([0.25, 0.25])
    p = full_check(c, r, Box(0.0, 0.0, 2.0, 1.0))
    assert p.n_triangles == 6 and p.n_channels == 11
    assert tri_sets(p)[(0, 1, 2)] == 1 and tri_sets(p)[(0, 1, 4)] == 1  # with bottom (2), top (4)
    # (1, y) with y = sqrt(.25 + (y - .5)^2) - .25: (y + .25)^2 = .25 + (y - .5)^2, 1.5 y = .4375
    y = 0.4375 / 1.5
    find_triangle(p, (0, 1, 2), (1.0, y))


def test_three_discs_equilateral_hull():
    # equal radii: the tangent circle is the circumcircle shrunk by r
    c = np.array([[0.0, 0.0], [1.0, 0.0], [0.5, SQ3 / 2]])
    p = full_check(c, np.full(3, 0.2), None)
    assert p.n_triangles == 1 and p.triangle_sites.tolist() == [[0, 1, 2]]
    assert np.allclose(p.triangle_center[0], [0.5, SQ3 / 6], atol=1e-12)
    assert p.triangle_radius[0] == pytest.approx(1 / SQ3 - 0.2, abs=1e-12)
    assert p.n_channels == 3 and np.all(np.sort(p.channel_triangles, axis=1) == [[-1, 0]] * 3)


def test_three_discs_box():
    c = np.array([[0.3, 0.3], [0.7, 0.35], [0.45, 0.7]])
    r = np.array([0.1, 0.15, 0.12])
    p = full_check(c, r, Box(0.0, 0.0, 1.0, 1.0))
    assert tri_sets(p)[(0, 1, 2)] == 1
    V = 7
    assert V - p.n_channels + p.n_triangles == 1


# --------------------------------------------------------------------------
# Transformed coordinates: offset 1e5, scale 1e-3
# --------------------------------------------------------------------------

def _combinatorics(p):
    """Triangles as CCW triples; channels as (pair, end triples), label-exact."""
    tri = [_rot_min(t) for t in p.triangle_sites.tolist()]
    ch = []
    for (a, b), ends in zip(p.channel_sites.tolist(), p.channel_triangles.tolist()):
        ch.append((a, b, tuple(tri[t] if t >= 0 else None for t in ends)))
    return Counter(tri), Counter(ch)


def _transform_cases():
    rng = np.random.default_rng(77)
    c, r = random_discs(rng, 20, 10)
    return {"random20": (c, r), "fig4": (FIG4_C / 4 + 0.5, FIG4_R / 4),
            "lattice2x2": (np.array([[0.25, 0.25], [0.75, 0.25], [0.75, 0.75], [0.25, 0.75]]), np.full(4, 0.1))}


TRANSFORM_CASES = [(kind, case, mode) for kind in ("offset1e5", "scale1e-3")
                   for case in ("random20", "fig4", "lattice2x2") for mode in ("hull", "box")]


@pytest.mark.parametrize("kind,case,mode", TRANSFORM_CASES)
def test_transformed_coordinates(kind, case, mode):
    """build_partition certifies the moved / scaled input, with the same
    combinatorics and the geometry transformed."""
    _transformed(kind, case, mode, certified=True)


@pytest.mark.parametrize("kind,case,mode", TRANSFORM_CASES)
def test_transformed_coordinates_uncertified(kind, case, mode):
    """The same, built with check=False (the partition itself, whatever its certificate says)."""
    _transformed(kind, case, mode, certified=False)


def _transformed(kind, case, mode, certified):
    c, r = _transform_cases()[case]
    box = Box(0.0, 0.0, 1.0, 1.0) if mode == "box" else None
    if kind == "offset1e5":
        off = np.array([1e5, -1e5])
        c2, r2, f = c + off, r, 1.0
        box2 = None if box is None else Box(box.x0 + off[0], box.y0 + off[1], box.x1 + off[0], box.y1 + off[1])
        # inputs are rounded to ~1e-11 at 1e5; allow the solves' amplification
        tol = 1e-9
    else:
        off, f = np.zeros(2), 1e-3
        c2, r2 = c * f, r * f
        box2 = None if box is None else Box(box.x0 * f, box.y0 * f, box.x1 * f, box.y1 * f)
        tol = 1e-12
    p = build_partition(c, r, box)
    q = build_partition(c2, r2, box2, check=certified).in_world()
    check_structure(q, c2, r2, box2, certified=certified)
    assert _combinatorics(p) == _combinatorics(q)
    # same geometry, transformed (the order of the output may follow labels only)
    kp = {(_rot_min(t), i) for i, t in enumerate(p.triangle_sites.tolist())}
    order_p = [i for _, i in sorted(kp)]
    order_q = [i for _, i in sorted((_rot_min(t), i) for i, t in enumerate(q.triangle_sites.tolist()))]
    scale = 1.0  # the untransformed inputs are of size ~1
    np.testing.assert_allclose((q.triangle_center[order_q] - off) / f, p.triangle_center[order_p], rtol=0, atol=tol * scale)
    np.testing.assert_allclose(q.triangle_radius[order_q] / f, p.triangle_radius[order_p], rtol=0, atol=tol * scale)
    cp = np.lexsort((p.channel_range[:, 0], p.channel_sites[:, 1], p.channel_sites[:, 0]))
    cq = np.lexsort((q.channel_range[:, 0], q.channel_sites[:, 1], q.channel_sites[:, 0]))
    np.testing.assert_allclose((q.channel_corners[cq] - off) / f, p.channel_corners[cp], rtol=0, atol=tol * scale)
    if kind == "scale1e-3":
        np.testing.assert_allclose(channel_areas(q) / f ** 2, channel_areas(p), rtol=0, atol=1e-12)


# --------------------------------------------------------------------------
# Radii differing 100:1
# --------------------------------------------------------------------------

def test_radii_100_to_1_ring_around_large_disc():
    """A disc r 1 at the origin and 8 discs r 0.01 on the circle of radius 1.5.
    By symmetry each vertex is (large, k, k+1) on the bisecting ray; the
    small discs' outer tangents (1.5 cos(22.5 deg) + 0.01 = 1.396 > 1 from
    the origin) keep the large disc off the hull: T = 8, E = 16 (large-small,
    and small-small hull channels)."""
    k = 8
    ang = 2 * math.pi * np.arange(k) / k
    c = np.concatenate([[[0.0, 0.0]], 1.5 * np.stack([np.cos(ang), np.sin(ang)], 1)])
    r = np.concatenate([[1.0], np.full(k, 0.01)])
    p = full_check(c, r, None)
    assert tri_sets(p) == Counter(tuple(sorted((0, 1 + j, 1 + (j + 1) % k))) for j in range(k))
    # rho - 1 = sqrt(rho^2 + 2.25 - 3 rho cos(pi/8)) - 0.01  =>  rho = 1.2699 / (3 cos(pi/8) - 1.98)
    rho = (2.25 - 0.99 ** 2) / (3 * math.cos(math.pi / 8) - 1.98)
    assert np.allclose(np.linalg.norm(p.triangle_center, axis=1), rho, atol=1e-12)
    assert np.allclose(p.triangle_radius, rho - 1, atol=1e-12)
    assert p.n_channels == 16
    assert Counter(map(tuple, np.sort(p.channel_triangles, axis=1).tolist()))[(-1, -1)] == 0
    assert neighbours(p, 0) == list(range(1, k + 1))


def test_radii_100_to_1_gap_disc():
    """Fig. 4 at 100:1: the small disc r 0.01: sqrt(1.44 + y^2) - 1 = |y| - .01
    gives |y| = (1.44 - .99^2) / 1.98."""
    c, r = FIG4_C, np.array([1.0, 1.0, 0.01])
    y = (1.44 - 0.99 ** 2) / 1.98
    for box in (None, Box(-3.0, -2.0, 3.0, 2.0)):
        p = full_check(c, r, box)
        assert tri_sets(p)[(0, 1, 2)] == 2
        find_triangle(p, (0, 1, 2), (0.0, y))
        find_triangle(p, (0, 1, 2), (0.0, -y))
        assert neighbours(p, 2) == [0, 1]


@pytest.mark.parametrize("seed", range(4))
def test_radii_100_to_1_random(seed):
    rng = np.random.default_rng(4242 + seed)
    c, r = random_discs(rng, 15, 100, fill=0.4)
    assert r.max() / r.min() == pytest.approx(100)
    full_check(c, r, None)
    full_check(c, r, Box(0.0, 0.0, 1.0, 1.0))


# --------------------------------------------------------------------------
# Hexagonal lattice: equilateral, generic (no co-circular quadruple)
# --------------------------------------------------------------------------

def hex_lattice(rows, cols, r=0.4):
    c = np.array([(i + 0.5 * (j % 2), j * SQ3 / 2) for j in range(rows) for i in range(cols)], float)
    return c, np.full(len(c), r)


@pytest.mark.parametrize("rows,mode", [(5, "hull"), (6, "hull"), (6, "box")])
def test_hexagonal_lattice_equals_delaunay_of_centres(rows, mode):
    """Equal radii: the generalized diagram is the ordinary one, so the GDP
    triangles are the centres' Delaunay triangles (unique: no four lattice
    points are co-circular); interior circles are equilateral, t = 1/sqrt3 - r."""
    c, r = hex_lattice(rows, 6)
    box = None
    if mode == "box":
        box = Box(-0.6, -0.6, 6.1, (rows - 1) * SQ3 / 2 + 0.6)
    p = build_partition(c, r, box)
    check_structure(p, c, r, box)
    assert np.all(p.triangle_split == -1) and len(p.split_sites) == 0
    n = len(r)
    disc_only = [tuple(sorted(t)) for t in p.triangle_sites.tolist() if max(t) < n]
    dt = Counter(tuple(sorted(s)) for s in Delaunay(c).simplices.tolist())
    if mode == "hull":
        assert Counter(disc_only) == dt and p.n_triangles == len(disc_only)
    else:  # the box cuts off the hull triangles whose circles reach a side
        assert set(disc_only) <= set(dt)
    # every interior lattice triangle is equilateral with side 1
    eq = np.isclose(p.triangle_radius, 1 / SQ3 - 0.4, atol=1e-12)
    assert eq.sum() == 2 * (rows - 1) * (6 - 1)  # 2 (cols - 1) equilateral per strip


def test_hexagonal_lattice_small_box_oracle():
    c, r = hex_lattice(4, 4)
    full_check(c, r, Box(-0.6, -0.6, 4.1, 3 * SQ3 / 2 + 0.6))


# --------------------------------------------------------------------------
# The split diagonals are channels of zero length, seen consistently
# --------------------------------------------------------------------------

def test_split_diagonal_channels_are_points():
    m = 4
    c, r = square_lattice(m, 0.3)
    p = build_partition(c, r, Box(-0.5, -0.5, m - 0.5, m - 0.5))
    groups = vertex_groups(p)
    tri_vertex = {t: k for k, g in enumerate(groups) for t in g["tris"]}
    _, diagonals = channel_keys(p, tri_vertex)
    assert len(diagonals) == (m - 1) ** 2
    for a, b, t0, t1, e in diagonals:
        corners = p.channel_corners[e]
        # J(alpha, 0) = J(beta, 0) on a, J(alpha, 1) = J(beta, 1) on b
        assert np.allclose(corners[0], corners[1], atol=1e-12) and np.allclose(corners[2], corners[3], atol=1e-12)
        assert abs(channel_areas(p)[e]) <= 1e-12


@pytest.mark.parametrize("delta", [d * s for d in (1e-10, 3e-10, 1e-9, 1e-8, 1e-7, 1e-6, 1e-5, 1e-3) for s in (1, -1)] + [0.0],
                         ids=lambda d: f"{d:g}")
def test_symmetric_four_discs_near_a_line(delta):
    """(0, 0), (1, delta), (2, delta), (3, 0): the two middle discs lifted together, so
    the far tangent circles of the two outer triples coincide (co-circular, ~1/delta away).
    The walks compute that centre a few ulps of ~1/delta apart (2e-10 at delta 1e-6): it
    is one vertex only if merged within ulps of its own coordinates (1e-7..1e-5 failed
    with the merge at 1e-12 of the input's size, 1e-9 failed before that)."""
    c = np.array([[0.0, 0.0], [1.0, delta], [2.0, delta], [3.0, 0.0]])
    r = np.full(4, 0.3)
    p = build_partition(c, r, None)
    check_structure(p, c, r, None)


JITTERED_SIDE_LIMIT = (
    "hull mode, a small lattice jittered by 1e-10: its side discs lie within the jitter of the "
    "hull's straight sides (far vertices ~1e10 out, near the walks' 1e-10 far-vertex filter), and "
    "the walks of the sides' discs do not settle (2 of 300 hull cases of a sweep over 2..5 square "
    "and hexagonal lattices, seeds 0..29, jitter 0..1e-3, all at 1e-10; none in box mode)")


SWEEP_EPS = (0, 1e-15, 1e-13, 1e-11, 1e-10, 1e-9, 3e-9, 1e-8, 1e-6, 1e-3)


def _jittered_lattice(seed, eps):
    """The sweep's lattice for (seed, eps): m x m, square (even seed) or hexagonal (odd),
    spacing 1, radius 0.3, every centre moved by a normal of deviation eps."""
    rng = np.random.default_rng(seed)
    for e in SWEEP_EPS:
        m = int(rng.integers(2, 6))
        hexagonal = seed % 2
        c = np.array([(i + 0.5 * (j % 2) * hexagonal, j * (SQ3 / 2 if hexagonal else 1.0))
                      for i in range(m) for j in range(m)], float)
        c += rng.normal(0.0, e, c.shape)
        if e == eps:
            return c, np.full(len(c), 0.3)
    raise ValueError(eps)


def test_hull_arc_across_direction_zero_of_its_start_disc():
    """2x2 lattice jittered by 1e-11: the right side is vertical to 9e-12, so the disc the hull
    starts on (largest x) holds the arc across direction 0. disc_hull used to close on the
    next disc instead, splitting that arc in two and giving the next disc a zero-length one;
    the walks then never settled."""
    c = np.array([[1.5634673612356316e-11, -2.0933582104707196e-11], [1.3710492931711142e-11, 1.0000000000077574],
                  [1.0000000000040798, -9.8317438623238587e-12], [0.9999999999954805, 0.99999999999790368]])
    hull = disc_hull(c, np.full(4, 0.3))
    assert sorted(hull.sites.tolist()) == [0, 1, 2, 3]  # one arc each
    p = build_partition(c, np.full(4, 0.3), None)
    check_structure(p, c, np.full(4, 0.3), None)
    assert p.n_triangles == 2


@pytest.mark.parametrize("seed,eps", [
    (16, 1e-11), (26, 1e-11), (2, 1e-9), (5, 1e-6), (9, 1e-13), (11, 1e-3), (7, 3e-9),
    (2, 1e-15), (0, 1e-11), (6, 1e-15), (14, 1e-11),
    pytest.param(13, 1e-10, marks=pytest.mark.xfail(strict=True, reason=JITTERED_SIDE_LIMIT)),
    (16, 1e-10), (24, 1e-10),
    pytest.param(20, 1e-10, marks=pytest.mark.xfail(strict=True, reason=JITTERED_SIDE_LIMIT)),
], ids=lambda v: f"{v:g}" if isinstance(v, float) else str(v))
def test_jittered_lattice_hull(seed, eps):
    """Small lattices jittered from 1e-15 to 1e-3 in hull mode, certified and consistent."""
    c, r = _jittered_lattice(seed, eps)
    p = build_partition(c, r, None)
    check_structure(p, c, r, None)
