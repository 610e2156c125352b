"""Reference cells in Gmsh's node order (checked against gmsh's getElementProperties in the tests).

Triangles live on the unit triangle (0,0), (1,0), (0,1); quadrilaterals on
[-1, 1]^2. Order p: the corners, then p - 1 nodes on every edge k -> k+1 in
that direction, then the interior nodes (order 2 quad: the centre; order 3
triangle: the centroid; order 3 quad: a small quad at +-1/3, corners first).

Each local node has a role: (0, k) corner k; (1, k, j) the j-th node
(1 <= j < p) of edge k, counted from corner k; (2, m) the m-th interior node.
"""

from __future__ import annotations

import numpy as np

GMSH_TYPE = {("tri", 1): 2, ("tri", 2): 9, ("tri", 3): 21,
             ("quad", 1): 3, ("quad", 2): 10, ("quad", 3): 36}
LINE_TYPE = {1: 1, 2: 8, 3: 26}
CORNERS = {"tri": np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]),
           "quad": np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])}
ORDERS = (1, 2, 3)
EDGES = {"tri": ((0, 1), (1, 2), (2, 0)), "quad": ((0, 1), (1, 2), (2, 3), (3, 0))}  # corner pairs, in order


def reference_nodes(kind: str, order: int):
    """(coords (n, 2), roles list) of the reference cell ``kind`` ('tri' or 'quad') of ``order``."""
    if order not in ORDERS:
        raise ValueError(f"order must be one of {ORDERS}")
    c = CORNERS[kind]
    nc = len(c)
    coords = [p for p in c]
    roles = [(0, k) for k in range(nc)]
    for k in range(nc):
        for j in range(1, order):
            coords.append(c[k] + j / order * (c[(k + 1) % nc] - c[k]))
            roles.append((1, k, j))
    if kind == "tri" and order == 3:
        coords.append(np.array([1 / 3, 1 / 3]))
        roles.append((2, 0))
    if kind == "quad" and order >= 2:
        inner = [np.zeros(2)] if order == 2 else list(c / 3.0)
        for m, p in enumerate(inner):
            coords.append(p)
            roles.append((2, m))
    return np.array(coords), roles


def n_interior(kind: str, order: int) -> int:
    return sum(1 for r in reference_nodes(kind, order)[1] if r[0] == 2)


def line_reference(order: int) -> np.ndarray:
    """Gmsh's line nodes on [-1, 1]: the two ends, then the interior nodes from the first end."""
    return np.array([-1.0, 1.0] + [-1.0 + 2.0 * j / order for j in range(1, order)])
