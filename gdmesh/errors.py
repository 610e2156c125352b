"""Errors that reach the user as a one-line message and an exit code (no traceback).

The exit codes, one per kind of failure: the README's "Exit codes" and ``gdmesh
--help`` show the same table (EXIT_CODES). gdmesh.cli.faults says which
exception ends in which code.
"""

EXIT_OK = 0
EXIT_FAILED = 1  # the computation could not certify its result
EXIT_BAD_INPUT = 2  # bad input file or bad command line (click uses 2 as well)
EXIT_JAMMED = 3  # gdmesh generate: the packing jammed before the target
EXIT_OUTPUT = 4  # a system error on the output (disk full, I/O error, file too large), or one on reading
EXIT_MEMORY = 5  # out of memory
EXIT_INTERNAL = 70  # an unexpected exception: a bug in gdmesh (EX_SOFTWARE of sysexits.h)
EXIT_INTERRUPTED = 130  # Ctrl-C: killed by SIGINT (128 + 2), as the shell reports it
EXIT_BROKEN_PIPE = 141  # the reader of stdout went away: killed by SIGPIPE (128 + 13), quietly
EXIT_TERMINATED = 143  # SIGTERM (128 + 15)

#: (code, meaning), in order: the table of the README and of ``gdmesh --help``
EXIT_CODES = (
    (EXIT_OK, "success"),
    (EXIT_FAILED, "the result could not be certified (none is written)"),
    (EXIT_BAD_INPUT, "bad input file, command line or output path (the message names the place)"),
    (EXIT_JAMMED, "gdmesh generate: the packing jammed before -n or --fraction"),
    (EXIT_OUTPUT, "the system failed a write or read: disk full, I/O error, file too large"),
    (EXIT_MEMORY, "out of memory"),
    (EXIT_INTERNAL, "internal error: a bug in gdmesh (please report it; -vv shows the traceback)"),
    (EXIT_INTERRUPTED, "interrupted (Ctrl-C, SIGINT)"),
    (EXIT_BROKEN_PIPE, "the reader of the output went away (SIGPIPE, as in `gdmesh ... | head`): no message"),
    (EXIT_TERMINATED, "terminated (SIGTERM)"),
)


class GdmeshError(Exception):
    """Base class: an error with a user-facing message and an exit code."""

    exit_code = EXIT_FAILED


class InputError(GdmeshError):
    """Bad input: the message names the file and the line or item."""

    exit_code = EXIT_BAD_INPUT


class CertificateError(GdmeshError):
    """A result failed its own verification; never returned silently."""

    exit_code = EXIT_FAILED


class OutputError(GdmeshError):
    """The system refused to write an output (disk full, I/O error): the message names it and the reason."""

    exit_code = EXIT_OUTPUT
