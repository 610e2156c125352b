"""gdmesh mesh: the minimal conforming curved mesh, read back with its real clients.

Every check on a written file uses gmsh itself (gmsh.open, minSICN,
getJacobians for areas, getElementProperties for the node order) or meshio;
conformity and the geometry of the nodes are checked on the connectivity read
back from the file.
"""

from __future__ import annotations

import subprocess
import sys

import gmsh
import meshio
import numpy as np
import pytest
from conftest import SAMPLES

from gdmesh.inclusions import Box, read_inclusions
from gdmesh.io.mesh_io import msh_text, write_mesh
from gdmesh.mesh import build_mesh
from gdmesh.mesh.build import PART_CHANNEL, PART_INCLUSION, PART_TRIANGLE
from gdmesh.geometry.hull import disc_hull
from gdmesh.mesh.quality import (cell_areas, conformity, edge_columns, edge_lengths, hull_boundary_distance,
                                 line_chord_areas, mesh_report)
from gdmesh.mesh.reference import GMSH_TYPE, LINE_TYPE, line_reference, reference_nodes
from gdmesh.partition.build import build_partition

from conftest import sample_files  # noqa: E402

# every sample but touching.csv (contacts: its own test below)
MESHED = [p.name for p in sample_files() if p.name != "touching.csv"]
KIND = {2: "tri", 9: "tri", 21: "tri", 3: "quad", 10: "quad", 36: "quad"}
INCLUSION_BOUND = {2: 2e-4, 3: 1e-5}


@pytest.fixture(scope="module")
def gm():
    gmsh.initialize()
    gmsh.option.setNumber("General.Terminal", 0)
    yield gmsh
    gmsh.finalize()


_PARTS = {}


def partition_of(name):
    if name not in _PARTS:
        inc = read_inclusions(str(SAMPLES / name))
        _PARTS[name] = (inc, build_partition(inc.centres, inc.radii, inc.box))
    return _PARTS[name]


def tally_cells(gm, groups, check):
    """Walk the 2D blocks read back from a .msh: ``check(t, tags, conn, ent)`` asserts
    their quality (and returns how many cells it let off); every cell has area > 0.
    Returns total area, inclusion area, [(kind, conn)], the number of cells, cells let off."""
    total, incl, blocks, n2, let_off = 0.0, 0.0, [], 0, 0
    for (dim, gname), els in groups.items():
        if dim != 2:
            continue
        for t, tags, conn, ent in els:
            let_off += check(t, tags, conn, ent) or 0
            a = gmsh_area(gm, t, tags, ent)
            assert (a > 0).all()
            total += a.sum()
            if gname != "matrix":
                incl += a.sum()
            blocks.append((KIND[t], conn))
            n2 += len(tags)
    return total, incl, blocks, n2, let_off


def positive_sicn(gm, kind=None, order=None):
    """A tally check: gmsh's minSICN > 0 for every cell (of ``kind`` and ``order`` if given)."""
    def check(t, tags, conn, ent):
        assert kind is None or KIND[t] == kind
        assert order is None or gm.model.mesh.getElementProperties(t)[2] == order
        q = gm.model.mesh.getElementQualities(tags, "minSICN")
        assert q.min() > 0, (t, q.min())
    return check


def check_box_mesh_file(gm, path, inc, order, only_kind=None):
    """gmsh reads the file: every cell minSICN > 0 (and of ``only_kind`` if given),
    total area = box area, inclusion area within the order's bound, conforming."""
    nodes, groups = read_back(gm, path)
    total, incl, blocks, _, _ = tally_cells(gm, groups, positive_sicn(gm, only_kind))
    assert abs(total - inc.box.area) <= 1e-12 * inc.box.area
    exact = np.pi * np.sum(inc.radii ** 2)
    if order in INCLUSION_BOUND:
        assert abs(incl - exact) <= INCLUSION_BOUND[order] * exact
    assert conformity(blocks, nodes, (inc.box.x0, inc.box.y0, inc.box.x1, inc.box.y1))["problems"] == []


def mesh_of(name, order, **kw):
    inc, part = partition_of(name)
    return inc, part, build_mesh(part, order=order, material_ids=inc.material_ids,
                                 material_names=inc.material_names, **kw)


def read_back(gm, path):
    """Nodes (by tag - 1), and per physical group: [(gmsh type, tags, conn (0-based), entity)]."""
    gm.clear()
    gm.open(str(path))
    tags, xyz, _ = gm.model.mesh.getNodes()
    nodes = np.zeros((int(tags.max()), 2))
    nodes[tags.astype(int) - 1] = xyz.reshape(-1, 3)[:, :2]
    groups = {}
    for dim, pid in gm.model.getPhysicalGroups():
        name = gm.model.getPhysicalName(dim, pid)
        out = []
        for ent in gm.model.getEntitiesForPhysicalGroup(dim, pid):
            types, etags, enodes = gm.model.mesh.getElements(dim, ent)
            for t, et, en in zip(types, etags, enodes):
                out.append((int(t), et, en.astype(np.int64).reshape(len(et), -1) - 1, ent))
        groups[(dim, name)] = out
    return nodes, groups


def gmsh_area(gm, t, tags, ent):
    _, _, order, _, _, _ = gm.model.mesh.getElementProperties(t)
    pts, w = gm.model.mesh.getIntegrationPoints(t, "Gauss%d" % (2 * order + 2))
    _, det, _ = gm.model.mesh.getJacobians(t, pts, tag=ent)
    return det.reshape(len(tags), -1) @ w


# ---------------------------------------------------------------- node order

@pytest.mark.parametrize("kind,order", sorted(GMSH_TYPE))
def test_reference_nodes_are_gmsh_node_order(gm, kind, order):
    ref, roles = reference_nodes(kind, order)
    _, dim, o, n, local, _ = gm.model.mesh.getElementProperties(GMSH_TYPE[(kind, order)])
    assert (dim, o, n) == (2, order, len(ref))
    assert np.allclose(np.asarray(local).reshape(-1, 2), ref, atol=1e-12)


@pytest.mark.parametrize("order", [1, 2, 3])
def test_line_nodes_are_gmsh_node_order(gm, order):
    _, dim, o, n, local, _ = gm.model.mesh.getElementProperties(LINE_TYPE[order])
    assert np.allclose(np.asarray(local), line_reference(order))


