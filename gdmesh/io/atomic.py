"""Output files, written the way a user expects whatever the path names.

- A regular file (new or existing, named directly or through symbolic links) is
  written to a temporary file beside the file the links end at, then renamed
  over it: a failed run leaves no file (an old one stays as it was), a reader
  never sees half a file, a link stays a link, and an existing file keeps its
  permission bits (and its owner and group where the system lets us). A new
  file gets the umask's permissions, as open() would give it. A dangling link
  is followed too: its target is created (as the shell's ``>`` does).
- Anything else (a character device such as /dev/null, /dev/full or a tty, a
  FIFO, a socket, a block device) is written through, in place, never replaced.
- /dev/stdout, /dev/stderr, /dev/fd/N and /proc/self/fd/N are that descriptor
  itself (so ``gdmesh ... -o /dev/stdout >> log`` appends, as ``>>`` says).
- "-" is standard output, which is never closed.

A directory, a missing or unwritable directory or a read-only file is an
InputError (exit 2; the CLI checks it before any work, output_target()). A write
the system refuses (disk full, an I/O error, a file too large) is an OutputError
naming the output and the system's reason (exit 4); a broken pipe (the reader
went away) stays a BrokenPipeError, which the CLI ends quietly.
"""

from __future__ import annotations

import contextlib
import errno
import io
import os
import re
import socket
import stat
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

from gdmesh.errors import InputError, OutputError

# the names of a process's own descriptors (Linux, the BSDs, macOS)
_FD_PATH = re.compile(r"^/(?:dev/fd|proc/(?:self|thread-self|(?P<pid>\d+))/fd)/(?P<fd>\d+)$")
_STD_PATH = {"/dev/stdin": 0, "/dev/stdout": 1, "/dev/stderr": 2}


@dataclass(frozen=True)
class OutputTarget:
    """What an output path names: ``kind`` "stdout" ("-"), "fd" (a descriptor of this
    process), "stream" (written through: not a regular file or directory) or "file" (a
    regular file, new or existing, at ``real``: the links followed)."""

    path: str
    kind: str
    real: str = ""
    fd: int = -1
    st: os.stat_result | None = None  # what is there now (None: a new file)


def output_target(path: str) -> OutputTarget:
    """Resolve ``path`` as an output; InputError if it cannot be one (a directory, a
    missing or unwritable directory, a read-only file)."""
    if path == "-":
        return OutputTarget(path, "stdout")
    fd = _own_descriptor(path)
    if fd is not None:
        try:
            os.fstat(fd)
        except OSError as exc:
            raise InputError(f"{path}: cannot write ({_reason(exc)})") from None
        return OutputTarget(path, "fd", fd=fd)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        st = None
    except NotADirectoryError:
        raise InputError(f"{path}: a part of the path is not a directory") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot write ({_reason(exc)})") from None
    if st is not None and stat.S_ISDIR(st.st_mode):
        raise InputError(f"{path}: is a directory")
    if st is not None and not stat.S_ISREG(st.st_mode):
        return OutputTarget(path, "stream", real=path, st=st)
    real = os.path.realpath(path)  # (a dangling link: the file it names)
    via = f" (the target of the link, {real!r})" if real != os.path.abspath(path) else ""
    parent = os.path.dirname(real)
    if not os.path.isdir(parent):
        raise InputError(f"the directory of {path!r}{via} does not exist")
    if not os.access(parent, os.W_OK):
        raise InputError(f"the directory of {path!r}{via} is not writable")
    if st is not None and not os.access(real, os.W_OK):
        raise InputError(f"{path}: the file is read-only{via}")
    return OutputTarget(path, "file", real=real, st=st)


def companion_path(path: str, suffix: str) -> str:
    """The file beside the output ``path`` (beside the file its links end at) with another
    suffix: the .h5 of an .xdmf, which names it relative to itself."""
    return str(Path(os.path.realpath(path)).with_suffix(suffix))


@contextlib.contextmanager
def atomic_output(path: str, binary: bool = True):
    """Yield a file object for ``path``; a regular file appears only if the block succeeds."""
    target = output_target(path)
    if target.kind == "file":
        with atomic_path(path) as tmp, open(tmp, "wb") as f:
            yield _whole(f, binary)
        return
    name = "standard output" if target.kind == "stdout" else path
    with _reported(name):
        if target.kind == "stdout":
            sys.stdout.flush()  # (text written before goes first)
            yield _whole(sys.stdout.buffer, binary)
            sys.stdout.buffer.flush()
            return
        with contextlib.ExitStack() as stack:
            yield _whole(stack.enter_context(_open_through(target, stack)), binary)


