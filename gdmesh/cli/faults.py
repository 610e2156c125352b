"""What a user is told when a run fails: one line on stderr and an exit code
(gdmesh.errors), never a traceback (an internal error shows one under -vv only).

Each failure has its class: bad input, a certificate that failed, a packing that
jammed, the system refusing a write (disk full), memory, a signal, a bug. A
broken pipe says nothing: the reader went away, as in ``gdmesh ... | head``.
"""

from __future__ import annotations

import errno
import signal
from dataclasses import dataclass

from gdmesh import __version__
from gdmesh.errors import (EXIT_BROKEN_PIPE, EXIT_INTERNAL, EXIT_INTERRUPTED, EXIT_MEMORY, EXIT_OUTPUT,
                           EXIT_TERMINATED, GdmeshError)


class Terminated(BaseException):
    """SIGTERM, raised in the main thread like KeyboardInterrupt, so that every ``with``
    unwinds (temporary files are removed)."""


def raise_terminated(signum, frame):
    raise Terminated()


@dataclass(frozen=True)
class Fault:
    """How a run ends: its exit code, the line for stderr (None: quiet), and the signal
    the process dies of (0: none; the shell then reports 128 + signal, as for any tool)."""

    code: int
    message: str | None
    signal: int = 0
    internal: bool = False  # a bug: -vv adds the traceback


#: the exit codes that are a signal's death, 128 + signal
SIGNAL_CODES = {EXIT_INTERRUPTED: signal.SIGINT, EXIT_BROKEN_PIPE: getattr(signal, "SIGPIPE", 13),
                EXIT_TERMINATED: signal.SIGTERM}


def fault_of(exc: BaseException) -> Fault:
    """The Fault of an exception that ended a subcommand."""
    if isinstance(exc, GdmeshError):
        return Fault(exc.exit_code, f"error: {exc}")
    if isinstance(exc, OSError) and exc.errno == errno.EPIPE:  # (BrokenPipeError)
        return Fault(EXIT_BROKEN_PIPE, None, SIGNAL_CODES[EXIT_BROKEN_PIPE])
    if isinstance(exc, KeyboardInterrupt):
        return Fault(EXIT_INTERRUPTED, "interrupted", signal.SIGINT)
    if isinstance(exc, Terminated):
        return Fault(EXIT_TERMINATED, "terminated", signal.SIGTERM)
    if isinstance(exc, MemoryError) or (isinstance(exc, OSError) and exc.errno == errno.ENOMEM):
        return Fault(EXIT_MEMORY, f"error: out of memory: {_text(exc) or 'an allocation failed'}")
    if isinstance(exc, OSError):  # (the outputs name themselves: gdmesh.io.atomic's OutputError)
        where = f"{exc.filename}: " if exc.filename else ""
        return Fault(EXIT_OUTPUT, f"error: {where}{exc.strerror or _text(exc)}")
    if isinstance(exc, RuntimeError) and "no locator available" in str(exc):  # numba's, at import
        return Fault(EXIT_OUTPUT, "error: no writable directory for the compiled loops' cache: set "
                                  "NUMBA_CACHE_DIR to one (or XDG_CACHE_HOME, or a writable TMPDIR)")
    return Fault(EXIT_INTERNAL, f"internal error: {type(exc).__name__}: {_text(exc)} (a bug in gdmesh "
                                f"{__version__}: please report it with the command and its input; -vv shows "
                                "the traceback)", internal=True)


def _text(exc: BaseException) -> str:
    """The exception's message on one line."""
    return " ".join(str(exc).split())