# ---------------------------------------------------------------- the mesh, through gmsh

@pytest.mark.parametrize("order", [1, 2, 3])
@pytest.mark.parametrize("name", MESHED)
def test_msh_valid_conforming_and_exact_area(gm, tmp_path, name, order):
    inc, part, mesh = mesh_of(name, order)
    path = tmp_path / "out.msh"
    write_mesh(mesh, str(path))
    nodes, groups = read_back(gm, path)
    assert len(nodes) == len(mesh.nodes)
    box = inc.box
    total, incl, blocks, n2, _ = tally_cells(gm, groups, positive_sicn(gm, order=order))
    # every 2D cell in exactly one physical group
    assert n2 == mesh.n_cells
    all_tags = np.concatenate([tags for (d, _), els in groups.items() if d == 2 for _, tags, _, _ in els])
    assert len(np.unique(all_tags)) == len(all_tags)
    assert abs(total - box.area) <= 1e-12 * box.area
    exact = np.pi * np.sum(inc.radii ** 2)
    if order in INCLUSION_BOUND:
        assert abs(incl - exact) <= INCLUSION_BOUND[order] * exact
    # conformity from the file's connectivity
    c = conformity(blocks, nodes, (box.x0, box.y0, box.x1, box.y1))
    assert c["problems"] == [], c
    # box sides: the line groups cover exactly the open edges, on their sides
    side_len = {"bottom": box.x1 - box.x0, "top": box.x1 - box.x0, "left": box.y1 - box.y0,
                "right": box.y1 - box.y0}
    n_lines = 0
    for side, length in side_len.items():
        (t, tags, conn, _), = groups[(1, side)]
        assert t == LINE_TYPE[order]
        n_lines += len(tags)
        xy = nodes[conn]
        coord = {"bottom": (1, box.y0), "top": (1, box.y1), "left": (0, box.x0), "right": (0, box.x1)}[side]
        assert np.abs(xy[..., coord[0]] - coord[1]).max() <= 1e-12 * box.size
        seg = np.linalg.norm(xy[:, 1] - xy[:, 0], axis=1)
        assert abs(seg.sum() - length) <= 1e-12 * box.size
    assert n_lines == c["open"]


@pytest.mark.parametrize("order", [2, 3])
@pytest.mark.parametrize("name", MESHED + ["touching.csv"])
def test_nodes_lie_on_the_circles(name, order):
    inc, part, mesh = mesh_of(name, order)
    for b in mesh.blocks:
        cols = edge_columns(b.kind, order)
        if b.kind == "tri":
            arc = b.part == PART_INCLUSION
            xy = mesh.nodes[b.conn[np.ix_(np.flatnonzero(arc), cols[1])]]
            c, r = part.sites.centres[b.site[arc]], part.sites.radii[b.site[arc]]
            d = np.linalg.norm(xy - c[:, None], axis=2) - r[:, None]
            assert np.abs(d).max() <= 1e-12 * r.max()
            # fan spokes are straight: edge nodes on the chord from the centre
            for k in (0, 2):
                e = mesh.nodes[b.conn[np.ix_(np.flatnonzero(arc), cols[k])]]
                v = e[:, 1] - e[:, 0]
                w = e[:, 2:] - e[:, :1]
                cross = v[:, None, 0] * w[..., 1] - v[:, None, 1] * w[..., 0]
                assert np.abs(cross).max() <= 1e-12 * part.sites.scale ** 2
        else:
            # channel quads: side lam = 0 (edge 3) on disc a
            assert (b.part == PART_CHANNEL).all()
            # one per s-subdivision, but the two cusp triangles at each contact point
            assert len(b.conn) == mesh.stats["subdivisions"] - 2 * mesh.stats["contacts"]
            assert mesh.stats["contacts"] == (9 if name == "touching.csv" else 0)


def test_quad_sides_follow_their_channel_sites():
    inc, part, mesh = mesh_of("fig1_700.csv", 2)
    # every node of an inclusion cell on its disc boundary is a node of a channel quad
    quad = next(b for b in mesh.blocks if b.kind == "quad")
    tri = next(b for b in mesh.blocks if b.kind == "tri")
    arc_nodes = tri.conn[tri.part == PART_INCLUSION][:, [1, 2, 4]]
    assert np.isin(arc_nodes, quad.conn).all()


def test_cell_counts_and_zero_length_channels():
    inc, part, mesh = mesh_of("square_lattice.csv", 2)
    rng = part.channel_range
    zero = np.sum(rng[:, 1] == rng[:, 0])
    assert zero > 0 and mesh.stats["zero_length_channels"] == zero
    tri = next(b for b in mesh.blocks if b.kind == "tri")
    assert np.sum(tri.part == PART_TRIANGLE) == part.n_triangles
    # every quad has one arc on disc a and, for disc-disc channels, one on b: one fan cell each
    quad = next(b for b in mesh.blocks if b.kind == "quad")
    assert np.sum(tri.part == PART_INCLUSION) > len(quad.conn)
    assert np.sum((tri.part == PART_CHANNEL)) == 4  # the box corners


def test_max_angle_subdivides():
    _, _, coarse = mesh_of("unit_cell.json", 2, max_angle=np.radians(30))
    _, _, fine = mesh_of("unit_cell.json", 2, max_angle=np.radians(10))
    assert fine.stats["subdivisions"] == 3 * coarse.stats["subdivisions"] == 36
    r_c, r_f = mesh_report(coarse), mesh_report(fine)
    exact = np.pi * read_inclusions(str(SAMPLES / "unit_cell.json")).radii[0] ** 2
    assert abs(r_f["inclusion_area"] - exact) < abs(r_c["inclusion_area"] - exact) / 50


@pytest.mark.parametrize("shift", [0.0, 1e-16, -1e-16, 3e-16])
def test_arcs_of_exactly_k_max_angles_are_k_parts(shift):
    """A centred disc in a unit box has four 90 deg channel arcs: 3 parts at 30 deg, 12 in all,
    whatever the last bit of the centre (the partition's round-off must not flip a ceil)."""
    c = np.array([[0.5 + shift, 0.5 - shift]])
    part = build_partition(c, np.array([0.3]), Box(0.0, 0.0, 1.0, 1.0))
    mesh = build_mesh(part, 2, max_angle=np.radians(30))
    assert mesh.stats["subdivisions"] == 12


