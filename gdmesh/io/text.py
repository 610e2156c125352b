"""Numbers to text, vectorized: the tables of the mesh files.

Python's ``"%r" % x`` costs about 1 us a float, and a 10^5-disc mesh has
1.5e7 coordinates. Here a table is rendered into a fixed-width byte matrix
with numpy, in chunks that stay in cache, and the padding dropped by one
boolean mask: about 1.5x faster than %-formatting for floats, as fast for
integers, in one code path.

Floats get 17 significant digits (enough to read back the same double),
trailing zeros dropped, positional for exponents -4..16 and scientific
otherwise: ``"%.17g"``. The digits come from one multiplication in long
double (64-bit mantissa on x86, 113 on aarch64), within 0.52 of the last
digit: 17 digits are spaced 10^(e-16) and a double's half ulp exceeds
0.555 of that, so the text reads back to the same double even where a tie of
the 17th digit rounds the other way (tests/test_text.py parses millions back).
Where long double is plain double, every float is written by Python's exact
``repr`` instead.
"""

from __future__ import annotations

import numpy as np

DIGITS = 17
_EXACT = np.finfo(np.longdouble).nmant >= 63  # else every float by repr
_CHUNK = 1 << 14  # rows rendered at once: the byte matrices stay in cache (2x faster than 1 << 20)


def table(*blocks) -> bytes:
    """Rows of 2D arrays side by side as text (one space between entries, a newline between
    rows, none at the end). Integer blocks as integers, float blocks with 17 digits."""
    blocks = [np.asarray(x) for x in blocks]
    blocks = [x[:, None] if x.ndim == 1 else x for x in blocks]
    n = len(blocks[0])
    if n == 0 or sum(x.shape[1] for x in blocks) == 0:
        return b""
    return b"\n".join(_chunk(blocks, k) for k in range(0, n, _CHUNK))


def _chunk(blocks, k):
    cols = []
    for x in blocks:
        x = x[k:k + _CHUNK]
        m, w = x.shape
        if not w:
            continue
        fields = _float_fields if x.dtype.kind == "f" else _int_fields
        f = fields(x.reshape(-1)).reshape(m, w, -1)
        cols.append(np.concatenate([f, np.full((m, w, 1), ord(" "), np.uint8)], axis=2).reshape(m, -1))
    out = np.concatenate(cols, axis=1)
    out[:, -1] = ord("\n")
    out = out.reshape(-1)
    return out[out != 0].tobytes()[:-1]


def _digits(v, width):
    """(n, width) uint8 ASCII digits of non-negative int64 ``v``, right-aligned, leading zeros
    (in 9-digit int32 pieces: int32 division is several times faster than int64)."""
    out = np.empty((width, len(v)), np.uint8)  # digit-major: contiguous writes
    v = np.asarray(v, np.int64)
    j = width
    while j > 0:
        piece = (v % 1_000_000_000).astype(np.int32)
        v = v // 1_000_000_000
        for _ in range(min(9, j)):
            j -= 1
            np.remainder(piece, 10, out=out[j], casting="unsafe")
            piece //= 10
    out += ord("0")
    return np.ascontiguousarray(out.T)


def _int_fields(v):
    """(n, w) uint8: each integer, padded with zero bytes (dropped later)."""
    mag = np.abs(v)
    width = len(str(int(mag.max())))
    d = _digits(mag, width)
    n_dig = np.ones(len(v), np.int64)
    for j in range(1, width):
        n_dig += mag >= 10 ** j
    d[np.arange(width)[None, :] < (width - n_dig)[:, None]] = 0
    sign = np.where(v < 0, ord("-"), 0).astype(np.uint8)[:, None]
    return np.concatenate([sign, d], axis=1)


def _float_fields(x):
    """(n, w) uint8: each float as text, padded with zero bytes. Rows are laid out by their
    decimal exponent (few distinct ones in a mesh), each group with plain column slices."""
    n = len(x)
    width = 1 + DIGITS + 6 + 5  # sign, '0.000' + 17 digits, 'e-ddd'
    if not _EXACT:
        return _repr_rows(np.zeros((n, width), np.uint8), x, np.arange(n))
    mag = np.abs(x)
    zero = mag == 0
    finite = np.isfinite(x) & ~zero
    safe = np.where(finite, mag, 1.0)
    e = np.floor(np.log10(safe)).astype(np.int64)
    m = _scaled(safe, e)
    low = np.flatnonzero(m < 10 ** (DIGITS - 1))  # log10 rounded up across a power of ten
    e[low] -= 1
    m[low] = _scaled(safe[low], e[low])
    carry = m >= 10 ** DIGITS  # rounding ran over, 9.99.. -> 10.0..
    m = np.where(carry, m // 10, m)
    e = np.where(carry, e + 1, e)
    d = _digits(m, DIGITS)  # (n, 17)
    last = DIGITS - 1 - np.argmax(d[:, ::-1] != ord("0"), axis=1)  # the last nonzero digit

    out = np.zeros((n, width), np.uint8)
    out[:, 0] = np.where(np.signbit(x) & ~zero, ord("-"), 0)
    for ev in np.unique(e).tolist():
        rows = np.flatnonzero(e == ev)
        pos, point, lead = _layout(ev)
        g = np.zeros((len(rows), width - 1), np.uint8)
        g[:, pos] = d[rows]
        g[:, point] = ord(".")
        g[:, lead] = ord("0")
        keep_to = np.maximum(last[rows], ev) if 0 <= ev < DIGITS else last[rows]
        end = pos[keep_to] + 1  # drops trailing zeros, and the point before none
        g *= np.arange(width - 1)[None, :] < end[:, None]
        if not -4 <= ev < DIGITS:
            expo = f"e{ev:+03d}".encode()
            at = DIGITS + 1
            g[:, at:at + len(expo)] = np.frombuffer(expo, np.uint8)
        out[rows, 1:] = g
    out[zero, 1:] = 0
    out[zero, 1] = ord("0")
    if np.any(~finite & ~zero):
        out = _repr_rows(out, x, np.flatnonzero(~finite & ~zero))
    return out


def _layout(e):
    """Columns of the 17 digits, of the point, and of leading zeros for decimal exponent e:
    'ddd.dddd' (0 <= e < 17), '0.000ddd' (-4 <= e < 0), else 'd.dddd' (its exponent follows)."""
    i = np.arange(DIGITS)
    if 0 <= e < DIGITS:
        return i + (i > e), e + 1, []
    if -4 <= e < 0:
        z = -e - 1
        return 2 + z + i, 1, [0] + list(range(2, 2 + z))
    return i + (i > 0), 1, []


def _scaled(a, e):
    """a * 10^(16 - e) in long double, rounded to int64 (powers of ten from a table)."""
    ld = np.longdouble
    if not len(a):
        return np.zeros(0, np.int64)
    k = DIGITS - 1 - e
    lo = int(k.min())
    powers = np.power(ld(10), np.arange(lo, int(k.max()) + 1).astype(ld))
    return np.rint(a.astype(ld) * powers[k - lo]).astype(np.int64)


def _repr_rows(chars, x, rows):
    texts = [repr(float(x[k])).encode() for k in rows.tolist()]
    width = max(chars.shape[1], max(len(t) for t in texts))
    if width > chars.shape[1]:
        chars = np.concatenate([chars, np.zeros((len(chars), width - chars.shape[1]), np.uint8)], axis=1)
    for k, t in zip(rows.tolist(), texts):
        chars[k] = 0
        chars[k, :len(t)] = np.frombuffer(t, np.uint8)
    return chars
