"""Validation: every bad input is refused with a message naming the place, and
the geometry checks (overlaps, touching, the box) against brute force.

The bad inputs are a table (BAD_INPUTS) so that test_cli.py runs the same
files through the command line; here each one has its own test, by name.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass

import numpy as np
import pytest

from gdmesh.cli.options import load_inclusions
from gdmesh.errors import EXIT_BAD_INPUT, InputError
from gdmesh.inclusions import Box, InclusionSet, close_pairs, read_inclusions, validate
from gdmesh.inclusions.readers import parse_box

# Two comment lines and a blank line before the header, and a comment and a
# blank line between rows, so that a file line is never the row index plus a
# constant: a message that counts rows instead of lines names the wrong line.
CSV_HEAD = "# made by hand\n\n# box: 0,0,10,10\nx,y,r\n"  # header on line 4


def csv_rows(*rows: str) -> str:
    """CSV_HEAD, then rows on lines 5, 7, 8, 10, 11, ... (a comment on 6, a blank line on 9)."""
    out, fillers = [], iter(["# a comment", ""])
    for k, row in enumerate(rows):
        out.append(row)
        if k in (0, 2):
            out.append(next(fillers))
    return CSV_HEAD + "\n".join(out) + "\n"


def json_items(*items, box=((0, 0), (10, 10))) -> str:
    doc = {"inclusions": list(items)}
    if box is not None:
        doc = {"domain": {"box": [list(p) for p in box]}, **doc}
    return json.dumps(doc, indent=1)


def disc(x, y, r, **extra):
    return {"shape": "disc", "center": [x, y], "radius": r, **extra}


GOOD = ["1.0,1.0,0.5", "3.0,1.0,0.5", "5.0,1.0,0.5", "7.0,1.0,0.5"]  # lines 5, 7, 8, 10


@dataclass
class Bad:
    """A bad input file; ``where`` and ``what`` (``{path}`` is the file name)
    must both appear in the message."""

    filename: str
    content: str | None  # None: the file does not exist
    where: str
    what: str
    box: str | None = None  # a --box option


BAD_INPUTS = {
    "missing_file": Bad("nope.csv", None, "{path}", "no such file"),
    "empty_file": Bad("empty.csv", "", "{path}", "empty"),
    "blank_file": Bad("blank.json", "  \n\n \n", "{path}", "empty"),
    "comments_only_csv": Bad("comments.csv", "# box: 0,0,1,1\n# nothing else\n\n", "{path}", "no header"),
    "header_only_csv": Bad("header.csv", CSV_HEAD + "\n# no rows\n", "{path}", "no inclusions"),
    "broken_json": Bad("broken.json", '{"inclusions": [\n {"center": [1, 2], "radius": 0.5},\n'
                       ' {"center": [3, 4] "radius": 0.5}\n]}\n', "{path}:3:", "invalid JSON"),
    "json_without_inclusions": Bad("noinc.json", '{"domain": {"box": [[0, 0], [1, 1]]}}', "{path}",
                                   '"inclusions"'),
    "unknown_shape": Bad("shape.json", json_items(disc(1, 1, 0.5), {"shape": "ellipse", "center": [3, 1],
                                                                     "radius": 0.5}),
                         "{path}: inclusions[1]", "unknown shape 'ellipse'"),
    "unknown_column": Bad("column.csv", "# c\nx,y,r,colour\n1,1,0.5,red\n", "{path}:2:", "unknown column 'colour'"),
    "header_without_radius": Bad("header_xy.csv", "# c\nx,y\n1,1\n", "{path}:2:", "x,y,r"),
    "malformed_number_csv": Bad("number.csv", csv_rows(GOOD[0], GOOD[1], "5.0,abc,0.5", GOOD[3]),
                                "{path}:8:", "'abc' is not a number"),
    # Python's float() takes "1_0" and non-ASCII digits, numpy's parser does not
    "malformed_number_csv_python_syntax": Bad("number_py.csv", csv_rows(GOOD[0], "3.0,1.0,0_5", GOOD[2]),
                                              "{path}:7:", "'0_5' is not a number"),
    "malformed_number_json": Bad("number.json", json_items(disc(1, 1, 0.5), disc(3, 1, 0.5), disc(5, 1, "0.5")),
                                 "{path}: inclusions[2].radius", "not a number"),
    "boolean_number_json": Bad("bool.json", json_items(disc(1, 1, 0.5), disc(True, 1, 0.5)),
                               "{path}: inclusions[1].center", "not a number"),
    "huge_integer_json": Bad("hugeint.json", json_items(disc(1, 1, 0.5)).replace("0.5", "1" + "0" * 400),
                             "{path}: inclusions[0].radius", "too large"),
    "too_many_columns": Bad("columns_many.csv", csv_rows(GOOD[0], GOOD[1], GOOD[2], "7.0,1.0,0.5,0.1"),
                            "{path}:10:", "expected 3 columns"),
    "too_few_columns": Bad("columns_few.csv", csv_rows(GOOD[0], "3.0,1.0", GOOD[2]),
                           "{path}:7:", "expected 3 columns"),
    "missing_material_field": Bad("columns_material.csv", "x,y,r,material\n1,1,0.5,a\n\n3,1,0.5\n",
                                  "{path}:4:", "expected 4 columns"),
    "empty_material_csv": Bad("material.csv", "x,y,r,material\n1,1,0.5,a\n# c\n3,1,0.5,\n",
                              "{path}:4:", "empty material"),
    "empty_material_json": Bad("material.json", json_items(disc(1, 1, 0.5), disc(3, 1, 0.5, material="")),
                               "{path}: inclusions[1].material", "non-empty string"),
    "nan_csv": Bad("nan.csv", csv_rows(GOOD[0], GOOD[1], "5.0,nan,0.5"), "{path}:8:", "NaN or Inf"),
    "inf_csv": Bad("inf.csv", csv_rows(GOOD[0], "inf,1.0,0.5"), "{path}:7:", "NaN or Inf"),
    "overflow_to_inf_csv": Bad("inf1e400.csv", csv_rows(GOOD[0], GOOD[1], GOOD[2], "7.0,1.0,1e400"),
                               "{path}:10:", "NaN or Inf"),
    "nan_json": Bad("nan.json", json_items(disc(1, 1, 0.5), disc(3, 1, float("nan"))),
                    "{path}: inclusions[1].radius", "not a finite number"),
    "inf_json": Bad("inf.json", json_items(disc(1, 1, 0.5), disc(3, float("-inf"), 0.5)),
                    "{path}: inclusions[1].center[1]", "not a finite number"),
    "radius_zero_csv": Bad("r0.csv", csv_rows(GOOD[0], GOOD[1], "5.0,1.0,0"), "{path}:8:", "radius must be > 0"),
    "radius_negative_csv": Bad("rneg.csv", csv_rows(GOOD[0], "3.0,1.0,-0.5"), "{path}:7:", "radius must be > 0"),
    "radius_zero_json": Bad("r0.json", json_items(disc(1, 1, 0.5), disc(3, 1, 0.5), disc(5, 1, 0)),
                            "{path}: inclusions[2]", "radius must be > 0"),
    "radius_negative_json": Bad("rneg.json", json_items(disc(1, 1, -0.5)), "{path}: inclusions[0]",
                                "radius must be > 0"),
    # rows 1 and 3 overlap (lines 7 and 10), rows 0 and 2 do not
    "overlap_csv": Bad("overlap.csv", csv_rows(GOOD[0], "3.0,1.0,0.5", GOOD[2], "3.5,1.5,0.5"),
                       "{path}:7 and {path}:10", "inclusions 1 and 3 overlap"),
    "overlap_json": Bad("overlap.json", json_items(disc(1, 1, 0.5), disc(5, 5, 1.0), disc(7, 7, 0.5),
                                                   disc(5.5, 6.9, 1.0)),
                        "{path}: inclusions[1] and inclusions[3]", "inclusions 1 and 3 overlap"),
    "coincident_discs": Bad("same.csv", csv_rows(GOOD[0], "3.0,1.0,0.5", "3.0,1.0,0.5"),
                            "{path}:7 and {path}:8", "overlap"),
    "leaves_box_csv": Bad("out.csv", csv_rows(GOOD[0], GOOD[1], "9.75,5.0,0.5"), "{path}:8:", "leaves the box"),
    "leaves_box_json": Bad("out.json", json_items(disc(1, 1, 0.5), disc(5, -0.25, 0.5)),
                           "{path}: inclusions[1]", "leaves the box"),
    "leaves_box_option": Bad("out_option.csv", "x,y,r\n1,1,0.5\n\n3,3,0.5\n", "{path}:4:", "leaves the box",
                             box="0,0,3.25,10"),
    "box_x1_below_x0_csv": Bad("box_x.csv", CSV_HEAD.replace("0,0,10,10", "10,0,0,10") + GOOD[0] + "\n",
                               "{path}:3:", "x1 > x0"),
    "box_x1_equal_x0_json": Bad("box_x.json", json_items(disc(1, 1, 0.5), box=((2, 0), (2, 10))),
                                "{path}: domain.box", "x1 > x0"),
    "box_y1_below_y0_json": Bad("box_y.json", json_items(disc(1, 1, 0.5), box=((0, 10), (10, 0))),
                                "{path}: domain.box", "y1 > y0"),
    "box_y1_equal_y0_csv": Bad("box_y.csv", CSV_HEAD.replace("0,0,10,10", "0,3,10,3") + GOOD[0] + "\n",
                               "{path}:3:", "y1 > y0"),
    "box_y1_below_y0_option": Bad("box_option.csv", "x,y,r\n1,1,0.5\n", "--box", "y1 > y0", box="0,2,10,1"),
    "box_malformed_csv": Bad("box_bad.csv", CSV_HEAD.replace("0,0,10,10", "0,0,ten,10") + GOOD[0] + "\n",
                             "{path}:3:", "four numbers"),
    "box_nan_json": Bad("box_nan.json", json_items(disc(1, 1, 0.5), box=((0, 0), (float("nan"), 10))),
                        "{path}: domain.box[1][0]", "not a finite number"),
    # misspelt or misplaced names: each would otherwise silently change what the file means
    # (the hull instead of the box, the default material), so each is refused by name and place
    "misspelt_domain_json": Bad("domian.json", json_items(disc(1, 1, 0.5)).replace('"domain"', '"domian"'),
                                "{path}: top level", "unknown key 'domian' (did you mean 'domain'?)"),
    "misspelt_inclusions_json": Bad("inclusion.json", json_items(disc(1, 1, 0.5)).replace('"inclusions"',
                                                                                          '"inclusion"'),
                                    "{path}: top level", "unknown key 'inclusion' (did you mean 'inclusions'?)"),
    "misspelt_box_json": Bad("bbox.json", json_items(disc(1, 1, 0.5)).replace('"box"', '"bbox"'),
                             "{path}: domain", "unknown key 'bbox' (did you mean 'box'?)"),
    "misspelt_material_json": Bad("materail.json", json_items(disc(1, 1, 0.5), disc(3, 1, 0.5, materail="glass")),
                                  "{path}: inclusions[1]",
                                  "unknown key 'materail' for a disc (did you mean 'material'?)"),
    "misspelt_radius_json": Bad("radus.json", json_items({"center": [1, 1], "radus": 0.5}),
                                "{path}: inclusions[0]", "unknown key 'radus' for a disc (did you mean 'radius'?)"),
    "misspelt_shape_json": Bad("disk.json", json_items({"shape": "disk", "center": [1, 1], "radius": 0.5}),
                               "{path}: inclusions[0]", "unknown shape 'disk' (did you mean 'disc'?)"),
    "unknown_key_json": Bad("colour.json", json_items(disc(1, 1, 0.5, colour="red")), "{path}: inclusions[0]",
                            "unknown key 'colour' for a disc (known: shape, material, center, centre, radius)"),
    "center_and_centre_json": Bad("centres.json", json_items({**disc(1, 1, 0.5), "centre": [2, 2]}),
                                  "{path}: inclusions[0]", "not both"),
    "misspelt_box_directive_csv": Bad("bbox.csv", CSV_HEAD.replace("# box:", "# bbox:") + GOOD[0] + "\n",
                                      "{path}:3:", "unknown directive 'bbox' (did you mean 'box'?)"),
    "capitalised_box_directive_csv": Bad("Box.csv", CSV_HEAD.replace("# box:", "# Box:") + GOOD[0] + "\n",
                                         "{path}:3:", "unknown directive 'Box' (did you mean 'box'?)"),
    "box_directive_after_the_header_csv": Bad("late_box.csv", "x,y,r\n1,1,0.5\n# box: 0,0,10,10\n3,1,0.5\n",
                                              "{path}:3:", "must come before the header row (line 1)"),
    "second_box_directive_csv": Bad("two_boxes.csv", "# box: 0,0,10,10\n# box: 0,0,20,20\nx,y,r\n1,1,0.5\n",
                                    "{path}:2:", "a second '# box:' directive (the first is {path}:1)"),
    "misspelt_material_column_csv": Bad("materail.csv", "# c\nx,y,r,materail\n1,1,0.5,glass\n", "{path}:2:",
                                        "unknown column 'materail' (did you mean 'material'?)"),
    "misspelt_radius_column_csv": Bad("rr.csv", "# c\nx,y,rr\n1,1,0.5\n", "{path}:2:",
                                      "unknown column 'rr' (did you mean 'r'?)"),
}


def write_bad(tmp_path, name: str):
    """Write the bad input ``name``; return (path, Bad) with ``where``/``what`` filled in."""
    bad = BAD_INPUTS[name]
    path = tmp_path / bad.filename
    if bad.content is not None:
        path.write_text(bad.content, encoding="utf-8")
    return path, Bad(bad.filename, bad.content, bad.where.format(path=path), bad.what.format(path=path), bad.box)


def refusal(tmp_path, name: str) -> str:
    """Read and validate the bad input as the CLI does; return the message, checked."""
    path, bad = write_bad(tmp_path, name)
    box = parse_box(bad.box, "--box") if bad.box else None
    with pytest.raises(InputError) as err:
        load_inclusions(str(path), box)
    message = str(err.value)
    assert err.value.exit_code == EXIT_BAD_INPUT
    assert bad.where in message, message
    assert bad.what in message, message
    assert "\n" not in message
    return message


def test_bad_inputs_are_all_distinct_files():
    # the table is shared with test_cli.py: one file per case in one directory
    assert len({b.filename for b in BAD_INPUTS.values()}) == len(BAD_INPUTS)


def test_missing_file(tmp_path):
    refusal(tmp_path, "missing_file")


def test_empty_file(tmp_path):
    refusal(tmp_path, "empty_file")


def test_blank_file(tmp_path):
    refusal(tmp_path, "blank_file")


def test_comments_only_csv(tmp_path):
    refusal(tmp_path, "comments_only_csv")


def test_header_only_csv(tmp_path, recwarn):
    refusal(tmp_path, "header_only_csv")
    assert not [w for w in recwarn if issubclass(w.category, UserWarning)]  # numpy's "no data" stays quiet


def test_broken_json(tmp_path):
    refusal(tmp_path, "broken_json")


def test_json_without_inclusions(tmp_path):
    refusal(tmp_path, "json_without_inclusions")


def test_unknown_shape(tmp_path):
    refusal(tmp_path, "unknown_shape")


def test_unknown_column(tmp_path):
    refusal(tmp_path, "unknown_column")


def test_header_without_radius(tmp_path):
    refusal(tmp_path, "header_without_radius")


def test_malformed_number_csv(tmp_path):
    refusal(tmp_path, "malformed_number_csv")


def test_malformed_number_csv_python_syntax(tmp_path):
    refusal(tmp_path, "malformed_number_csv_python_syntax")


def test_malformed_number_json(tmp_path):
    refusal(tmp_path, "malformed_number_json")


def test_boolean_number_json(tmp_path):
    refusal(tmp_path, "boolean_number_json")


def test_huge_integer_json(tmp_path):
    refusal(tmp_path, "huge_integer_json")


def test_too_many_columns(tmp_path):
    refusal(tmp_path, "too_many_columns")


def test_too_few_columns(tmp_path):
    refusal(tmp_path, "too_few_columns")


def test_missing_material_field(tmp_path):
    refusal(tmp_path, "missing_material_field")


def test_empty_material_csv(tmp_path):
    refusal(tmp_path, "empty_material_csv")


def test_empty_material_json(tmp_path):
    refusal(tmp_path, "empty_material_json")


def test_nan_csv(tmp_path):
    refusal(tmp_path, "nan_csv")


def test_inf_csv(tmp_path):
    refusal(tmp_path, "inf_csv")


def test_overflow_to_inf_csv(tmp_path):
    refusal(tmp_path, "overflow_to_inf_csv")


def test_nan_json(tmp_path):
    refusal(tmp_path, "nan_json")


def test_inf_json(tmp_path):
    refusal(tmp_path, "inf_json")


def test_radius_zero_csv(tmp_path):
    refusal(tmp_path, "radius_zero_csv")


def test_radius_negative_csv(tmp_path):
    refusal(tmp_path, "radius_negative_csv")


def test_radius_zero_json(tmp_path):
    refusal(tmp_path, "radius_zero_json")


def test_radius_negative_json(tmp_path):
    refusal(tmp_path, "radius_negative_json")


def test_overlap_csv(tmp_path):
    refusal(tmp_path, "overlap_csv")


def test_overlap_json(tmp_path):
    refusal(tmp_path, "overlap_json")


def test_coincident_discs(tmp_path):
    refusal(tmp_path, "coincident_discs")


def test_leaves_box_csv(tmp_path):
    refusal(tmp_path, "leaves_box_csv")


def test_leaves_box_json(tmp_path):
    refusal(tmp_path, "leaves_box_json")


def test_leaves_box_option(tmp_path):
    # the file has no box: only --box makes the disc on line 4 leave it
    path, _ = write_bad(tmp_path, "leaves_box_option")
    validate(read_inclusions(str(path)))
    refusal(tmp_path, "leaves_box_option")


def test_box_x1_below_x0_csv(tmp_path):
    refusal(tmp_path, "box_x1_below_x0_csv")


def test_box_x1_equal_x0_json(tmp_path):
    refusal(tmp_path, "box_x1_equal_x0_json")


def test_box_y1_below_y0_json(tmp_path):
    refusal(tmp_path, "box_y1_below_y0_json")


def test_box_y1_equal_y0_csv(tmp_path):
    refusal(tmp_path, "box_y1_equal_y0_csv")


def test_box_y1_below_y0_option(tmp_path):
    refusal(tmp_path, "box_y1_below_y0_option")


def test_box_malformed_csv(tmp_path):
    refusal(tmp_path, "box_malformed_csv")


def test_box_nan_json(tmp_path):
    refusal(tmp_path, "box_nan_json")


def test_unreadable_file(tmp_path, monkeypatch):
    # (the tests may run as root, where chmod 000 does not stop a read)
    path = tmp_path / "locked.csv"
    path.write_text("x,y,r\n1,1,0.5\n")

    def denied(self):
        raise PermissionError(13, "Permission denied", str(self))

    monkeypatch.setattr(type(path), "read_bytes", denied)
    with pytest.raises(InputError, match="locked.csv: cannot read the file .*Permission denied"):
        read_inclusions(str(path))



def test_misspelt_domain_json(tmp_path):
    refusal(tmp_path, "misspelt_domain_json")


def test_misspelt_inclusions_json(tmp_path):
    refusal(tmp_path, "misspelt_inclusions_json")


def test_misspelt_box_json(tmp_path):
    refusal(tmp_path, "misspelt_box_json")


def test_misspelt_material_json(tmp_path):
    refusal(tmp_path, "misspelt_material_json")


def test_misspelt_radius_json(tmp_path):
    refusal(tmp_path, "misspelt_radius_json")


def test_misspelt_shape_json(tmp_path):
    refusal(tmp_path, "misspelt_shape_json")


def test_unknown_key_json(tmp_path):
    refusal(tmp_path, "unknown_key_json")


def test_center_and_centre_json(tmp_path):
    refusal(tmp_path, "center_and_centre_json")


def test_misspelt_box_directive_csv(tmp_path):
    refusal(tmp_path, "misspelt_box_directive_csv")


def test_capitalised_box_directive_csv(tmp_path):
    refusal(tmp_path, "capitalised_box_directive_csv")


def test_box_directive_after_the_header_csv(tmp_path):
    refusal(tmp_path, "box_directive_after_the_header_csv")


def test_second_box_directive_csv(tmp_path):
    refusal(tmp_path, "second_box_directive_csv")


def test_misspelt_material_column_csv(tmp_path):
    refusal(tmp_path, "misspelt_material_column_csv")


def test_misspelt_radius_column_csv(tmp_path):
    refusal(tmp_path, "misspelt_radius_column_csv")


def test_other_comments_stay_comments_and_metadata_is_free(tmp_path):
    """What stays allowed: comments of any other form (also 'NAME:' far from a directive, and after
    the header), comments after data on a line, and JSON's free-form "metadata" of any shape."""
    csv = tmp_path / "ok.csv"
    csv.write_text("# source: micrograph 12\n#   note: the box follows\n# box: 0,0,10,10\nx,y,r\n"
                   "# operator: A. N. Other\n1,1,0.5  # box: not a directive here\n3,1,0.5\n# todo: more\n")
    inc = read_inclusions(str(csv))
    assert inc.box == Box(0, 0, 10, 10) and len(inc) == 2
    doc = json.loads(json_items(disc(1, 1, 0.5)))
    for meta in ({"micrograph": 12, "operator": "A. N. Other"}, [1, "two"], "free text", None):
        path = tmp_path / "ok.json"
        path.write_text(json.dumps({"metadata": meta, **doc}))
        inc = read_inclusions(str(path))
        assert inc.box == Box(0, 0, 10, 10) and len(inc) == 1