@pytest.mark.parametrize("deg", [30.0, 12.0])
@pytest.mark.parametrize("name", ["fig1_700.csv", "fig4_bimodal.json", "touching.csv"])
def test_no_arc_exceeds_the_max_angle(name, deg):
    inc, part, mesh = mesh_of(name, 2, max_angle=np.radians(deg))
    tri = next(b for b in mesh.blocks if b.kind == "tri")
    fan = tri.part == PART_INCLUSION
    c = part.sites.centres[tri.site[fan]]
    p, q = mesh.nodes[tri.conn[fan, 1]] - c, mesh.nodes[tri.conn[fan, 2]] - c
    ang = np.arctan2(p[:, 0] * q[:, 1] - p[:, 1] * q[:, 0], np.einsum("ij,ij->i", p, q))
    assert (ang > 0).all()
    # _subdivisions cuts at the arcs' actual end points, so the bound holds to round-off
    assert ang.max() <= np.radians(deg) * (1 + 1e-9)
    # and the arcs close every circle: their angles add up to 2 pi per disc
    assert np.allclose(np.bincount(tri.site[fan], ang), 2 * np.pi)


def _pair_mesh(gm, tmp_path, centres, radii, box, order):
    part = build_partition(np.array(centres, float), np.array(radii, float), box)
    mesh = build_mesh(part, order=order)
    path = tmp_path / "gap.msh"
    write_mesh(mesh, str(path))
    nodes, groups = read_back(gm, path)
    qmin, total = np.inf, 0.0
    for (dim, _), els in groups.items():
        if dim == 2:
            for t, tags, _, ent in els:
                qmin = min(qmin, gm.model.mesh.getElementQualities(tags, "minSICN").min())
                total += gmsh_area(gm, t, tags, ent).sum()
    return qmin, total


@pytest.mark.parametrize("order", [1, 2, 3])
def test_gaps_of_1e_5_r_stay_valid(gm, tmp_path, order):
    r = 1.0
    g = 1e-5 * r
    cases = [
        ([[3, 3], [5 + g, 3]], [1, 1]),  # equal pair
        ([[3, 3], [4.5 + g, 3]], [1, 0.5]),  # unequal pair
        ([[3, 3], [5 + g, 3], [4 + g / 2, 3 + np.sqrt(3) * (1 + g / 2)]], [1, 1, 1]),  # near-equilateral triple
        ([[3, 3], [5 + g, 3], [3, 5 + g], [5 + g, 5 + g]], [1, 1, 1, 1]),  # near-co-circular quadruple
        ([[1 + g, 3], [3.5, 3]], [1, 1]),  # near the left side
    ]
    box = Box(0.0, 0.0, 8.0, 8.0)
    for centres, radii in cases:
        qmin, total = _pair_mesh(gm, tmp_path, centres, radii, box, order)
        assert qmin > 0, (centres, qmin)
        assert abs(total - box.area) <= 1e-12 * box.area


@pytest.mark.parametrize("layers", [2, 3])
@pytest.mark.parametrize("order", [2, 3])
@pytest.mark.parametrize("name", ["fig4_bimodal.json", "square_lattice.csv", "near_contact.csv"])
def test_layers_valid_conforming_and_exact_area(gm, tmp_path, name, order, layers):
    inc, part, mesh = mesh_of(name, order, layers=layers)
    _, _, one = mesh_of(name, order)
    quads = lambda m: sum(len(b.conn) for b in m.blocks if b.kind == "quad")  # noqa: E731
    assert quads(mesh) == layers * quads(one)
    tri_parts = lambda m, k: sum(int(np.sum(b.part == k)) for b in m.blocks if b.kind == "tri")  # noqa: E731
    assert tri_parts(mesh, PART_TRIANGLE) == layers ** 2 * part.n_triangles
    assert tri_parts(mesh, PART_INCLUSION) == tri_parts(one, PART_INCLUSION)
    path = tmp_path / "k.msh"
    write_mesh(mesh, str(path))
    nodes, groups = read_back(gm, path)
    total, blocks = 0.0, []
    for (dim, _), els in groups.items():
        if dim == 2:
            for t, tags, conn, ent in els:
                assert gm.model.mesh.getElementQualities(tags, "minSICN").min() > 0
                total += gmsh_area(gm, t, tags, ent).sum()
                blocks.append((KIND[t], conn))
    assert abs(total - inc.box.area) <= 1e-12 * inc.box.area
    assert conformity(blocks, nodes, (inc.box.x0, inc.box.y0, inc.box.x1, inc.box.y1))["problems"] == []


@pytest.mark.parametrize("order,layers", [(1, 1), (2, 1), (3, 1), (2, 2)])
@pytest.mark.parametrize("name", ["fig1_700.csv", "near_contact.csv", "dense_grow.csv", "square_lattice.csv"])
def test_triangles_only(gm, tmp_path, name, order, layers):
    inc, part, mesh = mesh_of(name, order, layers=layers, cells="tri")
    assert [b.kind for b in mesh.blocks] == ["tri"]
    path = tmp_path / "t.msh"
    write_mesh(mesh, str(path))
    check_box_mesh_file(gm, path, inc, order, only_kind="tri")


@pytest.mark.parametrize("cells", ["mixed", "tri"])
@pytest.mark.parametrize("order", [1, 2, 3])
@pytest.mark.parametrize("name,size", [("unit_cell.json", 0.1), ("fig4_bimodal.json", 0.3), ("near_contact.csv", 0.5),
                                       ("fig1_700.csv", 0.04)])
def test_size_bounds_every_edge(gm, tmp_path, name, size, order, cells):
    inc, part, mesh = mesh_of(name, order, size=size, cells=cells)
    longest = max(edge_lengths(mesh.nodes, b.kind, b.conn).max() for b in mesh.blocks)
    assert longest <= size * (1 + 1e-9)
    path = tmp_path / "h.msh"
    write_mesh(mesh, str(path))
    check_box_mesh_file(gm, path, inc, order)
    # inclusion boundary nodes stay on their circles
    for b in mesh.blocks:
        if b.kind != "tri":
            continue
        sel = b.part == PART_INCLUSION
        c, r = part.sites.centres[b.site[sel]], part.sites.radii[b.site[sel]]
        d = np.linalg.norm(mesh.nodes[b.conn[sel]] - c[:, None], axis=2)
        assert (d <= r[:, None] * (1 + 1e-12)).all()  # nothing outside its disc


