"""gdmesh mesh: the minimal conforming curved mesh of the partition, to Gmsh, VTK or XDMF."""

from __future__ import annotations

import logging
import stat
import time
from pathlib import Path

import click
import numpy as np

from gdmesh.cli.options import (box_option, input_argument, input_format_option, layers_option, load_inclusions,
                                max_angle_option, order_option, output_callback, require_domain, size_option)
from gdmesh.io.atomic import output_target
from gdmesh.io.mesh_io import FORMATS, write_mesh
from gdmesh.mesh import build_mesh
from gdmesh.mesh.build import default_max_angle
from gdmesh.mesh.quality import mesh_report
from gdmesh.partition.build import build_partition

log = logging.getLogger("gdmesh")


@click.command("mesh")
@input_argument
@click.option("-o", "--output", metavar="OUT.msh", callback=output_callback, required=True,
              help="Output mesh: .msh (Gmsh), .vtu (VTK), .xdmf (+ .h5, order <= 2); "
                   "'-' writes to stdout with --format.")
@click.option("--format", "fmt", type=click.Choice(sorted(set(FORMATS.values()))), default=None,
              help="Output format (default: from the suffix).")
@order_option
@max_angle_option
@click.option("--cells", type=click.Choice(["mixed", "tri"]), default="mixed", show_default=True,
              help="mixed: curved quadrilaterals in channels, triangles elsewhere; tri: triangles only "
                   "(a single cell type, e.g. for dolfinx's XDMF).")
@size_option
@layers_option
@click.option("--msh-version", type=click.Choice(["4.1", "2.2"]), default="4.1", show_default=True,
              help="Gmsh file format version.")
@box_option
@input_format_option
def command(input, output, fmt, order, max_angle, cells, size, layers, msh_version, box, input_format):
    """Mesh the inclusions on their exact partition: by default the minimal
    mesh (one layer of curved quadrilaterals per channel, cut along it only
    where an arc would exceed --max-angle; one triangle per partition
    triangle; a fan of curved triangles in every inclusion), all conforming,
    every node on the true geometry.

    Without a box the domain is the convex hull of the inclusions (line group
    'boundary': its tangent segments and the inclusions' hull arcs). Touching inclusions meet at a mesh vertex (the cells
    at the cusp are valid except at the contact point itself). Physical groups: 'matrix', one per inclusion material,
    and the box sides bottom, right, top, left (or 'boundary'). With -v: cell counts, the
    smallest sampled Jacobian ratio, and the area errors.
    """
    if fmt is None and Path(output).suffix.lower() not in FORMATS:
        raise click.BadParameter(f"use a suffix in {', '.join(FORMATS)}, or --format", param_hint="-o/--output")
    kind = fmt or FORMATS.get(Path(output).suffix.lower())
    if kind == "xdmf" and order > 2:
        raise click.BadParameter("XDMF stops at order 2 (use .msh or .vtu for order 3)", param_hint="--order")
    if kind == "xdmf" and not _has_a_folder(output):
        raise click.BadParameter("XDMF writes OUT.xdmf and OUT.h5 beside it: give a file name (or a FIFO)",
                                 param_hint="-o/--output")
    if kind == "xdmf" and cells == "mixed":
        log.info("mesh: XDMF holds one cell type: triangles only (--cells tri)")
        cells = "tri"
    inc, _ = load_inclusions(input, box, input_format)
    require_domain(inc)
    t0 = time.perf_counter()
    part = build_partition(inc.centres, inc.radii, inc.box)
    t1 = time.perf_counter()
    deg = default_max_angle(order) if max_angle is None else max_angle
    mesh = build_mesh(part, order=order, max_angle=np.radians(deg), layers=layers, cells=cells, size=size,
                      material_ids=inc.material_ids, material_names=inc.material_names)
    t2 = time.perf_counter()
    write_mesh(mesh, output, fmt, msh_version=msh_version)
    t3 = time.perf_counter()
    if log.isEnabledFor(logging.INFO):
        r = mesh_report(mesh, part)
        log.info("mesh: order %d, max angle %g deg, %d layer(s): %d nodes, %s", order, deg,
                 mesh.stats["layers"], r["nodes"],
                 ", ".join(f"{v} {k}" for k, v in r["cells"].items()))
        log.info("mesh: smallest sampled Jacobian ratio %.3g (%d cell(s) not positive: only cusp cells, "
                 "at a contact point, may be)",
                 r["jacobian_ratio_min"], r["not_positive"])
        log.info("mesh: total area %.15g, %s %.15g, relative error %.2g",
                 r["area"], r["domain"], r["domain_area"], r["area_error"])
        log.info("mesh: inclusion area %.15g, exact %.15g, relative error %.2g",
                 r["inclusion_area"], r["inclusion_exact"], r["inclusion_error"])
        log.info("mesh: partition %.2f s, mesh %.2f s, write %.2f s", t1 - t0, t2 - t1, t3 - t2)


def _has_a_folder(output: str) -> bool:
    """Whether ``output`` has a directory to put an .h5 beside it: a file or a FIFO, not
    stdout, a descriptor or a device (-o /dev/null would make /dev/null.h5)."""
    target = output_target(output)
    return target.kind == "file" or (target.kind == "stream" and stat.S_ISFIFO(target.st.st_mode))