def test_the_same_words_in_both_formats(tmp_path):
    """A misspelt box and material read the same in CSV and JSON: 'did you mean' the same name."""
    pairs = [("misspelt_box_directive_csv", "misspelt_box_json"),
             ("misspelt_material_column_csv", "misspelt_material_json")]
    for csv_name, json_name in pairs:
        a, b = refusal(tmp_path, csv_name), refusal(tmp_path, json_name)
        hint = re.compile(r"\(did you mean '(\w+)'\?\)")
        assert hint.search(a)[1] == hint.search(b)[1]


def test_a_new_shape_or_domain_option_adds_its_names_in_one_place(tmp_path, monkeypatch):
    """The tables are the whole truth: a key added to a shape's table is read, and the
    misspelling of it refused, with no other change."""
    from gdmesh.inclusions import readers

    def ball(item, where):
        return readers._point(item["center"], where), readers._number(item["r"], where)

    monkeypatch.setitem(readers.SHAPES, "ball", readers.JsonShape(ball, ("center", "r")))
    path = tmp_path / "ball.json"
    path.write_text(json_items({"shape": "ball", "center": [1, 1], "r": 0.5}))
    assert read_inclusions(str(path)).radii.tolist() == [0.5]
    path.write_text(json_items({"shape": "ball", "center": [1, 1], "r": 0.5, "radius": 0.5}))
    with pytest.raises(InputError, match="unknown key 'radius' for a ball"):
        read_inclusions(str(path))
    monkeypatch.setitem(readers.CSV_DIRECTIVES, "periodic", lambda text, where: text)
    csv = tmp_path / "p.csv"
    csv.write_text("# periodc: x\nx,y,r\n1,1,0.5\n")
    with pytest.raises(InputError, match="did you mean 'periodic'"):
        read_inclusions(str(csv))

