"""Tests of the brute-force Voronoi-vertex oracle (tests/brute_force.py).

Every expected value is derived here from geometry (closed forms, symmetry,
scipy's ordinary Voronoi diagram for equal radii, Euler's formula, an
independent Newton search for tangent circles), never from the oracle's output.
"""

import itertools
import math
import os
import sys
from collections import Counter

import numpy as np
import pytest
from scipy.optimize import fsolve
from scipy.spatial import ConvexHull, Delaunay

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import brute_force as bf  # noqa: E402

SQ2 = math.sqrt(2.0)
UNIT_BOX = ((0.0, 0.0), (1.0, 1.0))


# --------------------------------------------------------------------------
# Independent helpers
# --------------------------------------------------------------------------

def distances(x, centres, radii, box=None):
    """Signed distances of x to all sites, written independently of the oracle."""
    out = [math.hypot(x[0] - c[0], x[1] - c[1]) - r for c, r in zip(centres, radii)]
    if box is not None:
        (x0, y0), (x1, y1) = box
        out += [x[1] - y0, x1 - x[0], y1 - x[1], x[0] - x0]
    return np.array(out)


def random_discs(rng, n, lo, hi, rmin, rmax, gap=0.0, tries=10000):
    """n non-overlapping discs with centres+radii inside [lo, hi]^2 (rejection)."""
    centres, radii = [], []
    for _ in range(tries):
        r = rng.uniform(rmin, rmax)
        c = rng.uniform(lo + r, hi - r, size=2)
        if all(np.hypot(*(c - c2)) >= r + r2 + gap for c2, r2 in zip(centres, radii)):
            centres.append(c)
            radii.append(r)
            if len(centres) == n:
                return np.array(centres), np.array(radii)
    raise RuntimeError("could not place discs")


def euler_excess(vertices):
    """sum over vertices of (number of sites - 2): the Voronoi graph's degree
    excess, which Euler's formula fixes (see the two tests that use it)."""
    return sum(len(v["sites"]) - 2 for v in vertices)


def hull_arcs(centres, radii, samples=2000):
    """Number of arcs of the boundary of conv(union of discs), i.e. of
    unbounded Voronoi edges, from a dense boundary sampling (generic input)."""
    ang = np.linspace(0.0, 2 * np.pi, samples, endpoint=False)
    pts = np.concatenate([c + r * np.c_[np.cos(ang), np.sin(ang)] for c, r in zip(centres, radii)])
    owner = np.repeat(np.arange(len(centres)), samples)
    seq = owner[ConvexHull(pts).vertices]  # counter-clockwise order
    return int(np.count_nonzero(seq != np.roll(seq, 1)))


def circumcentre(a, b, c):
    """Intersection of the perpendicular bisectors of ab and ac."""
    m = np.array([b - a, c - a])
    rhs = 0.5 * np.array([b @ b - a @ a, c @ c - a @ a])
    return np.linalg.solve(m, rhs)


def assert_vertex(v, sites, center, radius, tol=1e-10):
    assert v["sites"] == tuple(sites)
    np.testing.assert_allclose(v["center"], center, rtol=0, atol=tol)
    assert v["radius"] == pytest.approx(radius, abs=tol)


def by_sites(vertices):
    out = {}
    for v in vertices:
        out.setdefault(v["sites"], []).append(v)
    return out


# --------------------------------------------------------------------------
# tangent_circles
# --------------------------------------------------------------------------

def _newton_roots(triple, centres, radii, box, starts):
    """Tangent circles found by an unrelated method: fsolve on
    dist_i(x) - t = 0 from many starts; keeps converged roots with t >= 0."""
    def f(u):
        d = distances(u[:2], centres, radii, box)
        return [d[i] - u[2] for i in triple]

    found = []
    for s in starts:
        u, info, ier, _ = fsolve(f, s, full_output=True, xtol=1e-13)
        if ier == 1 and max(abs(np.array(f(u)))) < 1e-11 and u[2] >= 1e-9:
            if all(np.hypot(*(u[:2] - g[:2])) > 1e-6 for g in found):
                found.append(u)
    return found


