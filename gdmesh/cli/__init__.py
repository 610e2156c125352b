"""The gdmesh command line: one click group, one module per subcommand."""

from __future__ import annotations

import importlib
import logging
import sys

import click

from gdmesh import __version__
from gdmesh.errors import GdmeshError

log = logging.getLogger("gdmesh")


#: the subcommands, each (gdmesh.cli.NAME) imported when it runs or help lists it: all of
#: them at start-up cost 0.25 s (scipy.sparse for the conductivity solver, KD-trees, ...)
SUBCOMMANDS = ("conductivity", "generate", "info", "mesh", "plot", "partition")


class GdmeshGroup(click.Group):
    """Turns GdmeshError into one line on stderr and its exit code (no traceback)."""

    def list_commands(self, ctx):
        return list(SUBCOMMANDS)

    def get_command(self, ctx, name):
        if name not in SUBCOMMANDS:
            return None
        return importlib.import_module(f"gdmesh.cli.{name}").command

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except GdmeshError as exc:
            click.echo(f"gdmesh: error: {exc}", err=True)
            ctx.exit(exc.exit_code)


@click.group(cls=GdmeshGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, "--version", prog_name="gdmesh")
@click.option("-v", "--verbose", count=True, help="More messages on stderr (-vv for debug).")
@click.option("-q", "--quiet", count=True, help="Fewer messages on stderr (errors only).")
def cli(verbose: int, quiet: int):
    """Conforming curved meshes of particle composites, from the exact
    generalized Delaunay partition of the inclusions.

    Exit codes: 0 success, 1 the result failed its certificate, 2 bad input.
    """
    level = logging.WARNING - 10 * verbose + 10 * quiet
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("gdmesh: %(message)s"))
    log.handlers[:] = [handler]
    log.setLevel(max(logging.DEBUG, min(level, logging.ERROR)))
    log.propagate = False


def _glibc(call) -> None:
    """call(libc) with Linux's C library; elsewhere (or without those functions) nothing."""
    if not sys.platform.startswith("linux"):
        return
    try:
        import ctypes

        call(ctypes.CDLL(None))
    except (OSError, AttributeError):
        pass


def _keep_freed_memory():
    """Ask glibc to keep freed memory for reuse (no mmap'ed blocks, no trimming) for the
    rest of this process. Large arrays are otherwise mapped and unmapped one by one, and
    on a virtual machine that hands idle pages back to its host every fresh page is a
    host fault: at 10^6 discs the partition took 11.2 s instead of 12.9 s this way,
    at the same peak memory."""
    _glibc(lambda libc: (libc.mallopt(-4, 0), libc.mallopt(-1, 2**31 - 1)))  # M_MMAP_MAX, M_TRIM_THRESHOLD


def release_freed_memory():
    """Hand the heap's freed pages back to the system before a large write: a file
    written through the page cache (JSON, or a file system without O_DIRECT) then takes
    those recently touched pages instead of fresh ones the host must fault in (the 10^6
    partition's NPZ through the page cache: 2.2 -> 1.75 s)."""
    _glibc(lambda libc: libc.malloc_trim(0))


def main():
    _keep_freed_memory()
    cli(prog_name="gdmesh")
