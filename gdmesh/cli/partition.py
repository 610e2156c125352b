"""gdmesh partition: the exact generalized Delaunay partition of the inclusions."""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path

import click

from gdmesh.cli import release_freed_memory
from gdmesh.cli.options import (box_option, input_argument, input_format_option, load_inclusions, output_callback,
                                print_data)
from gdmesh.partition.build import build_partition
from gdmesh.io.partition_io import write_partition

log = logging.getLogger("gdmesh")


def certificate_text(c: dict) -> str:
    e, a = c["euler"], c["area"]
    return "\n".join([
        f"certificate:     {'ok' if c['ok'] else 'FAILED'}",
        f"sites:           {c['sites']}",
        f"triangles:       {c['triangles']}",
        f"channels:        {c['channels']} ({c['open_ends']} hull/corner ends)",
        f"Euler:           V-E+T = {e['V-E+T']}, 3T+h = {e['3T+h']}, 2E = {e['2E']}",
        f"empty circles:   worst violation {c['empty_circles']['worst_violation']:.3g} of the input size "
        f"(tolerance {c['empty_circles']['tolerance']:g})",
        f"areas:           elements {a['elements']:.12g}, domain {a['domain']:.12g}, "
        f"relative error {a['relative_error']:.2g}",
        f"co-circular:     {c['co_circular_splits']} polygon(s) split into triangles",
    ]) + "\n"


@click.command("partition")
@input_argument
@click.option("-o", "--output", metavar="OUT", callback=output_callback, default="-", show_default=True,
              help="OUT.json or OUT.npz; '-' writes JSON to stdout.")
@click.option("--format", "fmt", type=click.Choice(["json", "npz"]), default=None,
              help="Output format (default: from the suffix).")
@box_option
@input_format_option
@click.option("--check", is_flag=True,
              help="Print the certificate (stdout, as JSON, when the partition goes to a file; else stderr).")
def command(input, output, fmt, box, input_format, check):
    """Build the exact generalized Delaunay partition: triangles, channels, certificate.

    Every run verifies its result (empty circles, Euler's relations, areas);
    a failed certificate is an error (exit 1), never a silent result.
    """
    if fmt is None and output != "-" and Path(output).suffix.lower() not in (".json", ".npz"):
        raise click.BadParameter("use a .json or .npz suffix, or --format", param_hint="-o/--output")
    inc, _ = load_inclusions(input, box, input_format)
    t0 = time.perf_counter()
    part = build_partition(inc.centres, inc.radii, inc.box)
    c = part.certificate
    log.info("partition: %d sites, %d triangles, %d channels; certified in %.2f s (area error %.1e)",
             c["sites"], c["triangles"], c["channels"], time.perf_counter() - t0, c["area"]["relative_error"])
    release_freed_memory()
    write_partition(part, output, fmt, materials=inc.materials)
    if check:
        if output == "-":
            click.echo(certificate_text(c), err=True, nl=False)
        else:
            print_data(json.dumps(c, indent=1, sort_keys=True))