def test_tangent_circles_residual_and_completeness_random_triples():
    rng = np.random.default_rng(12345)
    box = ((0.0, 0.0), (2.0, 1.5))
    grid = [np.array([x, y, 0.3]) for x in np.linspace(-1, 3, 6) for y in np.linspace(-1, 2.5, 6)]
    n_circles = 0
    n_two = 0
    for trial in range(40):
        centres, radii = random_discs(rng, 5, 0.0, 1.5, 0.02, 0.3)
        n = len(centres)
        if trial % 2:  # disc-disc-disc
            triple = tuple(rng.choice(n, size=3, replace=False))
            use_box = None
        else:  # any triple of the 9 sites of the box problem
            triple = tuple(rng.choice(n + 4, size=3, replace=False))
            use_box = box
        circles = bf.tangent_circles(triple, centres, radii, use_box)
        assert len(circles) <= 2
        size = max(np.ptp(np.r_[centres, [[0, 0], [2, 1.5]]], axis=0))
        for center, t in circles:
            assert t >= 0.0
            d = distances(center, centres, radii, use_box)[list(triple)]
            np.testing.assert_allclose(d, t, rtol=0, atol=1e-10 * max(t, size))
        n_circles += len(circles)
        n_two += len(circles) == 2
        # Completeness: every tangent circle an independent search finds is
        # among the oracle's.
        for u in _newton_roots(triple, centres, radii, use_box, grid):
            assert any(np.hypot(*(u[:2] - c)) < 1e-7 and abs(u[2] - t) < 1e-7
                       for c, t in circles), (triple, u, circles)
    assert n_circles > 20 and n_two > 0  # the test is not vacuous


def test_tangent_circles_translation_and_scale_invariance():
    centres = np.array([[-1.2, 0.0], [1.2, 0.0], [0.0, 0.0]])
    radii = np.array([1.0, 1.0, 0.1])
    base = sorted((tuple(c), t) for c, t in bf.tangent_circles((0, 1, 2), centres, radii))
    for shift, factor in [((1e4, -3e4), 1.0), ((0.0, 0.0), 1e-3), ((5e2, 7e2), 1e3)]:
        got = sorted((tuple(c), t) for c, t in bf.tangent_circles(
            (0, 1, 2), centres * factor + shift, radii * factor))
        assert len(got) == len(base) == 2
        for (c, t), (c0, t0) in zip(got, base):
            np.testing.assert_allclose((np.array(c) - shift) / factor, c0, atol=1e-9)
            assert t / factor == pytest.approx(t0, abs=1e-9)


def test_tangent_circles_equal_radii_is_circumcircle():
    # Equal radii: t drops out of the linear equations; one root, the
    # circumcentre of the centres, with t = circumradius - r.
    a, b, c = np.array([0.0, 0.0]), np.array([3.0, 0.0]), np.array([1.0, 2.0])
    # circumcentre: x = 1.5 (bisector of ab); |p - a| = |p - c| gives y = 0.5.
    p = np.array([1.5, 0.5])
    circles = bf.tangent_circles((0, 1, 2), [a, b, c], [0.25] * 3)
    assert len(circles) == 1
    np.testing.assert_allclose(circles[0][0], p, atol=1e-12)
    assert circles[0][1] == pytest.approx(math.hypot(1.5, 0.5) - 0.25, abs=1e-12)


def test_tangent_circles_nearly_collinear_far_root():
    # Centres (0,0), (1,0), (2,eps): circumcentre (0.5, 1/eps + eps/2).
    eps = 1e-6
    circles = bf.tangent_circles((0, 1, 2), [[0, 0], [1, 0], [2, eps]], [0.2] * 3)
    assert len(circles) == 1
    y = 1 / eps + eps / 2
    np.testing.assert_allclose(circles[0][0], [0.5, y], rtol=1e-9)
    assert circles[0][1] == pytest.approx(math.hypot(0.5, y) - 0.2, rel=1e-9)


