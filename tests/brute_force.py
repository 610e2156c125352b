"""Brute-force reference for generalized Voronoi vertices of discs (test oracle).

Deliberately independent of the ``gdmesh`` package: it enumerates every triple
of sites, solves for every circle tangent to the three, and keeps the circles
that no site enters.  Cost is O(S^4) for S sites, meant for S <= ~40.

Site convention (shared with gdmesh):

* sites ``0 .. N-1`` are the discs, in input order; distance ``|x - c| - r``;
* in box mode ``box = ((x0, y0), (x1, y1))`` adds four line sites
  ``N``   bottom ``y = y0``, inward normal ``( 0,  1)``,
  ``N+1`` right  ``x = x1``, inward normal ``(-1,  0)``,
  ``N+2`` top    ``y = y1``, inward normal ``( 0, -1)``,
  ``N+3`` left   ``x = x0``, inward normal ``( 1,  0)``;
  distance ``n.x - b`` (signed; ``b = n.p`` for any point p on the side).
  Inside the box the nearest point of a side's line lies on the side segment,
  so the line distance *is* the segment distance there.

The tangent-circle solve follows ``/work/shared/design/gdp.md`` ("Exact tangent
circles"), written in a form that has no special cases for which unknowns are
determined: with ``tau = t + r0`` (distance to the centre of a reference disc,
placed at the origin) every site gives a *linear* equation in ``v = (x, y, tau)``
after subtracting the reference disc's ``|x|^2 = tau^2``; two independent linear
equations leave a line ``v = v0 + s w`` in (x, y, tau) space, and
``|x|^2 - tau^2 = 0`` along it is a quadratic in s.  Cramer's rule on the best
conditioned 2x2 minor gives ``v0`` (the minors are exactly the components of
``w = row0 x row1``), which covers the gdp.md ``x = p + q t`` form (pivot on t)
as well as the singular cases: equal radii (t drops out, pivot on x or y),
collinear centres, parallel sides.

``classify_channels`` adds the Voronoi edge pieces (channels) between the
vertices, found by splitting every pair's bisector at its vertices and testing
each piece; it doubles as a consistency check of the vertex enumeration.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

__all__ = [
    "box_sides",
    "site_distances",
    "input_scale",
    "tangent_circles",
    "brute_force_vertices",
    "classify_channels",
    "HULL_END",
    "CORNER_END",
]

# Acceptance of a root: the three distances must agree to this relative
# tolerance (relative to max(|t|, local size of the triple)).
_RESIDUAL_RTOL = 1e-9
# Circles larger than this times the triple's size are taken to be at
# infinity.  Near a common tangent line of the triple the quadratic's leading
# coefficient is a rounding residue, and the root's position error grows like
# eps * (t/size)^2 * size: at t = 1e7 size it is already ~1e-2 size, so such a
# "vertex" is indistinguishable from the exact answer (no vertex: the root is
# at infinity, the three sites share a hull tangent line).
_FAR_RATIO = 1e7
# Merge distance for roots that are the same vertex, relative to input scale.
_MERGE_RTOL = 1e-7


# --------------------------------------------------------------------------
# Sites
# --------------------------------------------------------------------------

def box_sides(box):
    """The four box sides as ``(normals (4, 2), offsets (4,))``, in site order
    bottom, right, top, left, so that ``normals @ x - offsets`` is the signed
    distance of x to each side (positive inside the box)."""
    (x0, y0), (x1, y1) = box
    if not (x1 > x0 and y1 > y0):
        raise ValueError(f"box must be ((x0, y0), (x1, y1)) with x0 < x1, y0 < y1; got {box!r}")
    normals = np.array([[0.0, 1.0], [-1.0, 0.0], [0.0, -1.0], [1.0, 0.0]])
    offsets = np.array([y0, -x1, -y1, x0], dtype=float)
    return normals, offsets


def _as_input(centres, radii):
    centres = np.asarray(centres, dtype=float).reshape(-1, 2)
    radii = np.asarray(radii, dtype=float).reshape(-1)
    if len(centres) != len(radii):
        raise ValueError(f"{len(centres)} centres but {len(radii)} radii")
    return centres, radii


def site_distances(x, centres, radii, box=None):
    """Signed distance of point x (2,) to every site, shape (N,) or (N+4,)."""
    centres, radii = _as_input(centres, radii)
    x = np.asarray(x, dtype=float)
    d = np.hypot(x[0] - centres[:, 0], x[1] - centres[:, 1]) - radii
    if box is not None:
        normals, offsets = box_sides(box)
        d = np.concatenate([d, normals @ x - offsets])
    return d


def input_scale(centres, radii, box=None):
    """Size of the input's bounding box (discs' extents and the box)."""
    centres, radii = _as_input(centres, radii)
    lo = [np.inf, np.inf]
    hi = [-np.inf, -np.inf]
    if len(centres):
        lo = np.min(centres - radii[:, None], axis=0)
        hi = np.max(centres + radii[:, None], axis=0)
    if box is not None:
        lo = np.minimum(lo, box[0])
        hi = np.maximum(hi, box[1])
    if not np.all(np.isfinite(lo)):
        return 1.0
    scale = float(np.max(np.subtract(hi, lo)))
    return scale if scale > 0 else 1.0


# --------------------------------------------------------------------------
# Tangent circles of one triple
# --------------------------------------------------------------------------

def _triple_geometry(sites_triple, centres, radii, box):
    """Split a triple into discs [(index, c, r)] and lines [(index, n, b)]."""
    n_discs = len(centres)
    discs, lines = [], []
    sides = box_sides(box) if box is not None else None
    for i in sites_triple:
        i = int(i)
        if 0 <= i < n_discs:
            discs.append((i, centres[i], float(radii[i])))
        elif sides is not None and n_discs <= i < n_discs + 4:
            lines.append((i, sides[0][i - n_discs], float(sides[1][i - n_discs])))
        else:
            raise IndexError(f"site {i} does not exist ({n_discs} discs, box={box is not None})")
    return discs, lines


def _distances_local(xl, ref, discs, lines):
    """Distances of the translated point xl (= x - ref) to the triple's sites,
    discs first then lines; the translation keeps the cancellation-prone
    differences x - c small."""
    out = []
    for _, c, r in discs:
        out.append(math.hypot(xl[0] - (c[0] - ref[0]), xl[1] - (c[1] - ref[1])) - r)
    for _, n, b in lines:
        out.append(n[0] * xl[0] + n[1] * xl[1] + (n[0] * ref[0] + n[1] * ref[1] - b))
    return out


def _gradients_local(xl, ref, discs, lines):
    """Gradients of the distances above (unit vectors); None at a disc centre."""
    out = []
    for _, c, _r in discs:
        dx, dy = xl[0] - (c[0] - ref[0]), xl[1] - (c[1] - ref[1])
        rho = math.hypot(dx, dy)
        if rho == 0.0:
            return None
        out.append((dx / rho, dy / rho))
    for _, n, _b in lines:
        out.append((n[0], n[1]))
    return out


def _residual(xl, t, ref, discs, lines):
    return max(abs(d - t) for d in _distances_local(xl, ref, discs, lines))


def _polish(xl, t, ref, discs, lines, size):
    """A few Newton steps on  dist_i(x) - t = 0  (i = 1..3) to remove the
    rounding of the closed-form solve.  Steps are only taken if they are tiny
    (so a root never jumps to its twin near a double root, where the Jacobian
    is singular) and actually lower the residual."""
    best = _residual(xl, t, ref, discs, lines)
    length = max(abs(t), size)
    if best <= 1e-14 * length or best > 1e-4 * length:
        return xl, t, best  # already exact, or not a root at all (sign branch)
    for _ in range(3):
        grads = _gradients_local(xl, ref, discs, lines)
        if grads is None:
            break
        dists = _distances_local(xl, ref, discs, lines)
        jac = np.array([[gx, gy, -1.0] for gx, gy in grads])
        rhs = -np.array([d - t for d in dists])
        try:
            step = np.linalg.solve(jac, rhs)
        except np.linalg.LinAlgError:
            break
        if not np.all(np.isfinite(step)) or np.linalg.norm(step) > 1e-6 * length:
            break
        xn = (xl[0] + step[0], xl[1] + step[1])
        tn = t + step[2]
        res = _residual(xn, tn, ref, discs, lines)
        if res >= best:
            break
        xl, t, best = xn, tn, res
    return xl, t, best


def _quadratic_roots(a, b, c):
    """Real roots s of  a s^2 + 2 b s + c = 0,  cancellation-free.  A slightly
    negative discriminant (rounding at a double root) is treated as zero; the
    caller's residual test rejects the root if it was really complex."""
    disc = b * b - a * c
    if disc < 0.0:
        if disc < -1e-10 * (b * b + abs(a * c)):
            return []
        disc = 0.0
    sq = math.sqrt(disc)
    q = -(b + math.copysign(sq, b))  # |q| = |b| + sq: no cancellation
    roots = []
    if q != 0.0:
        roots.append(c / q)
    if a != 0.0:
        # q == 0 here means b == 0 and a*c == 0, hence c == 0: the double root 0.
        roots.append(q / a)
    if disc == 0.0 and len(roots) == 2:
        roots = roots[:1]  # one (double) root, reported once
    return roots


