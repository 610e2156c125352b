"""The CSV fast path (a compiled scan + strtod) against Python's float() and np.loadtxt:
the same doubles bit for bit, and None for everything outside its plain grammar."""

import io

import numpy as np
import pytest

from gdmesh.inclusions import plain_csv, readers
from gdmesh.inclusions.plain_csv import plain_rows as plain_rows_at
from gdmesh.inclusions.readers import read_inclusions


def plain_rows(body: str, ncols: int):
    return plain_rows_at(("x,y,r\n" + body).encode("ascii"), 6, ncols)  # after a header line


pytestmark = pytest.mark.skipif(not plain_csv.AVAILABLE, reason="no strtod to link on this platform")

# decimal strings whose rounding is hard: halfway cases, subnormals, the limits, long digit strings
HARD = ["9007199254740993", "9007199254740992.5", "2.2250738585072011e-308", "2.2250738585072014e-308",
        "4.9406564584124654e-324", "2.4703282292062327e-324", "2.4703282292062328e-324", "1e-320",
        "1.7976931348623157e308", "1.7976931348623158e308", "1e400", "-1e400", "0.1", "0.30000000000000004",
        "1" + "0" * 40 + ".5", "0." + "0" * 30 + "1234567890123456789012345", "7.038531e-26",
        "123456789012345678901234567890e-30", "-0", "+0.0", "00012.5000", ".5", "5.", "-.5e+3", "+5.E-3"]


def reference(text: str, ncols: int) -> np.ndarray:
    """Python's float() field by field (blank lines skipped)."""
    rows = [[float(f) for f in line.split(",")] for line in text.splitlines() if line.strip()]
    return np.array(rows, dtype=float).reshape(-1, ncols)


def same_bits(a, b):
    return a.shape == b.shape and np.array_equal(a.view(np.int64), b.view(np.int64))


def test_hard_decimals_round_as_python_float():
    body = "".join(f"{x},{x},{x}\n" for x in HARD)
    assert same_bits(plain_rows(body, 3), reference(body, 3))


def test_random_doubles_in_many_spellings():
    rng = np.random.default_rng(3)
    x = np.concatenate([rng.normal(size=300) * 10.0 ** rng.integers(-300, 300, 300),
                        rng.uniform(0, 1000, 300), rng.integers(-10**6, 10**6, 300).astype(float)]).tolist()
    spell = [repr, lambda v: f"{v:.17g}", lambda v: f"{v:.3e}", lambda v: f"{v:.6f}", lambda v: f"{v:+.10E}"]
    lines = [",".join(spell[(k + c) % len(spell)](x[(k + c) % len(x)]) for c in range(3)) for k in range(len(x))]
    for body in ("\n".join(lines) + "\n", "\n".join(lines), "\r\n".join(lines) + "\r\n",
                 "\n\n".join(" \t" + line.replace(",", " ,\t") + "  " for line in lines) + "\n\n"):
        assert same_bits(plain_rows(body, 3), reference(body, 3))


def test_split_across_threads_agrees_with_loadtxt(monkeypatch):
    """A body larger than a part is cut at newlines and parsed on every core."""
    monkeypatch.setattr(plain_csv, "_PART", 4096)
    monkeypatch.setattr(plain_csv, "cores", lambda: 5)  # five parts on any machine
    rng = np.random.default_rng(5)
    values = rng.uniform(-1e3, 1e3, (20000, 3))
    lines = [f"{a!r},{b!r},{c!r}" for a, b, c in values.tolist()]
    for k in range(0, len(lines), 997):  # blank lines here and there, maybe at a cut
        lines[k] += "\n"
    body = "\n".join(lines)
    got = plain_rows(body, 3)
    assert same_bits(got, values)
    assert same_bits(got, np.loadtxt(io.StringIO(body), delimiter=","))


@pytest.mark.parametrize("body", [
    "1,2,3\n1e,2,3\n", "inf,2,3\n", "nan,2,3\n", "0x1p3,2,3\n", "1_0,2,3\n", "1,2\n", "1,2,3,4\n",
    "1,2,3 # a comment\n", "# a comment\n1,2,3\n", "1.5x,2,3\n", "1,,3\n", "1,2,3,\n", "1 2,3,4\n",
    "1,2,3\r4,5,6\n", "1,2,\x7f\n", "1,2,3\n\x0c1,2,3\n", "+,2,3\n", ".,2,3\n", "1e+,2,3\n", "--1,2,3\n",
])
def test_anything_not_plain_is_left_to_the_reader(body):
    assert plain_rows(body, 3) is None


def test_reader_gives_the_same_set_on_the_fast_and_the_slow_path(tmp_path, monkeypatch):
    """A comment line sends the file to np.loadtxt: same arrays as the compiled scan."""
    rng = np.random.default_rng(8)
    values = np.c_[rng.uniform(0, 100, (500, 2)), rng.uniform(0.01, 0.1, 500)]
    lines = ["x,y,r"] + [f"{a!r}, {b!r}, {c!r}" for a, b, c in values.tolist()]
    (tmp_path / "fast.csv").write_text("\n".join(lines) + "\n")
    (tmp_path / "slow.csv").write_text("\n".join(lines[:100] + ["# a comment in the middle"] + lines[100:]) + "\n")
    assert plain_rows("\n".join(lines[1:]), 3) is not None
    (tmp_path / "bom.csv").write_text("\ufeff" + "\n".join(lines) + "\n")  # not ASCII: the slow path too
    taken = []
    real = readers.plain_rows
    monkeypatch.setattr(readers, "plain_rows", lambda *a: taken.append(real(*a)) or taken[-1])
    fast = read_inclusions(str(tmp_path / "fast.csv"))
    assert taken and taken[0] is not None  # (the compiled scan read it)
    assert same_bits(fast.centres, values[:, :2]) and same_bits(fast.radii, values[:, 2])
    for name in ("slow.csv", "bom.csv"):
        slow = read_inclusions(str(tmp_path / name))
        assert same_bits(slow.centres, fast.centres) and same_bits(slow.radii, fast.radii)
    assert len(taken) == 2 and taken[1] is None  # the comment refused by the scan; the BOM file never offered


def test_columns_in_another_order(tmp_path):
    (tmp_path / "o.csv").write_text("r,x,y\n0.5,1,2\n0.25,3,4\n")
    inc = read_inclusions(str(tmp_path / "o.csv"))
    assert inc.centres.tolist() == [[1, 2], [3, 4]] and inc.radii.tolist() == [0.5, 0.25]