def test_tangent_circles_degenerate_triples_return_nothing():
    # Three collinear equal discs: the bisectors are parallel.
    assert bf.tangent_circles((0, 1, 2), [[0, 0], [1, 0], [2, 0]], [0.3] * 3) == []
    # Same, rotated and shifted (rank deficiency only up to rounding).
    th = 0.7
    rot = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
    pts = np.array([[0, 0], [1, 0], [2, 0]]) @ rot.T + [3.1, -0.4]
    assert bf.tangent_circles((0, 1, 2), pts, [0.3] * 3) == []
    # Three discs internally tangent at one point (1, 0): every (s, 0), s >= 1,
    # is equidistant, a continuum without isolated solution.
    assert bf.tangent_circles((0, 1, 2), [[0, 0], [0.5, 0], [0.8, 0]], [1.0, 0.5, 0.2]) == []
    # Identical discs: the same.
    assert bf.tangent_circles((0, 1, 2), [[0, 0], [0, 0], [3, 1]], [0.4, 0.4, 0.2]) == []
    with pytest.raises(ValueError):
        bf.tangent_circles((0, 0, 1), [[0, 0], [1, 0]], [0.1, 0.1])
    with pytest.raises(IndexError):
        bf.tangent_circles((0, 1, 2), [[0, 0], [1, 0]], [0.1, 0.1])  # no box: no site 2


def test_tangent_circles_lines():
    box = ((0.0, 0.0), (3.0, 1.0))
    # bottom, right, top (sites 0, 1, 2 with no discs): t = h/2, x = x1 - h/2.
    [(c, t)] = bf.tangent_circles((0, 1, 2), np.zeros((0, 2)), [], box)
    np.testing.assert_allclose(c, [2.5, 0.5], atol=1e-14)
    assert t == pytest.approx(0.5)
    # One disc r at (cx, cy) with bottom and left: x = (t, t) and
    # (t - cx)^2 + (t - cy)^2 = (t + r)^2, i.e.
    # t^2 - 2 (cx + cy + r) t + cx^2 + cy^2 - r^2 = 0 ; both roots in the plane.
    cx, cy, r = 1.0, 0.5, 0.2
    B = cx + cy + r
    roots = sorted([B - math.sqrt(B * B - cx * cx - cy * cy + r * r),
                    B + math.sqrt(B * B - cx * cx - cy * cy + r * r)])
    circles = sorted(bf.tangent_circles((0, 1, 4), [[cx, cy]], [r], box), key=lambda ct: ct[1])
    assert len(circles) == 2
    for (c, t), t_exp in zip(circles, roots):
        assert t == pytest.approx(t_exp, abs=1e-12)
        np.testing.assert_allclose(c, [t_exp, t_exp], atol=1e-12)


# --------------------------------------------------------------------------
# brute_force_vertices: closed-form configurations
# --------------------------------------------------------------------------

def test_equilateral_triangle_one_vertex_at_centroid():
    L, r = 2.0, 0.4
    centres = np.array([[0.0, 0.0], [L, 0.0], [L / 2, L * math.sqrt(3) / 2]]) + [5.0, -7.0]
    [v] = bf.brute_force_vertices(centres, [r] * 3)
    # centroid = circumcentre, at distance L/sqrt(3) from each corner
    assert_vertex(v, (0, 1, 2), centres.mean(axis=0), L / math.sqrt(3) - r)


def test_three_collinear_equal_discs_no_vertex():
    assert bf.brute_force_vertices([[0, 0], [1, 0], [2, 0]], [0.3] * 3) == []
    assert bf.brute_force_vertices([[0, 0], [1, 1], [2, 2]], [0.3] * 3) == []


def test_paper_fig4_two_vertices_on_one_triple():
    # Two big discs r=1 at (+-1.2, 0), a small one r=0.1 at the origin.
    # By symmetry x = 0; sqrt(1.44 + y^2) - 1 = |y| - 0.1 = t gives
    # 1.44 = 1.8 |y| + 0.81, |y| = 0.35, t = 0.25.
    centres = [[-1.2, 0.0], [1.2, 0.0], [0.0, 0.0]]
    vs = bf.brute_force_vertices(centres, [1.0, 1.0, 0.1])
    assert len(vs) == 2
    assert_vertex(vs[0], (0, 1, 2), [0.0, -0.35], 0.25)
    assert_vertex(vs[1], (0, 1, 2), [0.0, 0.35], 0.25)


def test_square_lattice_cocircular_vertices_merged():
    # 3x3 lattice, spacing 1, r = 0.3: every unit cell's centre is equidistant
    # (sqrt(2)/2 - r) to its four corner discs, and no other vertex exists.
    pts = [(i, j) for i in range(3) for j in range(3)]  # index 3*i + j
    vs = bf.brute_force_vertices(pts, [0.3] * 9)
    assert len(vs) == 4
    expected = {}
    for i, j in itertools.product(range(2), range(2)):
        sites = tuple(sorted([3 * i + j, 3 * i + j + 1, 3 * (i + 1) + j, 3 * (i + 1) + j + 1]))
        expected[sites] = (i + 0.5, j + 0.5)
    for v in vs:
        assert v["sites"] in expected
        assert_vertex(v, v["sites"], expected[v["sites"]], SQ2 / 2 - 0.3)