def tangent_circles(sites_triple, centres, radii, box=None):
    """Every circle externally tangent to three sites.

    Parameters
    ----------
    sites_triple : three site indices (see module docstring for numbering).
    centres (N, 2), radii (N,), box : None or ((x0, y0), (x1, y1)).

    Returns
    -------
    list of ``(center ndarray (2,), t float)`` with ``t >= 0`` and the signed
    distance of ``center`` to each of the three sites equal to t (to relative
    1e-9 of max(t, size of the triple)); both roots when two exist, ``[]`` when
    none does.  Roots with ``t > 1e7 * size of the triple`` are dropped as
    numerically at infinity (three sites on a common tangent line).  ``[]`` also for the continuum cases (identical or internally
    tangent discs, three same-direction parallel lines), which have no isolated
    tangent circle.  No emptiness test here: that is the caller's.
    """
    centres, radii = _as_input(centres, radii)
    if len(set(int(i) for i in sites_triple)) != 3:
        raise ValueError(f"need three distinct sites, got {tuple(sites_triple)}")
    discs, lines = _triple_geometry(sites_triple, centres, radii, box)

    # Work relative to the first disc of the triple (or the box centre for
    # three sides): every coordinate the solve sees is then of the size of the
    # triple, not of its position.
    if discs:
        ref = (float(discs[0][1][0]), float(discs[0][1][1]))
    else:
        (x0, y0), (x1, y1) = box
        ref = (0.5 * (x0 + x1), 0.5 * (y0 + y1))
    size = 0.0
    for _, c, r in discs:
        size = max(size, math.hypot(c[0] - ref[0], c[1] - ref[1]) + abs(r))
    for _, n, b in lines:
        size = max(size, abs(n[0] * ref[0] + n[1] * ref[1] - b))
    if size == 0.0:
        size = 1.0

    candidates = []  # (xl, t) in local coordinates
    if not discs:
        # Three lines  n_i.xl - t = b_i - n_i.ref : a 3x3 linear system.
        mat = np.array([[n[0], n[1], -1.0] for _, n, _ in lines])
        rhs = np.array([b - (n[0] * ref[0] + n[1] * ref[1]) for _, n, b in lines])
        det = np.linalg.det(mat)
        if abs(det) <= 1e-12:  # rows are O(1): same-direction parallel sides
            return []
        sol = np.linalg.solve(mat, rhs)
        candidates.append(((sol[0], sol[1]), sol[2]))
    else:
        r0 = discs[0][2]
        # Linear equations  row . (x, y, tau) = g  with tau = t + r0:
        #   disc k:  |x - c_k|^2 = (tau + rho_k)^2,  rho_k = r_k - r0, minus
        #            |x|^2 = tau^2  ->  c_k.x + rho_k tau = (|c_k|^2 - rho_k^2)/2
        #   line  :  n.x - tau = b - n.ref - r0
        rows, rhs = [], []
        for _, c, r in discs[1:]:
            cx, cy = c[0] - ref[0], c[1] - ref[1]
            rho = r - r0
            dist = math.hypot(cx, cy)
            rows.append((cx, cy, rho))
            rhs.append(0.5 * (dist - rho) * (dist + rho))  # factored: exact-ish near contact
        for _, n, b in lines:
            rows.append((n[0], n[1], -1.0))
            rhs.append(b - (n[0] * ref[0] + n[1] * ref[1]) - r0)
        (a0, a1), (g0, g1) = rows, rhs
        # Direction of the solution line; its components are the 2x2 minors.
        w = (a0[1] * a1[2] - a0[2] * a1[1],
             a0[2] * a1[0] - a0[0] * a1[2],
             a0[0] * a1[1] - a0[1] * a1[0])
        wn = math.sqrt(w[0] ** 2 + w[1] ** 2 + w[2] ** 2)
        if wn <= 1e-13 * math.sqrt(sum(a * a for a in a0) * sum(a * a for a in a1)):
            # Rank 1: proportional equations.  For distinct sites this needs
            # |c_k - c_0| = |r_k - r_0| (internally tangent / identical discs):
            # no isolated solution.
            return []
        # Particular solution: zero the unknown of the largest minor, Cramer on
        # the other two (the best-conditioned choice).
        k = max(range(3), key=lambda m: abs(w[m]))
        i, j = [m for m in range(3) if m != k]
        det = a0[i] * a1[j] - a0[j] * a1[i]
        v0 = [0.0, 0.0, 0.0]
        v0[i] = (g0 * a1[j] - g1 * a0[j]) / det
        v0[j] = (a0[i] * g1 - a1[i] * g0) / det
        w = [wk / wn for wk in w]
        # Move v0 to the point of the line closest to the origin, so that no
        # large offset cancels against s*w at the roots.
        proj = v0[0] * w[0] + v0[1] * w[1] + v0[2] * w[2]
        v0 = [v0[m] - proj * w[m] for m in range(3)]
        # |x|^2 - tau^2 = 0 on v = v0 + s w  (Minkowski form diag(1, 1, -1)).
        qa = w[0] * w[0] + w[1] * w[1] - w[2] * w[2]
        qb = w[0] * v0[0] + w[1] * v0[1] - w[2] * v0[2]
        qc = v0[0] * v0[0] + v0[1] * v0[1] - v0[2] * v0[2]
        for s in _quadratic_roots(qa, qb, qc):
            # tau < 0 is the sign-branch root |x| = -tau; the residual test
            # below rejects it (and the analogous branch of the other discs).
            candidates.append(((v0[0] + s * w[0], v0[1] + s * w[1]), v0[2] + s * w[2] - r0))

    out = []
    for xl, t in candidates:
        if not (math.isfinite(xl[0]) and math.isfinite(xl[1]) and math.isfinite(t)):
            continue
        xl, t, res = _polish(xl, t, ref, discs, lines, size)
        tol = _RESIDUAL_RTOL * max(abs(t), size)
        if res > tol or t < -tol or t > _FAR_RATIO * size:
            continue
        t = max(t, 0.0)  # -tol <= t < 0 is a rounded touching point
        center = np.array([xl[0] + ref[0], xl[1] + ref[1]])
        if any(np.linalg.norm(center - c2) <= tol for c2, _ in out):
            continue  # a double root that survived as two copies
        out.append((center, float(t)))
    return out


