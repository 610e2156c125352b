"""The convex hull of a union of discs, exactly.

The hull's support function is the upper envelope of h_i(theta) = c_i.u + r_i
over the directions u(theta); its pieces, in counterclockwise order, are the
hull arcs. The envelope is walked like a 1D sweep: from the current disc a at
direction theta, the next disc is the one whose outer common tangent with a
comes first counterclockwise. Ties (several discs on one tangent line, as in
a lattice or collinear centres) are taken in order along the line.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

TWO_PI = 2 * np.pi
ANGLE_TOL = 1e-9  # an overtaking this far behind is "here": wider than the tie tolerance below


@dataclass
class DiscHull:
    """Hull arcs in counterclockwise order.

    sites (H,)  disc index of each arc (a disc may hold several arcs)
    theta (H, 2) the arc's start and end direction (radians, end >= start;
                 zero-length arcs are discs that touch a straight hull side)
    Between arc k and arc k+1 runs the straight segment of their outer tangent.
    """

    sites: np.ndarray
    theta: np.ndarray

    def points(self, centres, radii):
        """(H, 2, 2): the start and end point of each arc."""
        c, r = centres[self.sites], radii[self.sites]
        u = np.stack([np.cos(self.theta), np.sin(self.theta)], axis=-1)
        return c[:, None, :] + r[:, None, None] * u

    def area(self, centres, radii) -> float:
        """Exact area, by the boundary integral of (x dy - y dx) / 2.

        Taken about the mean of the hull's centres: about the origin, coordinates
        far from it (an offset of 1e5) would cancel away most of the digits.
        """
        c, r = centres[self.sites], radii[self.sites]
        c = c - c.mean(axis=0)
        a, b = self.theta[:, 0], self.theta[:, 1]
        arcs = r * r * (b - a) + r * c[:, 0] * (np.sin(b) - np.sin(a)) - r * c[:, 1] * (np.cos(b) - np.cos(a))
        u = np.stack([np.cos(self.theta), np.sin(self.theta)], axis=-1)
        p = c[:, None, :] + r[:, None, None] * u
        start, end = p[:, 0], p[:, 1]
        nxt = np.roll(start, -1, axis=0)
        segments = end[:, 0] * nxt[:, 1] - end[:, 1] * nxt[:, 0]
        return 0.5 * float(arcs.sum() + segments.sum())


def hull_candidates(centres, radii) -> np.ndarray:
    """Discs that can be on the hull: within r_i - r_min of the centres' hull boundary.

    (If disc i is extreme in direction u then c_i.u + r_i >= max_j c_j.u + r_min.)
    """
    n = len(radii)
    if n <= 3:
        return np.arange(n)
    from scipy.spatial import ConvexHull, QhullError  # here: 0.2 s of start-up that box mode does without

    slack = radii - radii.min() + 1e-9 * (radii.max() + np.abs(centres).max())
    near = _near_extreme_polygon(centres, slack)
    try:
        hull = ConvexHull(centres[near])  # (the same hull: near holds every hull vertex)
    except QhullError:  # all centres collinear (or coincident): every disc may count
        return np.arange(n)
    normals, offsets = hull.equations[:, :2], -hull.equations[:, 2]
    keep = np.zeros(len(near), bool)
    for start in range(0, len(near), 1 << 16):  # depth = min over facets of (offset - n.c)
        part = near[start:start + (1 << 16)]
        depth = (offsets[None, :] - centres[part] @ normals.T).min(axis=1)
        keep[start:start + len(part)] = depth <= slack[part]
    return near[keep]


def _near_extreme_polygon(centres, slack):
    """The centres outside the polygon of the extreme centres in 8 directions, or inside
    it by at most ``slack`` (and a margin): a superset of those within it of the hull's
    boundary (that polygon lies inside the hull), holding every hull vertex. At 10^6
    discs a few thousand, for the hull and its depths (over all: 0.2 s)."""
    angles = np.arange(8) * (np.pi / 4)
    extreme = _extreme(centres, np.stack([np.cos(angles), np.sin(angles)], 1))  # counterclockwise on the hull
    extreme = extreme[np.r_[True, extreme[1:] != extreme[:-1]]]
    if len(extreme) > 1 and extreme[-1] == extreme[0]:
        extreme = extreme[:-1]
    if len(extreme) < 3:
        return np.arange(len(centres))
    p = centres[extreme]
    edge = np.roll(p, -1, axis=0) - p
    normals = np.stack([edge[:, 1], -edge[:, 0]], 1) / np.hypot(edge[:, 0], edge[:, 1])[:, None]  # outward
    offsets = np.einsum("ij,ij->i", normals, p)
    margin = 1e-9 * (np.abs(centres).max() + np.abs(slack).max())
    return np.flatnonzero(_shallow(centres, normals, offsets, slack + margin))


@njit(cache=True, nogil=True)
def _extreme(points, dirs):
    """For each direction, the first point furthest along it."""
    best = np.zeros(len(dirs), np.int64)
    for k in range(len(dirs)):
        top = -np.inf
        for i in range(len(points)):
            h = points[i, 0] * dirs[k, 0] + points[i, 1] * dirs[k, 1]
            if h > top:
                top, best[k] = h, i
    return best


@njit(cache=True, nogil=True)
def _shallow(points, normals, offsets, slack):
    """Whether each point's depth in the polygon (min over edges of offset - n.p) is at most its slack."""
    out = np.empty(len(points), np.bool_)
    for i in range(len(points)):
        depth = np.inf
        for k in range(len(normals)):
            depth = min(depth, offsets[k] - normals[k, 0] * points[i, 0] - normals[k, 1] * points[i, 1])
        out[i] = depth <= slack[i]
    return out