def test_good_files_around_the_bad_ones_are_accepted(tmp_path):
    # the bad files differ from these only in the bad spot: the checks do not refuse good input
    (tmp_path / "good.csv").write_text(csv_rows(*GOOD))
    (tmp_path / "good.json").write_text(json_items(*(disc(1 + 2 * k, 1, 0.5) for k in range(4))))
    for name in ("good.csv", "good.json"):
        inc = read_inclusions(str(tmp_path / name))
        check = validate(inc)
        assert len(inc) == 4 and inc.box == Box(0, 0, 10, 10)
        assert check.touching_pairs.shape == (0, 2) and check.touching_box.size == 0


def test_overlap_message_names_the_worst_pair_whatever_the_order():
    # several overlaps: the deepest is reported, with the pair in index order
    c = np.array([[0.0, 0.0], [10.0, 0.0], [0.9, 0.0], [10.5, 0.0]])
    inc = InclusionSet.discs(c, np.full(4, 0.5), source="f.json")
    with pytest.raises(InputError, match=r"inclusions 1 and 3 overlap by 0\.5\b"):
        validate(inc)


# ---------------------------------------------------------------- close_pairs


def brute_gaps(c, r):
    d = np.hypot(*(c[:, None, :] - c[None, :, :]).transpose(2, 0, 1))
    return d - r[:, None] - r[None, :]


