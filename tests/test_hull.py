"""The convex hull of a union of discs, against closed forms and independent constructions."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from gdmesh.geometry.hull import disc_hull


def hull_area(c, r):
    c, r = np.asarray(c, float), np.asarray(r, float)
    return disc_hull(c, r).area(c, r)


def stadium_like(d, r1, r2):
    """Area of the hull of two discs, centre distance d (> |r1 - r2|): the two
    arcs (pi +- 2 alpha, sin alpha = (r1 - r2) / d) and two right trapezoids
    between the centres and the tangent points (height L, sides r1 and r2)."""
    alpha = math.asin((r1 - r2) / d)
    length = math.sqrt(d * d - (r1 - r2) ** 2)
    return 0.5 * r1**2 * (math.pi + 2 * alpha) + 0.5 * r2**2 * (math.pi - 2 * alpha) + (r1 + r2) * length


def steiner(c, r):
    """Equal radii: the hull is the centres' hull grown by r, area A + P r + pi r^2."""
    h = ConvexHull(c)
    return h.volume + h.area * r + math.pi * r * r  # in 2D, volume is the area and area the perimeter


def nonoverlapping(rng, n, rmin, rmax, size):
    c, r = [], []
    while len(r) < n:
        ci, ri = rng.uniform(-size, size, 2), rng.uniform(rmin, rmax)
        if all(math.dist(ci, cj) > ri + rj for cj, rj in zip(c, r)):
            c.append(ci)
            r.append(ri)
    return np.array(c), np.array(r)


def test_one_disc():
    assert hull_area([[3.0, -2.0]], [0.7]) == pytest.approx(math.pi * 0.49, rel=1e-14)


@pytest.mark.parametrize("d,r1,r2", [(3.0, 1.0, 1.0), (2.0, 1.0, 1.0), (5.0, 2.0, 0.5), (2.5, 0.5, 2.0),
                                     (1.0, 0.7, 0.3), (10.0, 0.01, 3.0)])
def test_two_discs_closed_form(d, r1, r2):
    # also at an angle and away from the origin, in both input orders
    u = np.array([math.cos(0.7), math.sin(0.7)])
    c = np.array([[4.0, -1.0], [4.0, -1.0] + d * u])
    want = stadium_like(d, r1, r2)
    assert hull_area(c, [r1, r2]) == pytest.approx(want, rel=1e-12)
    assert hull_area(c[::-1], [r2, r1]) == pytest.approx(want, rel=1e-12)


def test_two_equal_discs_is_a_stadium():
    assert hull_area([[0.0, 0.0], [3.0, 0.0]], [0.5, 0.5]) == pytest.approx(math.pi * 0.25 + 3.0, rel=1e-14)


@pytest.mark.parametrize("tri", [[(0, 0), (4, 0), (1, 3)], [(0, 0), (2, 0), (1, math.sqrt(3))],
                                 [(-5, 2), (-1, 2.5), (-3, 9)]])
def test_three_equal_discs_closed_form(tri):
    r = 0.4
    p = np.array(tri, float)
    a, b, c = p
    area = 0.5 * abs((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))
    perimeter = math.dist(a, b) + math.dist(b, c) + math.dist(c, a)
    want = area + perimeter * r + math.pi * r * r
    assert hull_area(p, [r] * 3) == pytest.approx(want, rel=1e-13)
    assert hull_area(p[::-1], [r] * 3) == pytest.approx(want, rel=1e-13)  # clockwise input


def test_hidden_disc_is_not_on_the_hull():
    c = np.array([[0.0, 0.0], [6.0, 0.0], [3.0, 5.0], [3.0, 1.5]])
    r = np.array([1.0, 1.0, 1.0, 0.9])
    hull = disc_hull(c, r)
    assert 3 not in hull.sites.tolist()
    assert hull.area(c, r) == pytest.approx(steiner(c[:3], 1.0), rel=1e-13)