def test_size_with_contacts(gm, tmp_path):
    inc, part, mesh = mesh_of("touching.csv", 2, size=0.2)
    assert max(edge_lengths(mesh.nodes, b.kind, b.conn).max() for b in mesh.blocks) <= 0.2 * (1 + 1e-9)
    c = conformity([(b.kind, b.conn) for b in mesh.blocks], mesh.nodes,
                   (inc.box.x0, inc.box.y0, inc.box.x1, inc.box.y1))
    assert c["problems"] == []
    assert abs(mesh_report(mesh, part)["area_error"]) <= 1e-12


def contact_points(inc):
    """The contact points of touching discs and of discs touching the box (gap exactly 0)."""
    c, r = inc.centres, inc.radii
    pts = []
    for i in range(len(r)):
        for j in range(i + 1, len(r)):
            d = c[j] - c[i]
            if abs(np.linalg.norm(d) - r[i] - r[j]) <= 1e-12 * inc.box.size:
                pts.append(c[i] + r[i] * d / np.linalg.norm(d))
        b = inc.box
        for k, (dist, foot) in enumerate([(c[i, 1] - b.y0, (c[i, 0], b.y0)), (b.x1 - c[i, 0], (b.x1, c[i, 1])),
                                          (b.y1 - c[i, 1], (c[i, 0], b.y1)), (c[i, 0] - b.x0, (b.x0, c[i, 1]))]):
            if abs(dist - r[i]) <= 1e-12 * b.size:
                pts.append(np.array(foot))
    return np.array(pts)


@pytest.mark.parametrize("order,layers", [(1, 1), (2, 1), (3, 1), (2, 3), (3, 2)])
def test_touching_sites_meet_the_cusp_at_a_vertex(gm, tmp_path, order, layers):
    """touching.csv: 4 touching pairs and 4 discs on the box (5 contacts). Every cell is valid except,
    possibly, at a contact point itself: cells without a corner there have minSICN > 0,
    and the cusp cells have det J > 0 at every Gauss point (inside the cell)."""
    inc, part, mesh = mesh_of("touching.csv", order, layers=layers)
    contacts = contact_points(inc)
    assert len(contacts) == 9  # 4 pairs; 4 discs on the box, one of them on two sides
    path = tmp_path / "t.msh"
    write_mesh(mesh, str(path))
    nodes, groups = read_back(gm, path)
    # every contact point is a mesh node
    d = np.linalg.norm(nodes[:, None, :] - contacts[None], axis=2)
    assert (d.min(axis=0) <= 1e-12 * inc.box.size).all()
    at_contact = d.min(axis=1) <= 1e-12 * inc.box.size
    total, n_cusp, blocks = 0.0, 0, []
    for (dim, _), els in groups.items():
        if dim != 2:
            continue
        for t, tags, conn, ent in els:
            corners = 3 if KIND[t] == "tri" else 4
            cusp = at_contact[conn[:, :corners]].any(axis=1)
            q = gm.model.mesh.getElementQualities(tags, "minSICN")
            assert (q[~cusp] > 0).all()
            _, _, o, _, _, _ = gm.model.mesh.getElementProperties(t)
            pts, w = gm.model.mesh.getIntegrationPoints(t, "Gauss%d" % (2 * o + 2))
            _, det, _ = gm.model.mesh.getJacobians(t, pts, tag=ent)
            det = det.reshape(len(tags), -1)
            assert (det > 0).all()
            total += (det @ w).sum()
            n_cusp += int(cusp.sum())
            blocks.append((KIND[t], conn))
    # two channel cells per contact point, plus the fan cells of the discs there
    assert n_cusp >= 18
    assert abs(total - inc.box.area) <= 1e-12 * inc.box.area
    c = conformity(blocks, nodes, (inc.box.x0, inc.box.y0, inc.box.x1, inc.box.y1))
    assert c["problems"] == []


# ---------------------------------------------------------------- files

def test_msh_is_deterministic_and_meshio_reads_it(tmp_path):
    inc, part, mesh = mesh_of("fig4_bimodal.json", 2)
    a, b = tmp_path / "a.msh", tmp_path / "b.msh"
    write_mesh(mesh, str(a))
    write_mesh(mesh_of("fig4_bimodal.json", 2)[2], str(b))
    assert a.read_bytes() == b.read_bytes()
    m = meshio.read(str(a))
    assert len(m.points) == len(mesh.nodes)
    assert {c.type for c in m.cells} == {"quad9", "triangle6", "line3"}
    n2 = sum(len(c.data) for c in m.cells if c.type in ("quad9", "triangle6"))
    assert n2 == mesh.n_cells
    # physical names: matrix, the two materials, the sides
    assert set(m.field_data) == {"matrix", "large", "small", "bottom", "right", "top", "left"}
    # meshio keeps gmsh's node order for these cells: the quad9 centre is the mean of the
    # edge midpoints' bilinear blend only if the order is right; check the areas instead
    quad = next(c for c in m.cells if c.type == "quad9")
    area = cell_areas(m.points[:, :2], "quad", quad.data)
    assert (area > 0).all()


def test_msh_element_data_tags(gm, tmp_path):
    inc, part, mesh = mesh_of("fig4_bimodal.json", 2)
    path = tmp_path / "t.msh"
    write_mesh(mesh, str(path))
    m = meshio.read(str(path))
    names = {nm: pid for nm, (pid, dim) in m.field_data.items()}
    for cells, phys, mat, prt, site in zip(m.cells, m.cell_data["gmsh:physical"], *(
            m.cell_data.get(k, [None] * len(m.cells)) for k in ("material", "part", "site"))):
        if cells.type.startswith("line"):
            continue
        phys = np.asarray(phys)
        assert (np.asarray(mat) == phys).all()
        inclusion = np.asarray(prt) == PART_INCLUSION
        assert ((phys == names["matrix"]) == ~inclusion).all()
        s = np.asarray(site).astype(np.int64)
        assert ((s >= 0) == inclusion).all()
        mats = np.array(inc.material_names)[inc.material_ids[s[inclusion]]]
        assert (np.array([names[x] for x in mats]) == phys[inclusion]).all()


