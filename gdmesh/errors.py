"""Errors that reach the user as a one-line message and an exit code (no traceback)."""

#: exit codes, documented in the README
EXIT_OK = 0
EXIT_FAILED = 1  # the computation could not certify its result
EXIT_BAD_INPUT = 2  # bad input file or bad command line (click uses 2 as well)


class GdmeshError(Exception):
    """Base class: an error with a user-facing message and an exit code."""

    exit_code = EXIT_FAILED


class InputError(GdmeshError):
    """Bad input: the message names the file and the line or item."""

    exit_code = EXIT_BAD_INPUT


class CertificateError(GdmeshError):
    """A result failed its own verification; never returned silently."""

    exit_code = EXIT_FAILED
