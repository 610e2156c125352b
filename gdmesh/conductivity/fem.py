"""Isoparametric Lagrange finite elements for -div(c grad u) = 0 on a curved mesh.

Cells are plain (kind, conn) blocks in Gmsh node order (triangles of order p on
the unit triangle, quadrilaterals on [-1, 1]^2), the same as gdmesh.mesh writes
and gmsh reads, so a gmsh mesh goes through the same code. The element of a
cell is the Lagrange basis of its order mapped by the cell's own (curved) map
x(xi) = sum_k N_k(xi) x_k: gradients use the true Jacobian J(xi) at every
quadrature point, never the straight-sided one.

- quadrature(kind, degree): exact for polynomials of total degree ``degree`` on
  the unit triangle (collapsed Gauss: Gauss-Legendre in a, Gauss-Jacobi with
  weight (1 - b) in b, (u, v) = (a (1 - b), b), exact to the degree in both)
  and of degree ``degree`` in each variable on the square (tensor
  Gauss-Legendre). Default degree 4p + 4 (order 2: 7 x 7 points per cell).
  On straight triangles the stiffness integrand has degree 2p - 2 (exact); on
  curved cells it is rational, and the long thin channel cells of a minimal
  mesh, whose width varies along them, need the extra degrees: on the near-
  touching square array (f = 0.75, contrast 1e6, minimal order-2 mesh) the
  quadrature error of k is 2.6e-3 at degree 2p + 2, 3e-5 at 4p + 4; on a
  random 200-disc sample 1e-6 and 1e-10 (tests/test_conductivity.py checks
  the default against a degree-40 rule).
- element_stiffness: (m, n, n) matrices of all cells of a block at once
  (einsum over cells x quadrature points).
- assemble: COO -> CSR (duplicates summed).
- solve_dirichlet: prescribed values on some nodes, natural (insulated)
  conditions elsewhere; SuperLU (COLAMD ordering) on the free block.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.special import roots_jacobi

from gdmesh.mesh.quality import cell_jacobians, order_of

CHUNK = 8192  # cells per einsum (bounds the (cells, points, nodes) arrays)


def default_degree(order: int) -> int:
    return 4 * order + 4


def quadrature(kind: str, degree: int):
    """(points (q, 2), weights (q,)) on the reference cell of ``kind``, exact to ``degree``."""
    n = max(1, math.ceil((degree + 1) / 2))
    t, w = np.polynomial.legendre.leggauss(n)
    if kind == "quad":
        return (np.stack(np.meshgrid(t, t, indexing="ij"), axis=-1).reshape(-1, 2),
                np.outer(w, w).reshape(-1))
    if kind != "tri":
        raise ValueError(f"unknown cell kind {kind!r}")
    x, wj = roots_jacobi(n, 1.0, 0.0)  # weight (1 - x) on [-1, 1]
    a, wa = (t + 1) / 2, w / 2
    b, wb = (x + 1) / 2, wj / 4  # int_0^1 (1 - b) g(b) db = 1/4 sum wj g
    A, B = np.meshgrid(a, b, indexing="ij")
    pts = np.stack([A * (1 - B), B], axis=-1).reshape(-1, 2)
    return pts, np.outer(wa, wb).reshape(-1)


def element_stiffness(nodes: np.ndarray, kind: str, conn: np.ndarray, coef: np.ndarray,
                      degree: int | None = None):
    """(m, n, n) element matrices int_cell coef grad N_i . grad N_j dx of all cells of a block,
    and the number of cells whose det J is not positive at some quadrature point (inverted or
    folded cells, or clockwise ones; the matrices use |det J|: right for a clockwise cell, not
    to be trusted for a folded one)."""
    p = order_of(kind, conn.shape[1])
    pts, w = quadrature(kind, default_degree(p) if degree is None else degree)
    xu, xv, det, du, dv = cell_jacobians(nodes[conn], kind, p, pts)
    # grad N = J^-T (dN/du, dN/dv); with J = [[x_u, x_v], [y_u, y_v]]: det J * grad N = (gx, gy)
    gx = xv[..., 1, None] * du - xu[..., 1, None] * dv  # (m, q, n)
    gy = xu[..., 0, None] * dv - xv[..., 0, None] * du
    scale = np.asarray(coef, float)[:, None] * w[None, :] / np.abs(det)  # (m, q)
    K = np.einsum("mq,mqi,mqj->mij", scale, gx, gx) + np.einsum("mq,mqi,mqj->mij", scale, gy, gy)
    bad = int(np.sum((det <= 0).any(axis=1)))  # cells are counterclockwise (det J > 0)
    return K, bad


def assemble(nodes: np.ndarray, blocks, degree: int | None = None):
    """The global stiffness matrix (n, n) CSR of ``blocks`` [(kind, conn, coef (m,)), ...] and
    the number of cells with a non-positive det J at a quadrature point."""
    rows, cols, vals, bad = [], [], [], 0
    for kind, conn, coef in blocks:
        if not len(conn):
            continue
        n = conn.shape[1]
        for lo in range(0, len(conn), CHUNK):
            c = conn[lo:lo + CHUNK]
            K, b = element_stiffness(nodes, kind, c, np.asarray(coef)[lo:lo + CHUNK], degree)
            bad += b
            rows.append(np.repeat(c, n, axis=1).reshape(-1))
            cols.append(np.tile(c, (1, n)).reshape(-1))
            vals.append(K.reshape(-1))
    N = len(nodes)
    if not vals:
        return sp.csr_matrix((N, N)), bad
    K = sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(N, N))
    return K.tocsr(), bad


def solve_dirichlet(K, fixed: np.ndarray, values: np.ndarray) -> np.ndarray:
    """u (n,) with u[fixed] = values and (K u)[free] = 0 (natural conditions elsewhere)."""
    n = K.shape[0]
    u = np.zeros(n)
    u[fixed] = values
    free = np.ones(n, bool)
    free[fixed] = False
    if free.any():
        A = K[free][:, free].tocsc()
        rhs = -(K[free][:, fixed] @ np.asarray(values, float))
        u[free] = spla.splu(A).solve(rhs)  # COLAMD: on these meshes faster than the symmetric orderings
    return u
