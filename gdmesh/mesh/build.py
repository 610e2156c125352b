"""The minimal conforming curved mesh of a box-mode partition.

Cells (all placed by the exact element maps, gdmesh.elements.maps):
- channel (a, b) with a disc: one layer of curved quadrilaterals, the range
  [alpha, beta] cut into n equal parts of s, n the smallest count for which
  no arc on a (angle s) nor on disc b (angle of proj_b(x(s))) exceeds the
  maximum angle. Cell (xi, eta) in [-1, 1]^2 -> J(s_i + (eta+1)/2 (s_{i+1} - s_i), (xi+1)/2).
  A channel between two box sides is straight: one quad, or one triangle at a
  box corner (where the side lam = const collapses to the corner).
- triangle: the straight triangle over its touching points (barycentric).
- disc interior: a fan of curved triangles from the centre c, one per arc of
  the disc's boundary cut by its channels. The arc takes the nodes the channel
  puts on it: with A(t) = J(s_p + t (s_q - s_p), lam_side) (lam_side 0 on site
  a, 1 on site b), the fan cell maps barycentric (l0, l1, l2) to
  c + (1 - l0) (A(l2 / (l1 + l2)) - c). So disc b of a channel sees exactly
  the channel's (not equispaced) angles.
- ``cells="tri"``: every quad is cut along its diagonal 0-2 into two triangles
  mapped through the same J (the parameter square cut in two), so they are as
  valid as the quad.
Zero-length channels (co-circular splits) give no cells: the two triangles
at their ends share that side directly.

Numbering: corners are the triangles' touching points (merged across
zero-length channels), the box corners, the channels' inner subdivision points
and the disc centres. Edge nodes are numbered once per edge (sorted corner
pair, np.unique), interior nodes per cell. Everything is vectorized over cells.

Touching discs (a channel of zero width inside its range) are not handled by
this slice: the quad across the contact point would be degenerate, so
build_mesh refuses them (MeshError) rather than emit an invalid cell.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from gdmesh.elements.maps import channel_map, triangle_map
from gdmesh.errors import GdmeshError, InputError
from gdmesh.geometry.bisector import channel_points
from gdmesh.geometry.sites import SIDE_NAMES
from gdmesh.mesh.reference import reference_nodes

PART_INCLUSION, PART_CHANNEL, PART_TRIANGLE = 0, 1, 2
SAMPLES = 64  # per channel, to find the largest angular rate on disc b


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
    nodes: np.ndarray  # (n, 2)
    order: int
    blocks: list
    lines: dict  # side name -> (m, order + 1) node ids, Gmsh line order, counterclockwise around the box
    physical: dict  # name -> (dim, id), in id order
    stats: dict = field(default_factory=dict)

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


def _subdivisions(part, ch, max_angle):
    """Number of equal parts of s for channels ``ch`` (a disc, b disc or side)."""
    sites = part.sites
    rng = part.channel_range[ch]
    length = rng[:, 1] - rng[:, 0]
    a, b = part.channel_sites[ch, 0], part.channel_sites[ch, 1]
    n = np.where(a < sites.n_discs, np.ceil(length / max_angle), 1.0)
    bdisc = np.flatnonzero(b < sites.n_discs)
    if len(bdisc):
        t = np.linspace(0.0, 1.0, SAMPLES + 1)
        s = rng[bdisc, :1] + t[None, :] * length[bdisc, None]
        _, pb = channel_points(sites, a[bdisc, None], b[bdisc, None], s)
        v = pb - sites.centres[b[bdisc]][:, None, :]
        th = np.arctan2(v[..., 1], v[..., 0])
        dth = np.abs(np.angle(np.exp(1j * np.diff(th, axis=1))))
        nb = np.ceil(dth.max(axis=1) * SAMPLES / max_angle)
        n[bdisc] = np.maximum(n[bdisc], nb)
    return np.maximum(n, 1).astype(np.int64)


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


def _tri_bary(ref):
    return np.stack([1.0 - ref[:, 0] - ref[:, 1], ref[:, 0], ref[:, 1]], axis=1)


def default_max_angle(order: int) -> float:
    """Largest arc angle (degrees) by default: 30, and 22.5 at order 3.

    The area error of a Lagrange arc through equispaced angles is about
    2.3e-5 of the disc at order 3 with 30 degree arcs (1.6e-4 at order 2); 22.5
    degrees (16 arcs per circle) brings order 3 to 7e-6, below its 1e-5 bound."""
    return 22.5 if order == 3 else 30.0


def build_mesh(part, order: int = 2, max_angle: float | None = None, cells: str = "mixed",
               material_ids=None, material_names=("inclusion",)) -> Mesh:
    """The minimal conforming mesh of a box-mode partition (see module doc); max_angle in radians."""
    if max_angle is None:
        max_angle = np.radians(default_max_angle(order))
    sites = part.sites
    if sites.box is None:
        raise InputError("gdmesh mesh needs a box domain (give --box or a '# box:' line)")
    if cells not in ("mixed", "tri"):
        raise ValueError("cells must be 'mixed' or 'tri'")
    if not (0 < max_angle < np.pi / 2):
        raise InputError("--max-angle must be in (0, 90) degrees")
    nd, T, E = sites.n_discs, part.n_triangles, part.n_channels
    cs, ct, rng = part.channel_sites, part.channel_triangles, part.channel_range
    tol = 1e-12 * sites.scale
    box = sites.box
    box_corners = np.array([[box.x0, box.y0], [box.x1, box.y0], [box.x1, box.y1], [box.x0, box.y1]])
    wallwall = (cs >= nd).all(axis=1)
    corner_end = wallwall & (ct < 0).any(axis=1)
    if np.any(wallwall & (ct < 0).all(axis=1)):
        raise MeshError("a channel between two box sides with no triangle at either end")
    if np.any(~wallwall & (ct < 0).any(axis=1)):
        raise InputError("gdmesh mesh needs a box domain: the partition has hull ends")
    cc = part.channel_corners
    zero = ~corner_end & (np.linalg.norm(cc[:, 0] - cc[:, 1], axis=1) <= tol) & \
        (np.linalg.norm(cc[:, 3] - cc[:, 2], axis=1) <= tol)
    live = np.flatnonzero(~zero & ~corner_end)

    # --- corner ids: 3T touching points + 4 box corners, merged across zero-length channels
    ze = np.flatnonzero(zero)
    a0, b0 = _end_corners(part, ze, ct[ze, 0])
    a1, b1 = _end_corners(part, ze, ct[ze, 1])
    nv0 = 3 * T + 4
    g = coo_matrix((np.ones(2 * len(ze)), (np.r_[a0, b0], np.r_[a1, b1])), shape=(nv0, nv0))
    n_lab, label = connected_components(g, directed=False)
    next_id = n_lab
    vert_xy = {}  # filled below by the cell maps; corners come from the touching points
    groups = []

    # --- touching discs: a channel whose width vanishes inside its range
    if len(live):
        n_sub = _subdivisions(part, live, max_angle)
    else:
        n_sub = np.zeros(0, np.int64)
    if len(live):
        t = np.linspace(0.0, 1.0, 33)
        s = rng[live, :1] + t * (rng[live, 1:] - rng[live, :1])
        pa, pb = channel_points(sites, cs[live, 0, None], cs[live, 1, None], s)
        width = np.linalg.norm(pb - pa, axis=-1).min(axis=1)
        if np.any(width <= 1e-9 * sites.scale):
            raise MeshError("touching inclusions (a channel of zero width): not supported by gdmesh mesh yet")

    # --- channel quads
    la0, lb0 = _end_corners(part, live, ct[live, 0])
    la1, lb1 = _end_corners(part, live, ct[live, 1])
    m = int(n_sub.sum())
    cell_ch = np.repeat(live, n_sub)
    start = np.repeat(np.cumsum(n_sub) - n_sub, n_sub)
    i_of = np.arange(m) - start  # subdivision index within its channel
    nn = np.repeat(n_sub, n_sub)
    # vertex ids at s_i (lam 0 -> A, lam 1 -> B), i = 0..n; inner ones new
    inner = np.maximum(n_sub - 1, 0)
    inner_start = next_id + 2 * (np.cumsum(inner) - inner)
    next_id += 2 * int(inner.sum())
    rep_inner = np.repeat(inner_start, n_sub)

    def sub_vertex(i, side, e_pos):
        """Corner id at subdivision point i of the cells' channel (side 0 a, 1 b)."""
        first = label[np.where(side == 0, la0, lb0)[e_pos]]
        last = label[np.where(side == 0, la1, lb1)[e_pos]]
        mid = rep_inner + 2 * (i - 1) + side
        return np.where(i == 0, first, np.where(i == nn, last, mid))

    e_pos = np.repeat(np.arange(len(live)), n_sub)
    A0, A1 = sub_vertex(i_of, 0, e_pos), sub_vertex(i_of + 1, 0, e_pos)
    B0, B1 = sub_vertex(i_of, 1, e_pos), sub_vertex(i_of + 1, 1, e_pos)
    s_lo = rng[cell_ch, 0] + i_of / nn * (rng[cell_ch, 1] - rng[cell_ch, 0])
    s_hi = rng[cell_ch, 0] + (i_of + 1) / nn * (rng[cell_ch, 1] - rng[cell_ch, 0])
    s_hi = np.where(i_of + 1 == nn, rng[cell_ch, 1], s_hi)

    def place_quad_param(cells, a, b):
        """J at parameter-square points a (lam) and b (fraction of the cell's s range), (m, k)."""
        s = s_lo[cells, None] + b * (s_hi - s_lo)[cells, None]
        return channel_map(part, cell_ch[cells, None], s, a)

    quad_verts = np.stack([A0, B0, B1, A1], axis=1)
    if cells == "mixed":
        groups.append(_Group("quad", quad_verts, lambda c, ref: place_quad_param(
            c, (ref[None, :, 0] + 1) / 2, (ref[None, :, 1] + 1) / 2), PART_CHANNEL, np.full(m, -1)))
    else:
        unit = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
        for tri in ((0, 1, 2), (0, 2, 3)):
            p = unit[list(tri)]

            def place(c, ref, p=p):
                ab = _tri_bary(ref) @ p
                return place_quad_param(c, ab[None, :, 0], ab[None, :, 1])
            groups.append(_Group("tri", quad_verts[:, list(tri)], place, PART_CHANNEL, np.full(m, -1)))

    # --- triangles of the partition
    tri_verts = label[np.arange(3 * T).reshape(T, 3)]
    groups.append(_Group("tri", tri_verts, lambda c, ref: triangle_map(part, c[:, None], _tri_bary(ref)[None]),
                         PART_TRIANGLE, np.full(T, -1)))

    # --- box corners: the wall-wall channel there is one straight triangle
    ce = np.flatnonzero(corner_end)
    if len(ce):
        end = np.where(ct[ce, 0] >= 0, 0, 1)
        ia, ib = _end_corners(part, ce, ct[ce, end])
        cpt = np.where((end == 1)[:, None], cc[ce, 0], cc[ce, 1])  # J at the corner end
        which = np.argmin(np.linalg.norm(cpt[:, None, :] - box_corners[None], axis=2), axis=1)
        P = np.stack([box_corners[which], part.triangle_points.reshape(-1, 2)[ia],
                      part.triangle_points.reshape(-1, 2)[ib]], axis=1)
        orient = np.cross(P[:, 1] - P[:, 0], P[:, 2] - P[:, 0])
        swap = orient < 0
        P[swap] = P[swap][:, [0, 2, 1]]
        cv = np.stack([label[3 * T + which], label[ia], label[ib]], axis=1)
        cv[swap] = cv[swap][:, [0, 2, 1]]
        groups.append(_Group("tri", cv, lambda c, ref, P=P: np.einsum("kj,mjd->mkd", _tri_bary(ref), P[c]),
                             PART_CHANNEL, np.full(len(ce), -1)))

    # --- disc interiors: one fan cell per arc; arcs of site a (lam 0) and of disc b (lam 1)
    centre_id = next_id + np.arange(nd)
    next_id += nd
    a_cells = np.arange(m)  # every quad's a is a disc unless the channel is wall-wall
    a_cells = a_cells[cs[cell_ch, 0] < nd]
    b_cells = np.arange(m)[cs[cell_ch, 1] < nd]
    f_disc = np.r_[cs[cell_ch[a_cells], 0], cs[cell_ch[b_cells], 1]]
    f_ch = np.r_[cell_ch[a_cells], cell_ch[b_cells]]
    f_sp = np.r_[s_lo[a_cells], s_hi[b_cells]]  # CCW around the disc: s up on a, down on b
    f_sq = np.r_[s_hi[a_cells], s_lo[b_cells]]
    f_lam = np.r_[np.zeros(len(a_cells)), np.ones(len(b_cells))]
    f_verts = np.stack([centre_id[f_disc], np.r_[A0[a_cells], B1[b_cells]], np.r_[A1[a_cells], B0[b_cells]]], 1)
    f_centre = sites.centres[f_disc]

    def place_fan(c, ref):
        l = _tri_bary(ref)  # (k, 3)
        w = l[:, 1] + l[:, 2]
        frac = np.divide(l[:, 2], w, out=np.zeros_like(w), where=w > 0)
        s = f_sp[c, None] + frac[None] * (f_sq - f_sp)[c, None]
        arc = channel_map(part, f_ch[c, None], s, f_lam[c, None])
        cen = f_centre[c, None, :]
        return cen + (1.0 - l[None, :, 0, None]) * (arc - cen)
    groups.append(_Group("tri", f_verts, place_fan, PART_INCLUSION, f_disc))

    n_vert = next_id
    return _number(part, groups, n_vert, order, material_ids, material_names, box_corners,
                   dict(channels_meshed=int(len(live)), zero_length_channels=int(len(ze)),
                        corner_channels=int(len(ce)), subdivisions=int(m)))