def test_msh_22_reads_in_gmsh_and_meshio(gm, tmp_path):
    inc, part, mesh = mesh_of("hex_lattice.csv", 3)
    path = tmp_path / "v2.msh"
    write_mesh(mesh, str(path), msh_version="2.2")
    assert path.read_text().startswith("$MeshFormat\n2.2 0 8\n")
    nodes, groups = read_back(gm, path)
    total = 0.0
    for (dim, _), els in groups.items():
        if dim == 2:
            for t, tags, _, ent in els:
                assert gm.model.mesh.getElementQualities(tags, "minSICN").min() > 0
                total += gmsh_area(gm, t, tags, ent).sum()
    assert abs(total - inc.box.area) <= 1e-12 * inc.box.area
    m = meshio.read(str(path))
    assert {c.type for c in m.cells} == {"quad16", "triangle10", "line4"}


def test_vtu_xdmf_are_deterministic(tmp_path):
    for suffix, cells in ((".vtu", "mixed"), (".xdmf", "tri")):
        a, b = tmp_path / f"a{suffix}", tmp_path / f"b{suffix}"
        write_mesh(mesh_of("near_contact.csv", 2, cells=cells)[2], str(a))
        write_mesh(mesh_of("near_contact.csv", 2, cells=cells)[2], str(b))
        if suffix == ".xdmf":
            assert a.read_text().replace("a.h5", "b.h5") == b.read_text()
            assert (tmp_path / "a.h5").read_bytes() == (tmp_path / "b.h5").read_bytes()
        else:
            assert a.read_bytes() == b.read_bytes()


def test_msh_text_matches_file(tmp_path):
    _, _, mesh = mesh_of("unit_cell.json", 1)
    path = tmp_path / "u.msh"
    write_mesh(mesh, str(path))
    assert path.read_text() == msh_text(mesh)


# ---------------------------------------------------------------- command line

def run(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "gdmesh", *args], capture_output=True, text=True, cwd=cwd)


def test_cli_mesh_writes_and_reports(tmp_path):
    out = tmp_path / "m.msh"
    r = run("-v", "mesh", str(SAMPLES / "unit_cell.json"), "-o", str(out), "--order", "2")
    assert r.returncode == 0, r.stderr
    assert r.stdout == ""
    assert "inclusion area" in r.stderr and "relative error" in r.stderr
    assert out.read_text().startswith("$MeshFormat\n4.1 0 8\n")
    r = run("mesh", str(SAMPLES / "unit_cell.json"), "-o", str(out), "--max-angle", "15", "--msh-version", "2.2",
            "--layers", "2")
    assert r.returncode == 0, r.stderr
    assert out.read_text().startswith("$MeshFormat\n2.2 0 8\n")


def test_cli_mesh_to_stdout(tmp_path):
    r = run("mesh", str(SAMPLES / "unit_cell.json"), "-o", "-", "--format", "msh", "--order", "1")
    assert r.returncode == 0, r.stderr
    _, _, mesh = mesh_of("unit_cell.json", 1)
    assert r.stdout == msh_text(mesh)


def test_cli_mesh_errors_leave_no_file(tmp_path):
    out = tmp_path / "m.msh"
    r = run("mesh", str(SAMPLES / "unit_cell.json"), "-o", str(tmp_path / "m.xyz"))
    assert r.returncode == 2
    r = run("mesh", str(SAMPLES / "unit_cell.json"), "-o", str(out), "--order", "4")
    assert r.returncode == 2
    r = run("mesh", str(SAMPLES / "unit_cell.json"), "-o", str(out), "--max-angle", "0")
    assert r.returncode == 2
    r = run("mesh", str(SAMPLES / "unit_cell.json"), "-o", str(out), "--layers", "0")
    assert r.returncode == 2
    r = run("mesh", str(SAMPLES / "unit_cell.json"), "-o", str(out), "--size", "-1")
    assert r.returncode == 2
    nobox = tmp_path / "nobox.csv"
    nobox.write_text("x,y,r\n0,0,1\n")  # one inclusion and no box: no domain to mesh
    r = run("mesh", str(nobox), "-o", str(out))
    assert r.returncode == 2 and "box" in r.stderr
    assert not out.exists()


# ---------------------------------------------------------------- hull domains (no box)

HULL_INPUTS = {
    "fig1_700": None, "fig4_bimodal": None,
    "three": ([[0.0, 0.0], [3.0, 0.0], [0.0, 3.0]], [1.0, 0.5, 0.8]),
    "two": ([[0.0, 0.0], [3.0, 0.0]], [1.0, 0.5]),
    "collinear4": ([[0.0, 0.0], [3.0, 0.0], [6.0, 0.0], [9.0, 0.0]], [1.0, 1.0, 1.0, 1.0]),
    "collinear4_mixed": ([[0.0, 0.0], [3.0, 0.0], [5.0, 0.0], [9.0, 0.0]], [1.0, 0.7, 1.0, 0.5]),
}
_HULL_PARTS = {}


def hull_partition_of(name):
    """(centres, radii, material ids, names, partition) of a hull-mode input (a sample without its box)."""
    if name not in _HULL_PARTS:
        spec = HULL_INPUTS[name]
        if spec is None:
            inc = read_inclusions(str(SAMPLES / (name + (".csv" if name.startswith("fig1") else ".json"))))
            c, r, ids, names = inc.centres, inc.radii, inc.material_ids, inc.material_names
        else:
            c, r = np.array(spec[0]), np.array(spec[1])
            ids, names = None, ("inclusion",)
        _HULL_PARTS[name] = (c, r, ids, names, build_partition(c, r, None))
    return _HULL_PARTS[name]


def _at_tangent_points(nodes, centres, radii):
    """(n,) bool: the node is an end of a hull arc (where a tangent segment meets its disc)."""
    pts = disc_hull(centres, radii).points(centres, radii).reshape(-1, 2)
    scale = float(np.ptp(centres, axis=0).max() + 2 * radii.max())
    d = np.linalg.norm(nodes[:, None, :] - pts[None], axis=2)
    assert (d.min(axis=0) <= 1e-12 * scale).all()  # every tangent point is a mesh node
    return d.min(axis=1) <= 1e-12 * scale


