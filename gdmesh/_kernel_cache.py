"""Where numba keeps gdmesh's compiled loops (``@njit(cache=True)``), and when they are stale.

Where: beside the sources (``__pycache__``, numba's own choice) if that is
writable; else (a read-only install) the first writable of $XDG_CACHE_HOME/gdmesh
(or ~/.cache/gdmesh) and a private directory in the temporary directory, given to
numba as NUMBA_CACHE_DIR before it is imported. Without one numba refuses to
import a cached function ("no locator available"). A NUMBA_CACHE_DIR the user
set wins.

Stale: numba's cache checks only the file of each cached function, not the files
of the compiled functions it calls, which are compiled into it (geometry/grid.py's
``window``, walk.py's ``sinusoid``). So a stamp of all of gdmesh's sources, kept
with the cache, clears every cached loop of gdmesh when any source changed.
"""

from __future__ import annotations

import atexit
import contextlib
import hashlib
import os
import shutil
import stat
import sys
import tempfile
from pathlib import Path

STAMP = "numba-sources.sha256"
ROOT = Path(__file__).parent


def prepare_kernel_cache(root: Path = ROOT) -> None:
    """Choose the cache directory (before numba is imported), then clear it if stale."""
    base = os.environ.get("NUMBA_CACHE_DIR") or None
    if base is None and not _writable(root / "__pycache__"):
        base = _fallback_dir()
        if base is not None:
            os.environ["NUMBA_CACHE_DIR"] = base
            numba_config = sys.modules.get("numba.core.config")
            if numba_config is not None:  # (imported before gdmesh: it read the environment already)
                numba_config.CACHE_DIR = base
    refresh_kernel_cache(root, base)


def cache_path(source_dir: Path, base: str | None) -> Path:
    """The directory numba caches the functions of ``source_dir``'s modules in: its
    __pycache__, or under NUMBA_CACHE_DIR ``base`` as numba's UserProvidedCacheLocator names
    it (the directory's name and the SHA-1 of its absolute path)."""
    if base is None:
        return source_dir / "__pycache__"
    full = os.path.abspath(source_dir)
    return Path(base) / f"{os.path.basename(full)}_{hashlib.sha1(full.encode()).hexdigest()}"


def refresh_kernel_cache(root: Path = ROOT, base: str | None = None) -> None:
    """Clear gdmesh's cached loops in the cache ``base`` (None: beside the sources) unless its
    stamp matches the sources."""
    try:
        digest = hashlib.sha256()
        sources = sorted(root.rglob("*.py"))
        for path in sources:
            digest.update(path.relative_to(root).as_posix().encode() + b"\0" + path.read_bytes())
        stamp = cache_path(root, base) / STAMP
        if stamp.is_file() and stamp.read_text() == digest.hexdigest():
            return
        for folder in sorted({cache_path(p.parent, base) for p in sources}):
            for cached in [*folder.glob("*.nbi"), *folder.glob("*.nbc")]:
                cached.unlink(missing_ok=True)
        stamp.parent.mkdir(parents=True, exist_ok=True)
        stamp.write_text(digest.hexdigest())
    except OSError:  # a cache we cannot write: numba's own checks only
        pass


def _writable(folder: Path) -> bool:
    """Whether files can be made in ``folder`` (made if missing): numba's own test, done
    by trying (os.access does not see read-only mounts' every case, nor immutable files)."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=folder).close()
    except OSError:
        return False
    return True


def _fallback_dir() -> str | None:
    """$XDG_CACHE_HOME/gdmesh or ~/.cache/gdmesh, else a directory of this user's own in
    the temporary directory, else a fresh one for this process; None if none is writable."""
    xdg = os.environ.get("XDG_CACHE_HOME", "")
    home = os.path.expanduser("~")
    for parent in (xdg, os.path.join(home, ".cache")):
        if os.path.isabs(parent) and _writable(Path(parent) / "gdmesh"):
            return os.path.join(parent, "gdmesh")
    try:
        shared = Path(tempfile.gettempdir()) / f"gdmesh-{os.getuid() if hasattr(os, 'getuid') else 'user'}"
        with contextlib.suppress(FileExistsError):
            shared.mkdir(mode=0o700)
        if _private(shared) and _writable(shared):
            return str(shared)
        fresh = tempfile.mkdtemp(prefix="gdmesh-")  # (another user's, or unsafe: compiled anew, then removed)
    except OSError:
        return None
    atexit.register(shutil.rmtree, fresh, ignore_errors=True)
    return fresh


def _private(folder: Path) -> bool:
    """A real directory of this user's that no one else can write: the cache holds code
    (pickled), so one another user could plant files in is never used."""
    st = os.lstat(folder)
    mine = not hasattr(os, "getuid") or st.st_uid == os.getuid()
    return stat.S_ISDIR(st.st_mode) and mine and not st.st_mode & 0o022