def test_one_disc_centred_in_square_box():
    # Disc r at the centre of the unit box.  Near each corner the point
    # equidistant to the disc and the two adjacent sides lies on the diagonal,
    # e.g. (1 - t, t) at the bottom-right: sqrt(2) (1/2 - t) = t + r, so
    # t = (sqrt(2)/2 - r) / (1 + sqrt(2)).  The point equidistant to two
    # opposite sides and the disc lies outside the box (|x - 1/2| = 1/2 + r),
    # and the point of three sides is the disc's centre region (disc closer).
    r = 0.2
    t = (SQ2 / 2 - r) / (1 + SQ2)
    vs = bf.brute_force_vertices([[0.5, 0.5]], [r], box=UNIT_BOX)
    # sites: disc 0, bottom 1, right 2, top 3, left 4
    exp = {(0, 1, 2): (1 - t, t), (0, 2, 3): (1 - t, 1 - t),
           (0, 3, 4): (t, 1 - t), (0, 1, 4): (t, t)}
    assert [v["sites"] for v in vs] == sorted(exp)
    for v in vs:
        assert_vertex(v, v["sites"], exp[v["sites"]], t)


def test_one_disc_in_elongated_box():
    # Box [0,4]x[0,1], disc r=0.2 at (1, 0.5).  Left corners: x = (t, t),
    # (t-1)^2 + (t-1/2)^2 = (t+0.2)^2  ->  t^2 - 3.4 t + 1.21 = 0 (small root).
    # Bottom/top/disc: y = 1/2, t = 1/2, x = 1 + 0.7 (x = 0.3 is nearer the left
    # side).  Bottom/right/top: (3.5, 0.5), t = 1/2, disc at distance 2.3.
    box = ((0.0, 0.0), (4.0, 1.0))
    tc = (3.4 - math.sqrt(3.4 ** 2 - 4 * 1.21)) / 2
    vs = bf.brute_force_vertices([[1.0, 0.5]], [0.2], box=box)
    assert [v["sites"] for v in vs] == [(0, 1, 3), (0, 1, 4), (0, 3, 4), (1, 2, 3)]
    assert_vertex(vs[0], (0, 1, 3), (1.7, 0.5), 0.5)
    assert_vertex(vs[1], (0, 1, 4), (tc, tc), tc)
    assert_vertex(vs[2], (0, 3, 4), (tc, 1 - tc), tc)
    assert_vertex(vs[3], (1, 2, 3), (3.5, 0.5), 0.5)


def test_empty_boxes():
    # Square: the centre is equidistant (1/2) to all four sides.
    [v] = bf.brute_force_vertices(np.zeros((0, 2)), [], box=UNIT_BOX)
    assert_vertex(v, (0, 1, 2, 3), (0.5, 0.5), 0.5)
    # 2x1: the medial axis has the two vertices (1/2, 1/2) and (3/2, 1/2).
    vs = bf.brute_force_vertices(np.zeros((0, 2)), [], box=((0, 0), (2, 1)))
    assert len(vs) == 2
    assert_vertex(vs[0], (0, 1, 2), (1.5, 0.5), 0.5)
    assert_vertex(vs[1], (0, 2, 3), (0.5, 0.5), 0.5)