@pytest.mark.parametrize("seed", range(4))
def test_close_pairs_matches_brute_force_radii_100_to_1(seed):
    rng = np.random.default_rng(seed)
    n = 400
    r = 0.001 * 100 ** rng.random(n)  # log-uniform in [0.001, 0.1]: 100:1, seven factor-2 classes
    r[:2] = 0.001, 0.1
    c = rng.random((n, 2))
    gaps = brute_gaps(c, r)
    iu = np.triu_indices(n, 1)
    for max_gap in (-0.05, 0.0, 0.003, 0.02, 0.15):
        pairs, g = close_pairs(c, r, max_gap)
        want = np.flatnonzero(gaps[iu] <= max_gap)
        want_pairs = np.column_stack([iu[0][want], iu[1][want]])  # lexicographic already
        assert len(want) > 0, max_gap  # the case exercises something
        np.testing.assert_array_equal(pairs, want_pairs)
        np.testing.assert_allclose(g, gaps[iu][want], rtol=0, atol=1e-15)


def test_close_pairs_across_radius_classes_at_the_reach():
    # a tiny disc just within max_gap of a large one, and one just outside
    c = np.array([[0.0, 0.0], [1.0 + 0.01 + 0.05, 0.0], [0.0, -(1.0 + 0.01 + 0.0501)]])
    r = np.array([1.0, 0.01, 0.01])
    pairs, g = close_pairs(c, r, 0.05 + 1e-12)
    assert pairs.tolist() == [[0, 1]]
    assert g[0] == pytest.approx(0.05, abs=1e-12)


