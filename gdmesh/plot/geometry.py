"""What a picture of the partition is made of, as plain numpy arrays (no matplotlib).

Every function is vectorized over all elements of one kind and returns
arrays of shape (n, m, 2) (a fixed number m of points per element; curves
that need more points come in a few more arrays, m a power of two), so the
drawing code builds one compound path per kind without a Python loop per element.
- channel_polygons: arc on site a from alpha to beta, arc on site b back
  (J(s, 0) and J(s, 1) on a grid of s; the closing sides are J(beta, .) and
  J(alpha, .)), counterclockwise. The arcs are polylines whose chords lie
  inside the discs, which are drawn on top as exact circles: so a few chords
  give the exact picture (any number would: the polygon is the channel plus
  circular segments of its two discs; chords of at most MAX_CHORD_ANGLE keep
  it close to the channel for who draws it alone).
- triangle_polygons: the straight triangles of touching points, counterclockwise.
- voronoi_polylines: the generalized Voronoi edges x(s), s over each channel's
  range, from their exact form (gdmesh.geometry.bisector); edges that run to
  infinity (hull ends) are sampled towards their asymptote and cut where they
  leave a given rectangle.
- mesh_edge_polylines: every mesh edge once, evaluated on its Lagrange
  polynomial through its high-order nodes.
"""

from __future__ import annotations

import numpy as np

from gdmesh.geometry.bisector import bisector_point, channel_points
from gdmesh.mesh.quality import lagrange_1d, oriented_edges

FIRST_SEGMENTS = 4  # a Voronoi edge is first evaluated at this many segments (enough for most)
ARC_SEGMENTS = 2  # the same for a channel's arcs
MAX_SEGMENTS = 256  # on one curve
MAX_CHORD_ANGLE = np.pi / 4  # a chord of a channel's arc spans at most this angle of its disc
VORONOI_HULL_SAMPLES = 64  # points on an edge with an end at infinity (hull mode)
HULL_REACH = 1e-12  # the last sample before an asymptote: this fraction of the range away from it
MESH_EDGE_SAMPLES = 9  # points on a curved mesh edge (order >= 2)


def _ccw(poly: np.ndarray) -> np.ndarray:
    """The polygons (n, m, 2) turned counterclockwise (a nonzero-winding fill of
    one compound path of them is then seamless where neighbours share a side)."""
    x, y = poly[..., 0], poly[..., 1]
    area2 = np.sum(x * np.roll(y, -1, axis=1) - np.roll(x, -1, axis=1) * y, axis=1)
    return np.where((area2 < 0)[:, None, None], poly[:, ::-1], poly)


def _by_segments(n: int, evaluate, needed, first_segments: int = FIRST_SEGMENTS) -> list:
    """Curves 0..n-1 sampled with as many segments as each needs, in few arrays.

    ``evaluate(rows, frac)`` gives the curves ``rows`` at the range fractions
    ``frac``; ``needed(rows, first)`` the segments each needs, judged from the
    first evaluation at ``first_segments`` (a power of two; kept where it is enough).
    Needs are rounded up to powers of two, so there are a few arrays only."""
    rows = np.arange(n)
    first = evaluate(rows, np.linspace(0.0, 1.0, first_segments + 1))
    need = np.clip(np.nan_to_num(needed(rows, first), nan=MAX_SEGMENTS), first_segments, MAX_SEGMENTS)
    m = 2 ** np.ceil(np.log2(need)).astype(int)
    out = [first[m == first_segments]]
    for mm in np.unique(m[m > first_segments]):
        out.append(evaluate(rows[m == mm], np.linspace(0.0, 1.0, mm + 1)))
    return [x for x in out if len(x)]


def _turning(angles: np.ndarray) -> np.ndarray:
    """Absolute angle increments (..., m - 1) of a sequence of angles (..., m), each in [0, pi]."""
    return np.abs((np.diff(angles, axis=-1) + np.pi) % (2 * np.pi) - np.pi)


def channel_polygons(part) -> list:
    """Arrays (k, 2m, 2): the channels' boundaries, counterclockwise, m points per arc."""
    sites = part.sites
    a, b = part.channel_sites[:, 0], part.channel_sites[:, 1]
    lo, hi = part.channel_range[:, :1], part.channel_range[:, 1:]

    def evaluate(rows, frac):
        pa, pb = channel_points(sites, a[rows, None], b[rows, None], lo[rows] + (hi[rows] - lo[rows]) * frac)
        return np.concatenate([pa, pb[:, ::-1]], axis=1)

    def needed(rows, poly):
        m = poly.shape[1] // 2
        worst = np.zeros(len(rows))
        for half, site in ((poly[:, :m], a[rows]), (poly[:, m:], b[rows])):
            disc = site < sites.n_discs
            v = half - sites.centres[np.where(disc, site, 0)][:, None, :]
            inc = np.where(disc[:, None], _turning(np.arctan2(v[..., 1], v[..., 0])), 0.0)
            worst = np.maximum(worst, inc.max(axis=1))
        return np.ceil((m - 1) * worst / MAX_CHORD_ANGLE)

    return [_ccw(p) for p in _by_segments(part.n_channels, evaluate, needed, ARC_SEGMENTS)]


def triangle_polygons(part) -> np.ndarray:
    """(T, 3, 2): the straight triangles of touching points, counterclockwise."""
    return _ccw(np.asarray(part.triangle_points, float).reshape(-1, 3, 2))


