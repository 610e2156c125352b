"""Checks of a mesh from its node coordinates and cell connectivity alone.

All of them work on plain (kind, conn) blocks in Gmsh node order, so the tests
apply them to meshes read back from files as well as to built ones.
- cell_areas: the exact area of each isoparametric cell (boundary integral of
  its Lagrange edges, Gauss-Legendre, exact for polynomials);
- jacobian_range: min / max of det J at a lattice of points of each cell
  (a sampled check; gmsh's minSICN is the rigorous one);
- conformity: every edge in at most two cells with the same edge nodes, the
  edges of one cell only on the domain boundary.
"""

from __future__ import annotations

import itertools

import numpy as np

from gdmesh.mesh.reference import EDGES, line_reference, reference_nodes



def order_of(kind: str, n_nodes: int) -> int:
    for p in (1, 2, 3):
        if len(reference_nodes(kind, p)[1]) == n_nodes:
            return p
    raise ValueError(f"no {kind} of {n_nodes} nodes")


def edge_columns(kind: str, order: int):
    """For each edge k: its local columns, corners first, then the edge nodes from corner k."""
    _, roles = reference_nodes(kind, order)
    out = []
    for k, (k0, k1) in enumerate(EDGES[kind]):
        out.append([k0, k1] + [c for c, r in enumerate(roles) if r[0] == 1 and r[1] == k])
    return out


def lagrange_1d(order: int, t: np.ndarray):
    """Values and derivatives of the line's Lagrange basis (Gmsh order) at t in [-1, 1]."""
    pts = line_reference(order)
    V = np.vander(pts, order + 1, increasing=True)
    C = np.linalg.inv(V)
    T = np.vander(t, order + 1, increasing=True)
    dT = np.zeros_like(T)
    dT[:, 1:] = T[:, :-1] * np.arange(1, order + 1)
    return T @ C, dT @ C


def cell_areas(nodes: np.ndarray, kind: str, conn: np.ndarray) -> np.ndarray:
    """Signed area of every cell: 1/2 of the integral of x dy - y dx over its edges."""
    p = order_of(kind, conn.shape[1])
    g, w = np.polynomial.legendre.leggauss(p + 2)
    N, dN = lagrange_1d(p, g)
    area = np.zeros(len(conn))
    for cols in edge_columns(kind, p):
        xy = nodes[conn[:, cols]]  # (m, p+1, 2)
        x = np.einsum("qk,mkd->mqd", N, xy)
        dx = np.einsum("qk,mkd->mqd", dN, xy)
        area += 0.5 * np.einsum("q,mq->m", w, x[..., 0] * dx[..., 1] - x[..., 1] * dx[..., 0])
    return area


def edge_lengths(nodes: np.ndarray, kind: str, conn: np.ndarray) -> np.ndarray:
    """(m, edges) curve length of every edge of every cell (Gauss-Legendre on its Lagrange curve)."""
    p = order_of(kind, conn.shape[1])
    g, w = np.polynomial.legendre.leggauss(max(2 * p, 4))
    _, dN = lagrange_1d(p, g)
    out = []
    for cols in edge_columns(kind, p):
        dx = np.einsum("qk,mkd->mqd", dN, nodes[conn[:, cols]])
        out.append(np.linalg.norm(dx, axis=2) @ w)
    return np.stack(out, axis=1)


