"""Options shared by the subcommands, defined once."""

from __future__ import annotations

import logging
import math

import click

from gdmesh.errors import InputError
from gdmesh.inclusions import read_inclusions, validate
from gdmesh.inclusions.readers import parse_box
from gdmesh.inclusions.validate import validate_box
from gdmesh.io.atomic import atomic_output, output_target

log = logging.getLogger("gdmesh")


def box_callback(ctx, param, value):
    """X0,Y0,X1,Y1 -> a checked Box (x1 > x0, y1 > y0), for --box and the like."""
    if value is None:
        return None
    flag = "--" + param.name
    box = parse_box(value, flag)  # an InputError names the option: one line, exit 2
    validate_box(box, flag)
    return box


input_argument = click.argument("input", metavar="INPUT", type=str)
input_format_option = click.option("--input-format", type=click.Choice(["csv", "json"]), default=None,
                                   help="Input format (default: from the suffix; stdin: sniffed).")
box_option = click.option("--box", metavar="X0,Y0,X1,Y1", callback=box_callback, default=None,
                          help="Box domain (overrides the file's). Without a box: the convex hull.")


def _angle(ctx, param, value):
    if value is not None and not (math.isfinite(value) and 0 < value < 90):
        raise click.BadParameter("expected an angle in (0, 90) degrees")
    return value


def _length(ctx, param, value):
    if value is not None and not (math.isfinite(value) and value > 0):
        raise click.BadParameter("expected a length > 0")
    return value


# the mesh's refinement, the same in every subcommand that meshes
order_option = click.option("--order", type=click.IntRange(1, 3), default=2, show_default=True,
                            help="Polynomial order: 1 triangle/quad, 2 triangle6/quad9, 3 triangle10/quad16.")
max_angle_option = click.option("--max-angle", type=float, default=None, callback=_angle, metavar="DEG",
                                help="Largest arc of a cell on an inclusion, in degrees (default 30; 22.5 at "
                                     "order 3).")
size_option = click.option("--size", "size", type=float, default=None, callback=_length, metavar="H",
                           help="Refine until no cell edge is longer than H (more cells along s, layers across "
                                "channels, rings in the inclusions).")
layers_option = click.option("--layers", type=click.IntRange(1, None), default=1, show_default=True, metavar="K",
                             help="Cells across every channel (and K^2 per triangle); 1 is the minimal mesh.")


def output_callback(ctx, param, value):
    """Refuse an output that cannot be one (a directory; a missing or unwritable directory; a
    read-only file) before any work is done. Devices, FIFOs and links are fine: gdmesh.io.atomic."""
    if value is not None:
        try:
            output_target(value)
        except InputError as exc:
            raise click.BadParameter(str(exc)) from None
    return value


def print_data(text: str) -> None:
    """``text`` and a newline to stdout, the data channel (a failed write names it: exit 4)."""
    with atomic_output("-", binary=False) as f:
        f.write(text + "\n")


def output_option(help_text: str, required: bool = True):
    return click.option("-o", "--output", metavar="OUT", required=required, callback=output_callback,
                        help=help_text + " '-' for stdout.")


def load_inclusions(path: str, box=None, fmt=None):
    """Read and validate; INPUT '-' is stdin. Reports touching pairs on stderr."""
    inc = read_inclusions(path, fmt)
    if box is not None:
        inc = inc.with_box(box, "--box")
    check = validate(inc)
    if len(check.touching_pairs):
        log.info("%d touching pair(s) (gap within tolerance), e.g. %s", len(check.touching_pairs),
                 ", ".join(f"{i}-{j}" for i, j in check.touching_pairs[:5].tolist()))
    if len(check.touching_box):
        log.info("%d inclusion(s) touch the box", len(check.touching_box))
    log.debug("read %d inclusions from %s", len(inc), inc.source)
    return inc, check


def require_domain(inc) -> None:
    """A hull domain needs two inclusions (one disc has no convex hull to partition)."""
    if inc.box is None and len(inc.radii) < 2:
        raise InputError(f"{inc.source}: without a box (a '# box:' line, domain.box, or --box) the domain is "
                         "the inclusions' convex hull: give at least two")
