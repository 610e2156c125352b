"""Stale compiled loops: numba's cache (``@njit(cache=True)``) checks only the file
of each cached function, not the files of the compiled functions it calls, which are
compiled into it (geometry/grid.py's ``window``, walk.py's ``sinusoid``). So a stamp
of all of gdmesh's sources clears every cache when any source changed."""

from __future__ import annotations

import hashlib
from pathlib import Path

STAMP = "numba-sources.sha256"


def refresh_kernel_cache(root: Path = Path(__file__).parent) -> None:
    try:
        digest = hashlib.sha256()
        for path in sorted(root.rglob("*.py")):
            digest.update(path.relative_to(root).as_posix().encode() + b"\0" + path.read_bytes())
        stamp = root / "__pycache__" / STAMP
        if stamp.is_file() and stamp.read_text() == digest.hexdigest():
            return
        for cached in [*root.rglob("__pycache__/*.nbi"), *root.rglob("__pycache__/*.nbc")]:
            cached.unlink(missing_ok=True)
        stamp.parent.mkdir(exist_ok=True)
        stamp.write_text(digest.hexdigest())
    except OSError:  # a read-only install: numba's own cache checks only
        pass
