"""Readers, the in-memory set and writers: every sample, CSV vs JSON, material
order, input order, round trips, atomic output."""

from __future__ import annotations

import csv
import io
import json
import math
import os
import sys

import numpy as np
import pytest
from conftest import sample_files

from gdmesh.errors import InputError
from gdmesh.inclusions import Box, InclusionSet, read_inclusions, validate, write_inclusions
from gdmesh.inclusions.model import material_index
from gdmesh.inclusions.writers import inclusions_to_csv, inclusions_to_json
from gdmesh.io.atomic import atomic_output, atomic_path

# ---------------------------------------------------------------- an independent reader (the oracle)


def reference_read(path):
    """(centres, radii, materials, box) by the csv / json modules alone."""
    text = path.read_text(encoding="utf-8")
    if path.suffix == ".json":
        doc = json.loads(text)
        items = doc["inclusions"]
        centres = [it["center"] for it in items]
        radii = [it["radius"] for it in items]
        materials = [it.get("material", "inclusion") for it in items]
        b = doc.get("domain", {}).get("box")
        box = None if b is None else (b[0][0], b[0][1], b[1][0], b[1][1])
    else:
        box, rows = None, []
        for line in text.splitlines():
            if not rows and line.strip().lower().replace(" ", "").startswith("#box:"):
                box = tuple(float(v) for v in line.split(":", 1)[1].split(","))
            body = line.split("#", 1)[0].strip()
            if body:
                rows.append(body)
        records = list(csv.DictReader(rows, skipinitialspace=True))
        centres = [[float(rec["x"]), float(rec["y"])] for rec in records]
        radii = [float(rec["r"]) for rec in records]
        materials = [rec.get("material", "inclusion").strip() for rec in records]
    return np.array(centres, dtype=float).reshape(-1, 2), np.array(radii, dtype=float), materials, box