def test_close_pairs_small_inputs():
    for n in (0, 1):
        pairs, g = close_pairs(np.zeros((n, 2)), np.ones(n), 1.0)
        assert pairs.shape == (0, 2) and g.shape == (0,)
    pairs, g = close_pairs(np.array([[0.0, 0.0], [3.0, 4.0]]), np.array([1.0, 2.0]), 2.0)
    assert pairs.tolist() == [[0, 1]] and g.tolist() == [2.0]
    pairs, _ = close_pairs(np.array([[0.0, 0.0], [3.0, 4.0]]), np.array([1.0, 2.0]), 1.999)
    assert pairs.shape == (0, 2)


# ---------------------------------------------------------------- tolerances


def pair(rel_overlap: float, offset=0.0, scale=1.0, direction=(0.6, 0.8)):
    """Two discs (r 0.3 and 0.5, times scale) whose centre distance is
    (r1 + r2) (1 - rel_overlap), along ``direction``, shifted by ``offset``."""
    r = np.array([0.3, 0.5]) * scale
    d = r.sum() * (1 - rel_overlap)
    c = np.array([[0.0, 0.0], [d * direction[0], d * direction[1]]]) + offset
    return InclusionSet.discs(c, r, source="pair.csv")


@pytest.mark.parametrize("offset,scale", [(0.0, 1.0), (1e5, 1.0), (0.0, 1e-3), (-1e5, 1e-3)],
                         ids=["unit", "offset_1e5", "scaled_1e-3", "offset_and_scaled"])