def _check_hull_cells(gm, t, tags, conn, ent, at_tangent, nodes):
    """Every cell valid by gmsh's rigorous test (minDetJac: a Bernstein lower bound of det J over
    the cell, > 0) and det J > 0 at every Gauss point; minSICN > 0 for every cell but those with
    a corner at a tangent point (the geometry's zero angle between a tangent segment and its
    disc) and the slivers of the partition along long straight hull sides (corner aspect ratio
    above 1e4: a shape measure that small is below gmsh's resolution and reads 0 or NaN).
    Returns the number of those slivers."""
    corners = 3 if KIND[t] == "tri" else 4
    cusp = at_tangent[conn[:, :corners]].any(axis=1)
    xy = nodes[conn[:, :corners]]
    e = np.roll(xy, -1, axis=1) - xy
    area = 0.5 * np.abs((xy[..., 0] * np.roll(xy[..., 1], -1, axis=1)
                         - xy[..., 1] * np.roll(xy[..., 0], -1, axis=1)).sum(axis=1))
    longest = np.linalg.norm(e, axis=2).max(axis=1)
    sliver = longest ** 2 > 1e4 * area
    q = gm.model.mesh.getElementQualities(tags, "minSICN")
    assert (q[~cusp & ~sliver] > 0).all(), q[~cusp & ~sliver].min()
    assert (np.asarray(gm.model.mesh.getElementQualities(tags, "minDetJac")) > 0).all()
    _, _, o, _, _, _ = gm.model.mesh.getElementProperties(t)
    pts, w = gm.model.mesh.getIntegrationPoints(t, "Gauss%d" % (2 * o + 2))
    _, det, _ = gm.model.mesh.getJacobians(t, pts, tag=ent)
    assert (det.reshape(len(tags), -1) > 0).all()
    return int((sliver & ~cusp).sum())


def _exact_segments(nodes, lines, centres, radii, tol):
    """(m,) exact area between each boundary line and its chord: r^2 (d - sin d) / 2 on a hull arc
    (every node on one disc's circle), 0 on a tangent segment."""
    xy = nodes[lines]
    out = np.zeros(len(lines))
    for i, (c, r) in enumerate(zip(centres, radii)):
        on = (np.abs(np.linalg.norm(xy - c, axis=2) - r) <= tol).all(axis=1)
        if on.any():
            u, v = xy[on, 0] - c, xy[on, 1] - c
            d = np.arctan2(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0], (u * v).sum(axis=1))
            out[on] = 0.5 * r * r * (d - np.sin(d))
    return out


@pytest.mark.parametrize("order", [1, 2, 3])
@pytest.mark.parametrize("name", sorted(HULL_INPUTS))
def test_hull_msh_valid_conforming_and_exact_area(gm, tmp_path, name, order):
    c, r, ids, names, part = hull_partition_of(name)
    mesh = build_mesh(part, order=order, material_ids=ids, material_names=names)
    path = tmp_path / "out.msh"
    write_mesh(mesh, str(path))
    nodes, groups = read_back(gm, path)
    assert len(nodes) == len(mesh.nodes)
    at_tangent = _at_tangent_points(nodes, c, r)
    total, incl, blocks, n2, let_off = tally_cells(
        gm, groups, lambda t, tags, conn, ent: _check_hull_cells(gm, t, tags, conn, ent, at_tangent, nodes))
    assert n2 == mesh.n_cells
    assert let_off <= 0.002 * n2  # a few slivers (only on fig1_700's long hull sides)
    assert sorted(nm for d, nm in groups if d == 1) == ["boundary"]
    hull_area = disc_hull(c, r).area(c, r)
    scale = float(np.ptp(c, axis=0).max() + 2 * r.max())
    exact = np.pi * np.sum(r ** 2)
    if order in INCLUSION_BOUND:
        assert abs(incl - exact) <= INCLUSION_BOUND[order] * exact
        assert abs(total - hull_area) <= INCLUSION_BOUND[order] * hull_area  # the hull arcs are curved too
    c_ = conformity(blocks, nodes)
    assert c_["problems"] == [], c_
    (t, tags, lines, _), = groups[(1, "boundary")]
    assert t == LINE_TYPE[order]
    # the line group is exactly the open edges, every node of them on the hull's boundary
    assert len(tags) == c_["open"]
    assert np.array_equal(np.unique(np.sort(lines[:, :2], axis=1), axis=0),
                          _open_pairs(blocks))
    assert hull_boundary_distance(nodes[lines.reshape(-1)], c, r).max() <= 1e-12 * scale
    # lines run counterclockwise and close up: the area is exact up to the arcs' polynomial error,
    # which the exact circular segments put right to rounding
    arcs = _exact_segments(nodes, lines, c, r, 1e-12 * scale)
    assert abs(total - line_chord_areas(nodes, lines).sum() + arcs.sum() - hull_area) <= 1e-12 * hull_area
    assert (arcs > 0).sum() == mesh.stats["hull_arc_cells"]
    # every hull end segment (straight) and every hull arc cell gives one boundary line
    assert len(tags) == mesh.stats["hull_ends"] + mesh.stats["hull_arc_cells"]


def _open_pairs(blocks):
    pairs = []
    for kind, conn in blocks:
        for k0, k1 in ((0, 1), (1, 2), (2, 0)) if kind == "tri" else ((0, 1), (1, 2), (2, 3), (3, 0)):
            pairs.append(np.sort(conn[:, [k0, k1]], axis=1))
    u, cnt = np.unique(np.concatenate(pairs), axis=0, return_counts=True)
    return u[cnt == 1]