def assert_same_set(a: InclusionSet, b: InclusionSet):
    """Bit-identical arrays (dtypes included), names, ids and box."""
    for name in ("centres", "radii", "material_ids"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and x.shape == y.shape, name
        assert x.tobytes() == y.tobytes(), name
    assert a.material_names == b.material_names
    assert a.box == b.box


def test_there_are_samples_of_both_formats():
    suffixes = [p.suffix for p in sample_files()]
    assert ".csv" in suffixes and ".json" in suffixes


@pytest.mark.parametrize("path", sample_files(), ids=lambda p: p.name)
def test_every_sample_reads_as_the_reference_reader_does(path):
    inc = read_inclusions(str(path))
    centres, radii, materials, box = reference_read(path)
    assert inc.centres.dtype == np.float64 and inc.centres.shape == (len(radii), 2)
    assert inc.radii.dtype == np.float64 and inc.material_ids.dtype == np.int32
    assert inc.centres.tobytes() == centres.tobytes()
    assert inc.radii.tobytes() == radii.tobytes()
    assert inc.materials.tolist() == materials
    assert list(inc.material_names) == list(dict.fromkeys(materials))  # first appearance
    assert inc.box == (None if box is None else Box(*box))
    assert inc.source == str(path)
    validate(inc)


# ---------------------------------------------------------------- CSV and JSON give the same set

MIXED = [  # x, y, r, material: materials first seen in the order b, a, c
    (0.1, 0.2, 0.05, "b"),
    (0.7, 0.3, 0.08, "a"),
    (0.4, 0.8, 0.01, "b"),
    (1 / 3, 2 / 3, 0.1 / 3, "c"),
    (0.9, 0.9, 0.03, "a"),
]


def mixed_csv(with_box=True, crlf=False):
    lines = ["\ufeff# a microstructure" if crlf else "# a microstructure"]
    if with_box:
        lines.append("# box: 0,0,1,1")
    lines += ["", " X , y,R ,Material  "]
    for k, (x, y, r, m) in enumerate(MIXED):
        lines.append(f"{x!r}, {y!r},{r!r} ,{m}" + ("  # trailing comment" if k == 1 else ""))
        if k == 2:
            lines += ["", "   # an indented comment"]
    return ("\r\n" if crlf else "\n").join(lines) + "\n"


def mixed_json(with_box=True):
    doc = {"inclusions": [{"shape": "disc", "center": [x, y], "radius": r, "material": m} for x, y, r, m in MIXED]}
    if with_box:
        doc["domain"] = {"box": [[0, 0], [1, 1]]}
    return json.dumps(doc)


@pytest.mark.parametrize("with_box", [True, False])
def test_csv_and_json_readers_give_identical_arrays(tmp_path, with_box):
    (tmp_path / "m.csv").write_text(mixed_csv(with_box))
    (tmp_path / "m.json").write_text(mixed_json(with_box))
    a, b = read_inclusions(str(tmp_path / "m.csv")), read_inclusions(str(tmp_path / "m.json"))
    assert_same_set(a, b)
    np.testing.assert_array_equal(a.centres, [[x, y] for x, y, _, _ in MIXED])
    np.testing.assert_array_equal(a.radii, [r for _, _, r, _ in MIXED])
    assert a.box == (Box(0.0, 0.0, 1.0, 1.0) if with_box else None)


def test_crlf_and_bom_read_the_same(tmp_path):
    (tmp_path / "lf.csv").write_text(mixed_csv())
    (tmp_path / "crlf.csv").write_bytes(mixed_csv(crlf=True).encode("utf-8"))
    assert_same_set(read_inclusions(str(tmp_path / "lf.csv")), read_inclusions(str(tmp_path / "crlf.csv")))


def test_unit_cell_sample_is_the_same_set_in_both_forms():
    forms = {p.name: p for p in sample_files()}
    if not {"unit_cell.csv", "unit_cell.json"} <= set(forms):
        pytest.skip("the unit cell sample is not in both forms")
    assert_same_set(read_inclusions(str(forms["unit_cell.csv"])), read_inclusions(str(forms["unit_cell.json"])))


def test_material_ids_and_names_in_order_of_first_appearance(tmp_path):
    (tmp_path / "m.csv").write_text(mixed_csv())
    (tmp_path / "m.json").write_text(mixed_json())
    for inc in (read_inclusions(str(tmp_path / "m.csv")), read_inclusions(str(tmp_path / "m.json")),
                InclusionSet.discs(np.zeros((5, 2)), np.ones(5), [m for *_, m in MIXED])):
        assert inc.material_names == ("b", "a", "c")  # not sorted
        assert inc.material_ids.tolist() == [0, 1, 0, 2, 1]
        assert inc.materials.tolist() == ["b", "a", "b", "c", "a"]
    names, ids = material_index(["z", "z", "y", "x", "y", "w"])
    assert names == ("z", "y", "x", "w") and ids.tolist() == [0, 0, 1, 2, 1, 3]


def test_default_material(tmp_path):
    (tmp_path / "d.csv").write_text("x,y,r\n0,0,1\n3,0,1\n")
    (tmp_path / "d.json").write_text(json.dumps({"inclusions": [
        {"shape": "disc", "center": [0, 0], "radius": 1},
        {"shape": "disc", "center": [3, 0], "radius": 1, "material": "filler"},
        {"shape": "disc", "center": [6, 0], "radius": 1}]}))
    csv_set = read_inclusions(str(tmp_path / "d.csv"))
    assert csv_set.material_names == ("inclusion",) and csv_set.material_ids.tolist() == [0, 0]
    json_set = read_inclusions(str(tmp_path / "d.json"))
    assert json_set.material_names == ("inclusion", "filler")
    assert json_set.material_ids.tolist() == [0, 1, 0]
    assert json_set.box is None and csv_set.box is None


def test_column_order_and_input_order_are_kept(tmp_path):
    rng = np.random.default_rng(3)
    xyr = np.column_stack([rng.random((50, 2)) * 100, rng.random(50)])
    lines = ["r,material,y,x"] + [f"{r!r},m{k % 7},{y!r},{x!r}" for k, (x, y, r) in enumerate(xyr.tolist())]
    (tmp_path / "o.csv").write_text("\n".join(lines))  # and no final newline
    inc = read_inclusions(str(tmp_path / "o.csv"))
    assert inc.centres.tobytes() == np.ascontiguousarray(xyr[:, :2]).tobytes()
    assert inc.radii.tobytes() == np.ascontiguousarray(xyr[:, 2]).tobytes()
    assert inc.materials.tolist() == [f"m{k % 7}" for k in range(50)]


def test_stdin_is_sniffed_and_format_can_be_forced(monkeypatch):
    def feed(data: bytes):
        monkeypatch.setattr(sys, "stdin", io.TextIOWrapper(io.BytesIO(data)))

    feed(mixed_json().encode())
    from_json = read_inclusions("-")
    feed(mixed_csv().encode())
    from_csv = read_inclusions("-")
    assert_same_set(from_json, from_csv)
    assert from_json.source == from_csv.source == "<stdin>"
    feed(mixed_json().encode())
    with pytest.raises(InputError, match="<stdin>"):
        read_inclusions("-", "csv")  # forced: the JSON text is read as a (bad) CSV


def test_format_from_suffix_wins_over_content(tmp_path):
    (tmp_path / "a.txt").write_text(mixed_json())
    (tmp_path / "b.json").write_text(mixed_csv())
    assert len(read_inclusions(str(tmp_path / "a.txt"))) == 5  # no known suffix: sniffed
    with pytest.raises(InputError, match="invalid JSON"):
        read_inclusions(str(tmp_path / "b.json"))
    assert len(read_inclusions(str(tmp_path / "b.json"), "csv")) == 5


def test_csv_error_line_numbers_count_comments_and_blank_lines(tmp_path):
    # the located line of a validation error (here: the NaN) is the file line, not the row
    text = mixed_csv().splitlines()
    bad = text.index(next(t for t in text if t.startswith("0.9")))  # the last row
    text[bad] = "0.9,nan,0.03,a"
    (tmp_path / "n.csv").write_text("\n".join(text) + "\n")
    inc = read_inclusions(str(tmp_path / "n.csv"))
    assert inc.locate(4) == f"{tmp_path / 'n.csv'}:{bad + 1}"
    assert inc.locate(0) == f"{tmp_path / 'n.csv'}:5"
    with pytest.raises(InputError, match=f"n.csv:{bad + 1}: NaN"):
        validate(inc)


# ---------------------------------------------------------------- writers


def awkward_set(n=200, with_box=True, materials=True, seed=0):
    rng = np.random.default_rng(seed)
    c = rng.standard_normal((n, 2)) * 10.0 ** rng.integers(-8, 9, (n, 1))  # 17 decades
    c[0] = [0.1, 1 / 3]
    c[1] = [-0.0, 5e-324]  # signed zero, the smallest subnormal
    r = np.nextafter(rng.random(n), 2.0)  # values with 17 significant digits
    r[2] = 2.0 ** -1074 * 3
    names = [f"phase-{k % 3}" for k in (2, 0, 1)] + [f"phase-{k % 3}" for k in range(n - 3)] if materials else None
    box = Box(-1e9, -math.pi, 1e9 + 0.1, 2 / 3) if with_box else None
    return InclusionSet.discs(c, r, names, box=box)


@pytest.mark.parametrize("suffix", ["csv", "json"])
@pytest.mark.parametrize("with_box,materials", [(True, True), (False, False), (True, False)])
def test_write_then_read_is_bit_exact(tmp_path, suffix, with_box, materials):
    inc = awkward_set(with_box=with_box, materials=materials)
    out = tmp_path / f"set.{suffix}"
    write_inclusions(inc, str(out))
    back = read_inclusions(str(out))
    assert_same_set(inc, back)
    assert np.signbit(back.centres[1, 0])  # -0.0 stays negative
    write_inclusions(back, str(tmp_path / f"again.{suffix}"))
    assert (tmp_path / f"again.{suffix}").read_bytes() == out.read_bytes()  # and the bytes are stable


def test_csv_and_json_writers_agree_through_the_readers(tmp_path):
    inc = awkward_set(seed=1)
    (tmp_path / "s.csv").write_text(inclusions_to_csv(inc))
    (tmp_path / "s.json").write_text(inclusions_to_json(inc))
    assert_same_set(read_inclusions(str(tmp_path / "s.csv")), read_inclusions(str(tmp_path / "s.json")))


def test_write_to_stdout_and_unknown_format(tmp_path, capsysbinary):
    inc = awkward_set(n=5)
    write_inclusions(inc, "-")
    assert capsysbinary.readouterr().out.decode() == inclusions_to_csv(inc)
    with pytest.raises(ValueError, match="unknown inclusion format"):
        write_inclusions(inc, str(tmp_path / "set.xml"))
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------- atomic output


def test_atomic_output_leaves_no_file_when_the_block_raises(tmp_path):
    target = tmp_path / "out.json"
    with pytest.raises(RuntimeError, match="boom"):
        with atomic_output(str(target)) as f:
            f.write(b"half a file")
            raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []  # neither the target nor the temporary file


def test_atomic_output_keeps_the_old_file_when_the_block_raises(tmp_path):
    target = tmp_path / "out.csv"
    target.write_bytes(b"old")
    with pytest.raises(KeyboardInterrupt):
        with atomic_output(str(target), binary=False) as f:
            f.write("new")
            raise KeyboardInterrupt
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["out.csv"]


def test_atomic_output_writes_on_success_with_normal_permissions(tmp_path):
    target = tmp_path / "out.txt"
    with atomic_output(str(target), binary=False) as f:
        f.write("line\n")
        assert not target.exists()  # nobody sees half a file
    assert target.read_bytes() == b"line\n"
    assert [p.name for p in tmp_path.iterdir()] == ["out.txt"]
    umask = os.umask(0)
    os.umask(umask)
    assert target.stat().st_mode & 0o777 == 0o666 & ~umask  # as open() would make it, not mkstemp's 0600


def test_atomic_path_leaves_no_file_when_the_block_raises(tmp_path):
    target = tmp_path / "mesh.msh"
    with pytest.raises(ValueError):
        with atomic_path(str(target)) as tmp:
            assert tmp.endswith(".msh")
            with open(tmp, "w") as f:
                f.write("partial")
            raise ValueError
    assert list(tmp_path.iterdir()) == []
    with atomic_path(str(target)) as tmp:
        with open(tmp, "w") as f:
            f.write("whole")
    assert target.read_text() == "whole" and [p.name for p in tmp_path.iterdir()] == ["mesh.msh"]


def test_blank_lines_with_spaces_and_indented_comments(tmp_path):
    # numpy's parser skips "" and "#..." lines only: these once escaped as a ValueError traceback
    plain = "x,y,r\n0,0,1\n3,0,1\n6,0,1\n"
    (tmp_path / "plain.csv").write_text(plain)
    ref = read_inclusions(str(tmp_path / "plain.csv"))
    for k, text in enumerate(["x,y,r\n   \n0,0,1\n\t\n3,0,1\n  # indented\n6,0,1\n \n",
                              "x,y,r\r\n0,0,1\r\n  \r\n3,0,1\r\n\r\n\t# c\r\n6,0,1\r\n",
                              "  # box: 0,0,7,1\n  x , y , r\n 0,0,1\n  3,0,1\n6,0,1\n"]):
        (tmp_path / f"{k}.csv").write_text(text, newline="")
        inc = read_inclusions(str(tmp_path / f"{k}.csv"))
        assert_same_set(inc.with_box(None), ref)
    assert read_inclusions(str(tmp_path / "2.csv")).box == Box(0.0, 0.0, 7.0, 1.0)


@pytest.mark.parametrize("name", ["a,b", "glass#2", " padded", "two\nlines"])
def test_csv_writer_refuses_material_names_the_reader_would_change(tmp_path, name):
    inc = InclusionSet.discs([[0.0, 0.0], [3.0, 0.0]], [1.0, 1.0], ["plain", name])
    with pytest.raises(ValueError, match="cannot be written to CSV"):
        write_inclusions(inc, str(tmp_path / "m.csv"))
    assert list(tmp_path.iterdir()) == []
    write_inclusions(inc, str(tmp_path / "m.json"))  # JSON holds any name
    assert read_inclusions(str(tmp_path / "m.json")).material_names == ("plain", name)
