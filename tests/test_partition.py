"""Tests of the exact generalized Delaunay partition (gdmesh.partition).

Expected values come from the independent brute-force oracle
(tests/brute_force.py: every triple of sites, every tangent circle, every
bisector piece), from closed-form geometry written here, or from invariants
(Euler, areas, empty circles, conformity of the element boundaries) checked
with code that does not call the package's own checks. The package is used
only for ``build_partition``, its output arrays, and the documented channel
map ``gdmesh.geometry.bisector.channel_points``.

The helpers below (``check_structure``, ``match_oracle``, ...) are shared with
tests/test_partition_degenerate.py.
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
import time
from collections import Counter

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import ConvexHull, Delaunay, cKDTree

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import brute_force as bf  # noqa: E402

from gdmesh.geometry.bisector import channel_points  # noqa: E402
from gdmesh.inclusions.model import Box  # noqa: E402
from gdmesh.io.partition_io import ARRAYS  # noqa: E402
from gdmesh.partition.build import build_partition  # noqa: E402
from gdmesh.partition.certificate import channel_areas, triangle_areas  # noqa: E402

SAMPLES = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "samples")
TWO_PI = 2.0 * math.pi
SIDE_NORMALS = np.array([[0.0, 1.0], [-1.0, 0.0], [0.0, -1.0], [1.0, 0.0]])  # bottom, right, top, left


# --------------------------------------------------------------------------
# Input generators
# --------------------------------------------------------------------------

def random_discs(rng, n, ratio, lo=0.0, hi=1.0, fill=0.3, gap=0.0, tries=200000):
    """n non-overlapping discs inside [lo, hi]^2, radii log-uniform over a
    ``ratio``:1 range (rejection sampling, largest first, returned shuffled)."""
    L = hi - lo
    rmax = L * math.sqrt(fill / (math.pi * n)) * 1.2
    rmax = min(rmax, 0.3 * L)
    rmin = rmax / ratio
    radii = np.sort(np.exp(rng.uniform(math.log(rmin), math.log(rmax), n)))[::-1]
    if n >= 2:  # make the spread exactly ratio:1
        radii[0], radii[-1] = rmax, rmin
    centres = []
    k = 0
    for _ in range(tries):
        r = radii[k]
        c = rng.uniform(lo + r, hi - r, size=2)
        if all(math.hypot(*(c - c2)) >= r + radii[j] + gap for j, c2 in enumerate(centres)):
            centres.append(c)
            k += 1
            if k == n:
                perm = rng.permutation(n)
                return np.array(centres)[perm], radii[perm].copy()
    raise RuntimeError("could not place the discs")


def rsa_discs(rng, n, ratio, L=1.0, fill=0.45, max_rounds=200):
    """n random non-overlapping discs in [0, L]^2, radii uniform over a
    ratio:1 range: random sequential addition in vectorized batches (a batch
    candidate is dropped if it overlaps an accepted disc or an earlier
    candidate of its batch). ``fill`` sets the radii (the accepted area
    fraction ends up lower, ~0.75 fill)."""
    q = 1.0 / ratio
    rmax = math.sqrt(fill * L * L / (n * math.pi * (1 + q + q * q) / 3))
    C, R = np.zeros((0, 2)), np.zeros(0)
    for _ in range(max_rounds):
        need = n - len(R)
        if need <= 0:
            break
        m = max(4 * need, 64)
        r = rng.uniform(rmax * q, rmax, m)
        c = rng.uniform(0.0, 1.0, (m, 2)) * (L - 2 * r[:, None]) + r[:, None]
        ok = np.ones(m, bool)
        tree = cKDTree(c)
        if len(R):
            dm = tree.sparse_distance_matrix(cKDTree(C), 2 * rmax, output_type="ndarray")
            bad = dm["v"] < r[dm["i"]] + R[dm["j"]]
            ok[dm["i"][bad]] = False
        pr = tree.query_pairs(2 * rmax, output_type="ndarray")
        if len(pr):
            d = np.linalg.norm(c[pr[:, 0]] - c[pr[:, 1]], axis=1)
            ok[pr[d < r[pr[:, 0]] + r[pr[:, 1]]].max(axis=1)] = False
        idx = np.flatnonzero(ok)[:need]
        C, R = np.concatenate([C, c[idx]]), np.concatenate([R, r[idx]])
    if len(R) < n:
        raise RuntimeError(f"rsa: placed {len(R)} of {n}")
    return C, R


def jittered_lattice(rng, m, L=1.0):
    """m x m lattice cells of [0, L]^2, a centre jittered by 15 % of the cell
    in each, radii uniform in 5 %..35 % of the cell (never overlapping)."""
    h = L / m
    g = (np.stack(np.meshgrid(np.arange(m), np.arange(m), indexing="ij"), -1).reshape(-1, 2) + 0.5) * h
    c = g + rng.uniform(-0.15 * h, 0.15 * h, g.shape)
    r = rng.uniform(0.05 * h, 0.35 * h, len(g))
    return c, r


def read_csv_sample(name):
    """centres, radii and the Box of a samples/*.csv file ("# box: x0,y0,x1,y1" line)."""
    path = os.path.join(SAMPLES, name)
    with open(path) as fh:
        first = fh.readline()
    assert first.startswith("# box:"), first
    box = Box(*(float(v) for v in first.split(":", 1)[1].split(",")))
    data = np.loadtxt(path, delimiter=",", comments="#", skiprows=2, usecols=(0, 1, 2))
    return data[:, :2].copy(), data[:, 2].copy(), box


def bbox(box):
    """gdmesh Box -> the oracle's ((x0, y0), (x1, y1))."""
    return None if box is None else ((box.x0, box.y0), (box.x1, box.y1))


# --------------------------------------------------------------------------
# Independent geometry
# --------------------------------------------------------------------------

def side_offsets(box):
    return np.array([box.y0, -box.x1, -box.y1, box.x0])


def input_scale(centres, radii, box):
    lo = (centres - radii[:, None]).min(axis=0)
    hi = (centres + radii[:, None]).max(axis=0)
    s = float(np.max(hi - lo))
    if box is not None:
        s = max(s, box.x1 - box.x0, box.y1 - box.y0)
    return s


def site_distance(x, site, centres, radii, box):
    """Signed distance from points x (..., 2) to sites (...)."""
    x = np.asarray(x, float)
    shape = np.broadcast_shapes(x.shape[:-1], np.shape(site))
    x = np.broadcast_to(x, shape + (2,))
    site = np.broadcast_to(np.asarray(site), shape)
    n = len(radii)
    di = np.where(site < n, site, 0)
    d = np.linalg.norm(x - centres[di], axis=-1) - radii[di]
    if box is not None:
        wi = np.where(site < n, 0, site - n)
        wall = np.einsum("...k,...k->...", x, SIDE_NORMALS[wi]) - side_offsets(box)[wi]
        d = np.where(site < n, d, wall)
    return d


def nearest_site_distance(x, centres, radii, box, tree=None, reach=None):
    """min over all sites of the distance from each point x (M, 2), exactly
    (KD-tree over the discs: every disc that could be nearer is checked)."""
    x = np.atleast_2d(x)
    m = len(x)
    n = len(radii)
    out = np.full(m, np.inf)
    if n:
        tree = tree or cKDTree(centres)
        rmax = radii.max()
        k = min(n, 16)
        d, idx = tree.query(x, k=k)
        d, idx = d.reshape(m, k), idx.reshape(m, k)
        out = (d - radii[idx]).min(axis=1)
        if k < n:  # a disc beyond the k-th centre is nearer only if d_k - rmax < best
            unsure = np.flatnonzero(d[:, -1] - rmax < out)
            if len(unsure):
                near = tree.query_ball_point(x[unsure], out[unsure] + rmax)
                for row, members in zip(unsure, near):
                    mm = np.asarray(members, int)
                    out[row] = min(out[row], np.min(np.linalg.norm(centres[mm] - x[row], axis=1) - radii[mm]))
    if box is not None:
        out = np.minimum(out, (x @ SIDE_NORMALS.T - side_offsets(box)).min(axis=1))
    return out


def disc_hull_area(centres, radii):
    """Area of conv(union of discs), exactly, without the package's hull code.

    The cyclic sequence of hull discs is seeded from the convex hull of
    sampled boundary points and then repaired until every outer tangent of two
    consecutive hull discs supports all discs; the area is the boundary
    integral of (x dy - y dx) / 2 over the arcs and tangent segments.
    """
    n = len(radii)
    if n == 1:
        return math.pi * radii[0] ** 2
    # a disc extreme in direction u has c.u + r >= max_k c_k.u + r_min: its
    # centre is within r - r_min of the boundary of the centres' hull
    cand = np.arange(n)
    if n > 3:
        try:
            ch = ConvexHull(centres)
            depth = (-ch.equations[:, 2][None, :] - centres @ ch.equations[:, :2].T).min(axis=1)
            cand = np.flatnonzero(depth <= radii - radii.min() + 1e-9 * (1 + np.abs(centres).max()))
        except Exception:  # collinear centres
            pass
    ang = np.linspace(0.0, TWO_PI, 256, endpoint=False)
    pts = (centres[cand, None, :] + radii[cand, None, None] * np.stack([np.cos(ang), np.sin(ang)], -1)).reshape(-1, 2)
    owner = np.repeat(cand, len(ang))
    seq = list(owner[ConvexHull(pts).vertices])  # counterclockwise
    seq = [s for k, s in enumerate(seq) if s != seq[k - 1]] or seq[:1]

    def tangent(a, b):
        """Outward normal angle of the outer tangent from disc a to disc b (CCW)."""
        d = centres[b] - centres[a]
        w = math.acos(max(-1.0, min(1.0, (radii[a] - radii[b]) / math.hypot(*d))))
        return math.atan2(d[1], d[0]) - w

    scale = input_scale(centres, radii, None)
    for _ in range(4 * n + 8):
        worst, where = 1e-13 * scale, None
        for k in range(len(seq)):
            a, b = seq[k], seq[(k + 1) % len(seq)]
            if a == b:
                continue
            th = tangent(a, b)
            u = np.array([math.cos(th), math.sin(th)])
            excess = centres @ u + radii - (centres[a] @ u + radii[a])
            j = int(np.argmax(excess))
            if excess[j] > worst and j not in (a, b):
                worst, where = excess[j], (k, j)
        if where is None:
            break
        seq.insert(where[0] + 1, where[1])
    else:
        raise RuntimeError("hull repair did not converge")
    if len(seq) == 1:
        return math.pi * radii[seq[0]] ** 2
    h = len(seq)
    th_out = [tangent(seq[k], seq[(k + 1) % h]) for k in range(h)]
    area2 = 0.0
    for k in range(h):
        a = seq[k]
        c, r = centres[a], radii[a]
        t0, t1 = th_out[k - 1], th_out[k]  # arc of a from the incoming to the outgoing tangent
        delta = (t1 - t0 + 1e-9) % TWO_PI - 1e-9
        delta = max(delta, 0.0)
        t1 = t0 + delta
        area2 += r * r * delta + r * c[0] * (math.sin(t1) - math.sin(t0)) - r * c[1] * (math.cos(t1) - math.cos(t0))
        b = seq[(k + 1) % h]
        u = np.array([math.cos(th_out[k]), math.sin(th_out[k])])
        p, q = c + r * u, centres[b] + radii[b] * u
        area2 += p[0] * q[1] - p[1] * q[0]
    return 0.5 * area2


def bisector_x(s, a, b, centres, radii, box):
    """The bisector point of sites a, b whose foot on a has parameter s (gdp.md
    formulas, written here independently). Returns x (M, 2); inf where the
    bisector point is at infinity."""
    s = np.asarray(s, float)
    a = np.broadcast_to(a, s.shape)
    b = np.broadcast_to(b, s.shape)
    n = len(radii)
    out = np.full(s.shape + (2,), np.inf)
    for k in range(s.size):
        sk, ak, bk = float(s.flat[k]), int(a.flat[k]), int(b.flat[k])
        if ak < n:
            u = np.array([math.cos(sk), math.sin(sk)])
            ca, ra = centres[ak], radii[ak]
            if bk < n:
                d = ca - centres[bk]
                dr = radii[bk] - ra
                num, den = d @ d - dr * dr, 2.0 * (dr - d @ u)
            else:
                nb, ob = SIDE_NORMALS[bk - n], side_offsets(box)[bk - n]
                num, den = nb @ ca - ob + ra, 1.0 - nb @ u
            if den > 1e-15 * abs(num):
                out.flat[2 * k:2 * k + 2] = ca + num / den * u
        else:
            na, oa = SIDE_NORMALS[ak - n], side_offsets(box)[ak - n]
            nb, ob = SIDE_NORMALS[bk - n], side_offsets(box)[bk - n]
            tau = np.array([-na[1], na[0]])
            foot = sk * tau + oa * na
            t = (nb @ foot - ob) / (1.0 - na @ nb)
            out.flat[2 * k:2 * k + 2] = foot + t * na
    return out


def translated(p, o):
    """The partition moved by -o (a copy): areas are then integrated near the
    origin, whatever the input's position."""
    o = np.asarray(o, float)
    s = p.sites
    box = None if s.box is None else Box(s.box.x0 - o[0], s.box.y0 - o[1], s.box.x1 - o[0], s.box.y1 - o[1])
    sites = dataclasses.replace(s, centres=s.centres - o, offsets=s.offsets - s.normals @ o, box=box)
    rng = p.channel_range.copy()
    n = s.n_discs
    side = np.flatnonzero(p.channel_sites[:, 0] >= n)
    if len(side):  # the side parameter is tau.p
        nrm = s.normals[p.channel_sites[side, 0] - n]
        tau = np.stack([-nrm[:, 1], nrm[:, 0]], 1)
        rng[side] -= (tau @ o)[:, None]
    return dataclasses.replace(p, sites=sites, triangle_points=p.triangle_points - o,
                               triangle_center=p.triangle_center - o, channel_corners=p.channel_corners - o,
                               channel_range=rng)


# --------------------------------------------------------------------------
# Structural checks of a partition (independent of its certificate)
# --------------------------------------------------------------------------

def check_structure(p, centres, radii, box, interior_samples=3, tol=1e-9, certified=True):
    """Every invariant of the output arrays that geometry fixes; returns a
    dict of measured worst errors (for reports).

    tol is the relative tolerance (of the input size) for the vertex and
    emptiness checks; on-site and conformity checks are to 1e-12 of the
    coordinates' magnitude. Areas are integrated about the input's corner.
    certified: the partition's own certificate must say ok.
    """
    p = p.in_world()  # (checked against the input as given)
    centres = np.asarray(centres, float).reshape(-1, 2)
    radii = np.asarray(radii, float)
    n = len(radii)
    V = n + (4 if box is not None else 0)
    T, E = len(p.triangle_sites), len(p.channel_sites)
    scale = input_scale(centres, radii, box)
    mag = max(scale, float(np.abs(centres).max()) if n else 0.0,
              0.0 if box is None else max(abs(box.x0), abs(box.x1), abs(box.y0), abs(box.y1)))
    on_tol = 1e-12 * mag  # a point computed from coordinates of size mag
    report = {}
    if certified:
        assert p.certificate.get("ok") is True, p.certificate
    assert p.n_sites == V

    # shapes
    assert p.triangle_sites.shape == (T, 3) and p.triangle_points.shape == (T, 3, 2)
    assert p.triangle_center.shape == (T, 2) and p.triangle_radius.shape == (T,)
    assert p.triangle_split.shape == (T,) and p.triangle_channels.shape == (T, 3)
    assert p.channel_triangles.shape == (E, 2) and p.channel_range.shape == (E, 2)
    assert p.channel_corners.shape == (E, 4, 2)
    ts, tc, ct, cs = p.triangle_sites, p.triangle_channels, p.channel_triangles, p.channel_sites
    if T:
        assert ts.min() >= 0 and ts.max() < V
        assert np.all((ts[:, 0] != ts[:, 1]) & (ts[:, 1] != ts[:, 2]) & (ts[:, 0] != ts[:, 2]))
    if E:
        assert cs.min() >= 0 and cs.max() < V and np.all(cs[:, 0] != cs[:, 1])
        assert ct.min() >= -1 and ct.max() < T

    # Euler: V - E + T = 1, 3T + h = 2E (h open ends: hull ends or box corners)
    h = int(np.sum(ct < 0))
    assert V - E + T == 1, (V, E, T)
    assert 3 * T + h == 2 * E, (T, h, E)
    if box is not None:
        assert h == 4, "a box has exactly four corner ends"

    # channel a is a disc unless both sites are box sides; ranges ordered
    both_sides = (cs[:, 0] >= n) & (cs[:, 1] >= n)
    assert np.all((cs[:, 0] < n) | both_sides)
    assert np.all(p.channel_range[:, 1] >= p.channel_range[:, 0])
    if E:
        assert np.all(ct[both_sides].min(axis=1) >= -1)
        # a corner end only on two adjacent sides; a disc channel opens only on the hull
        if box is not None:
            assert not np.any(ct[~both_sides] < 0), "a disc channel with an open end in a box"
            corner = ct.min(axis=1) < 0
            ab = cs[corner] - n
            assert np.all((ab[:, 0] - ab[:, 1]) % 2 == 1), "corner channel between opposite sides"

    # triangles <-> channels: every side is one end of exactly one channel
    if T:
        assert np.all(tc >= 0), "a triangle side with no channel"
        t_idx = np.repeat(np.arange(T), 3)
        k_idx = np.tile(np.arange(3), T)
        e = tc[t_idx, k_idx]
        side = np.sort(np.stack([ts[t_idx, k_idx], ts[t_idx, (k_idx + 1) % 3]], 1), axis=1)
        assert np.array_equal(side, np.sort(cs[e], axis=1)), "triangle_channels names a channel of other sites"
        assert np.all((ct[e, 0] == t_idx) | (ct[e, 1] == t_idx)), "a channel does not end at the triangle naming it"
        ee, kk = np.nonzero(ct >= 0)
        from_tri = np.sort(t_idx * E + e)
        from_ch = np.sort(ct[ee, kk] * E + ee)
        assert np.array_equal(from_tri, from_ch), "channel ends and triangle sides disagree"

    # site -> channels CSR
    ind, sc = p.site_channels_indptr, p.site_channels
    assert len(ind) == V + 1 and ind[0] == 0 and ind[-1] == len(sc) == 2 * E
    assert np.all(np.diff(ind) >= 0)
    owner = np.repeat(np.arange(V), np.diff(ind))
    got = np.lexsort((sc, owner))
    want_owner = np.concatenate([cs[:, 0], cs[:, 1]])
    want_ch = np.concatenate([np.arange(E), np.arange(E)])
    want = np.lexsort((want_ch, want_owner))
    assert np.array_equal(owner[got], want_owner[want]) and np.array_equal(sc[got], want_ch[want]), \
        "site_channels does not list each site's channels"

    # triangles: the tangent circle, its touching points, emptiness, orientation
    cen, rad, pts = p.triangle_center, p.triangle_radius, p.triangle_points
    if T:
        assert np.all(rad >= -tol * scale)
        # a far circle (t ~ 1e8 on near-collinear hulls) is not representable closer than the ulp of its centre
        slack = (tol * scale + 8 * np.spacing(np.abs(cen).max(axis=1) + rad))[:, None]
        d3 = site_distance(cen[:, None, :], ts, centres, radii, box)
        err_t = float(np.max(np.abs(d3 - rad[:, None]) / slack))
        assert err_t <= 1, f"triangle circle does not touch its sites ({err_t:.3g} of the tolerance)"
        on = np.abs(site_distance(pts, ts, centres, radii, box))
        assert on.max() <= on_tol, f"a triangle corner is off its site by {on.max():.3g}"
        assert np.all(np.abs(np.linalg.norm(pts - cen[:, None, :], axis=-1) - rad[:, None]) <= slack)
        nearest = nearest_site_distance(cen, centres, radii, box)
        viol = float(np.max(rad - nearest)) / scale
        report["empty_violation"] = viol
        assert np.all(rad - nearest <= slack[:, 0]), f"a site enters a triangle's circle by {viol:.3g} of the input size"
        # counterclockwise: the sites in increasing angle around the circle
        u = pts - cen[:, None, :]
        ang = np.arctan2(u[..., 1], u[..., 0])
        turn = np.mod(np.roll(ang, -1, axis=1) - ang, TWO_PI).sum(axis=1)
        assert np.allclose(turn, TWO_PI, atol=1e-6), "triangle sites not counterclockwise"
        assert np.all(triangle_areas(p) >= -on_tol * scale)

    # co-circular splits
    check_splits(p, centres, radii, box)

    # channels: corners = the channel map at the range ends, on their sites
    if E:
        a, b = cs[:, 0], cs[:, 1]
        al, be = p.channel_range[:, 0], p.channel_range[:, 1]
        A0, A1, B1, B0 = (p.channel_corners[:, k] for k in range(4))
        pa0, pb0 = channel_points(p.sites, a, b, al)
        pa1, pb1 = channel_points(p.sites, a, b, be)
        for got, want in ((A0, pa0), (A1, pa1), (B1, pb1), (B0, pb0)):
            assert np.max(np.abs(got - want)) <= on_tol
        on_a = np.abs(site_distance(np.stack([A0, A1], 1), a[:, None], centres, radii, box)).max()
        on_b = np.abs(site_distance(np.stack([B0, B1], 1), b[:, None], centres, radii, box)).max()
        report["corner_on_site"] = float(max(on_a, on_b)) / mag
        assert max(on_a, on_b) <= on_tol, f"a channel corner is off its site by {max(on_a, on_b):.3g}"
        # conformity of the ends: corners = the end triangles' touching points
        worst = 0.0
        for end, (ca_, cb_) in ((0, (A0, B0)), (1, (A1, B1))):
            ee = np.flatnonzero(ct[:, end] >= 0)
            t = ct[ee, end]
            ka = np.argmax(ts[t] == a[ee, None], axis=1)
            kb = np.argmax(ts[t] == b[ee, None], axis=1)
            assert np.all(ts[t, ka] == a[ee]) and np.all(ts[t, kb] == b[ee])
            worst = max(worst, float(np.max(np.abs(pts[t, ka] - ca_[ee]), initial=0)),
                        float(np.max(np.abs(pts[t, kb] - cb_[ee]), initial=0)))
        report["end_conformity"] = worst / mag
        assert worst <= on_tol, f"a channel end is off its triangle's corner by {worst:.3g}"
        # open ends: the outer common tangent (hull) or the box corner
        for end, (ca_, cb_) in ((0, (A0, B0)), (1, (A1, B1))):
            ee = np.flatnonzero(ct[:, end] < 0)
            for e_ in ee:
                if box is None:
                    ua = (ca_[e_] - centres[a[e_]]) / radii[a[e_]]
                    ub = (cb_[e_] - centres[b[e_]]) / radii[b[e_]]
                    assert np.max(np.abs(ua - ub)) <= 1e-9, "hull end is not an outer common tangent"
                    support = centres @ ua + radii - ca_[e_] @ ua
                    assert support.max() <= tol * scale, "hull end tangent does not support all discs"
                else:
                    assert np.max(np.abs(ca_[e_] - cb_[e_])) <= on_tol, "corner end is not a point"
                    cx = [box.x0, box.x1]
                    cy = [box.y0, box.y1]
                    assert min(abs(ca_[e_][0] - x) for x in cx) <= on_tol
                    assert min(abs(ca_[e_][1] - y) for y in cy) <= on_tol
        # interior of each channel: its bisector points are Voronoi points of a and b
        if interior_samples:
            fr = (np.arange(interior_samples) + 0.5) / interior_samples
            S = al[:, None] + (be - al)[:, None] * fr[None, :]
            X = bisector_x(S, a[:, None], b[:, None], centres, radii, box)
            finite = np.all(np.isfinite(X), axis=-1)
            da = site_distance(X, np.broadcast_to(a[:, None], S.shape), centres, radii, box)
            db = site_distance(X, np.broadcast_to(b[:, None], S.shape), centres, radii, box)
            loc = tol * (scale + np.abs(da))
            assert np.all(np.abs(da - db)[finite] <= loc[finite]), "bisector formula disagrees"
            near = nearest_site_distance(X[finite], centres, radii, box)
            assert np.all(near >= da[finite] - loc[finite]), "a channel's interior is not on the Voronoi edge"
            pa, pb = channel_points(p.sites, np.broadcast_to(a[:, None], S.shape),
                                    np.broadcast_to(b[:, None], S.shape), S)
            on_a = np.abs(site_distance(pa, np.broadcast_to(a[:, None], S.shape), centres, radii, box))
            on_b = np.abs(site_distance(pb, np.broadcast_to(b[:, None], S.shape), centres, radii, box))
            assert max(on_a.max(), on_b.max()) <= on_tol

    # areas: discs + triangles + channels = the domain
    origin = (centres - radii[:, None]).min(axis=0) if box is None else np.array([box.x0, box.y0])
    dom = (box.x1 - box.x0) * (box.y1 - box.y0) if box is not None else disc_hull_area(centres - origin, radii)
    local = translated(p, origin)
    ch_area = channel_areas(local)
    total = math.pi * float(np.sum(radii ** 2)) + float(triangle_areas(local).sum()) + float(ch_area.sum())
    report["area_rel_error"] = abs(total - dom) / dom
    assert total == pytest.approx(dom, rel=1e-9, abs=0), (total, dom)
    assert np.all(ch_area > -1e-12 * scale * scale), ch_area.min()
    return report


def check_splits(p, centres, radii, box):
    """Co-circular polygons: fanned from their smallest site, listed CCW,
    triangle_split marking exactly their triangles, one centre per polygon."""
    ind, ss = p.split_sites_indptr, p.split_sites
    K = len(ind) - 1
    split = p.triangle_split
    assert ind[0] == 0 and ind[-1] == len(ss)
    assert np.all((split >= -1) & (split < K))
    if K:
        assert sorted(set(split[split >= 0].tolist())) == list(range(K)), "a polygon with no triangle"
    for g in range(K):
        poly = ss[ind[g]:ind[g + 1]]
        k = len(poly)
        assert k >= 4 and len(set(poly.tolist())) == k
        assert poly[0] == poly.min(), "polygon not listed from its smallest site"
        tri = np.flatnonzero(split == g)
        assert len(tri) == k - 2
        cen = p.triangle_center[tri]
        assert np.all(cen == cen[0]), "triangles of one split do not share their centre"
        assert np.all(p.triangle_radius[tri] == p.triangle_radius[tri[0]])
        # CCW around the centre: the touching points' angles increase
        foot = np.array([_project(cen[0], s, centres, radii, box) for s in poly])
        ang = np.arctan2(foot[:, 1] - cen[0][1], foot[:, 0] - cen[0][0])
        steps = np.mod(np.roll(ang, -1) - ang, TWO_PI)
        assert np.all(steps > 0) and steps.sum() == pytest.approx(TWO_PI), "polygon not counterclockwise"
        # the fan from poly[0]: (p0, p_i, p_{i+1}), as CCW triples
        want = Counter(_rot_min((poly[0], poly[i], poly[i + 1])) for i in range(1, k - 1))
        got = Counter(_rot_min(tuple(t)) for t in p.triangle_sites[tri].tolist())
        assert got == want, (got, want)
    # and every group of triangles sharing one circle (4+ sites) is one split;
    # "sharing" to 1e-12: nearer the merge tolerance either answer is right
    multi = vertex_groups(p, rtol=1e-12, only_multi=True)
    for grp in multi:
        ids = set(split[grp["tris"]].tolist())
        assert len(grp["sites"]) > 3 and len(ids) == 1 and ids != {-1}, \
            ("triangles at one circle not marked as one split", grp, ids)
    in_multi = np.zeros(len(split), bool)
    for grp in multi:
        in_multi[grp["tris"]] = True
    assert np.all(split[~in_multi] == -1), "a lone triangle marked as split"


def _project(x, s, centres, radii, box):
    n = len(radii)
    if s < n:
        v = x - centres[s]
        return centres[s] + radii[s] * v / np.linalg.norm(v)
    nrm = SIDE_NORMALS[s - n]
    return x - (x @ nrm - side_offsets(box)[s - n]) * nrm


def _rot_min(t):
    t = tuple(int(x) for x in t)
    k = t.index(min(t))
    return t[k:] + t[:k]


def vertex_labels(p, rtol=1e-9):
    """Label of each triangle's vertex: triangles whose centres coincide to
    rtol of the input size (connected components) share a label."""
    T = p.n_triangles
    if T < 2:
        return np.zeros(T, np.int64)
    pairs = cKDTree(p.triangle_center).query_pairs(rtol * p.sites.scale, output_type="ndarray")
    g = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(T, T))
    return connected_components(g, directed=False)[1]


def vertex_groups(p, rtol=1e-9, only_multi=False):
    """Our triangles grouped by coincident centre: one group per generalized
    Voronoi vertex, with the union of their sites (only_multi: just the groups
    of 2+ triangles)."""
    T = p.n_triangles
    if T == 0:
        return []
    label = vertex_labels(p, rtol)
    order = np.argsort(label, kind="stable")
    cuts = np.flatnonzero(np.diff(label[order])) + 1
    out = []
    for tris in np.split(order, cuts):
        if only_multi and len(tris) == 1:
            continue
        tris = tris.tolist()
        out.append({"sites": tuple(sorted(set(p.triangle_sites[tris].ravel().tolist()))),
                    "center": p.triangle_center[tris].mean(axis=0), "radius": float(p.triangle_radius[tris].mean()),
                    "tris": tris})
    return sorted(out, key=lambda g: (g["sites"], tuple(g["center"])))


def channel_keys(p, tri_vertex):
    """Our channels as (a, b, end0, end1) with the ends mapped through
    tri_vertex (triangle -> vertex id; -1 stays -1), the zero-length
    diagonals of split polygons left out (the oracle has no such channel:
    they are returned separately)."""
    n = p.sites.n_discs
    keys, diagonals = [], []
    for e in range(p.n_channels):
        a, b = (int(x) for x in p.channel_sites[e])
        t0, t1 = (int(x) for x in p.channel_triangles[e])
        v0 = tri_vertex[t0] if t0 >= 0 else -1
        v1 = tri_vertex[t1] if t1 >= 0 else -1
        if t0 >= 0 and t1 >= 0 and v0 == v1:
            diagonals.append((a, b, t0, t1, e))
            continue
        ends = (v0, v1)
        if _adjacent_sides(a, b, n):  # the oracle orders these from the corner, we by tau.p on a
            ends = tuple(sorted(ends))
        keys.append((a, b) + ends)
    return Counter(keys), diagonals


def _adjacent_sides(a, b, n):
    return a >= n and b >= n and (a - b) % 2 == 1


def oracle_channel_keys(chans, n):
    keys = []
    for ch in chans:
        a, b = ch["sites"]
        ends = tuple(-1 if e < 0 else e for e in ch["ends"])
        if _adjacent_sides(a, b, n):
            ends = tuple(sorted(ends))
        keys.append((a, b) + ends)
    return Counter(keys)


def match_oracle(p, centres, radii, box, rtol=1e-9):
    """Vertices and channels equal the brute-force enumeration."""
    centres = np.asarray(centres, float).reshape(-1, 2)
    radii = np.asarray(radii, float)
    n = len(radii)
    vs, chans = bf.classify_channels(centres, radii, bbox(box))
    scale = bf.input_scale(centres, radii, bbox(box))
    groups = vertex_groups(p)
    ours = sorted(g["sites"] for g in groups)
    theirs = sorted(v["sites"] for v in vs)
    assert ours == theirs, ("vertex site sets differ", sorted(set(ours) ^ set(theirs)))
    # geometry, and a map from our triangles to the oracle's vertex ids
    tri_vertex = {}
    used = set()
    for g in groups:
        cands = [k for k, v in enumerate(vs) if v["sites"] == g["sites"] and k not in used]
        k = min(cands, key=lambda k: np.linalg.norm(vs[k]["center"] - g["center"]))
        used.add(k)
        assert np.linalg.norm(vs[k]["center"] - g["center"]) <= rtol * scale, (g, vs[k])
        assert abs(vs[k]["radius"] - g["radius"]) <= rtol * scale, (g, vs[k])
        for t in g["tris"]:
            tri_vertex[t] = k
    ours_ch, diagonals = channel_keys(p, tri_vertex)
    theirs_ch = oracle_channel_keys(chans, n)
    assert ours_ch == theirs_ch, ("channels differ", ours_ch - theirs_ch, theirs_ch - ours_ch)
    # split diagonals: zero length, between two triangles of one polygon, k - 3 per polygon
    for a, b, t0, t1, e in diagonals:
        assert p.triangle_split[t0] >= 0 and p.triangle_split[t0] == p.triangle_split[t1]
        assert p.channel_range[e, 1] - p.channel_range[e, 0] <= 1e-12
    per_poly = Counter(p.triangle_split[t0] for _, _, t0, _, _ in diagonals)
    for g in range(len(p.split_sites_indptr) - 1):
        k = p.split_sites_indptr[g + 1] - p.split_sites_indptr[g]
        assert per_poly[g] == k - 3
    return vs, chans


def full_check(centres, radii, box=None, oracle=True, **kw):
    centres = np.asarray(centres, float).reshape(-1, 2)
    radii = np.asarray(radii, float)
    p = build_partition(centres, radii, box)
    check_structure(p, centres, radii, box, **kw)
    if oracle:
        match_oracle(p, centres, radii, box)
    return p


# --------------------------------------------------------------------------
# Against the brute-force oracle, small random inputs
# --------------------------------------------------------------------------

ORACLE_CASES = [(mode, ratio, seed) for mode in ("hull", "box") for ratio in (10, 100) for seed in range(12)]


@pytest.mark.parametrize("mode,ratio,seed", ORACLE_CASES, ids=[f"{m}-{r}to1-s{s}" for m, r, s in ORACLE_CASES])
def test_random_small_inputs_match_brute_force(mode, ratio, seed):
    rng = np.random.default_rng(1000 * ratio + seed + (0 if mode == "hull" else 77))
    n = 1 + (seed * 7 + ratio) % 25  # 1..25, spread over the seeds
    centres, radii = random_discs(rng, n, ratio)
    box = Box(0.0, 0.0, 1.0, 1.0) if mode == "box" else None
    if mode == "hull" and n == 1:
        n = 2  # N = 1 in hull mode has its own test; keep this one informative
        centres, radii = random_discs(rng, n, ratio)
    full_check(centres, radii, box)


@pytest.mark.parametrize("seed", range(6))
def test_random_dense_inputs_match_brute_force(seed):
    """Tighter packings (area fraction 0.5, some near contacts) in a box that
    the discs nearly touch; both modes."""
    rng = np.random.default_rng(500 + seed)
    n = 10 + 3 * seed
    centres, radii = random_discs(rng, n, 10, fill=0.5)
    full_check(centres, radii, None)
    lo = (centres - radii[:, None]).min(axis=0) - 1e-3
    hi = (centres + radii[:, None]).max(axis=0) + 1e-3
    full_check(centres, radii, Box(lo[0], lo[1], hi[0], hi[1]))


# --------------------------------------------------------------------------
# The classical Delaunay triangulation of the centres is not the answer
# --------------------------------------------------------------------------

def _delaunay_mismatch(centres, radii):
    p = build_partition(centres, radii, None)
    assert p.certificate["ok"]
    gdp = {tuple(sorted(t)) for t in p.triangle_sites.tolist()}
    dt = [tuple(sorted(t)) for t in Delaunay(centres).simplices.tolist()]
    wrong = sum(t not in gdp for t in dt) / len(dt)
    hull_gdp = {tuple(sorted(cs)) for cs, ct in zip(p.channel_sites.tolist(), p.channel_triangles.tolist())
                if min(ct) < 0}
    ch = ConvexHull(centres)
    hull_dt = {tuple(sorted(s)) for s in ch.simplices.tolist()}
    return p, wrong, hull_gdp, hull_dt


def test_delaunay_of_centres_is_not_the_gdp_fig1_sample():
    centres, radii, _ = read_csv_sample("fig1_700.csv")
    assert len(radii) == 700 and radii.max() / radii.min() > 4.5
    p, wrong, hull_gdp, hull_dt = _delaunay_mismatch(centres, radii)
    print(f"fig1_700: {100 * wrong:.1f} % of the centres' Delaunay triangles are not GDP triangles")
    assert wrong > 0.05, wrong
    assert hull_gdp != hull_dt, "the disc hull should differ from the centres' hull"


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_delaunay_of_centres_is_not_the_gdp_random_5to1(seed):
    rng = np.random.default_rng(seed)
    # ~700 discs, radii 5:1, area fraction ~0.35-0.4
    centres, radii = rsa_discs(rng, 700, 5.0)
    p, wrong, hull_gdp, hull_dt = _delaunay_mismatch(centres, radii)
    print(f"random 5:1, {len(radii)} discs: {100 * wrong:.1f} % of Delaunay triangles not GDP")
    assert wrong > 0.05, wrong
    # the GDP triangles are still Delaunay-like in number: T = 2V - 2 - h for a triangulation
    h = int(np.sum(p.channel_triangles < 0))
    assert p.n_triangles == 2 * len(radii) - 2 - h


# --------------------------------------------------------------------------
# Large inputs: certificate, Euler, areas, emptiness, conformity
# --------------------------------------------------------------------------

LARGE = {
    # 2 x 10^4 discs in each mode (hull mode builds ~3-5x slower than box mode)
    ("jittered", "box"): 141,
    ("random", "box"): 20000,
    ("jittered", "hull"): 141,
    ("random", "hull"): 20000,
}


@pytest.mark.parametrize("kind,mode", list(LARGE), ids=[f"{k}-{m}" for k, m in LARGE])
def test_large_input_certificate_and_invariants(kind, mode):
    rng = np.random.default_rng(42)
    size = LARGE[(kind, mode)]
    if kind == "jittered":
        centres, radii = jittered_lattice(rng, size)
    else:
        centres, radii = rsa_discs(rng, size, 5.0)
    box = Box(0.0, 0.0, 1.0, 1.0) if mode == "box" else None
    t0 = time.perf_counter()
    p = build_partition(centres, radii, box)
    build_time = time.perf_counter() - t0
    c = p.certificate
    assert c["ok"] and c["euler"]["V-E+T"] == 1 and c["euler"]["3T+h"] == c["euler"]["2E"]
    report = check_structure(p, centres, radii, box, interior_samples=1)
    # a triangulation-like count: no disc lost, every disc has a channel
    assert np.all(np.diff(p.site_channels_indptr) >= 2)
    # brute-force emptiness on a random subset of triangles (no KD-tree)
    sub = rng.choice(p.n_triangles, 300, replace=False)
    for t in sub:
        d = np.linalg.norm(centres - p.triangle_center[t], axis=1) - radii
        if box is not None:
            d = np.concatenate([d, SIDE_NORMALS @ p.triangle_center[t] - side_offsets(box)])
        assert d.min() >= p.triangle_radius[t] - 1e-9
        assert np.sum(d <= p.triangle_radius[t] + 1e-9) == 3
    print(f"{kind}-{mode}: {len(radii)} discs, build {build_time:.2f} s, {report}")


# --------------------------------------------------------------------------
# Permutation invariance
# --------------------------------------------------------------------------

def _relabelled(p, perm):
    """p's triangles and channels with disc k renamed perm[k] (sides unchanged):
    triangles as (CCW triple from its smallest site, rounded centre);
    channels as (pair, end triangle keys, corner set)."""
    n = p.sites.n_discs
    lab = np.concatenate([np.asarray(perm), np.arange(n, p.n_sites)])
    scale = p.sites.scale

    def rnd(x):
        return tuple(np.round(np.asarray(x) / (1e-9 * scale)).astype(np.int64).tolist())

    tri = [(_rot_min(lab[t]), rnd(c)) for t, c in zip(p.triangle_sites, p.triangle_center)]
    chans = []
    for (a, b), (t0, t1), corners in zip(p.channel_sites, p.channel_triangles, p.channel_corners):
        ends = tuple(sorted(tri[t] if t >= 0 else ((-1,), ()) for t in (t0, t1)))
        chans.append((tuple(sorted((int(lab[a]), int(lab[b])))), ends, tuple(sorted(rnd(q) for q in corners))))
    return Counter(tri), Counter(chans)


@pytest.mark.parametrize("mode", ["hull", "box"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_permutation_invariance(mode, seed):
    rng = np.random.default_rng(900 + seed)
    centres, radii = rsa_discs(rng, 500, 5.0)
    box = Box(0.0, 0.0, 1.0, 1.0) if mode == "box" else None
    p = build_partition(centres, radii, box)
    perm = rng.permutation(len(radii))  # new disc k is old disc perm[k]
    q = build_partition(centres[perm], radii[perm], box)
    inv = np.argsort(perm)  # old disc j is new disc inv[j]
    tri_p, ch_p = _relabelled(p, inv)
    tri_q, ch_q = _relabelled(q, np.arange(len(radii)))
    assert tri_p == tri_q
    assert ch_p == ch_q
    assert p.n_triangles == q.n_triangles and p.n_channels == q.n_channels


@pytest.mark.parametrize("mode", ["hull", "box"])
def test_permutation_invariance_square_lattice_polygons(mode):
    """With co-circular polygons the fan depends on the labels (smallest site
    first); the polygons themselves must be the same, relabelled."""
    m = 6
    centres = np.array([(i, j) for i in range(m) for j in range(m)], float)
    radii = np.full(m * m, 0.375)
    box = Box(-0.5, -0.5, m - 0.5, m - 0.5) if mode == "box" else None
    rng = np.random.default_rng(5)
    perm = rng.permutation(m * m)
    p = build_partition(centres, radii, box)
    q = build_partition(centres[perm], radii[perm], box)
    check_splits(q, centres[perm], radii[perm], box)
    lab_q = np.concatenate([perm, np.arange(m * m, m * m + (4 if box else 0))])

    def polys(part, lab):
        ind, ss = part.split_sites_indptr, part.split_sites
        return {_rot_min(tuple(int(lab[s]) for s in ss[ind[g]:ind[g + 1]])) for g in range(len(ind) - 1)}

    assert len(p.split_sites_indptr) - 1 == (m - 1) ** 2
    assert polys(p, np.arange(p.n_sites)) == polys(q, lab_q)
    assert p.n_triangles == q.n_triangles and p.n_channels == q.n_channels
    # triangles outside the polygons are label-independent
    lone_p = Counter(_rot_min(t) for t, g in zip(p.triangle_sites.tolist(), p.triangle_split) if g < 0)
    lone_q = Counter(_rot_min(lab_q[t]) for t, g in zip(q.triangle_sites.tolist(), q.triangle_split) if g < 0)
    assert lone_p == lone_q


# --------------------------------------------------------------------------
# The checks above can fail: corrupted partitions are caught
# --------------------------------------------------------------------------

def _corrupt(p, what):
    q = dataclasses.replace(p, **{f: getattr(p, f).copy() for f in (
        "triangle_sites", "triangle_points", "triangle_center", "triangle_radius", "triangle_split",
        "channel_sites", "channel_triangles", "channel_range", "channel_corners", "triangle_channels",
        "site_channels_indptr", "site_channels", "split_sites_indptr", "split_sites")})
    if what == "orientation":
        q.triangle_sites[0] = q.triangle_sites[0, ::-1]
        q.triangle_points[0] = q.triangle_points[0, ::-1]
    elif what == "centre":
        q.triangle_center[0] += 1e-7
    elif what == "corner":
        q.channel_corners[0, 1] += 1e-10
    elif what == "range":
        q.channel_range[0, 1] += 1e-6
    elif what == "swap_ends":
        e = int(np.flatnonzero(q.channel_triangles.min(axis=1) >= 0)[0])
        q.channel_triangles[e] = q.channel_triangles[e, ::-1]
    elif what == "triangle_channels":
        q.triangle_channels[[0, 1]] = q.triangle_channels[[1, 0]]
    elif what == "split":
        q.triangle_split[np.flatnonzero(q.triangle_split >= 0)[0]] = -1
    elif what == "fan":  # fan from another corner of the polygon
        g = np.flatnonzero(q.triangle_split == 0)
        poly = q.split_sites[:4]
        fan = np.array([[poly[1], poly[2], poly[3]], [poly[1], poly[3], poly[0]]])
        q.triangle_sites[g] = fan
    elif what == "site_channels":
        q.site_channels[[0, -1]] = q.site_channels[[-1, 0]]
    elif what == "drop_channel":
        keep = np.arange(1, q.n_channels)
        q.channel_sites, q.channel_triangles = q.channel_sites[keep], q.channel_triangles[keep]
        q.channel_range, q.channel_corners = q.channel_range[keep], q.channel_corners[keep]
    return q


CORRUPTIONS = ["orientation", "centre", "corner", "range", "swap_ends", "triangle_channels", "split", "fan",
               "site_channels", "drop_channel"]


@pytest.mark.parametrize("what", CORRUPTIONS)
def test_checks_detect_corruption(what):
    # a 2x2 co-circular cell next to generic discs, in a box
    c = np.array([[0.3, 0.3], [0.5, 0.3], [0.5, 0.5], [0.3, 0.5], [0.75, 0.7], [0.2, 0.8], [0.8, 0.25]])
    r = np.array([0.05, 0.05, 0.05, 0.05, 0.1, 0.08, 0.03])
    box = Box(0.0, 0.0, 1.0, 1.0)
    p = build_partition(c, r, box)
    check_structure(p, c, r, box)
    match_oracle(p, c, r, box)
    assert len(p.split_sites_indptr) == 2
    q = _corrupt(p, what)
    with pytest.raises(AssertionError):
        check_structure(q, c, r, box)
        match_oracle(q, c, r, box)


# --------------------------------------------------------------------------
# The exact rounds: every disc that rises above a cell's current envelope
# --------------------------------------------------------------------------

def _bench_lattice(n, seed):
    """benchmarks/make_discs.py's jittered lattice (hull mode on it has cells reaching 1e4 spacings out)."""
    sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "benchmarks"))
    import make_discs

    xyr, box = make_discs.make_discs(n, seed=seed)
    return xyr[:, :2].copy(), xyr[:, 2].copy(), Box(*box)


def _same_partition(p, q):
    """The same combinatorics exactly, the same geometry to round-off (a vertex is the mean
    of its discs' walks, whose candidate lists differ)."""
    for f in dataclasses.fields(p):
        a, b = getattr(p, f.name), getattr(q, f.name)
        if f.name in ("sites", "certificate", "frame"):
            continue
        if a.dtype.kind == "f":
            # far hull circles (t ~ 1e2 x the input) are computed by other candidate sets: relative round-off
            assert np.allclose(a, b, rtol=1e-12, atol=1e-12 * p.sites.scale), f.name
        else:
            assert np.array_equal(a, b), f.name


@pytest.mark.parametrize("mode", ["hull", "box"])
def test_exact_rounds_settle_from_three_candidates(monkeypatch, mode):
    """From walks with only 3 candidates per disc, the exact rounds give the partition of the
    default rounds, array for array; and again with the conflicts cut to 2 at a time, so that
    cells go through many cut-down steps (_exact_walks). The benchmark's lattice: in hull mode
    its cells reach 1e4 spacings out."""
    import gdmesh.partition.build as B

    c, r, box = _bench_lattice(2500, 0)
    box = box if mode == "box" else None
    default = build_partition(c, r, box)
    rounds, steps = B._walk_rounds, []
    monkeypatch.setattr(B, "_walk_rounds", lambda sites, hull: rounds(sites, hull, tiers=(3,)))
    _same_partition(build_partition(c, r, box), default)
    real = B._envelope_conflicts
    monkeypatch.setattr(B, "_envelope_conflicts", lambda *a: steps.append(1) or real(*a))
    monkeypatch.setattr(B, "EXACT_CAP", 2)
    _same_partition(build_partition(c, r, box), default)
    assert len(steps) > 4  # cells were cut down in steps


@pytest.mark.parametrize("mode", ["hull", "box"])
@pytest.mark.parametrize("seed", range(3))
def test_exact_rounds_from_walks_that_did_not_close_match_brute_force(monkeypatch, mode, seed):
    """Polydisperse discs (100:1) walked first with only their 2 nearest: many walks do not
    close (no envelope, so no ball to judge), and some cells the hull says are bounded go to
    infinity (their reach counts their finite vertices only). The exact rounds must still
    give the brute-force answer."""
    import gdmesh.partition.build as B

    rng = np.random.default_rng(40 + seed)
    c, r = random_discs(rng, 40, 100.0)
    box = Box(0.0, 0.0, 1.0, 1.0) if mode == "box" else None
    rounds, lost = B._walk_rounds, []
    monkeypatch.setattr(B, "_walk_rounds", lambda sites, hull: rounds(sites, hull, tiers=(2,)))
    real = B._exact_walks

    def counted(sites, near, cur, cells, extra, required, sectors, far):
        astray = 0 if sectors is None else np.sum(~np.isfinite(sectors.start[cur.hull_sites[:, 0], 0]))
        lost.append((len(cur.failed_discs), astray))
        return real(sites, near, cur, cells, extra, required, sectors, far)

    monkeypatch.setattr(B, "_exact_walks", counted)
    full_check(c, r, box)
    assert lost[0][0 if mode == "box" else 1] > 0  # (box: walks that did not close; hull: astray)


def _incomplete_walks(c, r, box, k):
    """Sites (in spatial order), their extra columns, and walks of every cell with only its
    k nearest discs (many cells too large), with each cell's reach."""
    import gdmesh.partition.build as B
    from gdmesh.geometry.hull import disc_hull
    from gdmesh.geometry.sites import Sites, spatial_order
    from gdmesh.partition.walk import HullSectors

    o = spatial_order(c)
    sites = Sites.build(c[o], r[o], box)
    n = sites.n_discs
    hull = None if box is not None else disc_hull(sites.centres, sites.radii)
    extra = np.tile(n + np.arange(4), (n, 1)) if hull is None else B._hull_neighbours(hull, n)
    cand, _ = B._candidates(B._Neighbours(sites), sites, np.arange(n), k, extra)
    res = B._walk_compact(sites, np.arange(n), cand, None if hull is None else HullSectors.from_hull(hull, n))
    reach = np.zeros(n)
    np.maximum.at(reach, res.vertex_sites[:, 0], res.vertex_t)
    return sites, extra, res, reach


def _conflict_layout(layout, mode):
    rng = np.random.default_rng(21)
    box = Box(0.0, 0.0, 1.0, 1.0)
    if layout == "lattice":
        c, r = jittered_lattice(rng, 40)
    elif layout == "large lattice":  # a grid of 150 x 150 cells: the 64 x 64 tiles prune too
        c, r = jittered_lattice(rng, 150)
    elif layout == "polydisperse 100:1":
        c, r = random_discs(rng, 150, 100.0)
    elif layout == "offset 1e5":
        c, r = jittered_lattice(rng, 14)
        c, box = c + 1e5, Box(1e5, 1e5, 1e5 + 1.0, 1e5 + 1.0)
    elif layout == "scaled 1e-3":
        c, r = jittered_lattice(rng, 14)
        c, r, box = c * 1e-3, r * 1e-3, Box(0.0, 0.0, 1e-3, 1e-3)
    elif layout == "small in the gaps":  # a co-circular lattice of large discs, a small one in each gap
        g = (np.stack(np.meshgrid(np.arange(8), np.arange(8)), -1).reshape(-1, 2) + 0.5) / 8
        gaps = g[(g[:, 0] < 0.9) & (g[:, 1] < 0.9)] + 1 / 16
        c, r = np.concatenate([g, gaps]), np.concatenate([np.full(len(g), 0.06), np.full(len(gaps), 0.01)])
    else:  # collinear centres
        c = np.stack([np.linspace(0.05, 0.95, 40), np.full(40, 0.5)], 1)
        r = rng.uniform(0.002, 0.01, 40)
    return c, r, (box if mode == "box" else None)


CONFLICT_LAYOUTS = ["lattice", "large lattice", "polydisperse 100:1", "offset 1e5", "scaled 1e-3", "small in the gaps",
                    "collinear"]


@pytest.mark.parametrize("mode", ["hull", "box"])
@pytest.mark.parametrize("layout", CONFLICT_LAYOUTS)
def test_conflict_lists_are_every_rising_disc_of_the_ball(layout, mode):
    """_envelope_conflicts passes over whole tiles of the bucket grid by bounds of their
    discs' sinusoids. Its lists must be those of judging every disc of the ball one by one
    (_rise), plus the sites of the current boundary and the extra columns; and a list cut
    to ``cap`` must keep the discs that rise most."""
    import gdmesh.partition.build as B
    from gdmesh.partition.walk import sinusoid

    c, r, box = _conflict_layout(layout, mode)
    sites, extra, res, reach = _incomplete_walks(c, r, box, 3)
    n = sites.n_discs
    todo = np.setdiff1d(np.arange(n), res.failed_discs)  # (the closed walks: the others have no envelope)
    assert len(todo) > n // 3
    indptr, items, capped = B._envelope_conflicts(sites, res, todo, reach[todo], extra)
    assert not capped.any()
    cap_ptr, cap_items, cap_capped = B._envelope_conflicts(sites, res, todo, reach[todo], extra, 4)
    ang, after, lo, hi = B._boundaries(sites, res, todo)
    radius = sites.radii[todo] + 2 * reach[todo] * (1 + 1e-9) + sites.radii.max() + 1e-9 * sites.scale
    args = (sites.centres, sites.radii, sites.normals, sites.offsets, n)
    # (on large inputs some cells at random and those reaching farthest: far hull cells' balls are every disc)
    rows = np.arange(len(todo)) if n <= 400 else np.union1d(
        np.random.default_rng(0).choice(len(todo), 60, replace=False), np.argsort(reach[todo])[-30:])
    rising = 0
    for q in rows:
        d = todo[q]
        fixed = set(extra[d][extra[d] >= 0].tolist())
        near = np.hypot(*(sites.centres - sites.centres[d]).T) <= radius[q]
        near[d] = False
        ball = np.flatnonzero(near).tolist()
        pieces = B._envelope_pieces(*args, d, ang[lo[q]:hi[q]], after[lo[q]:hi[q]])
        rise = {j: B._rise(pieces, *sinusoid(*args, d, j)) for j in ball}
        up = {j for j, v in rise.items() if v >= 0}
        fixed |= set(after[lo[q]:hi[q]][after[lo[q]:hi[q]] >= 0].tolist())
        want = fixed | up
        rising += len(up - fixed)
        got_cut = set(cap_items[cap_ptr[q]:cap_ptr[q + 1]].tolist())
        assert cap_capped[q] == (len(up) > 4)
        if cap_capped[q]:
            fourth = sorted(rise[j] for j in up)[-4]  # the cut keeps the 4 that rise most
            assert fixed <= got_cut <= fixed | up
            assert {j for j in up if rise[j] > fourth} <= got_cut
            assert all(rise[j] <= fourth for j in up - got_cut)
        else:
            assert got_cut == want
        assert items[indptr[q]:indptr[q + 1]].tolist() == sorted(want), d
    assert rising > len(rows) // 4  # the 3-candidate walks leave many discs above their envelopes


@pytest.mark.parametrize("mode", ["hull", "box"])
def test_envelope_conflicts_keep_every_true_neighbour(mode):
    """_envelope_conflicts cuts the exact round's candidates (here: every site) to the current
    boundary's sites and those rising above its envelope. From deliberately incomplete
    3-candidate walks, the cut list must hold every neighbour of the exact cell, and walking
    with it must give the exact cell's vertices."""
    import gdmesh.partition.build as B
    from gdmesh.geometry.sites import Sites
    from gdmesh.partition.walk import walk

    rng = np.random.default_rng(8)
    c, r = jittered_lattice(rng, 12)
    box = Box(0.0, 0.0, 1.0, 1.0) if mode == "box" else None
    sites = Sites.build(c, r, box)
    n = len(r)
    _, idx = cKDTree(c).query(c, 4)
    few = idx[:, 1:] if box is None else np.concatenate([idx[:, 1:], np.tile(n + np.arange(4), (n, 1))], 1)
    cur = walk(sites, np.arange(n), few, hull_mode=box is None)
    todo = np.setdiff1d(np.arange(n), cur.failed_discs)  # (the closed walks: the others have no envelope)
    every = np.array([[m for m in range(sites.n_sites) if m != d] for d in todo])
    sides = np.tile(n + np.arange(len(sites.offsets)), (n, 1))  # (as _walk_rounds gives them)
    indptr, items, _ = B._envelope_conflicts(sites, cur, todo, np.full(len(todo), np.inf), sides)
    cut = B._pad([items[indptr[q]:indptr[q + 1]] for q in range(len(todo))])
    assert not (cut == todo[:, None]).any() and len(todo) > n // 2
    assert np.mean((cut >= 0).sum(axis=1)) < every.shape[1] / 3  # it does cut
    full = walk(sites, todo, every, hull_mode=box is None)
    again = walk(sites, todo, cut, hull_mode=box is None)
    assert sorted(map(tuple, again.vertex_sites.tolist())) == sorted(map(tuple, full.vertex_sites.tolist()))
    assert sorted(map(tuple, again.hull_sites.tolist())) == sorted(map(tuple, full.hull_sites.tolist()))
    mine = np.isin(cur.vertex_sites[:, 0], todo)
    assert sorted(map(tuple, cur.vertex_sites[mine].tolist())) != sorted(map(tuple, full.vertex_sites.tolist()))
    for q, d in enumerate(todo):
        neighbours = set(full.vertex_sites[full.vertex_sites[:, 0] == d, 1:].reshape(-1).tolist())
        assert neighbours <= set(cut[q][cut[q] >= 0].tolist())


def test_confirmation_keys_do_not_overflow_near_the_site_limit():
    """A vertex found by its three discs is confirmed also when the site numbers are ~1.4e6
    (the old key, code * 3 + corner, wrapped around 2^63 from 1.46e6 sites on); one found
    twice by one disc and never by another is not."""
    from types import SimpleNamespace

    import gdmesh.partition.build as B
    from gdmesh.partition.walk import WalkResult

    v = B.MAX_SITES
    i, j, k = v - 3, v - 2, v - 1
    res = WalkResult(np.array([[i, j, k], [j, k, i], [k, i, j]]), np.zeros((3, 2)), np.ones(3), np.zeros(3, bool),
                     np.zeros((0, 2), np.int64), np.zeros(0), np.zeros(0, np.int8), np.zeros(0, np.int64))
    assert B._unconfirmed(SimpleNamespace(n_discs=v, n_sites=v), res, None) == {}
    short = WalkResult(res.vertex_sites[:2], res.vertex_x[:2], res.vertex_t[:2], res.vertex_tie[:2],
                       *list(dataclasses.astuple(res))[4:])
    assert B._unconfirmed(SimpleNamespace(n_discs=v, n_sites=v), short, None) == {i: {j, k}, j: {i, k}, k: {i, j}}
    # found twice by one disc is not found by the third; a box side's corner is not expected
    twice = WalkResult(res.vertex_sites[[0, 0, 1]], *list(dataclasses.astuple(short))[1:])
    twice.vertex_x, twice.vertex_t, twice.vertex_tie = np.zeros((3, 2)), np.ones(3), np.zeros(3, bool)
    assert B._unconfirmed(SimpleNamespace(n_discs=v, n_sites=v), twice, None) == {i: {j, k}, j: {i, k}, k: {i, j}}
    assert B._unconfirmed(SimpleNamespace(n_discs=v - 1, n_sites=v), short, None) == {}  # k is a side


@pytest.mark.parametrize("box", [Box(0.0, 0.0, 1.0, 1.0), None], ids=["box", "hull"])
def test_confirmation_by_lookups_in_the_finders_rows_against_brute_force(box):
    """_unconfirmed looks each row's two other rotations up in their finders' rows (which the
    walks give together); rows shuffled are put together by finder first. Both must
    be the brute-force answer, on walks with rows dropped (vertices some disc did not find)."""
    import gdmesh.partition.build as B
    from gdmesh.geometry.sites import Sites
    from gdmesh.partition.walk import WalkResult, walk

    rng = np.random.default_rng(13)
    centres, radii = jittered_lattice(rng, 25)
    sites = Sites.build(centres, radii, box)
    n = sites.n_discs
    extra = np.tile(n + np.arange(4), (n, 1)) if box is not None else np.full((n, 0), -1)
    cand, _ = B._candidates(B._Neighbours(sites), sites, np.arange(n), 10, extra)
    res = walk(sites, np.arange(n), cand, hull_mode=box is None)
    keep = rng.random(len(res.vertex_t)) > 0.01
    keep &= ~np.isin(res.vertex_sites[:, 0], rng.choice(n, 5, replace=False))  # discs with no rows at all
    none = WalkResult.empty()

    def rows(at):
        return WalkResult(res.vertex_sites[at], res.vertex_x[at], res.vertex_t[at], res.vertex_tie[at],
                          none.hull_sites, none.hull_angle, none.hull_kind, none.failed_discs)

    found = {tuple(t) for t in res.vertex_sites[keep].tolist()}
    want: dict = {}
    for t in found:
        for rot in ((t[1], t[2], t[0]), (t[2], t[0], t[1])):
            if rot[0] < n and rot not in found:
                for m in t:
                    if m < n:
                        want.setdefault(m, set()).update(x for x in t if x != m)
    grouped = np.flatnonzero(keep)
    shuffled = rng.permutation(grouped)
    assert B._finder_runs(res.vertex_sites[grouped], n)[2]
    assert not B._finder_runs(res.vertex_sites[shuffled], n)[2]
    assert len(want) > 20
    assert B._unconfirmed(sites, rows(grouped), None) == want
    assert B._unconfirmed(sites, rows(shuffled), None) == want
    # disc 2 found nothing: (0, 1, 2) is unfound, whatever the last row is
    codes = B._unfound_codes(np.array([[0, 1, 2], [1, 2, 0], [3, 0, 1]]), 4, 4)
    assert sorted(codes.tolist()) == [(0 * 4 + 1) * 4 + 2, (0 * 4 + 1) * 4 + 3]


@pytest.mark.parametrize("sizes", [(5000, 300, 40), (30, 3000, 10)])
def test_settled_rows_are_the_live_owned_ones_in_order(sizes):
    """_Events.settled packs the live rows that triangles are built from (found by the smallest
    site of the vertex, or at a tie): those rows, in round and row order, with the live hull events."""
    import gdmesh.partition.build as B
    from gdmesh.partition.walk import WalkResult

    rng = np.random.default_rng(14)
    n = 400
    events, parts = B._Events(), []
    for m in sizes:
        part = WalkResult(rng.integers(0, n, (m, 3)), rng.random((m, 2)), rng.random(m), rng.random(m) < 0.2,
                          rng.integers(0, n, (7, 2)), rng.random(7), np.ones(7, np.int8), rng.integers(0, n, 2))
        redo = np.zeros(n, bool)
        redo[rng.choice(n, 60, replace=False)] = True
        events.replace(redo, part)
        parts.append(part)
    live = events.live
    got = events.settled()
    owned = [lv[0] & (p.vertex_tie | ((p.vertex_sites[:, 0] < p.vertex_sites[:, 1]) &
                                      (p.vertex_sites[:, 0] < p.vertex_sites[:, 2]))) for p, lv in zip(parts, live)]
    for name in ("vertex_sites", "vertex_x", "vertex_t", "vertex_tie"):
        want = np.concatenate([getattr(p, name)[k] for p, k in zip(parts, owned)])
        assert np.array_equal(getattr(got, name), want), name
    for name, i in (("hull_sites", 1), ("hull_angle", 1), ("hull_kind", 1), ("failed_discs", 2)):
        want = np.concatenate([getattr(p, name)[lv[i]] for p, lv in zip(parts, live)])
        assert np.array_equal(getattr(got, name), want), name
    assert 0 < len(got.vertex_t) < sum(len(p.vertex_t) for p in parts) / 2


def test_too_many_sites_is_refused_plainly():
    from gdmesh.errors import InputError
    from gdmesh.partition.build import MAX_SITES

    n = MAX_SITES + 1
    with pytest.raises(InputError, match="at most 2097151"):
        build_partition(np.zeros((n, 2)), np.ones(n))


# ---------------------------------------------------------------- sorting and keys of the assembly

@pytest.mark.parametrize("kind", ["random", "rounded", "integers", "all equal", "huge integers"])
def test_group_sort_is_a_stable_lexsort(kind):
    """group_sort packs (group, quantized key, position) into one word; colliding
    quantized keys are put in exact order afterwards, so it must equal lexsort."""
    from gdmesh.partition.assemble import group_sort

    rng = np.random.default_rng(7)
    for m in (0, 1, 2, 17, 5000):
        g = rng.integers(0, max(1, m // 4), m)
        key = {"random": rng.random(m), "rounded": np.round(rng.random(m), 2),
               "integers": rng.integers(-3, 3, m).astype(float), "all equal": np.full(m, 0.25),
               "huge integers": rng.integers(0, 1 << 42, m) * (1 << 10) + rng.integers(0, 3, m)}[kind]
        assert np.array_equal(group_sort(g, key), np.lexsort((key, g)))
        assert np.array_equal(group_sort(g, key, local=True), np.lexsort((key, g)))  # the counting sort
    # site-numbered groups (counting sort): one group of 1000 rows (a big disc's), many of a few
    g = np.concatenate([np.zeros(1000, np.int64), rng.integers(1, 2000, 4000)])[rng.permutation(5000)]
    for key in (rng.random(5000), np.round(rng.random(5000), 1), rng.integers(0, 4, 5000)):
        assert np.array_equal(group_sort(g, key, local=True), np.lexsort((key, g)))
    # wide groups leave few bits for the key: every row then collides with its neighbours
    g = rng.integers(0, 1 << 40, 3000)
    key = rng.random(3000)
    assert np.array_equal(group_sort(np.repeat(g[:30], 100), key), np.lexsort((key, np.repeat(g[:30], 100))))


def test_close_clusters_brute_force_and_kd_tree_agree(monkeypatch):
    """close_clusters compares every pair of a few points (no scipy start-up) and uses a
    KD-tree and scipy's connected components beyond: the same labels, numbered alike."""
    import gdmesh.partition.assemble as A

    rng = np.random.default_rng(14)
    for m in (2, 3, 40, 700):
        centres = rng.uniform(0, 10, (max(m // 4, 1), 2))
        points = centres[rng.integers(0, len(centres), m)] + rng.normal(0, 1e-10, (m, 2)) * (rng.random((m, 1)) < 0.7)
        points[: m // 3] *= 1e6  # far circles: merged within ulps of their coordinates
        brute = A.close_clusters(points, 1e-9)
        monkeypatch.setattr(A, "BRUTE_CLUSTERS", 0)
        tree = A.close_clusters(points, 1e-9)
        monkeypatch.setattr(A, "BRUTE_CLUSTERS", 1024)
        assert np.array_equal(brute, tree) and brute.dtype == tree.dtype
        assert len(np.unique(brute)) < m or m < 4


def test_counting_index_is_a_stable_argsort():
    from gdmesh.geometry.grid import counting_index

    rng = np.random.default_rng(11)
    for v, keys in ((50, rng.integers(0, 50, 5000)), (7, np.zeros(7, np.int64)), (10, rng.integers(3, 5, 100)),
                    (4, np.array([3])), (3, np.zeros(0, np.int64))):
        indptr, at = counting_index(keys, v)
        assert np.array_equal(at, np.argsort(keys, kind="stable"))
        assert np.array_equal(indptr, np.r_[0, np.cumsum(np.bincount(keys, minlength=v))])


def test_rotation_codes_match_canonical_triples():
    from gdmesh.partition.assemble import canonical_triples, rotation_codes, triple_codes

    rng = np.random.default_rng(3)
    v = 1000
    t = np.stack([rng.permutation(v)[:3] for _ in range(3000)])
    code, corner = rotation_codes(t, v)
    canon = canonical_triples(t)
    assert np.array_equal(code, triple_codes(canon, v))
    assert np.array_equal(canon[np.arange(len(t)), corner], t[:, 0])  # where the first site went


@pytest.mark.parametrize("layout", ["uniform", "clustered", "collinear", "one disc"])
def test_empty_circle_check_grid_and_kd_paths_against_brute_force(layout):
    """The certificate's emptiness check (a bucket grid, a KD-tree for circles whose search
    square holds many discs) gives the brute-force worst violation, on empty, violated and
    huge circles, circles outside the data, and degenerate grids (collinear centres, one disc)."""
    from gdmesh.geometry.sites import Sites
    from gdmesh.geometry.grid import bucket_grid
    from gdmesh.partition.certificate import GRID_LIMIT, _grid_worst, _kd_worst

    rng = np.random.default_rng(7)
    n = {"uniform": 3000, "clustered": 3000, "collinear": 500, "one disc": 1}[layout]
    c = rng.random((n, 2)) * 100
    if layout == "clustered":
        c[: n - 10] = 50 + rng.random((n - 10, 2))  # all but ten in one small square
    if layout == "collinear":
        c[:, 1] = 3.0
    r = rng.uniform(0.01, 1.5, n) * 100 / np.sqrt(n)  # up to the grid's cell size: windows of several cells
    s = Sites.build(c, r, None)
    big, u = np.argmax(r), np.array([0.6, 0.8])
    t_big = np.array([0.001, 0.003, 0.02])
    groups = [  # each group's worst is checked alone: a max hides the small violations
        (c[rng.integers(0, n, 400)] + rng.normal(0, 0.05, (400, 2)), rng.uniform(0, 0.05, 400)),  # small, near discs
        (rng.random((50, 2)) * 300 - 100, rng.uniform(0, 50, 50)),  # anywhere, outside the data too
        (np.array([[50.0, 50.0], [1e7, -1e7]]), np.array([1e3, 1e7])),  # huge
        # circles that only the largest disc reaches into, by 1e-6, from as far as its radius allows
        (c[big] + (t_big + r[big] - 1e-6)[:, None] * u, t_big),
    ]
    kd = grid = False
    for v, t in groups:
        brute = np.max(t - (np.linalg.norm(c[None] - v[:, None], axis=2) - r[None]).min(axis=1))
        worst, rest = _grid_worst(s.centres, s.radii, v, t, r.max(), bucket_grid(s.centres), GRID_LIMIT)
        kd, grid = kd or len(rest) > 0, grid or len(rest) < len(t)
        if len(rest):
            worst = max(worst, _kd_worst(s, v[rest], t[rest], r.max()))
        assert worst == pytest.approx(brute, rel=1e-12, abs=1e-12)
        assert np.isclose(_kd_worst(s, v, t, r.max()), brute, rtol=1e-12, atol=1e-12)
    assert grid and (kd or layout == "one disc")  # both paths are taken (one disc: never full)


@pytest.mark.parametrize("layout", ["uniform", "clustered", "exact lattice", "collinear"])
def test_nearest_discs_from_the_grid_against_brute_force(layout):
    """The walks' k nearest discs (bucket grid, KD-tree where a block of cells cannot show
    them) are the brute-force nearest: the same distances (ties at the k-th either way)."""
    from gdmesh.geometry.sites import Sites
    from gdmesh.partition.build import _grid_nearest, _Neighbours

    rng = np.random.default_rng(2)
    if layout == "exact lattice":
        g = np.arange(40.0)
        c = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)  # every k-th distance is a tie
    else:
        c = rng.random((1600, 2)) * 40
        if layout == "clustered":
            c[:1500] = 20 + rng.random((1500, 2))
        if layout == "collinear":
            c[:, 1] = 7.0
    near = _Neighbours(Sites.build(c, np.full(len(c), 0.01), None))
    d_all = np.linalg.norm(c[:, None] - c[None], axis=2)
    np.fill_diagonal(d_all, np.inf)
    for k in (1, 10, 32):
        discs = rng.permutation(len(c))[: len(c) // 2] if k == 10 else np.arange(len(c))  # a subset too
        idx, dist = near.nearest(discs, k)
        brute = np.sort(d_all[discs], axis=1)[:, :k]
        assert np.allclose(np.sort(d_all[discs[:, None], idx], axis=1), brute, rtol=0, atol=1e-12)
        assert np.allclose(dist, brute[:, -1], rtol=0, atol=1e-12)
        assert all(len(set(row)) == k for row in idx.tolist())
    m = len(c)
    ok = np.zeros(m, bool)
    _grid_nearest(near.sites.centres, np.arange(m), np.arange(m), 10, 2, near.grid, np.empty((m, 10), np.int64),
                  np.empty(m), ok)
    assert ok.any() and (layout == "clustered") <= (~ok).any()  # the grid answers; the KD-tree too where needed


@pytest.mark.parametrize("layout", ["lattice", "clustered", "strip"])
def test_grid_balls_are_kd_tree_balls(layout):
    """grid_balls (the validation's ball queries) against
    cKDTree.query_ball_point: the same discs, for small, huge and infinite balls."""
    from gdmesh.geometry.grid import bucket_grid, grid_balls

    rng = np.random.default_rng(13)
    if layout == "lattice":
        c = jittered_lattice(rng, 30)[0]
    elif layout == "clustered":
        c = np.concatenate([rng.normal(0, 0.01, (400, 2)), rng.normal(5, 1, (400, 2))])
    else:
        c = np.c_[rng.uniform(0, 100, 600), rng.uniform(0, 1e-3, 600)]
    points = np.concatenate([c[:50] + rng.normal(0, 0.1, (50, 2)), rng.uniform(-50, 150, (10, 2))])
    reach = np.concatenate([rng.uniform(0, 0.2, 40), rng.uniform(1, 1e3, 19), [np.inf]])
    indptr, found = grid_balls(c, points, reach, bucket_grid(c))
    tree = cKDTree(c)
    for k in range(len(points)):
        want = np.arange(len(c)) if np.isinf(reach[k]) else np.sort(tree.query_ball_point(points[k], reach[k]))
        assert np.array_equal(np.sort(found[indptr[k]:indptr[k + 1]]), want), k


def test_unchecked_partition_has_an_empty_certificate():
    """check=False builds without the certificate: an empty one, never null in the files."""
    part = build_partition(np.array([[0.0, 0.0], [3.0, 0.0], [1.0, 2.0]]), np.full(3, 0.5), check=False)
    assert part.certificate == {} and part.n_triangles == 1


def test_walk_does_not_depend_on_its_chunks():
    """The walk runs its rows in chunks on every core (20000 rows: 4 chunks); walking the
    rows in blocks one at a time gives the same rows in the same order, bit for bit."""
    from gdmesh.geometry.sites import Sites
    from gdmesh.partition.build import _candidates, _Neighbours
    from gdmesh.partition.walk import walk

    centres, radii = jittered_lattice(np.random.default_rng(8), 141)
    sites = Sites.build(centres, radii, Box(0.0, 0.0, 1.0, 1.0))
    discs = np.arange(sites.n_discs)
    cand, _ = _candidates(_Neighbours(sites), sites, discs, 10, None)
    whole = walk(sites, discs, cand, False)
    blocks = [walk(sites, discs[s:s + 3000], cand[s:s + 3000], False) for s in range(0, len(discs), 3000)]

    def rows(results):
        vs = np.concatenate([r.vertex_sites for r in results])
        return np.concatenate([vs, np.concatenate([r.vertex_x for r in results]).view(np.int64),
                               np.concatenate([r.vertex_t for r in results]).view(np.int64)[:, None]], 1)

    assert len(whole.vertex_t) > 100000 and not len(whole.failed_discs)
    assert np.array_equal(rows([whole]), rows(blocks))


@pytest.mark.parametrize("box", [Box(0.0, 0.0, 1.0, 1.0), None], ids=["box", "hull"])
def test_a_candidate_given_twice_is_walked_once(box):
    """Candidates repeated in a row (the nearest discs and the required sites overlap) are
    walked once: the same rows, and no false co-circular ties (a jittered lattice has none)."""
    import gdmesh.partition.build as B
    from gdmesh.geometry.hull import disc_hull
    from gdmesh.geometry.sites import Sites
    from gdmesh.partition.walk import HullSectors

    centres, radii = jittered_lattice(np.random.default_rng(9), 30)
    sites = Sites.build(centres, radii, box)
    n = sites.n_discs
    extra = np.tile(n + np.arange(4), (n, 1)) if box is not None else B._hull_neighbours(
        disc_hull(sites.centres, sites.radii), n)
    sectors = None if box is not None else HullSectors.from_hull(disc_hull(sites.centres, sites.radii), n)
    cand, _ = B._candidates(B._Neighbours(sites), sites, np.arange(n), 10, extra)
    once = B._walk_compact(sites, np.arange(n), cand.copy(), sectors)  # (it packs its rows in place)
    twice = B._walk_compact(sites, np.arange(n), np.concatenate([cand, cand[:, ::-1]], axis=1), sectors)
    assert not once.vertex_tie.any() and len(once.vertex_t) > 4000
    for name in B.WalkResult.__dataclass_fields__:
        assert np.array_equal(getattr(once, name), getattr(twice, name)), name


@pytest.mark.parametrize("box", [Box(0.0, 0.0, 1.0, 1.0), None], ids=["box", "hull"])
def test_walk_rows_beyond_their_region_are_walked_again(monkeypatch, box):
    """The walk writes each chunk's rows into a region sized for about 8 vertices a cell;
    with room for one walk only, every chunk overflows and its other discs are walked
    again with their whole step budget: the same partition, array for array."""
    import gdmesh.partition.walk as walk_module

    centres, radii = jittered_lattice(np.random.default_rng(9), 60)
    ref = build_partition(centres, radii, box)
    short = []  # discs a region left over, per walked chunk
    real = walk_module._walk_rows

    def counted(*args):
        nv, nh, stop = real(*args)
        short.append(len(args[5]) - stop)  # (args[5]: the chunk's discs)
        return nv, nh, stop

    monkeypatch.setattr(walk_module, "_walk_rows", counted)
    monkeypatch.setattr(walk_module, "ROWS_PER_CELL", 0)
    got = build_partition(centres, radii, box)
    assert sum(short) > len(radii)  # (most discs of every round were walked again)
    for name in ARRAYS + ("triangle_neighbors",):
        assert np.array_equal(getattr(got, name), getattr(ref, name)), name
    assert got.certificate == ref.certificate


@pytest.mark.parametrize("box", [Box(0.0, 0.0, 1.0, 1.0), None], ids=["box", "hull"])
def test_walk_rows_stay_in_disc_order_when_regions_overflow(monkeypatch, box):
    """20000 discs in 4 chunks, every region too small: the rows are those of a walk with
    room for everything, in the same order, bit for bit (triangles average repeated rows
    in row order, so the order must not depend on the chunks)."""
    import gdmesh.partition.walk as walk_module
    from gdmesh.geometry.sites import Sites
    from gdmesh.partition.build import _candidates, _Neighbours

    import gdmesh.cores

    monkeypatch.setattr(gdmesh.cores, "cores", lambda: 2)  # 4 chunks of 5000 rows
    centres, radii = jittered_lattice(np.random.default_rng(8), 141)
    sites = Sites.build(centres, radii, box)
    discs = np.arange(sites.n_discs)
    extra = np.tile(sites.n_discs + np.arange(4), (len(discs), 1)) if box else np.full((len(discs), 0), -1)
    cand, _ = _candidates(_Neighbours(sites), sites, discs, 10, extra)
    roomy = walk_module.walk(sites, discs, cand, box is None, whole=True)
    monkeypatch.setattr(walk_module, "ROWS_PER_CELL", 0)
    tight = walk_module.walk(sites, discs, cand, box is None)
    for name in walk_module.WalkResult.__dataclass_fields__:
        a, b = getattr(roomy, name), getattr(tight, name)
        assert a.dtype == b.dtype and np.array_equal(a, b), name
    assert len(roomy.vertex_t) > 100000


def test_compiled_caches_are_cleared_when_any_source_changes(tmp_path):
    """numba checks only a cached function's own file; the stamp over every source clears the
    caches of all when any changed (a kernel holds the helpers it calls from other files)."""
    from gdmesh._kernel_cache import refresh_kernel_cache

    (tmp_path / "a.py").write_text("x = 1\n")
    (tmp_path / "sub" / "__pycache__").mkdir(parents=True)
    (tmp_path / "sub" / "b.py").write_text("y = 2\n")
    cache = tmp_path / "sub" / "__pycache__"
    cached = [cache / "b.f-1.py311.nbi", cache / "b.f-1.py311.1.nbc"]
    for f in cached:
        f.write_bytes(b"old")
    refresh_kernel_cache(tmp_path)  # no stamp yet: cleared
    assert not any(f.exists() for f in cached)
    for f in cached:
        f.write_bytes(b"new")
    refresh_kernel_cache(tmp_path)  # nothing changed: kept
    assert all(f.exists() for f in cached)
    (tmp_path / "a.py").write_text("x = 3\n")  # another file than the cached one
    refresh_kernel_cache(tmp_path)
    assert not any(f.exists() for f in cached)