def test_square_lattice_in_box():
    # 3x3 lattice (spacing 1, r = 0.3) in [-0.5, 2.5]^2.  Inner cells: four
    # 4-site vertices as in the plane.  Between two neighbouring boundary discs
    # and their side, e.g. discs (0,0), (1,0) and the bottom: x = 1/2,
    # y + 1/2 = t and sqrt(1/4 + y^2) - 0.3 = t  ->  y = (0.25 - 0.64) / 1.6.
    pts = [(i, j) for i in range(3) for j in range(3)]
    box = ((-0.5, -0.5), (2.5, 2.5))
    vs = bf.brute_force_vertices(pts, [0.3] * 9, box=box)
    groups = by_sites(vs)
    four = [v for v in vs if len(v["sites"]) == 4]
    assert len(four) == 4 and all(v["radius"] == pytest.approx(SQ2 / 2 - 0.3) for v in four)
    y = (0.25 - 0.64) / 1.6
    # discs (0,0)=0 and (1,0)=3 with the bottom side (site 9)
    [v] = groups[(0, 3, 9)]
    assert_vertex(v, (0, 3, 9), (0.5, y), y + 0.5)
    edge = [v for v in vs if len(v["sites"]) == 3 and sum(s >= 9 for s in v["sites"]) == 1]
    corner = [v for v in vs if sum(s >= 9 for s in v["sites"]) == 2]
    assert len(edge) == 8 and len(corner) == 4
    assert all(v["radius"] == pytest.approx(y + 0.5) for v in edge)  # symmetry
    assert len(vs) == 16
    assert euler_excess(vs) == 2 * 9 + 2


# --------------------------------------------------------------------------
# Touching sites (gap 0)
# --------------------------------------------------------------------------

def test_three_mutually_touching_discs():
    r = 0.5  # side 1 = 2r: every pair touches
    centres = np.array([[0.0, 0.0], [1.0, 0.0], [0.5, math.sqrt(3) / 2]])
    [v] = bf.brute_force_vertices(centres, [r] * 3)
    assert_vertex(v, (0, 1, 2), centres.mean(axis=0), 1 / math.sqrt(3) - r)


def test_disc_touching_all_four_sides():
    # r = 1/2 in the unit box: same corner formula as above.
    t = (SQ2 / 2 - 0.5) / (1 + SQ2)
    vs = bf.brute_force_vertices([[0.5, 0.5]], [0.5], box=UNIT_BOX)
    assert [v["sites"] for v in vs] == [(0, 1, 2), (0, 1, 4), (0, 2, 3), (0, 3, 4)]
    for v in vs:
        assert v["radius"] == pytest.approx(t, abs=1e-12)
        assert v["center"][0] in (pytest.approx(t), pytest.approx(1 - t))


def test_touching_hexagonal_packing_matches_scipy_delaunay():
    # Equal radii: the Apollonius diagram is the ordinary Voronoi diagram of
    # the centres, so the vertices are the Delaunay circumcentres (t = R - r).
    # Touching discs: a 4x4 patch of the triangular lattice with spacing 2r.
    # (Inner triangles are equilateral; along the zigzag sides there are
    # 1-1-sqrt(3) triangles; no four centres are co-circular on an empty circle.)
    r = 0.5
    pts = np.array([[i + 0.5 * (j % 2), j * math.sqrt(3) / 2] for j in range(4) for i in range(4)])
    vs = bf.brute_force_vertices(pts, [r] * len(pts))
    exp = {tuple(sorted(s)): circumcentre(*pts[s]) for s in Delaunay(pts).simplices}
    assert sorted(exp) == [v["sites"] for v in vs]
    n_equilateral = 0
    for v in vs:
        p = exp[v["sites"]]
        R = np.hypot(*(p - pts[v["sites"][0]]))
        n_equilateral += abs(R - 1 / math.sqrt(3)) < 1e-12
        assert_vertex(v, v["sites"], p, R - r)
    assert n_equilateral >= 12


def test_touching_pairs_in_box_euler():
    # Chains of touching discs, one touching the bottom side and one the left.
    centres = np.array([[0.3, 0.2], [0.7, 0.2], [1.5, 0.9], [1.5 + 0.3 * 0.6, 0.9 + 0.3 * 0.8],
                        [0.15, 1.2]])
    radii = np.array([0.2, 0.2, 0.15, 0.15, 0.15])
    box = ((0.0, 0.0), (2.2, 1.8))
    vs = bf.brute_force_vertices(centres, radii, box=box)
    assert euler_excess(vs) == 2 * len(centres) + 2
    assert all(len(v["sites"]) == 3 for v in vs)
    _assert_empty_circles(vs, centres, radii, box)


# --------------------------------------------------------------------------
# Random inputs: invariants from independent theory
# --------------------------------------------------------------------------