def test_touching_and_overlap_thresholds(offset, scale):
    for rel in (0.0, 1e-12, -1e-12):  # exactly touching, 1e-12 overlap, 1e-12 apart: all "touching"
        check = validate(pair(rel, offset, scale))
        assert check.touching_pairs.tolist() == [[0, 1]], rel
    check = validate(pair(-1e-6, offset, scale))  # 1e-6 apart: fine and not touching
    assert check.touching_pairs.shape == (0, 2)
    with pytest.raises(InputError, match="inclusions 0 and 1 overlap"):
        validate(pair(1e-6, offset, scale))


def test_exact_contact_on_a_345_diagonal():
    # gap exactly 0 in floating point: centre distance 5 = 2 + 3
    inc = InclusionSet.discs(np.array([[1.0, 1.0], [4.0, 5.0]]), np.array([2.0, 3.0]))
    assert validate(inc).touching_pairs.tolist() == [[0, 1]]


def lattice(offset: float, scale: float, gap: float):
    """A 6 x 6 lattice of unit-radius-times-scale discs; neighbours touch (gap 0)
    along rows and are ``gap`` apart along columns; box 0.5 r outside."""
    r = scale
    i, j = np.meshgrid(np.arange(6.0), np.arange(6.0), indexing="ij")
    c = np.column_stack([(2 * r * i).ravel(), ((2 * r + gap * scale) * j).ravel()]) + offset
    lo, hi = c.min(axis=0) - 1.5 * r, c.max(axis=0) + 1.5 * r
    return InclusionSet.discs(c, np.full(36, r), box=Box(lo[0], lo[1], hi[0], hi[1]))


