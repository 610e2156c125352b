"""The conforming curved mesh of a partition, box or hull mode (the minimal one by default).

Cells (all placed by the exact element maps, gdmesh.elements.maps):
- channel (a, b) with a disc: K layers (default 1) of curved quadrilaterals,
  the range [alpha, beta] cut into n equal parts of s, n the smallest count for
  which no arc on a (angle s) nor on disc b (angle of proj_b(x(s))) exceeds the
  maximum angle. Cell (i, j), (xi, eta) in [-1, 1]^2 ->
  J(s_i + (eta+1)/2 (s_{i+1} - s_i), (j + (xi+1)/2) / K).
  A channel between two box sides is straight: quads, or at a box corner (where
  its side lam = const collapses to the corner) a triangle.
- triangle: the straight triangle over its touching points (barycentric), cut
  regularly into K^2 triangles whose side points are the channel ends' lam = j / K.
- disc interior: a fan of curved triangles from the centre c, one per arc of
  the disc's boundary cut by its channels. The arc takes the nodes the channel
  puts on it: with A(t) = J(s_p + t (s_q - s_p), lam_side) (lam_side 0 on site
  a, 1 on site b), the fan cell maps barycentric (l0, l1, l2) to
  c + (1 - l0) (A(l2 / (l1 + l2)) - c). So disc b of a channel sees exactly
  the channel's (not equispaced) angles.
- ``cells="tri"``: every channel quad is cut along one diagonal into two
  triangles mapped through the same J (its parameter square cut in two). A cut
  is taken only if both triangles are certainly valid (every Bernstein
  coefficient of det J positive, gmsh's criterion); where neither diagonal
  passes (thin cells whose width changes fast), the channel piece is cut
  twice as fine along s, until all pass (refinement only where needed).
- ``size=H``: no cell edge longer than H (curve length): channel pieces cut
  along s until every side on a and b is within H / sqrt 2, K raised until
  every segment across a channel (at the subdivision points; the triangles'
  sides are such segments) and every side of a box-corner triangle is within
  H / K (H / (K sqrt 2) for triangles only), and each disc cut into
  R = ceil(r sqrt 2 / H) rings: ring vertices on the spokes at radius j / R,
  the polar fan map c + rho (A(t) - c), a small fan triangle inside and two
  triangles per ring cell. The sqrt 2 keeps the diagonals of the cells cut in
  two within H. K is global (a triangle's three sides must have K parts each).
Hull mode (no box): a channel end marked -1 is the outer common tangent segment
J(s_end, lam), a straight boundary side (its two points get corner ids, merged
where two hull ends meet on a disc that only touches a straight hull side); the
gaps of a disc's circle between its hull ends (the hull arcs) are fanned like
channel arcs (arc c + r u(s), cut at max_angle and h). The open edges (K per
hull end, one per hull-arc fan cell) are the line group "boundary". The channel
map meets the tangent segment tangentially (det J = 0 all along it), so the
s-cell at a hull end is HULL_CELL of an equal part (_cut) and its nodes are
pulled from the end (_hull_warp). Channel quads are checked by sampled det J and
their pieces cut finer where one is not positive (_quad_refine; hull mode only).
Zero-length channels (co-circular splits) give no cells: the two triangles
at their ends share that side directly.

Numbering: corners are the triangles' touching points (merged across
zero-length channels), the box corners, the channels' inner subdivision points
and the disc centres. Edge nodes are numbered once per edge (sorted corner
pair, np.unique), interior nodes per cell. Everything is vectorized over cells.

Touching sites (a channel of zero width at one point s* inside its range,
disc-disc or disc-side, gap <= 1e-9 of the input size as in validation): the
mesh keeps the exact geometry and meets the cusp with a vertex at the contact
point. The channel is cut at s* into two pieces; the cell on each side of s*
is a curved triangle (A, B, C) with C the contact point: the collapsed quad,
(l0, l1, l2) -> J(s_i + l2 (s* - s_i), l1 / (l0 + l1)). Its sides on a and b
are tangent at C, so its Jacobian vanishes at C (and only there). gmsh's
minSICN of these cusp cells (two per contact and layer), a bound that includes
the corner C, is therefore about 0: positive at orders 1 and 2, slightly
negative at order 3 (-2e-3 on samples/touching.csv) because the cubic arcs
of a and b cross at C at a tiny angle. det J > 0 at every Gauss point of
every cell, and every cell without a corner at a contact has minSICN > 0.
The two discs' fans have an ordinary vertex at C. (Cutting the cusp off
instead would change the geometry or the inclusions' contact.)
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from gdmesh.elements.maps import channel_map, triangle_map
from gdmesh.errors import GdmeshError, InputError
from gdmesh.inclusions.validate import coordinate_scale, gap_tolerance
from gdmesh.geometry.bisector import channel_points
from gdmesh.geometry.frame import Frame
from gdmesh.geometry.sites import SIDE_NAMES
from gdmesh.mesh.quality import edge_columns, jacobian_range, triangles_certainly_valid
from gdmesh.mesh.reference import EDGES, n_interior, reference_nodes

PART_INCLUSION, PART_CHANNEL, PART_TRIANGLE = 0, 1, 2
HULL_NAME = "boundary"  # the line group of a hull domain's boundary
HULL_WARP = 0.5  # see _hull_warp
SAMPLES = 16  # per channel piece, to find the largest angular rate on disc b


class MeshError(GdmeshError):
    """The mesh could not be built valid (exit 1)."""


@dataclass
class CellBlock:
    kind: str  # 'tri' or 'quad'
    conn: np.ndarray  # (m, nodes per cell), Gmsh node order
    material: np.ndarray  # (m,) physical id
    part: np.ndarray  # (m,) 0 inclusion interior, 1 channel, 2 triangle
    site: np.ndarray  # (m,) inclusion index for part 0, else -1


@dataclass
class Mesh:
    nodes: np.ndarray  # (n, 2), in the partition's frame (world_nodes() in the input's coordinates)
    order: int
    blocks: list
    lines: dict  # side name (or "boundary", hull mode) -> (m, order + 1) node ids, Gmsh line order, counterclockwise
    physical: dict  # name -> (dim, id), in id order
    stats: dict = field(default_factory=dict)
    frame: Frame = field(default_factory=Frame.identity)

    def world_nodes(self) -> np.ndarray:
        """The nodes in the input's coordinates (what the files hold)."""
        return self.frame.to_world(self.nodes)

    @property
    def n_cells(self) -> int:
        return sum(len(b.conn) for b in self.blocks)


# ---------------------------------------------------------------- cell groups before numbering

@dataclass
class _Group:
    """Cells of one kind placed by one map: corner vertex ids and a map of reference points."""

    kind: str
    verts: np.ndarray  # (m, 3 or 4) global corner ids
    place: callable  # (cells (m,), ref (k, 2)) -> (m, k, 2)
    part: int
    site: np.ndarray  # (m,)


def _ceil(x):
    """ceil, with the 1e-9 slack the checks allow: an arc of exactly 3 x max_angle is 3 parts, whatever
    its last bit (symmetric inputs must give symmetric meshes)."""
    return np.ceil(np.asarray(x) / (1 + 1e-9))