def _assert_empty_circles(vs, centres, radii, box):
    scale = 3.0
    for v in vs:
        d = distances(v["center"], centres, radii, box)
        assert np.all(d >= v["radius"] - 1e-9 * scale)
        np.testing.assert_allclose(d[list(v["sites"])], v["radius"], atol=1e-9 * scale)
        assert np.count_nonzero(np.abs(d - v["radius"]) <= 1e-9 * scale) == len(v["sites"])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_box_euler_formula(seed):
    # Voronoi graph of N discs + 4 sides in a box: nodes = V vertices + 4
    # corners (degree 3), edges E + 4 box sides, faces N + 4 cells + outside.
    # Euler and degree counting give  sum_v (deg v - 2) = 2N + 2.
    rng = np.random.default_rng(seed)
    centres, radii = random_discs(rng, 8, 0.0, 2.0, 0.05, 0.35)
    vs = bf.brute_force_vertices(centres, radii, box=((0, 0), (2, 2)))
    assert all(len(v["sites"]) == 3 for v in vs)  # generic input
    assert len(vs) == 2 * 8 + 2
    _assert_empty_circles(vs, centres, radii, ((0, 0), (2, 2)))


@pytest.mark.parametrize("seed", [3, 4, 5])
def test_random_plane_euler_formula(seed):
    # In the plane with a node at infinity of degree h (the number of hull
    # arcs), Euler gives  sum_v (deg v - 2) = 2N - 2 - h.
    rng = np.random.default_rng(seed)
    centres, radii = random_discs(rng, 9, 0.0, 2.0, 0.05, 0.4)
    vs = bf.brute_force_vertices(centres, radii)
    assert euler_excess(vs) == 2 * 9 - 2 - hull_arcs(centres, radii)
    _assert_empty_circles(vs, centres, radii, None)


def test_random_equal_radii_match_scipy_delaunay():
    rng = np.random.default_rng(7)
    pts = rng.uniform(0, 3, size=(12, 2))
    r = 0.5 * min(np.hypot(*(a - b)) for a, b in itertools.combinations(pts, 2)) * 0.9
    vs = bf.brute_force_vertices(pts, [r] * 12)
    exp = {tuple(sorted(s)): circumcentre(*pts[s]) for s in Delaunay(pts).simplices}
    assert sorted(exp) == [v["sites"] for v in vs]
    for v in vs:
        p = exp[v["sites"]]
        np.testing.assert_allclose(v["center"], p, rtol=1e-9, atol=1e-9)
        assert v["radius"] == pytest.approx(np.hypot(*(p - pts[v["sites"][0]])) - r, rel=1e-9)


def test_permutation_and_determinism():
    rng = np.random.default_rng(11)
    centres, radii = random_discs(rng, 6, 0.0, 2.0, 0.05, 0.35)
    box = ((0, 0), (2, 2))
    vs = bf.brute_force_vertices(centres, radii, box=box)
    again = bf.brute_force_vertices(centres, radii, box=box)
    assert [v["sites"] for v in vs] == [v["sites"] for v in again]
    assert all(np.array_equal(a["center"], b["center"]) for a, b in zip(vs, again))
    perm = rng.permutation(6)  # new disc k is old disc perm[k]
    pv = bf.brute_force_vertices(centres[perm], radii[perm], box=box)
    relabel = {k: int(perm[k]) for k in range(6)} | {6 + s: 6 + s for s in range(4)}
    mapped = sorted((tuple(sorted(relabel[s] for s in v["sites"])), tuple(np.round(v["center"], 9)))
                    for v in pv)
    orig = sorted((v["sites"], tuple(np.round(v["center"], 9))) for v in vs)
    assert mapped == orig


def test_tight_touching_lattice_in_box():
    # 4x4 lattice of discs r = 1/2 at spacing 1 in [0,4]^2: discs touch each
    # other and the sides.  Between two boundary discs and their side, e.g.
    # discs at (1/2, 1/2), (3/2, 1/2) and the bottom: x = 1, y = t and
    # sqrt(1/4 + (y - 1/2)^2) - 1/2 = y  ->  y = 1/8.  Corners: the disc and two
    # sides, on the diagonal: sqrt(2) (1/2 - t) = t + 1/2.
    k = 4
    pts = np.array([(i + 0.5, j + 0.5) for i in range(k) for j in range(k)])
    vs = bf.brute_force_vertices(pts, [0.5] * 16, box=((0, 0), (k, k)))
    four = [v for v in vs if len(v["sites"]) == 4]
    assert len(four) == 9
    assert all(v["radius"] == pytest.approx(SQ2 / 2 - 0.5, abs=1e-12) for v in four)
    edge = [v for v in vs if len(v["sites"]) == 3 and sum(s >= 16 for s in v["sites"]) == 1]
    assert len(edge) == 12 and all(v["radius"] == pytest.approx(1 / 8, abs=1e-12) for v in edge)
    corner = [v for v in vs if sum(s >= 16 for s in v["sites"]) == 2]
    t = (SQ2 / 2 - 0.5) / (1 + SQ2)
    assert len(corner) == 4 and all(v["radius"] == pytest.approx(t, abs=1e-12) for v in corner)
    assert len(vs) == 25 and euler_excess(vs) == 2 * 16 + 2