# ---------------------------------------------------------------- global numbering

_EDGES = {"tri": ((0, 1), (1, 2), (2, 0)), "quad": ((0, 1), (1, 2), (2, 3), (3, 0))}


def _number(part, groups, n_vert, order, material_ids, material_names, box_corners, stats):
    p = order
    # every (group, cell, edge): corner pair
    pairs = []
    for grp in groups:
        for k0, k1 in _EDGES[grp.kind]:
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
    coords = np.full((n_vert + n_edge * (p - 1) + sum(len(g.verts) * _n_int(g.kind, p) for g in groups), 2), np.nan)
    next_int = n_vert + n_edge * (p - 1)
    pos = 0
    conns, placed = [], []
    for grp in groups:
        ref, roles = reference_nodes(grp.kind, p)
        mcells = len(grp.verts)
        ne = len(_EDGES[grp.kind])
        eid = edge_id[pos:pos + ne * mcells].reshape(ne, mcells).T  # (m, ne)
        epairs = pairs[pos:pos + ne * mcells].reshape(ne, mcells, 2).transpose(1, 0, 2)
        pos += ne * mcells
        conn = np.empty((mcells, len(roles)), np.int64)
        nint = _n_int(grp.kind, p)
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

    # --- physical groups and cell data
    names = list(material_names)
    mids = np.zeros(part.sites.n_discs, np.int64) if material_ids is None else np.asarray(material_ids, np.int64)
    physical = {"matrix": (2, 1)}
    for k, nm in enumerate(names):
        physical[nm] = (2, 2 + k)
    for k, nm in enumerate(SIDE_NAMES):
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
    lines = _boundary_lines(conns, groups, pairs, once, coords, box_corners, p, part.sites.scale)
    mesh = Mesh(coords, order, blocks, lines, physical, stats)
    mesh.stats.update(nodes=len(coords), cells=mesh.n_cells, edges=int(n_edge))
    return mesh


def _n_int(kind, p):
    return sum(1 for r in reference_nodes(kind, p)[1] if r[0] == 2)


def _boundary_lines(conns, groups, pairs, once, coords, box_corners, p, scale):
    pos = 0
    segs = []
    for grp, conn in zip(groups, conns):
        _, roles = reference_nodes(grp.kind, p)
        ne = len(_EDGES[grp.kind])
        mcells = len(conn)
        for k in range(ne):
            sel = np.flatnonzero(once[pos + k * mcells: pos + (k + 1) * mcells])
            if len(sel):
                cols = [_EDGES[grp.kind][k][0], _EDGES[grp.kind][k][1]] + \
                    [c for c, r in enumerate(roles) if r[0] == 1 and r[1] == k]
                segs.append(conn[np.ix_(sel, cols)])
        pos += ne * mcells
    segs = np.concatenate(segs) if segs else np.zeros((0, p + 1), np.int64)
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