@pytest.mark.parametrize("offset,scale", [(0.0, 1.0), (1e5, 1.0), (0.0, 1e-3), (1e5, 1e-3)])
def test_lattice_validates_the_same_when_moved_or_scaled(offset, scale):
    ref = validate(lattice(0.0, 1.0, 1e-3))
    assert len(ref.touching_pairs) == 6 * 5  # along the rows only
    check = validate(lattice(offset, scale, 1e-3))
    np.testing.assert_array_equal(check.touching_pairs, ref.touching_pairs)
    # a relative overlap of 1e-6 along the columns is refused at every position and scale
    bad = lattice(offset, scale, -2e-6)
    with pytest.raises(InputError, match="overlap"):
        validate(bad)


@pytest.mark.parametrize("offset,scale", [(0.0, 1.0), (1e5, 1.0), (0.0, 1e-3)])
def test_box_contact_and_leaving(offset, scale):
    box = Box(offset, offset, offset + 10 * scale, offset + 10 * scale)
    r = np.array([1.0, 1.0]) * scale
    on_side = np.array([[1.0, 5.0], [5.0, 5.0]]) * scale + offset  # disc 0 touches the left side
    check = validate(InclusionSet.discs(on_side, r, box=box))
    assert check.touching_box.tolist() == [0]
    inside = on_side + [1e-6 * scale, 0.0]
    assert validate(InclusionSet.discs(inside, r, box=box)).touching_box.size == 0
    with pytest.raises(InputError, match="inclusion 0: the disc .* leaves the box"):
        validate(InclusionSet.discs(on_side - [1e-6 * scale, 0.0], r, box=box))