def _subdivisions(part, ch, s0, s1, max_angle, h=None):
    """Number of equal parts of s in [s0, s1] of channels ``ch`` so that no arc on site a
    (angle s) nor on disc b (angle of proj_b(x(s))) exceeds max_angle and, with ``h``, no
    side (arc length on a disc, length on a box side) exceeds h. Started from the largest
    sampled rate on b, then checked at the actual subdivision points and raised until true."""
    sites = part.sites
    nd = sites.n_discs
    length = s1 - s0
    a, b = part.channel_sites[ch, 0], part.channel_sites[ch, 1]
    ra = np.where(a < nd, sites.radii[np.minimum(a, nd - 1)] if nd else 1.0, 1.0)
    n = np.where(a < nd, _ceil(length / max_angle), 1.0)
    if h is not None:
        n = np.maximum(n, _ceil(length * ra / h))  # s is the angle on a disc, the length on a side
    bdisc = b < nd
    rb = np.where(bdisc, sites.radii[np.minimum(b, nd - 1)] if nd else 1.0, 1.0)

    def b_sides(idx, t):
        """Angles (b a disc) or lengths (b a side) of b's sides between parameters t (k, q)."""
        s = s0[idx, None] + t * length[idx, None]
        _, pb = channel_points(sites, a[idx, None], b[idx, None], s)
        v = pb - sites.centres[np.minimum(b[idx], max(nd - 1, 0))][:, None, :]
        th = np.arctan2(v[..., 1], v[..., 0])
        ang = np.abs(np.angle(np.exp(1j * np.diff(th, axis=1))))
        seg = np.linalg.norm(np.diff(pb, axis=1), axis=2)
        return np.where(bdisc[idx, None], ang, 0.0), np.where(bdisc[idx, None], rb[idx, None] * ang, seg)

    def need(ang, ln):
        k = ang / max_angle
        if h is not None:
            k = np.maximum(k, ln / h)
        return k

    idx = np.flatnonzero(bdisc | (h is not None))
    if len(idx):
        t = np.broadcast_to(np.linspace(0.0, 1.0, SAMPLES + 1), (len(idx), SAMPLES + 1))
        ang, ln = b_sides(idx, t)
        n[idx] = np.maximum(n[idx], _ceil(need(ang, ln).max(axis=1) * SAMPLES))
    n = np.maximum(n, 1).astype(np.int64)
    for _ in range(8):  # the actual sides at the chosen points
        if not len(idx):
            break
        counts = n[idx]
        width = int(counts.max()) + 1
        t = np.minimum(np.arange(width)[None, :] / counts[:, None], 1.0)
        ang, ln = b_sides(idx, t)
        over = need(ang, ln).max(axis=1) * (1 + 1e-9)
        bad = over > 1.0
        if not bad.any():
            break
        n[idx[bad]] = np.maximum(n[idx[bad]] + 1, np.ceil(n[idx[bad]] * over[bad])).astype(np.int64)
    return n


def _layers_for(part, pc, ps0, ps1, n_sub, corner_channels, box_corners, h):
    """Smallest K for which every segment across a channel at its subdivision points (and the
    triangles' sides, which are channel ends) and every side of a box-corner triangle,
    divided by K, is at most h."""
    longest = 0.0
    if len(pc):
        width = int(n_sub.max()) + 1
        t = np.minimum(np.arange(width)[None, :] / n_sub[:, None], 1.0)
        s = ps0[:, None] + t * (ps1 - ps0)[:, None]
        pa, pb = channel_points(part.sites, part.channel_sites[pc, 0, None], part.channel_sites[pc, 1, None], s)
        longest = float(np.linalg.norm(pb - pa, axis=2).max())
    longest = max(longest, float(np.linalg.norm(part.triangle_points - np.roll(part.triangle_points, 1, axis=1),
                                                axis=2).max()) if part.n_triangles else 0.0)
    # the corner triangle's sides on the walls: from the corner to its other two points (4 channels)
    for e in corner_channels:
        pts = part.channel_corners[e]
        corner = box_corners[np.argmin(np.linalg.norm(box_corners[:, None] - pts[None], axis=2).min(axis=1))]
        longest = max(longest, float(np.linalg.norm(pts - corner, axis=1).max()))
    return max(1, int(_ceil(longest / h)))


CONTACT_RTOL = 1e-9  # hull-end points closer than this (times the input size) are one point


def _contacts(part, ch):
    """s* of the contact point of each channel whose sites touch, else NaN: touching as the
    validation reports it (gap_tolerance), so a pair it calls apart is meshed apart.

    Disc-disc: the direction from c_a to c_b; disc-side: the direction -n of the side."""
    sites = part.sites
    nd = sites.n_discs
    a, b = part.channel_sites[ch, 0], part.channel_sites[ch, 1]
    rng = part.channel_range[ch]
    out = np.full(len(ch), np.nan)
    disc_a = a < nd
    if not disc_a.any():
        return out
    ca, ra = sites.centres[np.where(disc_a, a, 0)], sites.radii[np.where(disc_a, a, 0)]
    bi = np.where(b < nd, b, 0)
    gap_disc = np.linalg.norm(sites.centres[bi] - ca, axis=1) - ra - sites.radii[bi]
    d = sites.centres[bi] - ca
    s_disc = np.arctan2(d[:, 1], d[:, 0])
    if len(sites.offsets):
        wi = np.where(b < nd, 0, b - nd)
        nrm = sites.normals[wi]
        gap_side = np.einsum("ij,ij->i", ca, nrm) - sites.offsets[wi] - ra
        s_side = np.arctan2(-nrm[:, 1], -nrm[:, 0])
        gap = np.where(b < nd, gap_disc, gap_side)
        sc = np.where(b < nd, s_disc, s_side)
    else:
        gap, sc = gap_disc, s_disc
    scale = coordinate_scale(sites.centres, sites.radii)
    hit = disc_a & (gap <= gap_tolerance(np.where(b < nd, ra + sites.radii[bi], ra), scale))
    # into [alpha, beta]: the range is a counterclockwise arc from alpha
    sc = rng[:, 0] + np.mod(sc - rng[:, 0], 2 * np.pi)
    inside = sc < rng[:, 1]
    if np.any(hit & ~inside):
        raise MeshError("a contact point at the end of a channel (three sites meeting at a point)")
    out[hit] = sc[hit]
    return out


def _end_corners(part, e, t):
    """Touching-point ids (3 t + k) of channel e's sites a and b in its end triangle t."""
    tc, ts = part.triangle_channels[t], part.triangle_sites[t]
    hit = tc == e[:, None]
    if not hit.any(axis=1).all():
        raise MeshError("a channel is not a side of its end triangle (inconsistent partition)")
    k = np.argmax(hit, axis=1)
    first_a = ts[np.arange(len(t)), k] == part.channel_sites[e, 0]
    k1 = (k + 1) % 3
    return 3 * t + np.where(first_a, k, k1), 3 * t + np.where(first_a, k1, k)


# the parameter square (lam, s fraction) of a channel cell, corners in quad order, and its two splits
UNIT_SQUARE = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
SPLITS = (((0, 1, 2), (0, 2, 3)), ((0, 1, 3), (1, 2, 3)))
MAX_SPLIT_ROUNDS = 10


def _layer_cells(n_sub, pieces):
    """For the cells along the given channel pieces: each cell's piece, its index
    along the piece, and the piece's number of cells."""
    ns = n_sub[pieces]
    e_pos = np.repeat(pieces, ns)
    i_of = np.arange(len(e_pos)) - np.repeat(np.cumsum(ns) - ns, ns)
    return e_pos, i_of, n_sub[e_pos]