# --------------------------------------------------------------------------
# classify_channels
# --------------------------------------------------------------------------

def _check_channel_counts(centres, radii, box, hull_ends=None):
    """Vertex degree = number of its sites; V - E + T = 1 (paper); ends at
    infinity = hull arcs (plane) or 4 corner ends (box)."""
    vs, chans = bf.classify_channels(centres, radii, box)
    ends = Counter(e for ch in chans for e in ch["ends"])
    for k, v in enumerate(vs):
        assert ends[k] == len(v["sites"]), v
    n_sites = len(centres) + (4 if box is not None else 0)
    assert n_sites - len(chans) + len(vs) == 1
    if box is not None:
        assert ends[bf.CORNER_END] == 4 and ends[bf.HULL_END] == 0
    else:
        assert ends[bf.CORNER_END] == 0
        assert ends[bf.HULL_END] == (hull_arcs(centres, radii) if hull_ends is None else hull_ends)
    return vs, chans


def test_channels_fig4_split_edge():
    # The big discs' edge is cut by the small disc's cell into two hull
    # channels; the small disc has two channels, each between the two vertices.
    vs, chans = _check_channel_counts([[-1.2, 0.0], [1.2, 0.0], [0.0, 0.0]], [1.0, 1.0, 0.1], None)
    low, up = 0, 1  # vertices sorted by centre: (0, -0.35) then (0, 0.35)
    assert vs[low]["center"][1] < 0 < vs[up]["center"][1]
    H = bf.HULL_END
    # ends ordered by the angle on the lower-index disc, counter-clockwise
    assert chans == [{"sites": (0, 1), "ends": (H, low)}, {"sites": (0, 1), "ends": (up, H)},
                     {"sites": (0, 2), "ends": (low, up)}, {"sites": (1, 2), "ends": (up, low)}]


def test_channels_one_disc_in_box():
    vs, chans = _check_channel_counts([[0.5, 0.5]], [0.2], UNIT_BOX)
    # four disc-side channels between corner vertices, four wall-wall corner
    # channels, none between opposite sides.
    assert sorted(c["sites"] for c in chans) == [(0, 1), (0, 2), (0, 3), (0, 4),
                                                 (1, 2), (1, 4), (2, 3), (3, 4)]
    for c in chans:
        if 0 not in c["sites"]:
            assert c["ends"][0] == bf.CORNER_END
            assert vs[c["ends"][1]]["sites"] == tuple(sorted((0,) + c["sites"]))


def test_channels_lattices():
    pts = [(i, j) for i in range(3) for j in range(3)]
    # plane: 12 channels (lattice edges), 8 hull ends between boundary neighbours
    vs, chans = _check_channel_counts(pts, [0.3] * 9, None, hull_ends=8)
    assert len(chans) == 12
    assert all(abs(a // 3 - b // 3) + abs(a % 3 - b % 3) == 1 for a, b in (c["sites"] for c in chans))
    _check_channel_counts(pts, [0.3] * 9, ((-0.5, -0.5), (2.5, 2.5)))


@pytest.mark.parametrize("seed", [21, 22])
def test_channels_random(seed):
    rng = np.random.default_rng(seed)
    centres, radii = random_discs(rng, 8, 0.0, 2.0, 0.05, 0.4)
    _check_channel_counts(centres, radii, None)
    _check_channel_counts(centres, radii, ((0, 0), (2, 2)))


def test_channels_detect_missing_vertex():
    centres, radii = [[0.5, 0.5]], [0.2]
    vs = bf.brute_force_vertices(centres, radii, UNIT_BOX)
    with pytest.raises(RuntimeError, match="vertex is missing"):
        bf.classify_channels(centres, radii, UNIT_BOX, vertices=vs[1:])
