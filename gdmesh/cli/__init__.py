"""The gdmesh command line: one click group, one module per subcommand.

Every way a run can fail ends in one line on stderr and its own exit code
(gdmesh.errors.EXIT_CODES, classified in gdmesh.cli.faults), never a traceback.
"""

from __future__ import annotations

import contextlib
import importlib
import logging
import os
import signal
import sys
import traceback

import click

from gdmesh import __version__
from gdmesh.cli.faults import SIGNAL_CODES, Fault, fault_of, raise_terminated
from gdmesh.errors import EXIT_CODES, EXIT_OUTPUT

log = logging.getLogger("gdmesh")


#: the subcommands, each (gdmesh.cli.NAME) imported when it runs or help lists it: all of
#: them at start-up cost 0.25 s (scipy.sparse for the conductivity solver, KD-trees, ...)
SUBCOMMANDS = ("conductivity", "generate", "info", "mesh", "plot", "partition")

VERBOSITY = "gdmesh.verbosity"  # ctx.meta key of the root context: -v count minus -q count


class GdmeshGroup(click.Group):
    """Loads the subcommands lazily, gives each -v/-q, and turns whatever ends a run
    (an error, a signal, a bug) into one line on stderr and its exit code."""

    def list_commands(self, ctx):
        return list(SUBCOMMANDS)

    def get_command(self, ctx, name):
        if name not in SUBCOMMANDS:
            return None
        command = importlib.import_module(f"gdmesh.cli.{name}").command
        if not any(p.name == "verbose" for p in command.params):  # after the subcommand too: gdmesh mesh -v
            command.params += [_verbosity_option("verbose"), _verbosity_option("quiet")]
        return command

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except (click.exceptions.Exit, click.ClickException, click.exceptions.Abort, SystemExit):
            raise  # click's own: --help, usage errors (exit 2, its message)
        except BaseException as exc:  # noqa: B036 (KeyboardInterrupt and SIGTERM: after the with blocks ran)
            fault = fault_of(exc)
            report(fault, exc)
            ctx.exit(fault.code)


def report(fault: Fault, exc: BaseException | None = None) -> None:
    """The fault's line on stderr (and the traceback of a bug under -vv); quiet if stderr is gone."""
    with contextlib.suppress(OSError, ValueError):
        if fault.internal and exc is not None and log.isEnabledFor(logging.DEBUG):
            sys.stderr.write("".join(traceback.format_exception(exc)))
        if fault.message is not None:
            sys.stderr.write(f"gdmesh: {fault.message}\n")
        sys.stderr.flush()


def _verbosity_option(name: str) -> click.Option:
    flag = f"-{name[0]}", f"--{name}"
    return click.Option(flag, count=True, expose_value=False, callback=_add_verbosity,
                        help=_VERBOSITY_HELP[name])


_VERBOSITY_HELP = {"verbose": "More messages on stderr (-vv for debug).",
                   "quiet": "Fewer messages on stderr (errors only)."}


def _add_verbosity(ctx, param, value):
    if value:
        root = ctx.find_root()
        root.meta[VERBOSITY] = root.meta.get(VERBOSITY, 0) + (value if param.name == "verbose" else -value)
        _set_level(root.meta[VERBOSITY])


class _StderrHandler(logging.StreamHandler):
    """Messages to stderr; if stderr itself is gone, nothing (not logging's own traceback)."""

    def handleError(self, record):
        pass


def _set_level(verbosity: int) -> None:
    log.setLevel(max(logging.DEBUG, min(logging.WARNING - 10 * verbosity, logging.ERROR)))


_EXIT_TABLE = "\n".join(f"  {code:<4} {meaning}" for code, meaning in EXIT_CODES)


@click.group(cls=GdmeshGroup, context_settings={"help_option_names": ["-h", "--help"]},
             help="Conforming curved meshes of particle composites, from the exact generalized Delaunay "
                  "partition of the inclusions.\n\n\b\nExit codes:\n" + _EXIT_TABLE)
@click.version_option(__version__, "--version", prog_name="gdmesh")
@click.option("-v", "--verbose", count=True, help=_VERBOSITY_HELP["verbose"])
@click.option("-q", "--quiet", count=True, help=_VERBOSITY_HELP["quiet"])
@click.pass_context
def cli(ctx, verbose: int, quiet: int):
    ctx.meta[VERBOSITY] = verbose - quiet
    handler = _StderrHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("gdmesh: %(message)s"))
    log.handlers[:] = [handler]
    _set_level(verbose - quiet)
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
    """The entry point: runs the command line, then ends the process as its fault says
    (a signal's death for Ctrl-C, SIGTERM and a broken pipe, as other Unix tools end)."""
    _keep_freed_memory()
    signal.signal(signal.SIGTERM, raise_terminated)
    try:
        cli.main(prog_name="gdmesh")
        code = 0
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    try:  # data click.echo left in the buffer: its failure is the run's too
        sys.stdout.flush()
    except OSError as exc:
        fault = fault_of(exc)
        if fault.signal == 0:
            fault = Fault(EXIT_OUTPUT, f"error: cannot write standard output: {exc.strerror or exc}")
        report(fault)
        code = code or fault.code
    _end(code)


def _end(code: int) -> None:
    signum = SIGNAL_CODES.get(code)
    if signum is not None and hasattr(os, "kill"):
        with contextlib.suppress(OSError):  # bytes left for a reader that went away: dropped, not flushed
            os.dup2(os.open(os.devnull, os.O_WRONLY), 1)
        signal.signal(signum, signal.SIG_DFL)
        os.kill(os.getpid(), signum)
    sys.exit(code)