# --------------------------------------------------------------------------
# Voronoi vertices
# --------------------------------------------------------------------------

def brute_force_vertices(centres, radii, box=None, rtol=1e-9):
    """All generalized Voronoi vertices, by enumerating every triple of sites.

    Parameters
    ----------
    centres : (N, 2) disc centres.
    radii : (N,) disc radii.
    box : None (discs in the plane) or ((x0, y0), (x1, y1)); then the four
        sides are sites N..N+3 (bottom, right, top, left).
    rtol : a site is *strictly closer* than t, which kills a candidate, if its
        distance is below ``t - rtol*t - rtol*scale`` (scale = size of the
        input's bounding box); within that band of t it *touches* the circle
        and belongs to the vertex.

    Returns
    -------
    list of dicts ``{"sites": tuple (sorted, >= 3 indices), "center":
    ndarray (2,), "radius": float t}`` sorted by (sites, center).  Roots whose
    centres coincide to ``1e-7 * scale`` are one vertex whose site set is the
    union (e.g. four sites for each cell of a square lattice of equal discs);
    its centre and radius are the mean over the merged roots.
    """
    centres, radii = _as_input(centres, radii)
    n_sites = len(centres) + (4 if box is not None else 0)
    scale = input_scale(centres, radii, box)
    abs_tol = rtol * scale

    roots = []  # (center, t, set of sites)
    for triple in itertools.combinations(range(n_sites), 3):
        for center, t in tangent_circles(triple, centres, radii, box):
            if box is not None:
                (x0, y0), (x1, y1) = box
                if not (x0 - abs_tol <= center[0] <= x1 + abs_tol
                        and y0 - abs_tol <= center[1] <= y1 + abs_tol):
                    continue
            d = site_distances(center, centres, radii, box)
            tol = rtol * abs(t) + abs_tol
            if np.any(d < t - tol):
                continue  # a site enters the circle: not a Voronoi vertex
            # Sites touching to tolerance belong to the vertex even if (through
            # rounding) their own triples did not produce a mergeable root.
            touching = set(np.flatnonzero(d <= t + tol).tolist()) | set(triple)
            roots.append((center, t, touching))

    # Single-linkage merge of coincident roots (union-find).
    parent = list(range(len(roots)))

    def find(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    merge_tol = _MERGE_RTOL * scale
    for i, j in itertools.combinations(range(len(roots)), 2):
        if np.linalg.norm(roots[i][0] - roots[j][0]) <= merge_tol:
            parent[find(i)] = find(j)
    groups = {}
    for i in range(len(roots)):
        groups.setdefault(find(i), []).append(i)

    vertices = []
    for members in groups.values():
        sites = set()
        for m in members:
            sites |= roots[m][2]
        vertices.append({
            "sites": tuple(sorted(int(s) for s in sites)),
            "center": np.mean([roots[m][0] for m in members], axis=0),
            "radius": float(np.mean([roots[m][1] for m in members])),
        })
    vertices.sort(key=lambda v: (v["sites"], tuple(v["center"])))
    return vertices


# --------------------------------------------------------------------------
# Channels (Voronoi edge pieces)
# --------------------------------------------------------------------------

SQRT2 = math.sqrt(2.0)
HULL_END = -1    # channel end at infinity (plane mode: a hull channel)
CORNER_END = -2  # channel end at a box corner (the degenerate wall-wall channel)


class _Bisector:
    """The bisector {dist_a = dist_b} of two sites as a curve x(p), p in an
    open interval (lo, hi), with the inverse p(x) for points on it.

    * disc a and disc or line b: p is the angle of x - c_a relative to the
      direction e at the middle of the allowed range, x = c_a + rho(u) u with
      the gdp.md formulas  rho = (|d|^2 - dr^2) / (2 (dr - d.u)),  d = c_a - c_b,
      dr = r_b - r_a  (disc b)  and  rho = (h + r_a) / (1 - n.u),  h = n.c_a - b
      (line b); rho is finite and positive exactly for |p| < half-width.
    * two sides: the straight bisector inside the box, p its arc length.
    """

    def __init__(self, a, b, centres, radii, box):
        n_discs = len(centres)
        self.line_line = a >= n_discs and b >= n_discs
        self.valid = True
        if self.line_line:
            (x0, y0), (x1, y1) = box
            normals, _ = box_sides(box)
            na, nb = normals[a - n_discs], normals[b - n_discs]
            if abs(na @ nb) > 0.5:  # opposite sides: the mid-line
                self.origin = np.array([0.5 * (x0 + x1), 0.5 * (y0 + y1)])
                self.dir = np.array([-na[1], na[0]])
                half = 0.5 * (abs(self.dir[0]) * (x1 - x0) + abs(self.dir[1]) * (y1 - y0))
                self.lo, self.hi = -half, half
                self.corner_lo = False
            else:  # adjacent sides: the diagonal ray from their corner
                # corner = the point on both lines: n.x = b for both
                _, offsets = box_sides(box)
                mat = np.array([na, nb])
                self.origin = np.linalg.solve(mat, [offsets[a - n_discs], offsets[b - n_discs]])
                self.dir = (na + nb) / np.linalg.norm(na + nb)
                self.lo, self.hi = 0.0, SQRT2 * min(x1 - x0, y1 - y0)
                self.corner_lo = True
            return
        self.corner_lo = False
        self.ca = centres[a]
        self.ra = float(radii[a])
        if b < n_discs:
            d = centres[a] - centres[b]
            dr = float(radii[b] - radii[a])
            nd = float(np.hypot(*d))
            if nd <= abs(dr):  # nested discs: no bisector curve
                self.valid = False
                return
            self.num = 0.5 * (nd * nd - dr * dr)
            self.vec, self.off = d, dr           # denominator  off - vec.u
            self.e = -d / nd
            self.half = math.acos(max(-1.0, min(1.0, -dr / nd)))
        else:
            normals, offsets = box_sides(box)
            nb, bb = normals[b - n_discs], offsets[b - n_discs]
            self.num = float(nb @ centres[a] - bb) + self.ra
            self.vec, self.off = nb, 1.0         # denominator  1 - n.u
            self.e = -nb
            self.half = math.pi
        self.lo, self.hi = -self.half, self.half
        self.theta_e = math.atan2(self.e[1], self.e[0])

    def point(self, p):
        if self.line_line:
            return self.origin + p * self.dir
        th = self.theta_e + p
        u = np.array([math.cos(th), math.sin(th)])
        return self.ca + self.num / (self.off - self.vec @ u) * u

    def param(self, x):
        if self.line_line:
            return float((x - self.origin) @ self.dir)
        th = math.atan2(x[1] - self.ca[1], x[0] - self.ca[0]) - self.theta_e
        return (th + math.pi) % (2 * math.pi) - math.pi



def classify_channels(centres, radii, box=None, samples=5, rtol=1e-9, vertices=None):
    """Every channel (connected Voronoi edge piece) by brute force.

    For each pair of sites (a, b) the bisector is split at the parameters of
    the Voronoi vertices that contain both a and b; between two consecutive
    breakpoints membership of the Voronoi diagram cannot change (it changes
    only where a third site becomes equidistant, i.e. at a vertex), so each
    piece is tested at ``samples`` interior points.  Mixed answers mean a
    vertex is missing and raise ``RuntimeError``: this is also a consistency
    check of :func:`brute_force_vertices`.

    Returns ``(vertices, channels)``; vertices as from
    :func:`brute_force_vertices` (or the list passed in), channels a list of
    dicts ``{"sites": (a, b) with a < b, "ends": (i, j)}`` where an end is an
    index into ``vertices``, ``HULL_END`` (-1, unbounded: plane mode) or
    ``CORNER_END`` (-2, a box corner), ordered along the bisector (angle on disc
    a, or from the corner); sorted by (sites, ends).  Two channels with the same
    sites are a split edge (paper Fig. 4).  Nested discs have no bisector and
    no channel.
    """
    centres, radii = _as_input(centres, radii)
    if vertices is None:
        vertices = brute_force_vertices(centres, radii, box, rtol)
    n_sites = len(centres) + (4 if box is not None else 0)
    scale = input_scale(centres, radii, box)
    channels = []
    for a, b in itertools.combinations(range(n_sites), 2):
        bis = _Bisector(a, b, centres, radii, box)
        if not bis.valid:
            continue
        on = [(bis.param(v["center"]), k) for k, v in enumerate(vertices)
              if a in v["sites"] and b in v["sites"]]
        on.sort()
        breaks = [bis.lo] + [p for p, _ in on] + [bis.hi]
        labels = [CORNER_END if bis.corner_lo else HULL_END] + [k for _, k in on] + [HULL_END]
        for m in range(len(breaks) - 1):
            p0, p1 = breaks[m], breaks[m + 1]
            if p1 <= p0:
                continue
            inside = {_on_diagram(bis.point(p0 + (p1 - p0) * (q + 0.5) / samples),
                                  a, b, centres, radii, box, rtol, scale)
                      for q in range(samples)}
            if len(inside) > 1:
                raise RuntimeError(f"bisector of sites {a}, {b} changes membership between "
                                   f"breakpoints {labels[m]} and {labels[m + 1]}: a vertex is missing")
            if inside.pop():
                channels.append({"sites": (a, b), "ends": (labels[m], labels[m + 1])})
    channels.sort(key=lambda c: (c["sites"], c["ends"]))
    return vertices, channels


def _on_diagram(x, a, b, centres, radii, box, rtol, scale):
    """Is x (a point of the bisector of a, b) a Voronoi point of a and b?"""
    if not np.all(np.isfinite(x)):
        return False
    d = site_distances(x, centres, radii, box)
    t = 0.5 * (d[a] + d[b])
    others = np.delete(d, [a, b])
    if box is not None and np.any(d[len(centres):] < -rtol * scale):
        return False  # outside the box
    return bool(np.all(others >= t - (rtol * abs(t) + rtol * scale)))