@pytest.mark.parametrize("kw", [dict(layers=2), dict(cells="tri"), dict(size=0.4), dict(size=0.3, cells="tri")])
@pytest.mark.parametrize("name", ["three", "two", "collinear4_mixed", "fig4_bimodal"])
def test_hull_refined_valid_and_conforming(gm, tmp_path, name, kw):
    c, r, ids, names, part = hull_partition_of(name)
    mesh = build_mesh(part, order=2, material_ids=ids, material_names=names, **kw)
    path = tmp_path / "out.msh"
    write_mesh(mesh, str(path))
    nodes, groups = read_back(gm, path)
    at_tangent = _at_tangent_points(nodes, c, r)
    blocks = []
    for (dim, gname), els in groups.items():
        for t, tags, conn, ent in els if dim == 2 else ():
            _check_hull_cells(gm, t, tags, conn, ent, at_tangent, nodes)
            blocks.append((KIND[t], conn))
    c_ = conformity(blocks, nodes)
    assert c_["problems"] == []
    (_, tags, lines, _), = groups[(1, "boundary")]
    assert len(tags) == c_["open"]
    scale = float(np.ptp(c, axis=0).max() + 2 * r.max())
    assert hull_boundary_distance(nodes[lines.reshape(-1)], c, r).max() <= 1e-12 * scale
    total = sum(cell_areas(nodes, k, q).sum() for k, q in blocks)
    hull_area = disc_hull(c, r).area(c, r)
    arcs = _exact_segments(nodes, lines, c, r, 1e-12 * scale)
    assert abs(total - line_chord_areas(nodes, lines).sum() + arcs.sum() - hull_area) <= 1e-12 * hull_area
    if "size" in kw:
        for k, q in blocks:
            assert edge_lengths(nodes, k, q).max() <= kw["size"] * (1 + 1e-6)


def test_hull_mesh_report_and_cli(tmp_path):
    c, r, ids, names, part = hull_partition_of("three")
    rep = mesh_report(build_mesh(part, order=2), part)
    assert rep["domain"] == "hull" and rep["domain_area"] == pytest.approx(disc_hull(c, r).area(c, r), rel=1e-15)
    assert rep["area_error"] <= INCLUSION_BOUND[2]
    src = tmp_path / "fig1_nobox.csv"
    src.write_text("".join(l for l in (SAMPLES / "fig1_700.csv").read_text().splitlines(True)
                           if not l.startswith("# box:")))
    out = tmp_path / "h.msh"
    res = run("-v", "mesh", str(src), "-o", str(out))
    assert res.returncode == 0, res.stderr
    assert "hull" in res.stderr
    assert '"boundary"' in out.read_text()


# ---------------------------------------------------------------- VTU and XDMF, read back by VTK

try:  # VTK is the real client of .vtu and .xdmf; without it only these tests are skipped
    import vtk
    from vtk.util.numpy_support import vtk_to_numpy
except ImportError:  # pragma: no cover
    vtk = None

from gdmesh.io.mesh_io import VTK_FROM_GMSH, VTK_TYPE  # noqa: E402

needs_vtk = pytest.mark.skipif(vtk is None, reason="vtk is not installed")

VTK_KIND = {5: ("tri", 1), 9: ("quad", 1), 22: ("tri", 2), 28: ("quad", 2)}


def vtk_grid_blocks(grid):
    """(nodes, [(kind, conn in Gmsh order)], cell data) of a vtkUnstructuredGrid."""
    nodes = vtk_to_numpy(grid.GetPoints().GetData())[:, :2]
    types = vtk_to_numpy(grid.GetCellTypes() if vtk.vtkVersion.GetVTKMajorVersion() >= 9 and
                         vtk.vtkVersion.GetVTKMinorVersion() >= 6 else grid.GetCellTypesArray())
    conn = vtk_to_numpy(grid.GetCells().GetConnectivityArray())
    off = vtk_to_numpy(grid.GetCells().GetOffsetsArray())
    blocks = []
    for t in np.unique(types):
        sel = np.flatnonzero(types == t)
        size = off[sel[0] + 1] - off[sel[0]]
        c = np.stack([conn[off[i]:off[i + 1]] for i in sel])
        if t in VTK_KIND:
            kind, p = VTK_KIND[t]
        else:
            kind = {69: "tri", 70: "quad"}[int(t)]
            p = {6: 2, 10: 3, 9: 2, 16: 3}[int(size)]
        perm = VTK_FROM_GMSH.get((kind, p))
        if perm is not None:
            inv = np.argsort(perm)
            c = c[:, inv]
        blocks.append((kind, c.astype(np.int64), sel))
    data = {grid.GetCellData().GetArrayName(k): vtk_to_numpy(grid.GetCellData().GetArray(k))
            for k in range(grid.GetCellData().GetNumberOfArrays())}
    return nodes, blocks, data


@needs_vtk
@pytest.mark.parametrize("kind,order", sorted(VTK_TYPE))
def test_vtk_node_order_is_vtks(kind, order):
    """Write one reference cell; VTK's own parametric coordinates of its points must match."""
    ref, _ = reference_nodes(kind, order)
    perm = VTK_FROM_GMSH.get((kind, order), list(range(len(ref))))
    pts = ref[perm]
    if kind == "quad":
        pts = (pts + 1) / 2  # VTK quads live on [0, 1]^2
    grid = vtk.vtkUnstructuredGrid()
    P = vtk.vtkPoints()
    for x in pts:
        P.InsertNextPoint(x[0], x[1], 0.0)
    grid.SetPoints(P)
    ids = vtk.vtkIdList()
    for i in range(len(pts)):
        ids.InsertNextId(i)
    grid.InsertNextCell(VTK_TYPE[(kind, order)], ids)
    cell = grid.GetCell(0)
    pc = cell.GetParametricCoords()
    got = np.array([pc[3 * i:3 * i + 2] for i in range(cell.GetNumberOfPoints())])
    assert np.allclose(got, pts, atol=1e-12)


def _check_vtk_read(nodes, blocks, data, inc, mesh):
    box = inc.box
    total = 0.0
    n = 0
    for kind, conn, sel in blocks:
        a = cell_areas(nodes, kind, conn)
        assert (a > 0).all()
        total += a.sum()
        n += len(conn)
    assert n == mesh.n_cells
    assert abs(total - box.area) <= 1e-12 * box.area
    c = conformity([(k, c) for k, c, _ in blocks], nodes, (box.x0, box.y0, box.x1, box.y1))
    assert c["problems"] == []
    assert set(data) >= {"material", "part", "site"}
    assert ((data["site"] >= 0) == (data["part"] == PART_INCLUSION)).all()


