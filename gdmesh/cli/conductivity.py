"""gdmesh conductivity: the effective conductivity of a box sample on its gdmesh mesh."""

from __future__ import annotations

import json
import logging
import math
import time

import click
import numpy as np

from gdmesh.cli.options import (box_option, input_argument, input_format_option, layers_option, load_inclusions,
                                max_angle_option, order_option, print_data, size_option)
from gdmesh.conductivity import mesh_conductivity
from gdmesh.errors import InputError
from gdmesh.generate import achieved_fraction
from gdmesh.mesh import build_mesh
from gdmesh.mesh.build import default_max_angle
from gdmesh.partition.build import build_partition

log = logging.getLogger("gdmesh")


def _contrast(ctx, param, value):
    if not (math.isfinite(value) and value > 0):
        raise click.BadParameter("expected a conductivity ratio > 0 (e.g. 1e6 for a perfect conductor)")
    return value


@click.command("conductivity")
@input_argument
@click.option("--contrast", type=float, required=True, callback=_contrast, metavar="C",
              help="Conductivity of every inclusion over the matrix's (> 0; 1e6 is a perfect conductor, "
                   "1e-6 an insulator).")
@order_option
@max_angle_option
@size_option
@layers_option
@click.option("--json", "as_json", is_flag=True,
              help="Print {effective_conductivity, cells, dofs, boundary_conditions, ...} as JSON.")
@box_option
@input_format_option
def command(input, contrast, order, max_angle, size, layers, as_json, box, input_format):
    """Effective conductivity of the box sample INPUT: solves -div(c grad u) = 0
    (c = 1 in the matrix, C in the inclusions) with isoparametric finite
    elements of the mesh's order on the gdmesh mesh (the same mesh as
    `gdmesh mesh` with these options), once per axis: unit potential drop
    between the two opposite box sides normal to it, the other two sides
    insulated. k_xx is the flux through the right side per unit drop times
    width / height (k_yy likewise), computed from the energy of the solution.

    These conditions define the diagonal only: kxy and kyx are printed as
    undefined (JSON null). For one centred disc in a square box (the cell of a
    square array) they are exact. Needs a box domain.
    """
    inc, _ = load_inclusions(input, box, input_format)
    if inc.box is None:
        raise InputError(f"{inc.source}: gdmesh conductivity needs a box domain (a '# box:' line, domain.box, "
                         "or --box): the potential drop is applied between opposite box sides")
    t0 = time.perf_counter()
    part = build_partition(inc.centres, inc.radii, inc.box)
    deg = default_max_angle(order) if max_angle is None else max_angle
    mesh = build_mesh(part, order=order, max_angle=np.radians(deg), layers=layers, size=size,
                      material_ids=inc.material_ids, material_names=inc.material_names)
    t1 = time.perf_counter()
    log.info("conductivity: partition and mesh %.2f s (order %d, max angle %g deg, %d layer(s))", t1 - t0,
             order, deg, mesh.stats["layers"])
    res = mesh_conductivity(mesh, part.sites.box, contrast)  # (in the frame, as the mesh)
    fraction = achieved_fraction(inc)
    if as_json:
        print_data(json.dumps({"effective_conductivity": res.tensor, "cells": res.cells, "dofs": res.dofs,
                               "boundary_conditions": res.boundary_conditions, "contrast": contrast,
                               "order": order, "area_fraction": fraction}))
        return
    print_data("\n".join([
        f"{inc.source}: {len(inc)} inclusion(s), area fraction {fraction:.6g}, contrast {contrast:g}",
        f"mesh: order {order}, {res.cells} cells, {res.dofs} dofs",
        f"kxx  {res.kxx:.10g}",
        f"kyy  {res.kyy:.10g}",
        "kxy  undefined (not determined by these boundary conditions)",
        f"boundary conditions: {res.boundary_conditions}"]))