def test_collinear_and_lattice_ties():
    # every centre on one line, and a grid where many discs share a tangent line
    line = np.array([[k, 0.0] for k in range(6)])
    assert hull_area(line, [0.5] * 6) == pytest.approx(math.pi * 0.25 + 5.0, rel=1e-13)
    grid = np.array([[i, j] for i in range(5) for j in range(4)], float)
    hull = disc_hull(grid, np.full(20, 0.5))
    assert hull.area(grid, np.full(20, 0.5)) == pytest.approx(4 * 3 + 14 * 0.5 + math.pi * 0.25, rel=1e-13)
    # every boundary disc touches a straight side: it holds an arc (of zero length unless a
    # corner), in counterclockwise order along the side (index = 4 i + j)
    ring = [16, 17, 18, 19, 15, 11, 7, 3, 2, 1, 0, 4, 8, 12]
    sites = hull.sites.tolist()
    assert len(sites) == len(ring)
    k = ring.index(sites[0])
    assert sites == ring[k:] + ring[:k]


@pytest.mark.parametrize("seed", range(6))
def test_equal_radii_random_against_steiner(seed):
    rng = np.random.default_rng(seed)
    c, _ = nonoverlapping(rng, int(rng.integers(3, 25)), 0.2, 0.2, 3.0)
    assert hull_area(c, np.full(len(c), 0.2)) == pytest.approx(steiner(c, 0.2), rel=1e-12)


@pytest.mark.parametrize("seed", range(6))
def test_unequal_radii_random_against_a_fine_polygon(seed):
    # the hull of K points on every circle lies inside the disc hull and misses at most
    # a sliver of width r (1 - cos(pi/K)) along the boundary: bracket the area
    rng = np.random.default_rng(100 + seed)
    c, r = nonoverlapping(rng, int(rng.integers(2, 15)), 0.05, 1.0, 3.0)
    k = 4096
    t = np.linspace(0, 2 * np.pi, k, endpoint=False)
    pts = (c[:, None, :] + r[:, None, None] * np.stack([np.cos(t), np.sin(t)], axis=-1)).reshape(-1, 2)
    poly = ConvexHull(pts)
    exact = hull_area(c, r)
    slack = poly.area * r.max() * (1 - math.cos(math.pi / k))
    assert poly.volume - 1e-12 <= exact <= poly.volume + slack + 1e-12


@pytest.mark.parametrize("seed", range(4))
def test_arcs_are_counterclockwise_and_joined_by_common_tangents(seed):
    rng = np.random.default_rng(200 + seed)
    c, r = nonoverlapping(rng, 12, 0.05, 1.0, 3.0)
    hull = disc_hull(c, r)
    theta = hull.theta
    assert np.all(theta[:, 1] >= theta[:, 0])
    np.testing.assert_allclose(theta[1:, 0], theta[:-1, 1], atol=1e-12)  # one normal direction at a joint
    assert theta[-1, 1] - theta[0, 0] == pytest.approx(2 * np.pi, abs=1e-12)  # the normals turn once
    p = hull.points(c, r)
    start, end = p[:, 0], np.roll(p[:, 1], 1, axis=0)  # end of the previous arc -> start of this one
    u = np.stack([np.cos(theta[:, 0]), np.sin(theta[:, 0])], axis=1)
    np.testing.assert_allclose(np.sum((start - end) * u, axis=1), 0, atol=1e-12)  # the segment is tangent
    # every disc lies on the inner side of every arc's supporting line
    for k in range(len(hull.sites)):
        for ang in theta[k]:
            n = np.array([math.cos(ang), math.sin(ang)])
            support = c[hull.sites[k]] @ n + r[hull.sites[k]]
            assert np.all(c @ n + r <= support + 1e-12)


