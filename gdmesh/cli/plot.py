"""gdmesh plot: a picture of the partition, its generalized Voronoi diagram, a mesh."""

from __future__ import annotations

import logging
import time
from pathlib import Path

import click
import numpy as np

from gdmesh.cli.options import (box_callback, box_option, input_argument, input_format_option, load_inclusions, output_callback,
                                require_domain)
from gdmesh.errors import InputError
from gdmesh.io.atomic import atomic_output
from gdmesh.partition.build import build_partition
from gdmesh.plot import MAX_LABELS

log = logging.getLogger("gdmesh")

FORMATS = {".png": "png", ".svg": "svg", ".pdf": "pdf"}


def _draw_module():
    """gdmesh.plot.draw, or a one-line error when matplotlib is missing."""
    try:
        from gdmesh.plot import draw
    except ImportError as exc:
        if not (exc.name or "").split(".")[0] in ("matplotlib", "PIL"):
            raise
        raise InputError('gdmesh plot needs matplotlib: pip install "gdmesh[plot]"') from None
    return draw


def _window(ctx, param, value):
    box = box_callback(ctx, param, value)
    return None if box is None else (box.x0, box.y0, box.x1, box.y1)


@click.command("plot")
@input_argument
@click.option("-o", "--output", metavar="OUT.png", callback=output_callback, required=True,
              help="Output picture: .png, .svg or .pdf; '-' writes to stdout with --format.")
@click.option("--format", "fmt", type=click.Choice(sorted(set(FORMATS.values()))), default=None,
              help="Output format (default: from the suffix).")
@click.option("--voronoi", is_flag=True, help="Add the generalized Voronoi diagram (its exact curved edges).")
@click.option("--mesh", "with_mesh", is_flag=True, help="Draw the cells of `gdmesh mesh` (curved edges).")
@click.option("--order", type=click.IntRange(1, 3), default=None,
              help="Order of the --mesh cells (default 2).")
@click.option("--labels", is_flag=True, help=f"Number the inclusions at their centres (at most {MAX_LABELS}).")
@click.option("--dpi", type=click.IntRange(10, 1200), default=150, show_default=True,
              help="Resolution: the longer side of the picture is 8 inches.")
@click.option("--window", metavar="X0,Y0,X1,Y1", callback=_window, default=None,
              help="Show this rectangle only (a detail); default: the domain plus a margin.")
@box_option
@input_format_option
def command(input, output, fmt, voronoi, with_mesh, order, labels, dpi, window, box, input_format):
    """Draw the partition like the paper's figures: inclusions blue, channels
    grey, triangles white (outside the domain transparent), a box domain's
    outline black; --voronoi adds the generalized Voronoi diagram in red
    (hyperbola, parabola and straight arcs from their exact form; edges to
    infinity in hull mode are cut at the picture), --mesh the curved cell edges
    of the mesh (through their high-order nodes).

    PNG is an 8-bit palette image (every flat colour exact); SVG and PDF are
    vector pictures. The same input gives the same bytes.
    """
    suffix = Path(output).suffix.lower()
    if fmt is None and (output == "-" or suffix not in FORMATS):
        raise click.BadParameter(f"use a suffix in {', '.join(FORMATS)}, or --format", param_hint="-o/--output")
    if order is not None and not with_mesh:
        raise click.BadParameter("--order sets the order of the --mesh cells: add --mesh", param_hint="--order")
    kind = fmt or FORMATS[suffix]
    draw = _draw_module()
    inc, _ = load_inclusions(input, box, input_format)
    if labels and len(inc.radii) > MAX_LABELS:
        raise InputError(f"--labels: one number per inclusion is for at most {MAX_LABELS} inclusions "
                         f"(got {len(inc.radii)}); use --window on a detail, or leave --labels out")
    require_domain(inc)
    t0 = time.perf_counter()
    part = build_partition(inc.centres, inc.radii, inc.box)
    t1 = time.perf_counter()
    mesh = None
    if with_mesh:
        from gdmesh.mesh import build_mesh

        mesh = build_mesh(part, order=order or 2, material_ids=inc.material_ids,
                          material_names=inc.material_names)
    t2 = time.perf_counter()
    if window is not None:  # (the picture is drawn in the partition's frame: no axes show its numbers)
        window = tuple(part.frame.to_local(np.reshape(window, (2, 2))).reshape(-1).tolist())
    fig = draw.render(part, voronoi=voronoi, mesh=mesh, labels=labels, dpi=dpi, limits=window)
    with atomic_output(output, binary=True) as f:
        draw.save(fig, f, kind)
    t3 = time.perf_counter()
    w, h = fig.canvas.get_width_height()
    log.info("plot: %d inclusions, %d channels, %d triangles%s; %d x %d px at %d dpi", len(inc.radii),
             part.n_channels, part.n_triangles, f", {mesh.n_cells} mesh cells" if mesh else "", w, h, dpi)
    log.info("plot: partition %.2f s, mesh %.2f s, draw and write %.2f s", t1 - t0, t2 - t1, t3 - t2)
