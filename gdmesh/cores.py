"""Compiled loops over rows, on every core.

The kernels release the GIL (``nogil``), so threads run them side by side. Their
outputs are allocated by the caller, in the main thread: memory a thread
allocates stays in that thread's arena, which the main thread does not reuse
(at 10^6 discs that was 0.2-0.3 GB more peak, and every fresh page costs time).
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor


def cores() -> int:
    return os.cpu_count() or 1


def on_cores(job, items) -> list:
    """[job(x) for x in items], on up to one thread per core."""
    items = list(items)
    workers = min(cores(), len(items))
    if workers <= 1:
        return [job(x) for x in items]
    with ThreadPoolExecutor(workers) as pool:
        return list(pool.map(job, items))


def row_spans(m: int, least: int = 1 << 14, per_core: int = 1) -> list[tuple[int, int]]:
    """Rows 0..m-1 as ``per_core`` (start, stop) ranges per core, none of fewer than ``least`` rows."""
    parts = max(1, min(per_core * cores(), m // least))
    cuts = [m * p // parts for p in range(parts + 1)]
    return list(zip(cuts[:-1], cuts[1:]))
