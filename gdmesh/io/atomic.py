"""Atomic output: write to a temporary file beside the target, then rename.

A failed run leaves no output file behind, and a reader never sees half a file.
"-" means standard output (binary), which is never closed.
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
from pathlib import Path

from gdmesh.errors import InputError


@contextlib.contextmanager
def atomic_output(path: str, binary: bool = True):
    """Yield a file object for ``path``; it appears only if the block succeeds."""
    if path == "-":
        stream = sys.stdout.buffer if binary else sys.stdout
        yield stream
        stream.flush()
        return
    with atomic_path(path) as tmp:
        with open(tmp, "wb" if binary else "w", **({} if binary else {"encoding": "utf-8", "newline": "\n"})) as f:
            yield f


def _publish(tmp: str, target: Path) -> None:
    """Give the file the permissions a plain open() would (mkstemp makes it 0600), then rename."""
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    os.replace(tmp, target)


@contextlib.contextmanager
def atomic_path(path: str):
    """Yield a temporary path (same suffix) for writers that want a file name."""
    target = Path(path)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{target.stem}.", suffix=target.suffix, dir=target.parent or ".")
    except OSError as exc:  # no such directory, not writable: the user's to mend, not a crash
        raise InputError(f"{path}: cannot write ({exc.strerror or exc})") from None
    os.close(fd)
    try:
        yield tmp
        _publish(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