def _quad_refine(part, pc, ps0, ps1, n_sub, K, order, start_c, end_c, hl, hh, rounds=6):
    """n_sub raised (doubling the equal parts) on the pieces where a channel quad's det J, sampled
    at a 7 x 7 lattice, is not positive (cells at a contact or a hull end are not checked)."""
    ref, _ = reference_nodes("quad", order)
    n_sub = n_sub.copy()
    pending = np.arange(len(pc))
    for done in range(rounds + 1):  # the last pass only checks the last refinement
        e_pos, i_of, nn = _layer_cells(n_sub, pending)
        lo, hi = hl[e_pos], hh[e_pos]
        skip = ((start_c[e_pos] | lo) & (i_of == 0)) | ((end_c[e_pos] | hi) & (i_of + 1 == nn))
        cell = np.flatnonzero(~skip)
        if not len(cell):
            break
        s0, s1 = ps0[e_pos[cell]], ps1[e_pos[cell]]
        t_lo = _cut(i_of[cell], nn[cell], lo[cell], hi[cell])
        t_hi = _cut(i_of[cell] + 1, nn[cell], lo[cell], hi[cell])
        sc = np.repeat(np.arange(len(cell)), K)
        jl = np.tile(np.arange(K), len(cell))
        frac = (ref[None, :, 1] + 1) / 2
        s = (s0 + t_lo * (s1 - s0))[sc, None] + frac * ((t_hi - t_lo) * (s1 - s0))[sc, None]
        xy = channel_map(part, pc[e_pos[cell]][sc, None], s, (jl[:, None] + (ref[None, :, 0] + 1) / 2) / K)
        jmin, _ = jacobian_range(xy.reshape(-1, 2), "quad", np.arange(xy.shape[0] * xy.shape[1]).reshape(xy.shape[:2]))
        bad = np.unique(e_pos[cell][sc[~(jmin > 0)]])
        if not len(bad):
            break
        if done == rounds:
            raise MeshError(f"channel quads still inverted after {rounds} refinements")
        n_sub[bad] = _doubled(n_sub[bad], hl[bad], hh[bad])
        pending = bad
    return n_sub


def _doubled(n_sub, at_start, at_end):
    """Twice the equal parts of a piece, the short hull-end cells (see _cut) kept single."""
    return 2 * n_sub - at_start - at_end


def _tri_split(part, pc, ps0, ps1, n_sub, K, order, starts_at_contact, ends_at_contact, size,
               starts_at_hull, ends_at_hull):
    """Diagonal (0: corners 0-2, 1: corners 1-3) of every layer cell, and the final n_sub.

    Each round checks only the pieces refined in the round before; a last pass gives all cells."""
    ref, _ = reference_nodes("tri", order)
    bary = _tri_bary(ref)
    t9 = np.linspace(0.0, 1.0, 9)
    n_sub = n_sub.copy()

    def check(pieces):
        """Per layer cell of ``pieces``: the chosen diagonal or -1, and the cell's piece."""
        e_pos, i_of, nn = _layer_cells(n_sub, pieces)
        m = len(e_pos)
        s0, s1 = ps0[e_pos], ps1[e_pos]
        hl, hh = starts_at_hull[e_pos], ends_at_hull[e_pos]
        s_lo = s0 + _cut(i_of, nn, hl, hh) * (s1 - s0)
        s_hi = np.where(i_of + 1 == nn, s1, s0 + _cut(i_of + 1, nn, hl, hh) * (s1 - s0))
        sc = np.repeat(np.arange(m), K)
        jl = np.tile(np.arange(K), m)
        ch = pc[e_pos][sc, None]
        cusp = ((starts_at_contact[e_pos] & (i_of == 0)) | (ends_at_contact[e_pos] & (i_of + 1 == nn)))[sc]
        # at a hull end both corners are tangent points (a zero angle): det J = 0 there is allowed
        free = np.zeros((m * K, 4), bool)
        free[:, [0, 1]] = (hl & (i_of == 0))[sc, None]
        free[:, [2, 3]] = (hh & (i_of + 1 == nn))[sc, None]
        ok = np.zeros((2, m * K), bool)
        for d in (0, 1):
            good = np.ones(m * K, bool)
            for corners in SPLITS[d]:
                ab = bary @ UNIT_SQUARE[list(corners)]  # (k, 2) parameter points of the triangle's nodes
                s = s_lo[sc, None] + _hull_warp(ab[None, :, 1], free[:, :1], free[:, 2:3]) * (s_hi - s_lo)[sc, None]
                good &= triangles_certainly_valid(channel_map(part, ch, s, (jl[:, None] + ab[None, :, 0]) / K), order,
                                                  free=free[:, list(corners)])
            ok[d] = good
        # prefer the shorter diagonal (a curve: sampled length); with --size it must fit in H
        length = np.empty((2, m * K))
        for d, (lam, frac) in enumerate(((t9, t9), (1.0 - t9, t9))):
            s = s_lo[sc, None] + _hull_warp(frac[None], free[:, :1], free[:, 2:3]) * (s_hi - s_lo)[sc, None]
            xy = channel_map(part, ch, s, (jl[:, None] + lam[None]) / K)
            length[d] = np.linalg.norm(np.diff(xy, axis=1), axis=2).sum(axis=1)
        if size is not None:
            ok &= length <= size
        ok[:, cusp] = True  # cusp cells are triangles already
        d = np.where(ok[0] & (~ok[1] | (length[0] <= length[1])), 0, np.where(ok[1], 1, -1))
        # a hull-end cell has a zero angle at both tangent points (the geometry's cusp): where no
        # diagonal is certainly valid up to those corners, the shorter one (refining would not help)
        hull_cell = free.any(axis=1) & (d < 0)
        d[hull_cell] = np.where(length[0, hull_cell] <= length[1, hull_cell], 0, 1)
        return d, e_pos[sc]

    pending = np.arange(len(pc))
    for _ in range(MAX_SPLIT_ROUNDS):
        d, owner = check(pending)
        bad = np.unique(owner[d < 0])
        if not len(bad):
            break
        n_sub[bad] = _doubled(n_sub[bad], starts_at_hull[bad], ends_at_hull[bad])
        pending = bad
    else:
        raise MeshError("--cells tri: some channel cells admit no valid split into triangles")
    if len(pending) < len(pc):  # the settled pieces were checked at their final counts: one pass for all
        d, _ = check(np.arange(len(pc)))
    if np.any(d < 0):
        raise MeshError("--cells tri: some channel cells admit no valid split into triangles")
    return d, n_sub