def _monomials(kind, p, x):
    """Monomials and their derivatives at points x (k, 2)."""
    if kind == "tri":
        exps = [(i, j) for i in range(p + 1) for j in range(p + 1 - i)]
    else:
        exps = list(itertools.product(range(p + 1), repeat=2))
    u, v = x[:, 0:1], x[:, 1:2]
    e = np.array(exps, float)
    M = u ** e[:, 0] * v ** e[:, 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        Mu = np.where(e[:, 0] > 0, e[:, 0] * u ** np.maximum(e[:, 0] - 1, 0) * v ** e[:, 1], 0.0)
        Mv = np.where(e[:, 1] > 0, e[:, 1] * u ** e[:, 0] * v ** np.maximum(e[:, 1] - 1, 0), 0.0)
    return M, Mu, Mv


def _lagrange(kind: str, order: int, x: np.ndarray):
    """Values, d/du and d/dv of the Lagrange basis (Gmsh order) at reference points x (k, 2):
    three (k, n) arrays (the monomials times the inverse Vandermonde matrix of the nodes)."""
    ref, _ = reference_nodes(kind, order)
    V, _, _ = _monomials(kind, order, ref)
    C = np.linalg.inv(V)
    return tuple(M @ C for M in _monomials(kind, order, np.asarray(x, float)))


def shape_functions(kind: str, order: int, x: np.ndarray) -> np.ndarray:
    """N of the Lagrange basis at reference points x (k, 2): a (k, n) array (rows sum to 1)."""
    return _lagrange(kind, order, x)[0]


def shape_derivatives(kind: str, order: int, x: np.ndarray):
    """d N / d(u, v) of the Lagrange basis at reference points x (k, 2): two (k, n) arrays."""
    _, du, dv = _lagrange(kind, order, x)
    return du, dv


def sample_points(kind: str, n: int = 6) -> np.ndarray:
    t = np.linspace(0.0, 1.0, n + 1)
    if kind == "tri":
        return np.array([(a, b) for a in t for b in t if a + b <= 1.0 + 1e-12])
    t = 2 * t - 1
    return np.array([(a, b) for a in t for b in t])


def cell_jacobians(xy: np.ndarray, kind: str, order: int, points: np.ndarray):
    """At reference ``points`` of cells with nodes ``xy`` (m, n, 2): d(x, y)/du and d(x, y)/dv
    (m, q, 2) each, det J (m, q), and the basis derivatives dN/du, dN/dv (q, n) each."""
    du, dv = shape_derivatives(kind, order, points)
    xu = np.einsum("qk,mkd->mqd", du, xy)
    xv = np.einsum("qk,mkd->mqd", dv, xy)
    det = xu[..., 0] * xv[..., 1] - xu[..., 1] * xv[..., 0]
    return xu, xv, det, du, dv


def jacobian_range(nodes: np.ndarray, kind: str, conn: np.ndarray, n: int = 6):
    """(min, max) over the sample lattice of det J, per cell (m,) each."""
    det = cell_jacobians(nodes[conn], kind, order_of(kind, conn.shape[1]), sample_points(kind, n))[2]
    return det.min(axis=1), det.max(axis=1)


def oriented_edges(kind: str, conn: np.ndarray) -> list:
    """Per edge k of the cells, (m, p + 1) node ids in one orientation per edge whatever the
    cell: the smaller corner first, then the edge nodes from it (equal rows = one edge)."""
    out = []
    for cols in edge_columns(kind, order_of(kind, conn.shape[1])):
        e = conn[:, cols]
        fwd = e[:, 0] < e[:, 1]
        inner = np.where(fwd[:, None], e[:, 2:], e[:, :1:-1])
        out.append(np.concatenate([np.sort(e[:, :2], axis=1), inner], axis=1))
    return out


def conformity(blocks, nodes, box=None, tol: float = 1e-9) -> dict:
    """Edges of all cells of ``blocks`` [(kind, conn), ...]: every edge in one or two cells,
    a shared edge with identical nodes (in opposite directions), open edges on the box
    (x0, y0, x1, y1) if given. Returns counts and a list of problems (empty when conforming)."""
    seqs = [e for kind, conn in blocks for e in oriented_edges(kind, conn)]
    if not seqs:
        return {"edges": 0, "interior": 0, "open": 0, "problems": []}
    width = max(s.shape[1] for s in seqs)
    if any(s.shape[1] != width for s in seqs):
        return {"problems": ["cells of different orders"]}
    allseq = np.concatenate(seqs)
    pair_u, pair_inv, pair_cnt = np.unique(allseq[:, :2], axis=0, return_inverse=True, return_counts=True)
    full_u = np.unique(allseq, axis=0)
    problems = []
    if len(full_u) != len(pair_u):
        problems.append(f"{len(full_u) - len(pair_u)} edge(s) with different nodes in their two cells")
    if np.any(pair_cnt > 2):
        problems.append(f"{int(np.sum(pair_cnt > 2))} edge(s) in more than two cells")
    open_pairs = pair_u[pair_cnt == 1]
    if box is not None and len(open_pairs):
        x0, y0, x1, y1 = box
        a, b = nodes[open_pairs[:, 0]], nodes[open_pairs[:, 1]]
        s = tol * max(x1 - x0, y1 - y0)
        on = ((np.abs(a[:, 0] - x0) <= s) & (np.abs(b[:, 0] - x0) <= s)) | \
             ((np.abs(a[:, 0] - x1) <= s) & (np.abs(b[:, 0] - x1) <= s)) | \
             ((np.abs(a[:, 1] - y0) <= s) & (np.abs(b[:, 1] - y0) <= s)) | \
             ((np.abs(a[:, 1] - y1) <= s) & (np.abs(b[:, 1] - y1) <= s))
        if not on.all():
            problems.append(f"{int(np.sum(~on))} open edge(s) inside the domain")
    used = np.unique(np.concatenate([c.reshape(-1) for _, c in blocks]))
    if len(used) != len(nodes):
        problems.append(f"{len(nodes) - len(used)} node(s) in no cell")
    return {"edges": int(len(pair_u)), "interior": int(np.sum(pair_cnt == 2)), "open": int(len(open_pairs)),
            "problems": problems}


def mesh_report(mesh, part=None) -> dict:
    """Counts, areas and the sampled Jacobian of a built Mesh (for -v and the tests)."""
    from gdmesh.mesh.build import PART_INCLUSION

    cells, area, inclusion, ratio, bad = {}, 0.0, 0.0, np.inf, 0
    names = {"tri": "triangles", "quad": "quadrilaterals"}
    for b in mesh.blocks:
        cells[names[b.kind]] = cells.get(names[b.kind], 0) + len(b.conn)
        a = cell_areas(mesh.nodes, b.kind, b.conn)
        area += float(a.sum())
        inclusion += float(a[b.part == PART_INCLUSION].sum())
        lo, hi = jacobian_range(mesh.nodes, b.kind, b.conn)
        bad += int(np.sum(lo <= 0))
        if len(lo):
            ratio = min(ratio, float((lo / hi).min()))
    unit2 = mesh.frame.unit ** 2  # areas in the input's units
    out = {"nodes": int(len(mesh.nodes)), "cells": cells, "area": area * unit2, "inclusion_area": inclusion * unit2,
           "jacobian_ratio_min": ratio, "not_positive": bad}
    if part is not None:
        box = part.sites.box
        if box is not None:
            domain, kind = box.area, "box"
        else:  # the convex hull of the discs (its arcs are curved: the total has the arcs' error)
            from gdmesh.geometry.hull import disc_hull

            c, r = part.sites.centres, part.sites.radii
            domain, kind = disc_hull(c, r).area(c, r), "hull"
        exact = float(np.pi * np.sum(part.sites.radii ** 2))
        out.update(domain=kind, domain_area=domain * unit2, area_error=abs(area - domain) / domain,
                   inclusion_exact=exact * unit2, inclusion_error=abs(inclusion - exact) / exact if exact else 0.0)
        if box is not None:
            out["box_area"] = box.area * unit2
    return out


def hull_boundary_distance(points: np.ndarray, centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """(k,) distance of each point to the boundary of the convex hull of the discs: its straight
    segments (outer common tangents) and its arcs (a disc's circle, within the arc's angles)."""
    from gdmesh.geometry.hull import disc_hull

    hull = disc_hull(centres, radii)
    ends = hull.points(centres, radii)  # (H, 2, 2)
    p0, p1 = ends[:, 1], np.roll(ends[:, 0], -1, axis=0)  # segment from arc k's end to arc k+1's start
    x = np.asarray(points, float)[:, None, :]
    d = p1 - p0
    dd = np.maximum(np.einsum("hd,hd->h", d, d), 1e-300)
    t = np.clip(np.einsum("khd,hd->kh", x - p0, d) / dd, 0.0, 1.0)
    seg = np.linalg.norm(x - (p0 + t[..., None] * d), axis=2).min(axis=1)
    c, r = centres[hull.sites], radii[hull.sites]
    v = x - c
    ang = np.arctan2(v[..., 1], v[..., 0])
    inside = np.mod(ang - hull.theta[:, 0], 2 * np.pi) <= (hull.theta[:, 1] - hull.theta[:, 0]) + 1e-12
    arc = np.where(inside, np.abs(np.linalg.norm(v, axis=2) - r), np.inf).min(axis=1)
    return np.minimum(seg, arc)


def line_chord_areas(nodes: np.ndarray, lines: np.ndarray) -> np.ndarray:
    """(m,) signed area between each Lagrange line (Gmsh order: ends, then inner nodes) and its
    chord, positive where the curve bulges to the right of its direction (outwards on a
    counterclockwise boundary, where it adds to the domain): 1/2 of the integral of x dy - y dx over the curve minus the chord's."""
    p = lines.shape[1] - 1
    g, w = np.polynomial.legendre.leggauss(p + 2)
    N, dN = lagrange_1d(p, g)
    xy = nodes[lines]
    x = np.einsum("qk,mkd->mqd", N, xy)
    dx = np.einsum("qk,mkd->mqd", dN, xy)
    curve = 0.5 * np.einsum("q,mq->m", w, x[..., 0] * dx[..., 1] - x[..., 1] * dx[..., 0])
    a, b = xy[:, 0], xy[:, 1]
    return curve - 0.5 * (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])


def _bernstein_tri(d: int):
    """Lattice points (n, 2) of degree d on the unit triangle and the inverse of the
    Bernstein basis matrix there: coefficients = inv @ values."""
    from math import factorial

    if d == 0:
        return np.array([[1 / 3, 1 / 3]]), np.ones((1, 1))
    idx = [(i, j) for j in range(d + 1) for i in range(d + 1 - j)]
    pts = np.array([(i / d, j / d) for i, j in idx])
    l0, l1, l2 = 1 - pts[:, 0] - pts[:, 1], pts[:, 0], pts[:, 1]
    M = np.empty((len(idx), len(idx)))
    for c, (i, j) in enumerate(idx):
        k = d - i - j
        M[:, c] = factorial(d) / (factorial(i) * factorial(j) * factorial(k)) * l1 ** i * l2 ** j * l0 ** k
    return pts, np.linalg.inv(M)


def triangles_certainly_valid(xy: np.ndarray, order: int, margin: float = 0.0, free=None) -> np.ndarray:
    """(m,) True where det J > 0 on the whole cell is certain: every Bernstein coefficient of
    det J (a polynomial of degree 2 (order - 1)) exceeds ``margin`` times their largest.
    ``xy`` (m, n, 2): the nodes of Gmsh-ordered triangles of ``order``. ``free`` (m, 3) bool:
    corners where det J may vanish (a zero angle of the geometry): their coefficient (det J at
    the corner) need only be >= -1e-9 times the largest, so det J > 0 everywhere but there."""
    pts, inv = _bernstein_tri(2 * (order - 1))
    coef = cell_jacobians(xy, "tri", order, pts)[2] @ inv.T
    big = np.abs(coef).max(axis=1)
    if free is None or not np.any(free):
        return coef.min(axis=1) > margin * big
    d = 2 * (order - 1)
    lower = np.repeat((margin * big)[:, None], coef.shape[1], axis=1)
    if d:
        for k, col in enumerate((0, d, coef.shape[1] - 1)):  # lattice points (0,0), (d,0), (0,d)
            lower[:, col] = np.where(free[:, k], -1e-9 * big, lower[:, col])
    return (coef > lower).all(axis=1)
