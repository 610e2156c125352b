"""Mesh files: Gmsh .msh (4.1 or 2.2, ASCII), VTK .vtu (ASCII), XDMF .xdmf + .h5 (orders 1, 2).

XDMF: one grid "mesh"; a single cell type gives a plain topology (what dolfinx
reads); the arrays are in OUT.h5
under /mesh (geometry, topology, material, part, site).

Deterministic (the same mesh gives the same bytes) and atomic (gdmesh.io.atomic).
Node tags are 1..n in mesh order; 2D cells come first, grouped by physical
group and cell type, then the box sides as line elements. Every 2D cell is in
exactly one physical group: ``matrix`` (channels, triangles) or its
inclusion's material; the sides are the line groups bottom, right, top, left (a hull
domain: the one line group boundary).
The integer cell data ``material`` (the physical id), ``part`` (0 inclusion
interior, 1 channel, 2 triangle) and ``site`` (inclusion index for part 0,
else -1) are $ElementData sections over all elements (gmsh reads them as
views, meshio as cell data); the side lines carry their physical id as
material, and part = site = -1. Version 2.2 files carry the physical
groups only: meshio 5.3's 2.2 reader fails on any $ElementData section.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gdmesh.io.atomic import atomic_output, atomic_path, companion_path
from gdmesh.io.text import table
from gdmesh.mesh.reference import GMSH_TYPE, LINE_TYPE

CELL_DATA = ("material", "part", "site")
FORMATS = {".msh": "msh", ".vtu": "vtu", ".xdmf": "xdmf"}
# VTK cell types (linear for order 1, Lagrange above) and the VTK node order as
# positions in Gmsh's: triangles agree up to order 3; the order 3 quad differs in
# the directions of edges 2 and 3 (VTK runs them 3 -> 2 and 0 -> 3) and in its
# interior nodes (VTK: lexicographic).
VTK_TYPE = {("tri", 1): 5, ("quad", 1): 9, ("tri", 2): 69, ("quad", 2): 70, ("tri", 3): 69, ("quad", 3): 70}
VTK_FROM_GMSH = {("quad", 3): [0, 1, 2, 3, 4, 5, 6, 7, 9, 8, 11, 10, 12, 13, 15, 14]}


def _fmt_nodes(tags, xy):
    return table(tags, xy, np.zeros(len(xy)))


def _cells_2d(mesh):
    """[(physical id, kind, conn, material, part, site)] grouped by physical id then kind."""
    out = []
    for b in mesh.blocks:
        for pid in np.unique(b.material).tolist():
            sel = np.flatnonzero(b.material == pid)
            out.append((pid, b.kind, b.conn[sel], b.material[sel], b.part[sel], b.site[sel]))
    out.sort(key=lambda r: (r[0], r[1] != "quad"))
    return out


def _rows(first_tag, conn, extra=()):
    tags = np.arange(first_tag, first_tag + len(conn))
    cols = [tags[:, None]] + [np.full((len(conn), 1), x) for x in extra] + [conn + 1]
    return table(np.concatenate(cols, axis=1).astype(np.int64))


def msh_text(mesh, version: str = "4.1") -> str:
    return b"".join(msh_parts(mesh, version)).decode("ascii")


def msh_parts(mesh, version: str = "4.1"):
    """The .msh file as a sequence of byte strings (written one by one: no copy of the whole)."""
    if version not in ("4.1", "2.2"):
        raise ValueError("msh version must be 4.1 or 2.2")
    p = mesh.order
    nodes = mesh.world_nodes()
    n = len(nodes)
    phys = sorted(mesh.physical.items(), key=lambda kv: kv[1][1])
    used2 = sorted({int(x) for b in mesh.blocks for x in np.unique(b.material)})
    groups = [(nm, d, i) for nm, (d, i) in phys if (d == 2 and i in used2) or (d == 1 and len(mesh.lines.get(nm, ())))]
    out = []

    def put(*pieces):  # text and tables, one line each
        for x in pieces:
            out.append(x.encode("ascii") if isinstance(x, str) else x)
            out.append(b"\n")

    put(f"$MeshFormat\n{version} 0 8\n$EndMeshFormat")
    put("$PhysicalNames\n%d\n%s\n$EndPhysicalNames" % (
        len(groups), "\n".join(f'{d} {i} "{nm}"' for nm, d, i in groups)))
    cells = _cells_2d(mesh)
    sides = [(nm, i, mesh.lines[nm]) for nm, d, i in groups if d == 1]
    n2 = sum(len(c[2]) for c in cells)
    n_el = n2 + sum(len(s[2]) for s in sides)
    if version == "2.2":
        put(f"$Nodes\n{n}", _fmt_nodes(np.arange(1, n + 1), nodes), "$EndNodes", f"$Elements\n{n_el}")
        tag = 1
        for pid, kind, conn, *_ in cells:
            t = GMSH_TYPE[(kind, p)]
            if len(conn):
                put(_rows(tag, conn, (t, 2, pid, pid)))
            tag += len(conn)
        for nm, pid, conn in sides:
            t = LINE_TYPE[p]
            if len(conn):
                put(_rows(tag, conn, (t, 2, pid, pid)))
            tag += len(conn)
        put("$EndElements")
    else:
        # entities: one surface per 2D physical group, one curve per side
        ent = [f"0 {len(sides)} {len(used2)} 0"]
        lo, hi = nodes.min(axis=0).tolist(), nodes.max(axis=0).tolist()
        surf_tag = {}
        for k, (nm, pid, conn) in enumerate(sides):
            a, b = nodes[conn.reshape(-1)].min(axis=0).tolist(), nodes[conn.reshape(-1)].max(axis=0).tolist()
            ent.append(f"{k + 1} {a[0]!r} {a[1]!r} 0 {b[0]!r} {b[1]!r} 0 1 {pid} 0")
        for k, pid in enumerate(used2):
            surf_tag[pid] = k + 1
            ent.append(f"{k + 1} {lo[0]!r} {lo[1]!r} 0 {hi[0]!r} {hi[1]!r} 0 1 {pid} 0")
        put("$Entities\n" + "\n".join(ent) + "\n$EndEntities")
        first = surf_tag[used2[0]] if used2 else 1
        put(f"$Nodes\n1 {n} 1 {n}\n2 {first} 0 {n}", table(np.arange(1, n + 1)), table(nodes, np.zeros(n)),
            "$EndNodes")
        put(f"$Elements\n{len(cells) + len(sides)} {n_el} 1 {n_el}")
        tag = 1
        for pid, kind, conn, *_ in cells:
            put(f"2 {surf_tag[pid]} {GMSH_TYPE[(kind, p)]} {len(conn)}", _rows(tag, conn))
            tag += len(conn)
        for k, (nm, pid, conn) in enumerate(sides):
            put(f"1 {k + 1} {LINE_TYPE[p]} {len(conn)}", _rows(tag, conn))
            tag += len(conn)
        put("$EndElements")
    for name in CELL_DATA if version == "4.1" else ():
        k = CELL_DATA.index(name)
        vals = [c[3 + k] for c in cells] + \
            [np.full(len(conn), pid if name == "material" else -1) for _, pid, conn in sides]
        vals = np.concatenate(vals) if vals else np.zeros(0, int)
        put(f'$ElementData\n1\n"{name}"\n1\n0.0\n3\n0\n1\n{len(vals)}',
            table(np.arange(1, len(vals) + 1), vals.astype(np.int64)), "$EndElementData")
    return out


def _vtk_conn(kind, order, conn):
    perm = VTK_FROM_GMSH.get((kind, order))
    return conn if perm is None else conn[:, perm]


def vtu_text(mesh) -> str:
    return b"".join(vtu_parts(mesh)).decode("ascii")


def vtu_parts(mesh):
    """VTK XML unstructured grid (ASCII) of the 2D cells, VTK Lagrange cells in VTK node order,
    as a sequence of byte strings."""
    p = mesh.order
    conns = [_vtk_conn(b.kind, p, b.conn) for b in mesh.blocks]
    types = np.concatenate([np.full(len(b.conn), VTK_TYPE[(b.kind, p)]) for b in mesh.blocks])
    flat = np.concatenate([c.reshape(-1) for c in conns])
    offsets = np.cumsum(np.concatenate([np.full(len(c), c.shape[1]) for c in conns]))
    n, m = len(mesh.nodes), len(types)

    def arr(typ, name, values, comps=None):
        attr = f' NumberOfComponents="{comps}"' if comps else ""
        body = table(np.asarray(values, np.float64 if typ.startswith("Float") else np.int64))
        return [f'<DataArray type="{typ}" Name="{name}"{attr} format="ascii">'.encode(), body, b"</DataArray>"]

    pts = np.concatenate([mesh.world_nodes(), np.zeros((n, 1))], axis=1)
    lines = [
        '<?xml version="1.0"?>',
        '<VTKFile type="UnstructuredGrid" version="1.0" byte_order="LittleEndian" header_type="UInt64">',
        "<UnstructuredGrid>",
        f'<Piece NumberOfPoints="{n}" NumberOfCells="{m}">',
        "<Points>", *arr("Float64", "Points", pts, 3), "</Points>",
        "<Cells>", *arr("Int64", "connectivity", flat.reshape(-1, 1)), *arr("Int64", "offsets", offsets),
        *arr("UInt8", "types", types), "</Cells>", "<CellData>"]
    for name in CELL_DATA:
        lines += arr("Int32", name, np.concatenate([getattr(b, name) for b in mesh.blocks]).astype(np.int64))
    lines += ["</CellData>", "</Piece>", "</UnstructuredGrid>", "</VTKFile>"]
    out = []
    for x in lines:
        out += [x.encode("ascii") if isinstance(x, str) else x, b"\n"]
    return out


# XDMF topology names of single-type grids: one grid of one cell type, which
# every reader (dolfinx included) takes; a "Mixed" topology is not written
XDMF_NAME = {("tri", 1): "Triangle", ("quad", 1): "Quadrilateral", ("tri", 2): "Triangle_6",
             ("quad", 2): "Quadrilateral_9"}


def xdmf_arrays(mesh) -> dict:
    """The HDF5 datasets of the XDMF file: geometry, topology, the cell data."""
    p = mesh.order
    if p > 2:
        raise ValueError("XDMF has no cells of order 3 (use .msh or .vtu)")
    blocks = [b for b in mesh.blocks if len(b.conn)]
    if len(blocks) != 1:
        raise ValueError("XDMF holds one cell type: build the mesh with cells='tri'")
    out = {"geometry": np.ascontiguousarray(mesh.world_nodes(), dtype=np.float64),
           "topology": np.ascontiguousarray(blocks[0].conn, dtype=np.int64)}
    for name in CELL_DATA:
        out[name] = np.concatenate([getattr(b, name) for b in blocks]).astype(np.int32)
    return out


def xdmf_text(mesh, h5_name: str, arrays: dict) -> str:
    """The XDMF of ``arrays`` (xdmf_arrays(mesh)), which live in ``h5_name``."""
    p = mesh.order
    blocks = [b for b in mesh.blocks if len(b.conn)]
    m = sum(len(b.conn) for b in blocks)
    top = arrays["topology"]
    ttype = XDMF_NAME[(blocks[0].kind, p)]
    tdims = f"{top.shape[0]} {top.shape[1]}"

    def item(name, dims, ntype, prec):
        return (f'<DataItem Dimensions="{dims}" NumberType="{ntype}" Precision="{prec}" Format="HDF">'
                f"{h5_name}:/mesh/{name}</DataItem>")
    attrs = "\n".join(f'<Attribute Name="{nm}" AttributeType="Scalar" Center="Cell">{item(nm, m, "Int", 4)}'
                      "</Attribute>" for nm in CELL_DATA)
    return "\n".join([
        '<?xml version="1.0"?>', '<Xdmf Version="3.0">', "<Domain>", '<Grid Name="mesh" GridType="Uniform">',
        f'<Topology TopologyType="{ttype}" NumberOfElements="{m}">{item("topology", tdims, "Int", 8)}</Topology>',
        f'<Geometry GeometryType="XY">{item("geometry", f"{len(mesh.nodes)} 2", "Float", 8)}</Geometry>',
        attrs, "</Grid>", "</Domain>", "</Xdmf>", ""])


def write_xdmf(mesh, path: str) -> None:
    """OUT.xdmf and OUT.h5 beside it (both atomic; the .h5 appears first)."""
    import h5py

    h5 = Path(companion_path(path, ".h5"))  # (beside the file a link ends at: the .xdmf names it relatively)
    arrays = xdmf_arrays(mesh)
    with atomic_path(str(h5)) as tmp:
        with h5py.File(tmp, "w", track_order=True) as f:
            g = f.create_group("mesh")
            for name, a in arrays.items():
                g.create_dataset(name, data=a)
    with atomic_output(path, binary=True) as f:
        f.write(xdmf_text(mesh, h5.name, arrays).encode("ascii"))


def write_mesh(mesh, path: str, fmt: str | None = None, msh_version: str = "4.1") -> None:
    """Write ``mesh`` to ``path`` ('-' for stdout with an explicit fmt), atomically."""
    if fmt is None:
        fmt = FORMATS.get(Path(path).suffix.lower())
        if fmt is None:
            raise ValueError(f"unknown mesh format for {path!r} (use {', '.join(FORMATS)})")
    if fmt == "msh":
        parts = msh_parts(mesh, msh_version)
        with atomic_output(path, binary=True) as f:
            for x in parts:
                f.write(x)
    elif fmt == "xdmf":
        if path == "-":
            raise ValueError("XDMF needs a file name (it writes OUT.xdmf and OUT.h5)")
        write_xdmf(mesh, path)
    elif fmt == "vtu":
        parts = vtu_parts(mesh)
        with atomic_output(path, binary=True) as f:
            for x in parts:
                f.write(x)
    else:
        raise ValueError(f"unknown mesh format {fmt!r}")
