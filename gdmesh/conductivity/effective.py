"""The effective conductivity of a box sample, per axis, from two potential-drop solves.

For the x axis: u = 0 on the left side, u = 1 on the right side, the bottom and
top sides insulated (natural condition), c = 1 in the matrix and c = contrast
in the inclusions. The total flux Q through the right side per unit drop is
the energy u^T K u (= the sum of the reactions (K u)_i at the right side's
nodes, since (K u)_i = 0 at every free node; the test checks both and the
left side's, which is -Q). With the box W x H:

    k_xx = (Q / H) / (1 / W) = Q W / H,   k_yy = Q_y H / W.

These mixed conditions define the diagonal only. For a cell with the
symmetries of a square array (one centred disc) they are exact: the solution
equals the periodic one. For a random sample they give the sample's apparent
conductivity under these conditions (the off-diagonal terms are not defined
and are reported as None / null).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np

from gdmesh.conductivity.fem import assemble, solve_dirichlet
from gdmesh.mesh.build import PART_INCLUSION
from gdmesh.mesh.quality import cell_areas

log = logging.getLogger("gdmesh")

BOUNDARY_CONDITIONS = ("per axis: unit potential drop between the two opposite box sides normal to it "
                       "(u = 0 on the low side, u = 1 on the high side), the other two sides insulated; "
                       "k = flux per unit drop times the box's length along the axis over its width across; "
                       "the off-diagonal terms are not defined by these conditions and are reported as null")

AXES = {"x": ("left", "right"), "y": ("bottom", "top")}


@dataclass
class AxisSolve:
    k: float  # the effective conductivity along the axis
    energy: float  # u^T K u for the unit drop (= flux Q)
    reaction_high: float  # sum of (K u)_i over the nodes of the high side (u = 1): Q
    reaction_low: float  # ... of the low side (u = 0): -Q
    u: np.ndarray = field(repr=False)


@dataclass
class Conductivity:
    kxx: float
    kyy: float
    cells: int
    dofs: int
    bad_cells: int  # cells with det J <= 0 at a quadrature point (0 for a valid mesh)
    axes: dict  # "x", "y" -> AxisSolve
    boundary_conditions: str = BOUNDARY_CONDITIONS
    inclusion_fraction: float | None = None  # the mesh's inclusion area over its total (gdmesh meshes)

    @property
    def tensor(self) -> list:
        """[[kxx, None], [None, kyy]]: the off-diagonal terms are not defined by the conditions."""
        return [[self.kxx, None], [None, self.kyy]]


def side_nodes(lines: dict) -> dict:
    """Side name -> sorted unique node ids of its line cells (corners belong to two sides)."""
    return {k: np.unique(v) for k, v in lines.items()}


def effective_conductivity(nodes, blocks, sides: dict, box, degree: int | None = None) -> Conductivity:
    """Both axes on a mesh given as ``nodes`` (n, 2), ``blocks`` [(kind, conn, coef (m,)), ...] and
    ``sides`` {'left', 'right', 'bottom', 'top'} -> node ids; ``box`` has x0, y0, x1, y1."""
    t0 = time.perf_counter()
    K, bad = assemble(nodes, blocks, degree)
    t1 = time.perf_counter()
    if bad:
        log.warning("conductivity: %d cell(s) with det J <= 0 at a quadrature point (inverted or folded)", bad)
    width, height = box.x1 - box.x0, box.y1 - box.y0
    geometry = {"x": width / height, "y": height / width}
    axes = {}
    for axis, (low, high) in AXES.items():
        lo, hi = sides[low], sides[high]
        if np.intersect1d(lo, hi).size:
            raise ValueError(f"a node on both the {low} and the {high} side")
        fixed = np.concatenate([lo, hi])
        u = solve_dirichlet(K, fixed, np.r_[np.zeros(len(lo)), np.ones(len(hi))])
        r = K @ u
        energy = float(u @ r)
        axes[axis] = AxisSolve(energy * geometry[axis], energy, float(r[hi].sum()), float(r[lo].sum()), u)
    t2 = time.perf_counter()
    cells = sum(len(conn) for _, conn, _ in blocks)
    log.info("conductivity: %d cells, %d dofs; assembly %.2f s, two solves %.2f s", cells, len(nodes),
             t1 - t0, t2 - t1)
    return Conductivity(axes["x"].k, axes["y"].k, cells, len(nodes), bad, axes)


def mesh_blocks(mesh, contrast: float):
    """[(kind, conn, coef)] of a gdmesh Mesh: c = contrast in every inclusion cell, 1 elsewhere."""
    return [(b.kind, b.conn, np.where(b.part == PART_INCLUSION, float(contrast), 1.0)) for b in mesh.blocks]


def mesh_conductivity(mesh, box, contrast: float, degree: int | None = None) -> Conductivity:
    """The effective conductivity of a gdmesh Mesh of a box domain (see the module doc)."""
    missing = [s for pair in AXES.values() for s in pair if s not in mesh.lines]
    if missing:
        raise ValueError(f"the mesh has no box side(s) {', '.join(missing)}")
    res = effective_conductivity(mesh.nodes, mesh_blocks(mesh, contrast), side_nodes(mesh.lines), box, degree)
    areas = [(cell_areas(mesh.nodes, b.kind, b.conn), b.part == PART_INCLUSION) for b in mesh.blocks]
    res.inclusion_fraction = float(sum(a[i].sum() for a, i in areas) / sum(a.sum() for a, _ in areas))
    return res


def wiener_bounds(fraction: float, contrast: float):
    """(harmonic, arithmetic) means of the two phases: bounds of the apparent conductivity of any
    sample under the per-axis conditions (u = x / W is an admissible potential, a uniform flux
    along the axis an admissible flux), isotropic or not."""
    f, c = float(fraction), float(contrast)
    return 1.0 / ((1.0 - f) + f / c), (1.0 - f) + f * c


def hashin_shtrikman(fraction: float, contrast: float):
    """(lower, upper) 2D Hashin-Shtrikman bounds of an isotropic two-phase composite: matrix 1,
    inclusions ``contrast`` at area fraction ``fraction``. Each is
    k_a + f_b / (1 / (k_b - k_a) + f_a / (2 k_a)) with the reference phase a the matrix or
    the inclusions; the lower one has the less conducting phase as reference."""
    f, c = float(fraction), float(contrast)
    if c == 1.0:
        return 1.0, 1.0
    on_matrix = 1.0 + f / (1.0 / (c - 1.0) + (1.0 - f) / 2.0)
    on_inclusion = c + (1.0 - f) / (1.0 / (1.0 - c) + f / (2.0 * c))
    return min(on_matrix, on_inclusion), max(on_matrix, on_inclusion)
