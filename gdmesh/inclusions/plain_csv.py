"""The CSV reader's fast path: rows of plain decimal numbers, by a compiled scan.

np.loadtxt takes about 1 s for 10^6 rows of three 17-digit numbers (330 ns a
number). This scan checks each field's syntax itself and converts it with the
C library's strtod, which rounds correctly, as Python's float() and loadtxt do:
the same doubles, 0.2 s on two cores. It takes only what it is sure of (spaces
or tabs around fields, LF or CRLF, blank lines, fields such as ``-1.5e-3``,
``.5``, ``2.``). Anything else (a comment, a name, inf or nan, a wrong field
count) makes it return None, and the reader's own path decides: the same
numbers, or the same error message.
"""

from __future__ import annotations

import sys

import numpy as np
from numba import njit, types

from gdmesh.cores import cores, on_cores

# resolved by name when the kernel is linked (so the compiled cache stays valid)
_strtod = types.ExternalFunction("strtod", types.float64(types.voidptr, types.voidptr))
AVAILABLE = sys.platform.startswith(("linux", "darwin"))  # a C library that exports strtod to the process

_PART = 1 << 22  # bytes below which one thread parses everything

_SPACE, _TAB, _LF, _CR, _COMMA = 32, 9, 10, 13, 44


def plain_rows(raw: bytes, start: int, ncols: int):
    """(M, ncols) float64 of the plain numbers in raw[start:] (a CSV body), or None
    if they are not all plain. ``raw`` is read in place: a bytes object always ends
    in a NUL (Python's C API promises it), where strtod stops."""
    if not AVAILABLE:
        return None
    data = np.frombuffer(raw, np.uint8)
    n = len(raw)
    parts = min(cores(), max(1, (n - start) // _PART))
    cuts = [start]
    for k in range(1, parts):  # parts end after a newline
        cut = raw.find(b"\n", max(cuts[-1], start + (n - start) * k // parts))
        if cut >= 0:
            cuts.append(cut + 1)
    cuts.append(n)
    spans = [(a, b) for a, b in zip(cuts[:-1], cuts[1:]) if b > a] or [(n, n)]
    # one output, each part's rows from the count of lines before it (no text copies: with
    # them, or outputs made in the threads, the 10^6 partition's peak grew by 200 MB)
    first = np.cumsum([0] + [raw.count(b"\n", a, b) for a, b in spans])
    values = np.empty((first[-1] + 1, ncols))

    def parse(k):
        last = k == len(spans) - 1  # (its last line may have no newline)
        return _parse(data, spans[k][0], spans[k][1], values[first[k]:first[k + 1] + last])

    rows = on_cores(parse, range(len(spans)))
    if min(rows) < 0:
        return None
    end = rows[0]
    for k in range(1, len(spans)):  # close the gaps blank lines left (in place, downwards)
        if first[k] != end:
            values[end:end + rows[k]] = values[first[k]:first[k] + rows[k]]
        end += rows[k]
    return values[:end]


@njit(cache=True, nogil=True)
def _number_end(data, i, stop):
    """The end of the plain decimal number at i ([+-] digits [. digits] [e [+-] digits],
    with a digit before or after the point), or -1."""
    if i < stop and (data[i] == 43 or data[i] == 45):  # + -
        i += 1
    digits = 0
    while i < stop and 48 <= data[i] <= 57:
        i += 1
        digits += 1
    if i < stop and data[i] == 46:  # .
        i += 1
        while i < stop and 48 <= data[i] <= 57:
            i += 1
            digits += 1
    if digits == 0:
        return -1
    if i < stop and (data[i] == 101 or data[i] == 69):  # e E
        i += 1
        if i < stop and (data[i] == 43 or data[i] == 45):
            i += 1
        exponent = i
        while i < stop and 48 <= data[i] <= 57:
            i += 1
        if i == exponent:
            return -1
    return i


@njit(cache=True, nogil=True)
def _parse(data, start, stop, out):
    """Rows of data[start:stop] into out; their count, or -1 if a line is not plain."""
    base = data.ctypes.data
    end = np.zeros(1, np.intp)  # (8 bytes from the thread's arena)
    ncols = out.shape[1]
    rows = 0
    i = start
    while i < stop:
        col = 0
        while True:
            while i < stop and (data[i] == _SPACE or data[i] == _TAB):
                i += 1
            if col == 0 and (i == stop or data[i] == _LF or data[i] == _CR):
                break  # a blank line
            j = _number_end(data, i, stop)
            if j < 0 or rows == out.shape[0]:
                return -1
            value = _strtod(base + i, end.ctypes.data)
            if end[0] - base != j:  # strtod read otherwise (a locale's decimal point): not ours
                return -1
            out[rows, col] = value
            col += 1
            i = j
            while i < stop and (data[i] == _SPACE or data[i] == _TAB):
                i += 1
            if col < ncols:
                if i == stop or data[i] != _COMMA:
                    return -1
                i += 1
            else:
                break
        if i < stop and data[i] == _CR:
            i += 1
        if i < stop:
            if data[i] != _LF:
                return -1
            i += 1
        if col:
            rows += 1
    return rows