def test_touching_pairs_against_brute_force_on_a_packed_set():
    # equal discs on a dyadic square grid: every grid neighbour touches exactly, diagonals do not
    n = 7
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    c = np.column_stack([i.ravel(), j.ravel()]) * 0.25
    r = np.full(n * n, 0.125)
    check = validate(InclusionSet.discs(c, r, box=Box(-0.125, -0.125, 1.625, 1.625)))
    g = brute_gaps(c, r)
    want = np.argwhere(np.triu(np.abs(g) <= 1e-12, 1))
    assert len(want) == 2 * n * (n - 1)
    np.testing.assert_array_equal(check.touching_pairs, want)
    assert len(check.touching_box) == 4 * (n - 1)


@pytest.mark.parametrize("layout", ["uniform", "a dense cluster", "wide radii", "collinear"])
def test_close_pairs_grid_path_equals_the_kd_trees(layout, monkeypatch):
    """close_pairs answers most discs from a bucket grid (the rest, or everyone when many
    search squares are full, from KD-trees): the same pairs and gaps as the KD-trees alone."""
    import sys

    validate_module = sys.modules["gdmesh.inclusions.validate"]
    rng = np.random.default_rng(5)
    n = 12000
    c = rng.random((n, 2)) * 100
    r = rng.uniform(0.1, 0.5, n)
    if layout == "a dense cluster":  # (overlapping) their squares are full: the KD path for those only
        c[:70] = 30 + rng.random((70, 2)) * 0.01
    if layout == "wide radii":
        r = np.exp(rng.uniform(np.log(0.01), np.log(3), n))
    if layout == "collinear":
        c[:, 1] = 1.0
        r = rng.uniform(0.001, 0.003, n)  # below the cell size (100 / n): the grid answers
    g = validate_module.bucket_grid(c)
    full = np.count_nonzero(validate_module._window_counts(c, r + r.max() + 0.05, g) > 64)
    # the path each layout takes: the grid, the grid and the KD-trees, or the KD-trees alone
    expect = {"uniform": full == 0, "collinear": full == 0, "a dense cluster": 0 < full <= n // 100,
              "wide radii": full > n // 100}
    assert expect[layout]
    for max_gap in (1e-9, 0.05, -0.02):
        grid = close_pairs(c, r, max_gap)
        monkeypatch.setattr(validate_module, "GRID_LIMIT", -1)  # every square is full: KD-trees only
        kd = close_pairs(c, r, max_gap)
        monkeypatch.undo()
        assert len(grid[0]) > 0 or max_gap < 0
        assert np.array_equal(grid[0], kd[0]) and np.array_equal(grid[1], kd[1])
    # an infinite gap: every pair (a square that is not finite is not answered from the grid)
    assert len(close_pairs(c[:50], r[:50], np.inf)[0]) == 50 * 49 // 2
    # and against brute force on the first 600
    m = 600
    d = np.linalg.norm(c[:m, None] - c[None, :m], axis=2) - r[:m, None] - r[None, :m]
    i, j = np.nonzero(np.triu(d <= 0.05, 1))
    assert np.array_equal(close_pairs(c[:m], r[:m], 0.05)[0], np.stack([i, j], 1))