def _lattice(corners, sides, K, next_id):
    """Regular refinement of triangles into K^2: (verts (m K^2, 3), bary (m K^2, 3, 3) of the
    sub-triangle corners in the parent, parent (m K^2,), next_id).

    ``corners`` (m, 3) ids; ``sides`` (m, 3, K - 1) ids of the inner points of side k from
    corner k to corner k + 1; the (K - 1)(K - 2) / 2 inner points get new ids."""
    m = len(corners)
    pts = [(i, j, K - i - j) for i in range(K + 1) for j in range(K + 1 - i)]  # (i0, i1, i2)
    index = {p: n for n, p in enumerate(pts)}
    ids = np.empty((m, len(pts)), np.int64)
    n_in = 0
    for n, (i0, i1, i2) in enumerate(pts):
        lat = (i0, i1, i2)
        if K in lat:
            ids[:, n] = corners[:, lat.index(K)]
            continue
        zero = [k for k in range(3) if lat[k] == 0]
        if zero:  # on side k (corner k -> k + 1) opposite the corner k + 2 with i = 0
            k = (zero[0] + 1) % 3
            ids[:, n] = sides[:, k, lat[(k + 1) % 3] - 1]
        else:
            ids[:, n] = next_id + np.arange(m) * max((K - 1) * (K - 2) // 2, 1) + n_in
            n_in += 1
    next_id += m * ((K - 1) * (K - 2) // 2)
    tris = []
    for (i0, i1, i2) in pts:
        if i0 >= 1:  # "up": towards corner 0
            tris.append(((i0, i1, i2), (i0 - 1, i1 + 1, i2), (i0 - 1, i1, i2 + 1)))
        if i0 >= 1 and i1 >= 1 and i2 < K:
            tris.append(((i0, i1, i2), (i0 - 1, i1, i2 + 1), (i0, i1 - 1, i2 + 1)))
    ok = []
    for t in tris:
        if all(min(p) >= 0 and sum(p) == K for p in t):
            b = np.array(t, float) / K
            u, v = b[1] - b[0], b[2] - b[0]
            if u[1] * v[2] - u[2] * v[1] < 0:  # orientation in (l1, l2)
                t = (t[0], t[2], t[1])
            ok.append(t)
    ok = sorted(set(ok))
    sub = np.array([[index[p] for p in t] for t in ok])  # (K^2, 3)
    bary = np.array([[np.array(p, float) / K for p in t] for t in ok])  # (K^2, 3, 3)
    verts = ids[:, sub].reshape(-1, 3)
    parent = np.repeat(np.arange(m), len(ok))
    return verts, np.tile(bary, (m, 1, 1)), parent, next_id


HULL_CELL = 0.25  # the cell at a hull end: this fraction of the piece's equal parts


def _cut(k, n, lo, hi):
    """Fraction of the piece's range at cut k of n cells: equal parts, but with a hull end
    (``lo`` at the start, ``hi`` at the end) the cell there is HULL_CELL of a part (the piece
    has n - lo - hi equal parts and one short cell per hull end)."""
    k, n = np.asarray(k), np.asarray(n)
    lo, hi = np.asarray(lo, np.int64), np.asarray(hi, np.int64)
    base = n - lo - hi
    t = (k - lo) / base
    t = np.where((lo == 1) & (k == 1), HULL_CELL / base, t)
    t = np.where((hi == 1) & (k == n - 1), 1.0 - HULL_CELL / base, t)
    return np.where(k <= 0, 0.0, np.where(k >= n, 1.0, t))


def _hull_warp(frac, lo, hi):
    """The s fraction of a cell at a hull end, pulled away from the end: v + HULL_WARP v (1 - v)
    from it. There the channel map J meets the tangent segment tangentially (the channel's height
    above it grows like the square of the distance in s), so a cell placed at equal steps of s
    has det J = 0 all along the segment (its nodes' heights are those of an exact parabola);
    pulled, the height grows linearly from the segment, and the cell is valid."""
    frac = np.asarray(frac, float)
    w = HULL_WARP * frac * (1.0 - frac)
    return np.where(lo, frac + w, np.where(hi, frac - w, frac))


def _tri_bary(ref):
    return np.stack([1.0 - ref[:, 0] - ref[:, 1], ref[:, 0], ref[:, 1]], axis=1)


def default_max_angle(order: int) -> float:
    """Largest arc angle (degrees) by default: 30, and 22.5 at order 3.

    The area error of a Lagrange arc through equispaced angles is about
    2.3e-5 of the disc at order 3 with 30 degree arcs (1.6e-4 at order 2); 22.5
    degrees (16 arcs per circle) brings order 3 to 7e-6, below its 1e-5 bound."""
    return 22.5 if order == 3 else 30.0


def build_mesh(part, order: int = 2, max_angle: float | None = None, layers: int = 1, cells: str = "mixed",
               size: float | None = None, material_ids=None, material_names=("inclusion",)) -> Mesh:
    """The conforming mesh of a partition, box or hull mode (see module doc); max_angle in radians,
    ``layers`` cells across every channel (1: the minimal mesh), ``size`` the longest cell edge."""
    if size is not None and not (np.isfinite(size) and size > 0):
        raise InputError("--size must be a positive number")
    if cells not in ("mixed", "tri"):
        raise ValueError("cells must be 'mixed' or 'tri'")
    if int(layers) != layers or layers < 1:
        raise InputError("--layers must be a whole number >= 1")
    layers = int(layers)
    if max_angle is None:
        max_angle = np.radians(default_max_angle(order))
    sites = part.sites
    if not (0 < max_angle < np.pi / 2):
        raise InputError("--max-angle must be in (0, 90) degrees")
    nd, T, E = sites.n_discs, part.n_triangles, part.n_channels
    cs, ct, rng = part.channel_sites, part.channel_triangles, part.channel_range
    tol = 1e-12 * sites.scale
    box = sites.box
    if box is not None:
        box_corners = np.array([[box.x0, box.y0], [box.x1, box.y0], [box.x1, box.y1], [box.x0, box.y1]])
    else:  # hull mode: no box corners (their 4 ids below stay unused)
        box_corners = np.zeros((4, 2))
    wallwall = (cs >= nd).all(axis=1)
    corner_end = wallwall & (ct < 0).any(axis=1)
    if np.any(wallwall & (ct < 0).all(axis=1)):
        raise MeshError("a channel between two box sides with no triangle at either end")
    hull_end = ~wallwall[:, None] & (ct < 0)  # (E, 2): the end is an outer common tangent segment
    if box is not None and hull_end.any():
        raise MeshError("a channel with a hull end in a box domain (inconsistent partition)")
    if box is None and nd and not E:
        raise InputError("gdmesh mesh needs at least two inclusions without a box")
    cc = part.channel_corners
    zero = ~corner_end & ~hull_end.any(axis=1) & (np.linalg.norm(cc[:, 0] - cc[:, 1], axis=1) <= tol) & \
        (np.linalg.norm(cc[:, 3] - cc[:, 2], axis=1) <= tol)
    live = np.flatnonzero(~zero & ~corner_end)

    # --- corner ids: 3T touching points + 4 box corners + 2 per hull end (its points on a and b),
    # merged across zero-length channels and where two hull ends meet on a disc (a disc that only
    # touches a straight side of the hull: a hull arc of zero length)
    ze = np.flatnonzero(zero)
    a0, b0 = _end_corners(part, ze, ct[ze, 0])
    a1, b1 = _end_corners(part, ze, ct[ze, 1])
    he_e, he_end = np.nonzero(hull_end)
    n_he = len(he_e)
    he_id = np.full((E, 2), -1, np.int64)
    he_id[he_e, he_end] = np.arange(n_he)
    he_pa = np.where((he_end == 0)[:, None], cc[he_e, 0], cc[he_e, 1])  # J(s_end, 0), on a
    he_pb = np.where((he_end == 0)[:, None], cc[he_e, 3], cc[he_e, 2])  # J(s_end, 1), on b
    he_pts = np.concatenate([he_pa, he_pb])
    he_disc = np.r_[cs[he_e, 0], cs[he_e, 1]]
    nv0 = 3 * T + 4 + 2 * n_he
    mi, mj = np.zeros(0, np.int64), np.zeros(0, np.int64)
    if n_he:
        from scipy.spatial import cKDTree

        pr = cKDTree(he_pts).query_pairs(CONTACT_RTOL * sites.scale, output_type="ndarray")
        pr = pr[he_disc[pr[:, 0]] == he_disc[pr[:, 1]]]
        mi, mj = 3 * T + 4 + pr[:, 0], 3 * T + 4 + pr[:, 1]
    g = coo_matrix((np.ones(2 * len(ze) + len(mi)), (np.r_[a0, b0, mi], np.r_[a1, b1, mj])), shape=(nv0, nv0))
    n_lab, label = connected_components(g, directed=False)
    next_id = n_lab
    groups = []

    # --- pieces of channels: a channel whose width vanishes at a contact point s* (touching
    # sites) is cut there into two pieces; the cells at s* are triangles with a corner at the contact
    def live_ends(end):
        ia, ib = np.empty(len(live), np.int64), np.empty(len(live), np.int64)
        hull = hull_end[live, end]
        ia[~hull], ib[~hull] = _end_corners(part, live[~hull], ct[live[~hull], end])
        k = he_id[live[hull], end]
        ia[hull], ib[hull] = 3 * T + 4 + k, 3 * T + 4 + n_he + k
        return ia, ib
    la0, lb0 = live_ends(0)
    la1, lb1 = live_ends(1)
    s_star = _contacts(part, live)
    touch = np.flatnonzero(np.isfinite(s_star))
    p_live = np.r_[np.arange(len(live)), touch]  # the piece's channel, as an index into live
    p_touch = np.r_[np.full(len(live), -1), np.arange(len(touch))]
    ps0 = np.r_[rng[live, 0], s_star[touch]]
    ps1 = np.r_[np.where(np.isfinite(s_star), s_star, rng[live, 1]), rng[live[touch], 1]]
    start_c = np.r_[np.zeros(len(live), bool), np.ones(len(touch), bool)]  # starts at a contact
    end_c = np.r_[np.isfinite(s_star), np.zeros(len(touch), bool)]  # ends at one
    contact_of = np.r_[np.where(np.isfinite(s_star), np.cumsum(np.isfinite(s_star)) - 1, -1), p_touch[len(live):]]
    by = np.lexsort((ps0, live[p_live]))  # pieces by channel, then along s
    p_live, ps0, ps1, start_c, end_c, contact_of = (x[by] for x in (p_live, ps0, ps1, start_c, end_c, contact_of))
    pc = live[p_live]
    h_arc = h_lam = None
    if size is not None:  # diagonals of split cells stay within H: sides within H / sqrt 2
        h_arc = size / np.sqrt(2.0)
        h_lam = size if cells == "mixed" else size / np.sqrt(2.0)
    n_sub = _subdivisions(part, pc, ps0, ps1, max_angle, h_arc) if len(pc) else np.zeros(0, np.int64)
    # a piece at a hull end gets one more, short, cell there (see _cut and _hull_warp)
    p_hull_lo, p_hull_hi = hull_end[pc, 0] & ~start_c, hull_end[pc, 1] & ~end_c
    n_sub = n_sub + p_hull_lo + p_hull_hi

    # --- layers: K across every channel (--size: enough that no segment across a channel, at
    # the subdivision points, and no side of a box-corner triangle exceeds H)
    K = layers
    if size is not None:
        K = max(K, _layers_for(part, pc, ps0, ps1, n_sub, np.flatnonzero(corner_end), box_corners, h_lam))

    # --- the channel ends: K - 1 inner points on each end segment (lam = j / K), shared with the
    # triangle side there; a zero-length channel's two ends are one segment
    endline = next_id + np.arange(E * 2 * (K - 1), dtype=np.int64).reshape(E, 2, K - 1)
    next_id += E * 2 * (K - 1)
    endline[ze, 1] = endline[ze, 0]

    def end_column(e, end, a_id, b_id):
        """(len(e), K + 1) corner ids along the end segment of channels e, from site a to site b."""
        return np.concatenate([a_id[:, None], endline[e, end], b_id[:, None]], axis=1)

    contact_id = next_id + np.arange(len(touch))
    next_id += len(touch)
    col0 = end_column(live, 0, label[la0], label[lb0])[p_live]
    col1 = end_column(live, 1, label[la1], label[lb1])[p_live]
    cid = np.where(contact_of >= 0, np.r_[contact_id, -1][contact_of], -1)
    ccol = np.repeat(cid[:, None], K + 1, axis=1)
    pcol0 = np.where(start_c[:, None], ccol, col0)
    pcol1 = np.where(end_c[:, None], ccol, col1)

    # --- hull mode: channels along long straight hull sides are long and thin; their quads are
    # checked (sampled det J) and the pieces with an inverted one cut finer along s
    if box is None and cells == "mixed" and len(pc):
        n_sub = _quad_refine(part, pc, ps0, ps1, n_sub, K, order, start_c, end_c, p_hull_lo, p_hull_hi)

    # --- triangles only: every channel quad is cut along a diagonal; where neither diagonal
    # gives two certainly valid triangles (Bernstein coefficients of det J), its piece is cut
    # finer along s, until all are
    diag = None
    if cells == "tri":
        diag, n_sub = _tri_split(part, pc, ps0, ps1, n_sub, K, order, start_c, end_c, size,
                                 p_hull_lo, p_hull_hi)

    # --- channel cells: n_sub equal parts of s per piece, K equal parts of lam
    n_p = len(pc)
    col_start = np.cumsum(n_sub + 1) - (n_sub + 1)  # first column of each piece
    cols = np.empty((int((n_sub + 1).sum()), K + 1), np.int64)
    cols[col_start] = pcol0
    cols[col_start + n_sub] = pcol1
    inner_cols = np.setdiff1d(np.arange(len(cols)), np.r_[col_start, col_start + n_sub])
    cols[inner_cols] = next_id + np.arange(len(inner_cols) * (K + 1)).reshape(len(inner_cols), K + 1)
    next_id += len(inner_cols) * (K + 1)
    m = int(n_sub.sum())  # cells along s
    e_pos = np.repeat(np.arange(n_p), n_sub)
    i_of = np.arange(m) - np.repeat(np.cumsum(n_sub) - n_sub, n_sub)
    nn = n_sub[e_pos]
    cell_ch = pc[e_pos]
    c_lo = col_start[e_pos] + i_of  # column at s_i
    s0, s1 = ps0[e_pos], ps1[e_pos]
    hl, hh = p_hull_lo[e_pos], p_hull_hi[e_pos]
    s_lo = s0 + _cut(i_of, nn, hl, hh) * (s1 - s0)
    s_hi = np.where(i_of + 1 == nn, s1, s0 + _cut(i_of + 1, nn, hl, hh) * (s1 - s0))
    hull_lo = hl & (i_of == 0)  # the s-cell starts at a hull end
    hull_hi = hh & (i_of + 1 == nn)  # it ends at one
    # layer cells: (s-cell, j)
    sc = np.repeat(np.arange(m), K)
    jl = np.tile(np.arange(K), m)
    v00, v01 = cols[c_lo[sc], jl], cols[c_lo[sc], jl + 1]
    v10, v11 = cols[c_lo[sc] + 1, jl], cols[c_lo[sc] + 1, jl + 1]

    def place_param(cells, lam, frac):
        """J at layer fraction ``lam`` and s fraction ``frac`` of layer cells ``cells``, (m, k)."""
        c = sc[cells, None]
        s = s_lo[c] + _hull_warp(frac, hull_lo[c], hull_hi[c]) * (s_hi - s_lo)[c]
        return channel_map(part, cell_ch[c], s, (jl[cells, None] + lam) / K)

    cusp_hi = v10 == v11  # the cell ends at a contact point C: triangle (v00, v01, C)
    cusp_lo = v00 == v01  # it starts at one: triangle (C, v11, v10)
    if np.any(cusp_hi & cusp_lo):
        raise MeshError("a channel piece between two contact points")
    quad = np.flatnonzero(~cusp_hi & ~cusp_lo)
    qverts = np.stack([v00, v01, v11, v10], axis=1)[quad]
    if diag is None:
        groups.append(_Group("quad", qverts, lambda c, ref: place_param(
            quad[c], (ref[None, :, 0] + 1) / 2, (ref[None, :, 1] + 1) / 2), PART_CHANNEL, np.full(len(quad), -1)))
    else:
        dq = diag[quad]
        for d in (0, 1):
            for corners in SPLITS[d]:
                sel = np.flatnonzero(dq == d)
                uv = UNIT_SQUARE[list(corners)]

                def place_split(c, ref, sel=sel, uv=uv):
                    ab = _tri_bary(ref) @ uv
                    return place_param(quad[sel[c]], ab[None, :, 0], ab[None, :, 1])
                groups.append(_Group("tri", qverts[sel][:, list(corners)], place_split, PART_CHANNEL,
                                     np.full(len(sel), -1)))
    hi_c, lo_c = np.flatnonzero(cusp_hi), np.flatnonzero(cusp_lo)
    if len(hi_c):
        def place_hi(c, ref):
            l = _tri_bary(ref)
            w = l[:, 0] + l[:, 1]
            lam = np.divide(l[:, 1], w, out=np.zeros_like(w), where=w > 0)
            return place_param(hi_c[c], lam[None], l[None, :, 2])
        groups.append(_Group("tri", np.stack([v00, v01, v10], axis=1)[hi_c], place_hi, PART_CHANNEL,
                             np.full(len(hi_c), -1)))
    if len(lo_c):
        def place_lo(c, ref):
            l = _tri_bary(ref)
            w = l[:, 1] + l[:, 2]
            lam = np.divide(l[:, 1], w, out=np.zeros_like(w), where=w > 0)
            return place_param(lo_c[c], lam[None], 1.0 - l[None, :, 0])
        groups.append(_Group("tri", np.stack([v00, v11, v10], axis=1)[lo_c], place_lo, PART_CHANNEL,
                             np.full(len(lo_c), -1)))

    # --- triangles of the partition: K^2 sub-triangles each, sides from their channels' ends
    tri_corners = label[np.arange(3 * T).reshape(T, 3)]
    tri_sides = np.empty((T, 3, K - 1), np.int64)
    ts = part.triangle_sites
    for k in range(3):
        e = part.triangle_channels[:, k]
        if np.any(e < 0):
            raise MeshError("a triangle side without its channel (inconsistent partition)")
        end = np.where(ct[e, 0] == np.arange(T), 0, 1)
        fwd = ts[:, k] == cs[e, 0]  # corner k is on site a: lam runs from corner k to k + 1
        line = endline[e, end]
        tri_sides[:, k] = np.where(fwd[:, None], line, line[:, ::-1])
    sub_verts, sub_bary, parent, next_id = _lattice(tri_corners, tri_sides, K, next_id)
    groups.append(_Group("tri", sub_verts, lambda c, ref: triangle_map(
        part, parent[c, None], np.einsum("kj,mjl->mkl", _tri_bary(ref), sub_bary[c])), PART_TRIANGLE,
        np.full(len(sub_verts), -1)))

    # --- box corners: the wall-wall channel there is one straight triangle (C, A, B), K^2 cells
    ce = np.flatnonzero(corner_end)
    if len(ce):
        end = np.where(ct[ce, 0] >= 0, 0, 1)
        ia, ib = _end_corners(part, ce, ct[ce, end])
        cpt = np.where((end == 1)[:, None], cc[ce, 0], cc[ce, 1])  # J at the corner end
        which = np.argmin(np.linalg.norm(cpt[:, None, :] - box_corners[None], axis=2), axis=1)
        P = np.stack([box_corners[which], part.triangle_points.reshape(-1, 2)[ia],
                      part.triangle_points.reshape(-1, 2)[ib]], axis=1)
        u, v = P[:, 1] - P[:, 0], P[:, 2] - P[:, 0]
        swap = u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0] < 0
        P[swap] = P[swap][:, [0, 2, 1]]
        cv = np.stack([label[3 * T + which], label[ia], label[ib]], axis=1)
        cv[swap] = cv[swap][:, [0, 2, 1]]
        sides = np.empty((len(ce), 3, K - 1), np.int64)
        sides[:, 0] = next_id + np.arange(len(ce) * (K - 1)).reshape(len(ce), K - 1)
        next_id += len(ce) * (K - 1)
        sides[:, 2] = next_id + np.arange(len(ce) * (K - 1)).reshape(len(ce), K - 1)
        next_id += len(ce) * (K - 1)
        line = endline[ce, end]
        sides[:, 1] = np.where(swap[:, None], line[:, ::-1], line)  # corner 1 is A unless swapped
        cverts, cbary, cparent, next_id = _lattice(cv, sides, K, next_id)
        Pc = P[cparent]
        groups.append(_Group("tri", cverts, lambda c, ref: np.einsum(
            "kj,mjl,mld->mkd", _tri_bary(ref), cbary[c], Pc[c]), PART_CHANNEL, np.full(len(cverts), -1)))

    # --- disc interiors: one fan cell per arc; arcs of site a (lam 0) and of disc b (lam 1)
    centre_id = next_id + np.arange(nd)
    next_id += nd
    A0, A1 = cols[c_lo, 0], cols[c_lo + 1, 0]
    B0, B1 = cols[c_lo, K], cols[c_lo + 1, K]
    a_cells = np.arange(m)[cs[cell_ch, 0] < nd]
    b_cells = np.arange(m)[cs[cell_ch, 1] < nd]
    f_disc = np.r_[cs[cell_ch[a_cells], 0], cs[cell_ch[b_cells], 1]]
    f_ch = np.r_[cell_ch[a_cells], cell_ch[b_cells]]
    f_sp = np.r_[s_lo[a_cells], s_hi[b_cells]]  # CCW around the disc: s up on a, down on b
    f_sq = np.r_[s_hi[a_cells], s_lo[b_cells]]
    f_lam = np.r_[np.zeros(len(a_cells)), np.ones(len(b_cells))]
    f_verts = np.stack([centre_id[f_disc], np.r_[A0[a_cells], B1[b_cells]], np.r_[A1[a_cells], B0[b_cells]]], 1)
    # hull arcs (no box): the parts of a disc's circle between its hull ends, on the domain boundary
    g_disc, g_sp, g_sq, g_verts, next_id = _hull_arcs(part, he_e, he_end, he_pb, label[3 * T + 4:],
                                                      centre_id, max_angle, h_arc, next_id)
    n_hull_fan = len(g_disc)
    f_disc, f_sp, f_sq = np.r_[f_disc, g_disc], np.r_[f_sp, g_sp], np.r_[f_sq, g_sq]
    f_ch, f_lam = np.r_[f_ch, np.full(n_hull_fan, -1)], np.r_[f_lam, np.zeros(n_hull_fan)]
    f_verts = np.concatenate([f_verts, g_verts]).astype(np.int64)
    f_centre = sites.centres[f_disc]

    # rings (--size): R equal steps of the radius per disc; ring vertex (v, j) at radius j / R
    # on the spoke of boundary vertex v; the innermost cell is a small fan triangle, each ring
    # cell (a curved quad in the polar parameters) is cut into two triangles
    R_disc = np.ones(nd, np.int64) if size is None else np.maximum(
        1, _ceil(sites.radii / h_arc)).astype(np.int64)
    R = R_disc[f_disc]
    # keyed by (disc, boundary vertex): a contact point is a boundary vertex of two discs
    span = np.int64(next_id + 1)
    bkeys, first = np.unique(np.repeat(f_disc, 2) * span + f_verts[:, 1:].reshape(-1), return_index=True)
    b_R = R_disc[np.repeat(f_disc, 2)[first]]
    b_off = next_id + np.cumsum(b_R - 1) - (b_R - 1)
    next_id += int((b_R - 1).sum())

    def ring_vertex(v, j, rr, cen, disc):
        """Id of the ring vertex of boundary vertex v of ``disc`` at level j of rr (0 the centre, rr v)."""
        k = np.searchsorted(bkeys, disc * span + v)
        return np.where(j == 0, cen, np.where(j == rr, v, b_off[np.minimum(k, len(bkeys) - 1)] + j - 1))

    f_rep = np.repeat(np.arange(len(f_disc)), R)
    lev = np.arange(int(R.sum())) - np.repeat(np.cumsum(R) - R, R)  # ring level 0..R-1 (0 inner)
    Rr, cen_r = R[f_rep], f_verts[f_rep, 0]
    P, Q = f_verts[f_rep, 1], f_verts[f_rep, 2]

    def polar(c, rho, t):
        """The fan map in polar parameters: c + rho (A(t) - c), A the arc of fan cell c."""
        s = f_sp[c, None] + t * (f_sq - f_sp)[c, None]
        on_hull = f_ch[c] < 0
        if on_hull.any():  # the circle itself: c + r u(s)
            s = np.broadcast_to(s, np.broadcast_shapes(s.shape, np.shape(rho))).copy()
            arc = np.empty(s.shape + (2,))
            ch = ~on_hull
            if ch.any():
                arc[ch] = channel_map(part, f_ch[c[ch], None], s[ch], f_lam[c[ch], None])
            rr = sites.radii[f_disc[c[on_hull]]][:, None, None]
            arc[on_hull] = f_centre[c[on_hull], None, :] + rr * np.stack([np.cos(s[on_hull]), np.sin(s[on_hull])], -1)
        else:
            arc = channel_map(part, f_ch[c, None], s, f_lam[c, None])
        cen = f_centre[c, None, :]
        return cen + rho[..., None] * (arc - cen)

    inner = np.flatnonzero(lev == 0)
    rho1 = 1.0 / R[f_rep[inner]]

    def place_inner(c, ref):
        l = _tri_bary(ref)  # (k, 3)
        w = l[:, 1] + l[:, 2]
        frac = np.divide(l[:, 2], w, out=np.zeros_like(w), where=w > 0)
        return polar(f_rep[inner[c]], (1.0 - l[None, :, 0]) * rho1[c, None], frac[None])
    one = np.ones(len(inner), np.int64)
    dsc = f_disc[f_rep]
    groups.append(_Group("tri", np.stack([cen_r[inner], ring_vertex(P[inner], one, Rr[inner], cen_r[inner], dsc[inner]),
                                          ring_vertex(Q[inner], one, Rr[inner], cen_r[inner], dsc[inner])], 1),
                         place_inner, PART_INCLUSION, f_disc[f_rep[inner]]))
    ring = np.flatnonzero(lev > 0)
    if len(ring):
        j, rr, cn, dr = lev[ring], Rr[ring], cen_r[ring], dsc[ring]
        Pj, Pk = ring_vertex(P[ring], j, rr, cn, dr), ring_vertex(P[ring], j + 1, rr, cn, dr)
        Qj, Qk = ring_vertex(Q[ring], j, rr, cn, dr), ring_vertex(Q[ring], j + 1, rr, cn, dr)
        # parameter corners (rho, t): P_j, P_j+1, Q_j+1 and P_j, Q_j+1, Q_j
        for verts, corners in (((Pj, Pk, Qk), ((0, 0), (1, 0), (1, 1))), ((Pj, Qk, Qj), ((0, 0), (1, 1), (0, 1)))):
            uv = np.array(corners, float)

            def place_ring(c, ref, uv=uv):
                ab = _tri_bary(ref) @ uv  # (k, 2): ring fraction, arc fraction
                cell = ring[c]
                rho = (lev[cell, None] + ab[None, :, 0]) / Rr[cell, None]
                return polar(f_rep[cell], rho, np.broadcast_to(ab[None, :, 1], rho.shape))
            groups.append(_Group("tri", np.stack(verts, 1), place_ring, PART_INCLUSION, f_disc[f_rep[ring]]))

    n_vert = next_id
    n_open = K * n_he + n_hull_fan  # boundary edges in hull mode
    return _number(part, groups, n_vert, order, material_ids, material_names,
                   box_corners if box is not None else None, n_open,
                   dict(channels_meshed=int(len(live)), zero_length_channels=int(len(ze)),
                        corner_channels=int(len(ce)), subdivisions=int(m), contacts=int(len(touch)),
                        layers=K, rings=int(R_disc.max()) if nd else 0, hull_ends=int(n_he),
                        hull_arc_cells=int(n_hull_fan)))


# ---------------------------------------------------------------- global numbering



def _number(part, groups, n_vert, order, material_ids, material_names, box_corners, n_open, stats):
    p = order
    # corner ids that no cell uses (the far end of a zero-length channel, a corner channel's
    # corner end) are dropped: contiguous numbering
    used = np.sort(np.concatenate([g.verts.reshape(-1) for g in groups]))
    used = used[np.r_[True, used[1:] != used[:-1]]] if len(used) else used  # np.unique by sorting: faster
    remap = np.full(n_vert, -1, np.int64)
    remap[used] = np.arange(len(used))
    for g in groups:
        g.verts = remap[g.verts]
    n_vert = len(used)
    # every (group, cell, edge): corner pair
    pairs = []
    for grp in groups:
        for k0, k1 in EDGES[grp.kind]:
            pairs.append(np.stack([grp.verts[:, k0], grp.verts[:, k1]], axis=1))
    pairs = np.concatenate(pairs) if pairs else np.zeros((0, 2), np.int64)
    if np.any(pairs[:, 0] == pairs[:, 1]):
        raise MeshError("a degenerate cell (two equal corners)")
    lo, hi = pairs.min(axis=1), pairs.max(axis=1)
    key = lo.astype(np.int64) * n_vert + hi
    ukey, edge_id, edge_count = np.unique(key, return_inverse=True, return_counts=True)
    n_edge = len(ukey)
    if np.any(edge_count > 2):
        raise MeshError("a mesh edge shared by more than two cells (non-conforming)")
    coords = np.full((n_vert + n_edge * (p - 1) + sum(len(g.verts) * n_interior(g.kind, p) for g in groups), 2), np.nan)
    next_int = n_vert + n_edge * (p - 1)
    pos = 0
    conns, placed = [], []
    for grp in groups:
        ref, roles = reference_nodes(grp.kind, p)
        mcells = len(grp.verts)
        ne = len(EDGES[grp.kind])
        eid = edge_id[pos:pos + ne * mcells].reshape(ne, mcells).T  # (m, ne)
        epairs = pairs[pos:pos + ne * mcells].reshape(ne, mcells, 2).transpose(1, 0, 2)
        pos += ne * mcells
        conn = np.empty((mcells, len(roles)), np.int64)
        nint = n_interior(grp.kind, p)
        for col, role in enumerate(roles):
            if role[0] == 0:
                conn[:, col] = grp.verts[:, role[1]]
            elif role[0] == 1:
                k, j = role[1], role[2]
                fwd = epairs[:, k, 0] < epairs[:, k, 1]
                conn[:, col] = n_vert + eid[:, k] * (p - 1) + np.where(fwd, j - 1, p - 1 - j)
            else:
                conn[:, col] = next_int + np.arange(mcells) * nint + role[1]
        next_int += mcells * nint
        xy = grp.place(np.arange(mcells), ref) if mcells else np.zeros((0, len(roles), 2))
        placed.append((conn, xy))
        conns.append(conn)
    for conn, xy in reversed(placed):  # a shared node keeps the first group's value (channels first)
        coords[conn.reshape(-1)] = xy.reshape(-1, 2)
    if np.isnan(coords).any():
        raise MeshError("internal: a node without coordinates")
    coords = part.frame.snap(coords)  # the cells as the files will hold them, which every check judges

    # --- physical groups and cell data
    names = list(material_names)
    mids = np.zeros(part.sites.n_discs, np.int64) if material_ids is None else np.asarray(material_ids, np.int64)
    physical = {"matrix": (2, 1)}
    for k, nm in enumerate(names):
        physical[nm] = (2, 2 + k)
    for k, nm in enumerate(SIDE_NAMES if box_corners is not None else (HULL_NAME,)):
        physical[nm] = (1, 2 + len(names) + k)
    by_kind = {}
    for grp, conn in zip(groups, conns):
        mat = np.where(grp.part == PART_INCLUSION, 2 + mids[np.maximum(grp.site, 0)], 1)
        by_kind.setdefault(grp.kind, []).append((conn, mat, np.full(len(conn), grp.part), grp.site))
    blocks = []
    for kind in ("quad", "tri"):
        if kind in by_kind:
            parts = by_kind[kind]
            blocks.append(CellBlock(kind, *(np.concatenate([q[i] for q in parts]).astype(np.int64) for i in range(4))))

    # --- boundary lines: edges of one cell only, on the box sides
    once = edge_count[edge_id] == 1
    lines = _boundary_lines(conns, groups, pairs, once, coords, box_corners, p, part.sites.scale, n_open)
    mesh = Mesh(coords, order, blocks, lines, physical, stats, part.frame)
    mesh.stats.update(nodes=len(coords), cells=mesh.n_cells, edges=int(n_edge))
    return mesh


def _boundary_lines(conns, groups, pairs, once, coords, box_corners, p, scale, n_open=0):
    pos = 0
    segs = []
    for grp, conn in zip(groups, conns):
        ne = len(EDGES[grp.kind])
        mcells = len(conn)
        for k, cols in enumerate(edge_columns(grp.kind, p)):
            sel = np.flatnonzero(once[pos + k * mcells: pos + (k + 1) * mcells])
            if len(sel):
                segs.append(conn[np.ix_(sel, cols)])
        pos += ne * mcells
    segs = np.concatenate(segs) if segs else np.zeros((0, p + 1), np.int64)
    if box_corners is None:  # hull: the open edges are the hull ends' segments and the hull arcs
        if len(segs) != n_open:
            raise MeshError(f"{len(segs)} open mesh edges where the hull has {n_open} (non-conforming)")
        mid = coords[segs[:, :2]].mean(axis=1)
        inside = _interior_point(coords, segs) if len(segs) else np.zeros(2)
        ang = np.arctan2(mid[:, 1] - inside[1], mid[:, 0] - inside[0])
        return {HULL_NAME: segs[np.argsort(ang, kind="stable")]}
    x0, y0 = box_corners[0]
    x1, y1 = box_corners[2]
    tol = 1e-9 * scale
    a, b = coords[segs[:, 0]], coords[segs[:, 1]]
    on = [(np.abs(a[:, 1] - y0) <= tol) & (np.abs(b[:, 1] - y0) <= tol),
          (np.abs(a[:, 0] - x1) <= tol) & (np.abs(b[:, 0] - x1) <= tol),
          (np.abs(a[:, 1] - y1) <= tol) & (np.abs(b[:, 1] - y1) <= tol),
          (np.abs(a[:, 0] - x0) <= tol) & (np.abs(b[:, 0] - x0) <= tol)]
    side = np.full(len(segs), -1)
    for k in range(4):
        side[(side < 0) & on[k]] = k
    if np.any(side < 0):
        raise MeshError("an open mesh edge inside the box (non-conforming)")
    out = {}
    for k, nm in enumerate(SIDE_NAMES):
        s = segs[side == k]
        # along the side, counterclockwise around the box
        t = coords[s[:, 0]] @ np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])[k]
        out[nm] = s[np.argsort(t, kind="stable")]
    return out