def test_touching_discs_and_translation():
    # a touching pair (allowed input); moving the set far away keeps the area (to round-off:
    # about the origin, an offset of 1e5 once cost 7 digits)
    c = np.array([[0.0, 0.0], [2.0, 0.0], [1.0, 3.0]])
    r = np.array([1.0, 1.0, 0.5])
    a = hull_area(c, r)
    for offset in (1e5, -3e6, 1e7):  # the area is taken about the hull's own centre, not the origin
        assert hull_area(c + offset, r) == pytest.approx(a, rel=1e-12)
    assert hull_area(c * 1e-3, r * 1e-3) == pytest.approx(a * 1e-6, rel=1e-12)
    assert hull_area(c[:2], r[:2]) == pytest.approx(math.pi + 4.0, rel=1e-14)


@pytest.mark.parametrize("layout", ["uniform", "polydisperse", "lattice", "collinear", "circle", "offset 1e5",
                                    "few", "at the slack"])
def test_hull_candidates_are_those_of_the_depth_over_every_disc(layout):
    """hull_candidates computes depths only near the polygon of the extreme centres; the result
    must be that of every disc's depth in the centres' hull (within r_i - r_min of its boundary)."""
    from gdmesh.geometry.hull import hull_candidates

    rng = np.random.default_rng(5)
    if layout == "uniform":
        c, r = rng.uniform(0, 1, (5000, 2)), np.full(5000, 1e-3)
    elif layout == "polydisperse":
        c, r = rng.uniform(0, 1, (5000, 2)), np.exp(rng.uniform(np.log(1e-4), np.log(1e-2), 5000))
    elif layout == "lattice":  # many centres on each straight side
        g = np.stack(np.meshgrid(np.arange(60.0), np.arange(60.0)), -1).reshape(-1, 2)
        c, r = g, rng.uniform(0.1, 0.4, len(g))
    elif layout == "collinear":
        c, r = np.stack([np.linspace(0, 1, 50), np.zeros(50)], 1), rng.uniform(0.001, 0.005, 50)
    elif layout == "circle":  # every centre on the hull
        a = np.linspace(0, 2 * np.pi, 400, endpoint=False)
        c, r = np.stack([np.cos(a), np.sin(a)], 1), rng.uniform(0.001, 0.005, 400)
    elif layout == "offset 1e5":
        c, r = rng.uniform(0, 1, (3000, 2)) + 1e5, rng.uniform(1e-4, 3e-3, 3000)
    elif layout == "at the slack":  # a square's corners (its 8 extreme centres), then centres whose
        # depth is their slack (r - r_min) +- 1e-7: kept or not by the filter's own margin
        t = rng.uniform(0.1, 0.9, 200)
        depth = rng.uniform(0.01, 0.05, 200) + rng.choice([-1e-7, 1e-7], 200)
        side = rng.integers(0, 4, 200)
        inner = np.stack([np.choose(side, [t, 1 - depth, 1 - t, depth]),
                          np.choose(side, [depth, t, 1 - depth, 1 - t])], 1)
        c = np.concatenate([[[0, 0], [1, 0], [1, 1], [0, 1]], inner, rng.uniform(0.3, 0.7, (100, 2))])
        r = np.concatenate([np.full(4, 1e-3), 1e-3 + depth + rng.choice([-1e-7, 1e-7], 200), np.full(100, 1e-3)])
    else:
        c, r = rng.uniform(0, 1, (5, 2)), rng.uniform(0.01, 0.02, 5)
    try:
        hull = ConvexHull(c)
    except Exception:  # collinear: every disc may count
        want = np.arange(len(r))
    else:
        depth = (-hull.equations[:, 2][None, :] - c @ hull.equations[:, :2].T).min(axis=1)
        want = np.flatnonzero(depth <= r - r.min() + 1e-9 * (r.max() + np.abs(c).max()))
    got = hull_candidates(c, r)
    assert np.array_equal(got, want)
    assert len(want) < len(r) or layout in ("collinear", "circle", "few")
    if layout == "at the slack":
        assert 50 < np.isin(np.arange(4, 204), want).sum() < 150  # both sides of the threshold
