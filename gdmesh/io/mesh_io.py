"""Mesh files: Gmsh .msh (4.1 or 2.2, ASCII), written directly as text.

Deterministic (the same mesh gives the same bytes) and atomic (gdmesh.io.atomic).
Node tags are 1..n in mesh order; 2D cells come first, grouped by physical
group and cell type, then the box sides as line elements. Every 2D cell is in
exactly one physical group: ``matrix`` (channels, triangles) or its
inclusion's material; the sides are the line groups bottom, right, top, left.
The integer cell data ``material`` (the physical id), ``part`` (0 inclusion
interior, 1 channel, 2 triangle) and ``site`` (inclusion index for part 0,
else -1) are $ElementData sections over the 2D cells (gmsh reads them as
views, meshio as cell data).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gdmesh.io.atomic import atomic_output
from gdmesh.mesh.reference import GMSH_TYPE, LINE_TYPE

CELL_DATA = ("material", "part", "site")
FORMATS = {".msh": "msh"}


def _fmt_nodes(tags, xy):
    lines = [f"{t} {x!r} {y!r} 0" for t, (x, y) in zip(tags.tolist(), xy.tolist())]
    return "\n".join(lines)


def _cells_2d(mesh):
    """[(physical id, kind, conn, material, part, site)] grouped by physical id then kind."""
    out = []
    for b in mesh.blocks:
        for pid in np.unique(b.material).tolist():
            sel = np.flatnonzero(b.material == pid)
            out.append((pid, b.kind, b.conn[sel], b.material[sel], b.part[sel], b.site[sel]))
    out.sort(key=lambda r: (r[0], r[1] != "quad"))
    return out


def _rows(first_tag, conn):
    tags = np.arange(first_tag, first_tag + len(conn))
    arr = np.concatenate([tags[:, None], conn + 1], axis=1)
    return "\n".join(" ".join(map(str, r)) for r in arr.tolist())


def msh_text(mesh, version: str = "4.1") -> str:
    if version not in ("4.1", "2.2"):
        raise ValueError("msh version must be 4.1 or 2.2")
    p = mesh.order
    nodes = mesh.nodes
    n = len(nodes)
    phys = sorted(mesh.physical.items(), key=lambda kv: kv[1][1])
    used2 = sorted({int(x) for b in mesh.blocks for x in np.unique(b.material)})
    groups = [(nm, d, i) for nm, (d, i) in phys if (d == 2 and i in used2) or (d == 1 and len(mesh.lines.get(nm, ())))]
    out = []
    out.append(f"$MeshFormat\n{version} 0 8\n$EndMeshFormat")
    out.append("$PhysicalNames\n%d\n%s\n$EndPhysicalNames" % (
        len(groups), "\n".join(f'{d} {i} "{nm}"' for nm, d, i in groups)))
    cells = _cells_2d(mesh)
    sides = [(nm, i, mesh.lines[nm]) for nm, d, i in groups if d == 1]
    n2 = sum(len(c[2]) for c in cells)
    n_el = n2 + sum(len(s[2]) for s in sides)
    if version == "2.2":
        out.append(f"$Nodes\n{n}\n{_fmt_nodes(np.arange(1, n + 1), nodes)}\n$EndNodes")
        rows = []
        tag = 1
        for pid, kind, conn, *_ in cells:
            t = GMSH_TYPE[(kind, p)]
            rows.append("\n".join(f"{tag + k} {t} 2 {pid} {pid} " + " ".join(map(str, (r + 1).tolist()))
                                  for k, r in enumerate(conn)))
            tag += len(conn)
        for nm, pid, conn in sides:
            t = LINE_TYPE[p]
            rows.append("\n".join(f"{tag + k} {t} 2 {pid} {pid} " + " ".join(map(str, (r + 1).tolist()))
                                  for k, r in enumerate(conn)))
            tag += len(conn)
        out.append(f"$Elements\n{n_el}\n" + "\n".join(r for r in rows if r) + "\n$EndElements")
    else:
        # entities: one surface per 2D physical group, one curve per side
        ent = [f"0 {len(sides)} {len(used2)} 0"]
        lo, hi = nodes.min(axis=0), nodes.max(axis=0)
        surf_tag = {}
        for k, (nm, pid, conn) in enumerate(sides):
            a, b = nodes[conn.reshape(-1)].min(axis=0), nodes[conn.reshape(-1)].max(axis=0)
            ent.append(f"{k + 1} {a[0]!r} {a[1]!r} 0 {b[0]!r} {b[1]!r} 0 1 {pid} 0")
        for k, pid in enumerate(used2):
            surf_tag[pid] = k + 1
            ent.append(f"{k + 1} {lo[0]!r} {lo[1]!r} 0 {hi[0]!r} {hi[1]!r} 0 1 {pid} 0")
        out.append("$Entities\n" + "\n".join(ent) + "\n$EndEntities")
        first = surf_tag[used2[0]] if used2 else 1
        out.append(f"$Nodes\n1 {n} 1 {n}\n2 {first} 0 {n}\n" + "\n".join(map(str, range(1, n + 1))) + "\n" +
                   "\n".join(f"{x!r} {y!r} 0" for x, y in nodes.tolist()) + "\n$EndNodes")
        blocks = []
        tag = 1
        for pid, kind, conn, *_ in cells:
            blocks.append(f"2 {surf_tag[pid]} {GMSH_TYPE[(kind, p)]} {len(conn)}\n" + _rows(tag, conn))
            tag += len(conn)
        for k, (nm, pid, conn) in enumerate(sides):
            blocks.append(f"1 {k + 1} {LINE_TYPE[p]} {len(conn)}\n" + _rows(tag, conn))
            tag += len(conn)
        out.append(f"$Elements\n{len(blocks)} {n_el} 1 {n_el}\n" + "\n".join(blocks) + "\n$EndElements")
    for name in CELL_DATA:
        vals = np.concatenate([c[3 + CELL_DATA.index(name)] for c in cells]) if cells else np.zeros(0, int)
        body = "\n".join(f"{k + 1} {v}" for k, v in enumerate(vals.tolist()))
        out.append(f'$ElementData\n1\n"{name}"\n1\n0.0\n3\n0\n1\n{len(vals)}\n{body}\n$EndElementData')
    return "\n".join(out) + "\n"


def write_mesh(mesh, path: str, fmt: str | None = None, msh_version: str = "4.1") -> None:
    """Write ``mesh`` to ``path`` ('-' for stdout with an explicit fmt), atomically."""
    if fmt is None:
        fmt = FORMATS.get(Path(path).suffix.lower())
        if fmt is None:
            raise ValueError(f"unknown mesh format for {path!r} (use {', '.join(FORMATS)})")
    if fmt == "msh":
        text = msh_text(mesh, msh_version)
        with atomic_output(path, binary=True) as f:
            f.write(text.encode("ascii"))
    else:
        raise ValueError(f"unknown mesh format {fmt!r}")
