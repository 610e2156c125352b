"""gdmesh generate: random non-overlapping discs in a box, reproducible from a seed."""

from __future__ import annotations

import logging
import math
import sys
import time
from pathlib import Path

import click

from gdmesh.cli.options import box_callback, output_option
from gdmesh.errors import InputError
from gdmesh.generate import (MAX_ATTEMPTS, METHODS, achieved_fraction, generate, parse_distribution,
                             parse_radius)
from gdmesh.inclusions import write_inclusions

log = logging.getLogger("gdmesh")


class _Count(click.ParamType):
    """A positive integer; "1e5" is accepted."""

    name = "N"

    def convert(self, value, param, ctx):
        try:
            f = float(value)
        except (TypeError, ValueError):
            self.fail(f"{value!r} is not a number", param, ctx)
        if not (math.isfinite(f) and f == int(f) and f >= 1):
            self.fail(f"expected a whole number >= 1, got {value!r}", param, ctx)
        return int(f)


def _bad(param_hint, exc):
    return click.BadParameter(str(exc).split(": ", 1)[-1], param_hint=param_hint)


def _radius(ctx, param, value):
    try:
        return parse_radius(value)
    except ValueError as exc:
        raise click.BadParameter(str(exc)) from None


def _nonnegative(ctx, param, value):
    if not (math.isfinite(value) and value >= 0):
        raise click.BadParameter(f"must be a finite number >= 0, got {value:g}")
    return value


def _fraction(ctx, param, value):
    if value is not None and not 0 < value < 1:
        raise click.BadParameter(f"must lie strictly between 0 and 1, got {value:g}")
    return value


class _Progress:
    """A one-line counter on stderr, redrawn in place; only for a terminal."""

    def __init__(self, method: str):
        self.method, self.shown, self.last = method, False, 0.0

    def __call__(self, done, total):
        now = time.monotonic()  # display only: the result never depends on it
        if now - self.last < 0.1 and done != total:
            return
        self.last = now
        if self.method == "rsa":
            text = f"placed {done}/{total} discs"
        else:
            text = f"grown to area fraction {done:.4f} of {total:.4f}"
        sys.stderr.write(f"\rgdmesh: {text}\x1b[K")
        sys.stderr.flush()
        self.shown = True

    def close(self):
        if self.shown:
            sys.stderr.write("\r\x1b[K")
            sys.stderr.flush()


@click.command("generate")
@click.option("-n", "--count", type=_Count(), default=None, help="Number of discs.")
@click.option("--fraction", type=float, default=None, callback=_fraction, metavar="F",
              help="Instead of -n: add discs until their area fraction of the box reaches F (0 < F < 1).")
@click.option("--radius", required=True, metavar="RMIN:RMAX", callback=_radius,
              help="Radius range (or one radius R for equal discs).")
@click.option("--distribution", default="uniform", show_default=True,
              metavar="uniform|lognormal:MU,SIGMA|bimodal:R1,R2,P",
              help="Radius law on [RMIN, RMAX]: uniform; log(r) normal with mean MU and standard "
                   "deviation SIGMA, truncated; R1 with probability P, else R2.")
@click.option("--gap", type=float, default=0.0, show_default=True, callback=_nonnegative, metavar="G",
              help="Minimum gap between two discs.")
@click.option("--margin", type=float, default=0.0, show_default=True, callback=_nonnegative, metavar="M",
              help="Minimum distance of a disc to the box sides.")
@click.option("--box", required=True, metavar="X0,Y0,X1,Y1", callback=box_callback, help="The box domain.")
@click.option("--seed", type=click.IntRange(min=0), required=True, metavar="S",
              help="Seed of the random generator; the same arguments give the same file.")
@click.option("--method", type=click.Choice(METHODS), default="rsa", show_default=True,
              help="rsa: random sequential addition (jams near 0.547 for equal discs); grow: RSA start, "
                   "then growth with overlap relaxation (up to about 0.84).")
@click.option("--max-attempts", type=click.IntRange(min=1), default=MAX_ATTEMPTS, show_default=True,
              metavar="K", help="RSA is jammed after K consecutive failed trial positions.")
@output_option("Output file, .csv or .json;")
@click.option("--format", "fmt", type=click.Choice(["csv", "json"]), default=None,
              help="Output format (default: from the suffix; '-': csv).")
def command(count, fraction, radius, distribution, gap, margin, box, seed, method, max_attempts, output, fmt):
    """Random non-overlapping discs in a box (random sequential addition, or growth).

    Radii are drawn first and placed large to small. The same arguments give a
    byte-identical file; another seed gives another one. Exit code 3 when the
    packing jams before reaching -n or --fraction (no file is written).

    \b
    Example (the Fig. 1 setting of the paper, radii varying 5:1):
      gdmesh generate -n 700 --radius 0.004:0.02 --box 0,0,1,1 --seed 1 -o discs.csv
    """
    if (count is None) == (fraction is None):
        raise click.UsageError("give exactly one of -n/--count and --fraction")
    suffix = Path(output).suffix.lower()
    if fmt is None and output != "-" and suffix not in (".csv", ".json"):
        raise click.BadParameter(f"the output must end in .csv or .json (or be '-'), or give --format; got "
                                 f"{output!r}", param_hint="'-o' / '--output'")
    try:
        dist = parse_distribution(distribution, *radius)
    except InputError as exc:
        raise _bad("'--distribution'", exc) from None
    show = sys.stderr.isatty() and log.isEnabledFor(logging.WARNING)
    progress = _Progress(method) if show else None
    try:
        inc = generate(box, dist, seed, n=count, fraction=fraction, gap=gap, margin=margin, method=method,
                       max_attempts=max_attempts, progress=progress)
    finally:
        if progress is not None:
            progress.close()
    write_inclusions(inc, output, fmt)
    if log.isEnabledFor(logging.WARNING):  # the summary is the point of the run: shown unless -q
        target = f" (target {fraction:g})" if fraction is not None else ""
        click.echo(f"gdmesh: {len(inc)} discs, area fraction {achieved_fraction(inc):.6f}{target}, "
                   f"radii {inc.radii.min():.6g}..{inc.radii.max():.6g}"
                   + ("" if output == "-" else f" -> {output}"), err=True)