def _towards_one(m: int) -> np.ndarray:
    """m increasing fractions of a range, uniform on [0, 1/2), then geometric
    towards 1 (x(s) ~ 1/(s - s_end) near an end at infinity, so the points step
    outwards by a factor of about 2 instead of jumping to infinity)."""
    h = m // 2
    return np.concatenate([np.linspace(0.0, 0.5, h, endpoint=False),
                           0.5 + 0.5 * (1.0 - np.geomspace(1.0, HULL_REACH, m - h))])


def _hull_grid(m: int, inf_start: np.ndarray, inf_end: np.ndarray) -> np.ndarray:
    """(k, m) fractions of each range in [0, 1], clustering at the ends at infinity."""
    one = _towards_one(m)
    h = m // 2
    both = np.concatenate([0.5 * (1.0 - _towards_one(h)[::-1]), 0.5 + 0.5 * _towards_one(m - h)])
    out = np.where(inf_end[:, None], one, np.linspace(0.0, 1.0, m))
    out = np.where(inf_start[:, None], 1.0 - one[::-1], out)
    return np.where((inf_start & inf_end)[:, None], both, out)


def _cut_outside(x: np.ndarray, rect) -> np.ndarray:
    """Polylines (k, m, 2) that run away to infinity, cut to ``rect`` (x0, y0, x1, y1):
    walking both ways from the point nearest the rectangle's centre, every point
    after the first one outside is replaced by that one (so the last segment
    still points along the curve, and no point is far out)."""
    x0, y0, x1, y1 = rect
    k, m, _ = x.shape
    if not k:
        return x
    out = ~((x[..., 0] >= x0) & (x[..., 0] <= x1) & (x[..., 1] >= y0) & (x[..., 1] <= y1))
    d = np.hypot(x[..., 0] - 0.5 * (x0 + x1), x[..., 1] - 0.5 * (y0 + y1))
    start = np.argmin(d, axis=1)[:, None]
    j = np.arange(m)[None, :]
    fwd = out & (j >= start)
    first = np.where(fwd.any(axis=1), fwd.argmax(axis=1), m - 1)[:, None]
    bwd = (out & (j <= start))[:, ::-1]
    last = np.where(bwd.any(axis=1), m - 1 - bwd.argmax(axis=1), 0)[:, None]
    idx = np.clip(np.broadcast_to(j, (k, m)), last, first)
    return np.take_along_axis(x, idx[..., None], axis=1)


def _segments_needed(x: np.ndarray, tol: float) -> np.ndarray:
    """Segments per polyline (k, m, 2) so that the chords of a curve with the
    same length L and turning theta stay within ``tol`` of it: an arc cut in n
    parts has a sagitta of about L theta / (8 n^2)."""
    d = np.diff(x, axis=1)
    length = np.hypot(d[..., 0], d[..., 1]).sum(axis=1)
    turn = _turning(np.arctan2(d[..., 1], d[..., 0])).sum(axis=1)
    return np.ceil(np.sqrt(length * turn / (8.0 * tol)))


def voronoi_polylines(part, rect, tol: float, n_hull: int = VORONOI_HULL_SAMPLES) -> list:
    """The Voronoi edges x(s), s over each channel's range: a list of arrays (k, m, 2).

    Bounded edges (between two vertices, or a vertex and a box corner) are
    grouped by the number of points they need for chords within ``tol`` of the
    curve (powers of two, so a few groups). Edges to infinity (hull mode) get
    n_hull points and are cut to ``rect`` (x0, y0, x1, y1), a rectangle around
    the picture: the cut point lies outside it, so what is visible is exact up
    to sampling."""
    a, b = part.channel_sites[:, 0], part.channel_sites[:, 1]
    lo, hi = part.channel_range[:, :1], part.channel_range[:, 1:]
    # in hull mode a missing end triangle is an end at infinity; in box mode it is a (finite) box corner
    open_end = part.channel_triangles < 0 if part.sites.box is None else np.zeros(part.channel_triangles.shape, bool)
    hull = open_end.any(axis=1)

    def points(rows, frac):
        x, _ = bisector_point(part.sites, a[rows, None], b[rows, None], lo[rows] + (hi[rows] - lo[rows]) * frac)
        return x

    bounded = np.flatnonzero(~hull)
    out = _by_segments(len(bounded), lambda rows, frac: points(bounded[rows], frac),
                       lambda rows, x: _segments_needed(x, tol))
    unb = np.flatnonzero(hull)
    if len(unb):
        out.append(_cut_outside(points(unb, _hull_grid(n_hull, open_end[unb, 0], open_end[unb, 1])), rect))
    return out


def mesh_edge_polylines(mesh, n: int = MESH_EDGE_SAMPLES) -> np.ndarray:
    """(M, q, 2): every cell edge once, on its Lagrange curve (q = 2 at order 1, else n)."""
    edges = [e for blk in mesh.blocks for e in oriented_edges(blk.kind, blk.conn)]
    ids = np.concatenate(edges) if edges else np.zeros((0, mesh.order + 1), int)
    ids = np.unique(ids, axis=0)
    p = ids.shape[1] - 1
    N, _ = lagrange_1d(p, np.linspace(-1.0, 1.0, 2 if p == 1 else n))
    return np.einsum("qk,mkd->mqd", N, mesh.nodes[ids])