@contextlib.contextmanager
def atomic_path(path: str):
    """Yield a path to write (for writers that want a file name): a temporary file
    beside a regular target, renamed over it when the block succeeds; the target
    itself when it is written through (a device, a FIFO: the writer opens it)."""
    target = output_target(path)
    if target.kind != "file":
        with _reported(path):
            yield path
        return
    real = Path(target.real)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{real.stem}.", suffix=real.suffix, dir=real.parent)
    except OSError as exc:  # a directory that went away or turned read-only since the check
        raise InputError(f"{path}: cannot write ({_reason(exc)})") from None
    os.close(fd)
    try:
        with _reported(path):
            yield tmp
            _publish(tmp, target)
    except BaseException:  # (KeyboardInterrupt and SIGTERM too: no temporary file is left)
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def _publish(tmp: str, target: OutputTarget) -> None:
    """Give the file the permissions (and owner) of the file it replaces, or those a
    plain open() would give a new one (mkstemp makes it 0600); then rename it over."""
    old = target.st
    if old is None:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
    else:
        with contextlib.suppress(OSError):  # (only root may give a file away; a group we are in, anyone)
            os.chown(tmp, old.st_uid, old.st_gid)
        with contextlib.suppress(OSError):
            os.chown(tmp, -1, old.st_gid)
        os.chmod(tmp, stat.S_IMODE(old.st_mode) & 0o777)
    os.replace(tmp, target.real)


def _open_through(target: OutputTarget, stack: contextlib.ExitStack):
    """A binary file object writing straight into a descriptor, a device, a FIFO or a socket."""
    if target.kind == "fd":
        fd = os.dup(target.fd)
    elif stat.S_ISSOCK(target.st.st_mode):
        sock = stack.enter_context(socket.socket(socket.AF_UNIX, socket.SOCK_STREAM))
        sock.connect(target.real)
        fd = os.dup(sock.fileno())
    else:  # no O_CREAT, no O_TRUNC: the thing itself, never a new file in its place
        fd = os.open(target.real, os.O_WRONLY | getattr(os, "O_CLOEXEC", 0))
    return open(fd, "wb")


class _WholeWrites(io.RawIOBase):
    """Every write taken whole. A pipe whose reader went away can take part of a large
    write and report only the count; CPython's BufferedWriter then returns that count and
    drops the rest, silently. Writing the rest raises the BrokenPipeError instead."""

    def __init__(self, f):
        super().__init__()
        self._f = f

    def writable(self) -> bool:
        return True

    def write(self, data) -> int:
        view = memoryview(data).cast("B")
        done = 0
        while done < len(view):
            n = self._f.write(view[done:])
            done = len(view) if n is None else done + n  # (None: a buffered stream took it all)
        return done

    def flush(self) -> None:
        if not self._f.closed:  # (also when it is collected, after its file was closed)
            self._f.flush()


def _whole(f, binary: bool):
    """``f`` (binary) as the writers see it: whole writes; text (UTF-8, "\\n") unless ``binary``."""
    whole = _WholeWrites(f)
    return whole if binary else io.TextIOWrapper(whole, encoding="utf-8", newline="\n", write_through=True)


@contextlib.contextmanager
def _reported(name: str):
    """An OSError of the block (a write the system refused) as one OutputError naming the output;
    a broken pipe passes (the reader went away: the CLI ends quietly)."""
    try:
        yield
    except BrokenPipeError:
        raise
    except OSError as exc:
        if exc.errno == errno.EPIPE:
            raise
        raise OutputError(f"cannot write {name}: {_reason(exc)}") from exc


def _own_descriptor(path: str) -> int | None:
    """N if ``path`` names this process's descriptor N (/dev/stdout, /proc/self/fd/N, or a link to one)."""
    p = os.path.abspath(path)
    for _ in range(40):  # (the kernel's own limit on a chain of links)
        if p in _STD_PATH:
            return _STD_PATH[p]
        m = _FD_PATH.match(p)
        if m and (m["pid"] is None or int(m["pid"]) == os.getpid()):
            return int(m["fd"])
        try:
            link = os.readlink(p)
        except OSError:  # not a link (or no such path): an ordinary path
            return None
        p = os.path.normpath(os.path.join(os.path.dirname(p), link))
    return None


def _reason(exc: OSError) -> str:
    """The system's reason, in one line ("No space left on device")."""
    if exc.strerror:
        return exc.strerror
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__