@needs_vtk
@pytest.mark.parametrize("order", [1, 2, 3])
@pytest.mark.parametrize("name", ["fig4_bimodal.json", "near_contact.csv"])
def test_vtu_read_by_vtk_and_meshio(tmp_path, name, order):
    inc, part, mesh = mesh_of(name, order)
    path = tmp_path / "m.vtu"
    write_mesh(mesh, str(path))
    r = vtk.vtkXMLUnstructuredGridReader()
    r.SetFileName(str(path))
    r.Update()
    _check_vtk_read(*vtk_grid_blocks(r.GetOutput()), inc, mesh)
    m = meshio.read(str(path))
    assert len(m.points) == len(mesh.nodes)
    assert sum(len(c.data) for c in m.cells) == mesh.n_cells


@needs_vtk
@pytest.mark.parametrize("order", [1, 2])
@pytest.mark.parametrize("name", ["fig4_bimodal.json", "square_lattice.csv"])
def test_xdmf_read_by_vtk_and_h5py(tmp_path, name, order):
    import h5py

    inc, part, mesh = mesh_of(name, order, cells="tri")
    path = tmp_path / "m.xdmf"
    write_mesh(mesh, str(path))
    assert (tmp_path / "m.h5").exists()
    assert path.read_text().count("<Grid ") == 1 and "Mixed" not in path.read_text()
    r = vtk.vtkXdmfReader()
    r.SetFileName(str(path))
    r.Update()
    grid = r.GetOutputDataObject(0)
    nodes, blocks, data = vtk_grid_blocks(grid)
    assert {k for k, _, _ in blocks} == {"tri"}
    _check_vtk_read(nodes, blocks, data, inc, mesh)
    with h5py.File(tmp_path / "m.h5", "r") as f:
        assert np.array_equal(f["mesh/geometry"][()], mesh.nodes)
        assert len(f["mesh/material"]) == mesh.n_cells
    m = meshio.read(str(path))
    assert sum(len(c.data) for c in m.cells) == mesh.n_cells


def test_xdmf_refuses_mixed_cells(tmp_path):
    inc, part, mesh = mesh_of("fig4_bimodal.json", 2)
    with pytest.raises(ValueError, match="one cell type"):
        write_mesh(mesh, str(tmp_path / "m.xdmf"))
    assert not list(tmp_path.iterdir())


@needs_vtk
def test_xdmf_triangles_only_is_one_cell_type(tmp_path):
    inc, part, mesh = mesh_of("fig4_bimodal.json", 2, cells="tri")
    path = tmp_path / "t.xdmf"
    write_mesh(mesh, str(path))
    assert 'TopologyType="Triangle_6"' in path.read_text()
    m = meshio.read(str(path))
    assert [c.type for c in m.cells] == ["triangle6"]
    assert len(m.cells[0].data) == mesh.n_cells
    assert cell_areas(m.points[:, :2], "tri", m.cells[0].data).sum() == pytest.approx(inc.box.area, rel=1e-12)
    r = vtk.vtkXdmfReader()
    r.SetFileName(str(path))
    r.Update()
    _check_vtk_read(*vtk_grid_blocks(r.GetOutputDataObject(0)), inc, mesh)


def test_cli_vtu_and_xdmf(tmp_path):
    r = run("mesh", str(SAMPLES / "unit_cell.json"), "-o", str(tmp_path / "m.vtu"), "--order", "3", "--size", "0.1")
    assert r.returncode == 0, r.stderr
    r = run("mesh", str(SAMPLES / "unit_cell.json"), "-o", str(tmp_path / "m.xdmf"))
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "m.h5").exists()
    assert 'TopologyType="Triangle_6"' in (tmp_path / "m.xdmf").read_text()  # one cell type by default
    r = run("mesh", str(SAMPLES / "unit_cell.json"), "-o", str(tmp_path / "t.xdmf"), "--cells", "tri")
    assert r.returncode == 0, r.stderr
    assert 'TopologyType="Triangle_6"' in (tmp_path / "t.xdmf").read_text()
    r = run("mesh", str(SAMPLES / "unit_cell.json"), "-o", str(tmp_path / "n.xdmf"), "--order", "3")
    assert r.returncode == 2 and "XDMF" in r.stderr
    assert not (tmp_path / "n.xdmf").exists() and not (tmp_path / "n.h5").exists()


@pytest.mark.parametrize("gap,touching", [(0.0, True), (1e-13, True), (1e-7, False)])
def test_contacts_are_the_pairs_validation_calls_touching(gap, touching):
    """Small discs in a large box: a gap of 1e-5 r is a narrow channel, not a contact, as the
    validation says (the mesh used 1e-9 of the box size, which made it a contact)."""
    from gdmesh.inclusions import InclusionSet, validate
    from gdmesh.mesh.build import _contacts

    r = 0.01
    c = np.array([[500.0, 500.0], [500.0 + 2 * r + gap, 500.0]])
    box = Box(0.0, 0.0, 1000.0, 1000.0)
    check = validate(InclusionSet(c, np.full(2, r), np.zeros(2, np.int32), ("inclusion",), box=box))
    assert (len(check.touching_pairs) == 1) == touching
    part = build_partition(c, np.full(2, r), box)
    pair = np.flatnonzero((part.channel_sites[:, 0] < 2) & (part.channel_sites[:, 1] < 2))
    assert len(pair) == 1
    assert np.isfinite(_contacts(part, pair)[0]) == touching


@pytest.mark.parametrize("bad_checks,raises", [(6, False), (7, True)])
def test_quad_refine_checks_its_last_refinement(monkeypatch, bad_checks, raises):
    """Hull mode samples the channel quads' det J and refines up to 6 times: the 6th refinement
    is checked too (a mesh bad after 6 checks but good after the 6th refinement is kept), and
    a mesh still bad then is refused, not returned."""
    import gdmesh.mesh.build as MB

    inc = read_inclusions(str(SAMPLES / "fig4_bimodal.json"))
    part = build_partition(inc.centres, inc.radii, None)
    real, calls = MB.jacobian_range, []

    def jac(*a, **k):
        calls.append(1)
        jmin, jmax = real(*a, **k)
        return (np.minimum(jmin, -1.0) if len(calls) <= bad_checks else jmin), jmax

    monkeypatch.setattr(MB, "jacobian_range", jac)
    if raises:
        with pytest.raises(MB.MeshError, match="after 6 refinements"):
            build_mesh(part, order=2)
    else:
        build_mesh(part, order=2)
    assert len(calls) == 7