def _interior_point(coords, segs):
    """A point inside the (convex) domain: the mean of the boundary edges' midpoints."""
    return coords[segs[:, :2]].mean(axis=(0, 1))


def _hull_arcs(part, he_e, he_end, he_pb, he_label, centre_id, max_angle, h, next_id):
    """Fan arcs of the discs along the hull: (disc, s_p, s_q, verts (centre, P, Q), next_id).

    A hull end of channel (a, b) at s_end starts the gap of a's circle after the channel's
    arc when s_end = beta and ends it when s_end = alpha; on b the other way round. Each
    gap (start vertex != end vertex) runs counterclockwise to the nearest end on its disc,
    cut into equal angles no larger than max_angle (and no longer than h)."""
    sites = part.sites
    n_he = len(he_e)
    empty = np.zeros(0, np.int64)
    if not n_he:
        return empty, np.zeros(0), np.zeros(0), np.zeros((0, 3), np.int64), next_id
    cs, rng = part.channel_sites, part.channel_range
    a, b = cs[he_e, 0], cs[he_e, 1]
    vb = he_pb - sites.centres[b]
    ang = np.r_[rng[he_e, he_end], np.arctan2(vb[:, 1], vb[:, 0])]
    disc = np.r_[a, b]
    vert = np.r_[he_label[:n_he], he_label[n_he:2 * n_he]]
    start = np.r_[he_end == 1, he_end == 0]
    finish_by_disc = {}
    for k in np.flatnonzero(~start):
        finish_by_disc.setdefault(int(disc[k]), []).append(k)
    out = []
    for k in np.flatnonzero(start):
        d = int(disc[k])
        cand = np.array(finish_by_disc.get(d, []), np.int64)
        if not len(cand):
            raise MeshError("a hull end without its hull arc (inconsistent partition)")
        if np.any(vert[cand] == vert[k]):
            continue  # zero-length hull arc: the disc only touches a straight side
        delta = np.mod(ang[cand] - ang[k], 2 * np.pi)
        f = cand[np.argmin(delta)]
        out.append((d, float(ang[k]), float(np.min(delta)), int(vert[k]), int(vert[f])))
    if not out:
        return empty, np.zeros(0), np.zeros(0), np.zeros((0, 3), np.int64), next_id
    gd = np.array([o[0] for o in out], np.int64)
    g0 = np.array([o[1] for o in out])
    gl = np.array([o[2] for o in out])
    vs = np.array([o[3] for o in out], np.int64)
    vf = np.array([o[4] for o in out], np.int64)
    n = _ceil(gl / max_angle)
    if h is not None:
        n = np.maximum(n, _ceil(gl * sites.radii[gd] / h))
    n = np.maximum(n, 1).astype(np.int64)
    m = int(n.sum())
    g = np.repeat(np.arange(len(gd)), n)
    i = np.arange(m) - np.repeat(np.cumsum(n) - n, n)
    inner = next_id + np.cumsum(n - 1) - (n - 1)  # first inner vertex of each gap
    next_id += int((n - 1).sum())
    p_id = np.where(i == 0, vs[g], inner[g] + i - 1)
    q_id = np.where(i + 1 == n[g], vf[g], inner[g] + i)
    sp = g0[g] + i / n[g] * gl[g]
    sq = np.where(i + 1 == n[g], g0[g] + gl[g], g0[g] + (i + 1) / n[g] * gl[g])
    return gd[g], sp, sq, np.stack([centre_id[gd[g]], p_id, q_id], axis=1), next_id