def disc_hull(centres, radii) -> DiscHull:
    """The hull arcs of the union of the discs (centres (N,2), radii (N,))."""
    cand = hull_candidates(centres, radii)
    c, r = centres[cand], radii[cand]
    m = len(cand)
    if m == 1:
        return DiscHull(cand.copy(), np.array([[0.0, TWO_PI]]))
    # start at direction 0 with the disc that wins just after it
    h0 = c[:, 0] + r
    top = np.flatnonzero(h0 >= h0.max() - 1e-12 * (np.abs(h0).max() + 1))
    a = start = int(top[np.argmax(c[top, 1])])
    theta, sites, arcs = 0.0, [], []
    for _ in range(4 * m + 8):  # each disc holds at most 2m arcs in theory; m+4 is typical
        d = c - c[a]
        dist = np.hypot(d[:, 0], d[:, 1])
        dist[a] = np.inf
        w = np.arccos(np.clip((r[a] - r) / dist, -1.0, 1.0))
        cross = np.arctan2(d[:, 1], d[:, 0]) - w  # direction where disc k overtakes a
        delta = np.mod(cross - theta + ANGLE_TOL, TWO_PI) - ANGLE_TOL
        delta[a] = np.inf
        best = delta.min()
        tied = np.flatnonzero(delta <= best + 1e-10)
        ahead = dist[tied] * np.sin(w[tied])  # distance along the tangent line
        k = int(tied[np.argmin(ahead)])
        end = theta + max(best, 0.0)
        if end >= TWO_PI - 1e-9 and (k == start or a == start or end > TWO_PI + 1e-9):
            # back at the start (discs tied at direction 0 come just before it; on the start
            # disc itself its arc runs on across direction 0, into the first one)
            if a == start:
                arcs[0] = (theta - TWO_PI, arcs[0][1])
            else:
                sites.append(a)
                arcs.append((theta, min(end, TWO_PI)))
                arcs[0] = (min(end, TWO_PI) - TWO_PI, arcs[0][1])
            break
        sites.append(a)
        arcs.append((theta, end))
        a, theta = k, end
    else:
        raise RuntimeError("disc hull walk did not close")
    return DiscHull(cand[np.array(sites)], np.array(arcs))
