"""The mesh files' number tables (gdmesh.io.text) against Python's own formatting."""

import numpy as np
import pytest

from gdmesh.io import text
from gdmesh.io.text import table


def _floats(n, seed):
    """Doubles of every magnitude and sign: random bit patterns (finite ones), plus the
    decimal-looking and edge values a mesh has."""
    rng = np.random.default_rng(seed)
    bits = rng.integers(0, 2 ** 63, n, dtype=np.int64).view(np.float64)
    bits = bits[np.isfinite(bits)] * rng.choice([-1.0, 1.0], len(bits[np.isfinite(bits)]))
    special = np.array([0.0, 1.0, -1.0, 12.0, 0.1, 0.5, 1 / 3, 1e-4, 9.9999999999999991e-05, 1e-5, 1e16,
                        9999999999999998.0, 1e17, 1.2345e17, 5e-324, 2.2250738585072014e-308,
                        1.7976931348623157e308, 0.99999999999999989, 123456.789, 1e5 + 1e-11])
    scaled = rng.random(n) * 10.0 ** rng.integers(-8, 9, n)
    return np.concatenate([special, bits, scaled])


@pytest.mark.parametrize("seed", [0, 1])
def test_floats_read_back_exactly_and_match_17g(seed):
    x = _floats(200_000, seed)
    words = table(x).decode().split("\n")
    assert len(words) == len(x)
    back = np.array([float(w) for w in words])
    assert np.array_equal(back, x)  # every value reads back to the same double
    ref = ["%.17g" % v for v in x.tolist()]
    differ = [k for k, (w, r) in enumerate(zip(words, ref)) if w != r]
    # Python's correctly rounded %.17g, but near ties of the 17th digit the long double
    # multiplication may round the other way (still exact on reading back): rare, rarer
    # where 10^k is exact in long double (|k| <= 27, the magnitudes of a mesh)
    assert len(differ) <= 1e-2 * len(x), [(words[k], ref[k]) for k in differ[:5]]
    mesh_like = np.abs(x) >= 1e-8
    mesh_like &= np.abs(x) < 1e8
    assert np.isin(np.flatnonzero(mesh_like), differ).sum() <= 5e-3 * mesh_like.sum()


def test_special_floats_and_zeros():
    x = np.array([0.0, -0.0, np.inf, -np.inf, np.nan, -2.5e-7, 1e22])
    assert table(x).decode().split("\n") == ["0", "0", "inf", "-inf", "nan", "-2.4999999999999999e-07", "1e+22"]


def test_ints_match_percent_d():
    rng = np.random.default_rng(3)
    a = rng.integers(-1, 10 ** 9, (5000, 7))
    a[0] = [0, -1, 9, 10, 99, 100, 10 ** 9 - 1]
    assert table(a).decode() == "\n".join(" ".join("%d" % v for v in row) for row in a.tolist())


def test_blocks_side_by_side_and_in_chunks(monkeypatch):
    monkeypatch.setattr(text, "_CHUNK", 7)  # rows cross chunk ends
    tags = np.arange(1, 51)
    xy = np.random.default_rng(4).random((50, 2)) * 3
    got = table(tags, xy, np.zeros(50)).decode()
    rows = got.split("\n")
    assert [r.split()[0] for r in rows] == [str(t) for t in tags] and all(r.endswith(" 0") for r in rows)
    assert np.array_equal(np.array([r.split()[1:3] for r in rows], float), xy)
    assert table(np.zeros((0, 3))) == b""


def test_without_long_double_every_float_by_repr(monkeypatch):
    monkeypatch.setattr(text, "_EXACT", False)
    x = _floats(2000, 5)
    assert table(x).decode().split("\n") == [repr(v) for v in x.tolist()]
