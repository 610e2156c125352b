"""Readers for inclusion files (CSV and JSON) into one InclusionSet.

Both readers fill the same arrays; the per-shape knowledge lives in SHAPES
(JSON) and CSV_SHAPES (CSV columns), so a new shape touches only those tables.
Valid input takes a fast path (a CSV of plain numbers: a compiled scan,
plain_csv.py; else np.loadtxt, or json); when it fails, a slow line-by-line
pass finds the exact place to name in the message.
"""

from __future__ import annotations

import io
import json
import math
import re
import sys
import warnings
from pathlib import Path

import numpy as np

from gdmesh.errors import InputError
from gdmesh.inclusions.model import DEFAULT_MATERIAL, Box, InclusionSet, material_index
from gdmesh.inclusions.plain_csv import plain_rows

# CSV: the numeric columns of each shape, and the optional ones
CSV_SHAPES = {"disc": ("x", "y", "r")}
CSV_OPTIONAL = ("material",)


def _disc_from_json(item: dict, where: str):
    """A JSON disc item -> (centre (2,), radius)."""
    centre = item.get("center", item.get("centre"))
    if centre is None:
        raise InputError(f"{where}: a disc needs \"center\": [x, y]")
    if "radius" not in item:
        raise InputError(f"{where}: a disc needs \"radius\"")
    return _point(centre, f"{where}.center"), _number(item["radius"], f"{where}.radius")


# JSON: shape name -> parser of one item
SHAPES = {"disc": _disc_from_json}


def read_inclusions(path: str, fmt: str | None = None) -> InclusionSet:
    """Read an inclusion file; ``path`` "-" reads standard input.

    The format comes from ``fmt`` ("csv"/"json"), else the suffix, else (stdin)
    the first character. Raises InputError naming the place of any problem.
    Validation of the geometry (overlaps, box) is separate: see validate().
    """
    if path == "-":
        source, data = "<stdin>", sys.stdin.buffer.read()
    else:
        source = str(path)
        p = Path(path)
        if not p.exists():
            raise InputError(f"{source}: no such file")
        if p.is_dir():
            raise InputError(f"{source}: is a directory, not an inclusion file")
        try:
            data = p.read_bytes()
        except OSError as exc:
            raise InputError(f"{source}: cannot read the file ({exc.strerror or exc})") from None
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputError(f"{source}: not a UTF-8 text file ({exc.reason} at byte {exc.start})") from None
    if not text or text.isspace():  # (no stripped copy of a large file)
        raise InputError(f"{source}: the file is empty")
    fmt = (fmt or _format_of(source, text)).lower()
    if fmt == "json":
        return _read_json(text, source)
    if fmt == "csv":
        return _read_csv(text, source, data if len(data) == len(text) else None)
    raise InputError(f"{source}: unknown input format {fmt!r} (use .csv or .json)")


def _format_of(source: str, text: str) -> str:
    suffix = Path(source).suffix.lower().lstrip(".")
    if suffix in ("csv", "json"):
        return suffix
    return "json" if re.match(r"\s*[{\[]", text) else "csv"


# ---------------------------------------------------------------- CSV

def _data_lines(text: str):
    """(line number, fields) of every non-blank, non-comment line (lazily: the header
    is the first, and splitting 10^6 lines to find it took 0.1 s)."""
    start, number = 0, 0
    while start < len(text):
        end = text.find("\n", start)
        end = len(text) if end < 0 else end
        number += 1
        body = text[start:end].split("#", 1)[0].strip()
        start = end + 1
        if body:
            yield number, [f.strip() for f in body.split(",")]


BOX_COMMENT = re.compile(r"^\s*#\s*box\s*:\s*(.*)$", re.IGNORECASE)
BLANKISH = re.compile(r"^[^\S\n]+(?=#|$)", re.MULTILINE)  # the spaces of a blank line or before a comment


def _read_csv(text: str, source: str, ascii_bytes: bytes | None = None) -> InclusionSet:
    """``ascii_bytes``: the file's bytes if they are its text (ASCII), for the compiled fast path."""
    rows = _data_lines(text)
    header_line, header = next(rows, (None, None))
    if header is None:
        raise InputError(f"{source}: no header row (only comments and blank lines)")
    box, box_where = _csv_box(text, source, header_line)
    columns = [h.lower() for h in header]
    shape = next((s for s, cols in CSV_SHAPES.items() if set(cols) <= set(columns)), None)
    if shape is None:
        wanted = " or ".join(",".join(c) for c in CSV_SHAPES.values())
        raise InputError(f"{source}:{header_line}: the header must name the columns {wanted} "
                         f"(got {','.join(header)})")
    known = set(CSV_SHAPES[shape]) | set(CSV_OPTIONAL)
    for name in columns:
        if name not in known:
            raise InputError(f"{source}:{header_line}: unknown column {name!r} "
                             f"(known: {', '.join(sorted(known))})")
    if len(set(columns)) != len(columns):
        raise InputError(f"{source}:{header_line}: a column is named twice")
    numeric = [columns.index(c) for c in CSV_SHAPES[shape]]

    def locate(i: int) -> str:
        for k, (number, _) in enumerate(_data_lines(text)):
            if k == i + 1:  # row 0 is the header
                return f"{source}:{number}"
        return f"{source}: row {i + 1}"

    start = 0
    for _ in range(header_line):  # the body: everything after the header line
        start = text.find("\n", start) + 1 or len(text)
    values = None
    if ascii_bytes is not None and len(numeric) == len(columns):  # numbers only: the compiled scan
        values = plain_rows(ascii_bytes, start, len(columns))
    if values is not None:
        values, names = (values if numeric == sorted(numeric) else values[:, numeric]), None
    else:
        values, names = _read_rows(text, start, source, columns, numeric)
    if values.shape[0] == 0:
        raise InputError(f"{source}: no inclusions after the header")
    if names is not None and np.any(names == ""):
        raise InputError(f"{locate(int(np.flatnonzero(names == '')[0]))}: empty material name")
    ids_names = material_index(names) if names is not None else ((DEFAULT_MATERIAL,), np.zeros(len(values), np.int32))
    return InclusionSet(values[:, :2], values[:, 2], ids_names[1], ids_names[0], box, source, locate,
                        box_where)


def _read_rows(text: str, start: int, source: str, columns: list[str], numeric: list[int]):
    """The rows after text[:start] by np.loadtxt: (values (M, 3), material names or None)."""
    body = text[start:]
    try:
        return _parse_rows(body, columns, numeric)
    except (ValueError, IndexError) as exc:
        # np.loadtxt skips empty lines and lines starting with "#", but not a line of
        # spaces or an indented comment: empty those, and try once more
        cleaned = BLANKISH.sub("", body)
        try:
            if cleaned == body:
                raise exc
            return _parse_rows(cleaned, columns, numeric)
        except (ValueError, IndexError) as exc2:
            _locate_csv_error(text, source, columns, numeric)
            # the slow pass finds every error np.loadtxt can meet; this is only a safety net
            raise InputError(f"{source}: cannot read the rows ({exc2})") from None


def _parse_rows(body: str, columns: list[str], numeric: list[int]):
    """np.loadtxt's path: (values (M, 3), material names or None); ValueError if anything is off."""
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # "input contained no data": reported by the caller
        values = np.loadtxt(io.StringIO(body), delimiter=",", comments="#", usecols=numeric,
                            ndmin=2, dtype=np.float64, encoding=None)
        names = None
        if "material" in columns and values.shape[0]:
            names = np.loadtxt(io.StringIO(body), delimiter=",", comments="#",
                               usecols=[columns.index("material")], dtype=str, ndmin=1)
            names = np.char.strip(names)
        if values.shape[0]:
            _check_column_count(body, len(columns), values.shape[0])
    return values, names


def _csv_box(text: str, source: str, header_line: int) -> tuple[Box | None, str | None]:
    """A comment "# box: x0,y0,x1,y1" before the header gives the domain box
    (and the place that names it in messages)."""
    for number, line in enumerate(text.split("\n", header_line - 1)[: header_line - 1], start=1):
        match = BOX_COMMENT.match(line)
        if match:
            return parse_box(match.group(1), f"{source}:{number}"), f"{source}:{number}"
    return None, None


def parse_box(text: str, where: str) -> Box:
    """"X0,Y0,X1,Y1" -> Box (its validity is checked by validate_box)."""
    parts = [p.strip() for p in text.split(",")]
    if len(parts) != 4:
        raise InputError(f"{where}: a box is X0,Y0,X1,Y1 (four numbers), got {text!r}")
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise InputError(f"{where}: a box is X0,Y0,X1,Y1 (four numbers), got {text!r}") from None
    return Box(*values)


def _check_column_count(body: str, ncols: int, nrows: int):
    """np.loadtxt with usecols tolerates extra columns: count the separators too.

    Called after loadtxt succeeded on every column, so no row has fewer than
    ncols - 1 separators; then the total count is exact iff every row's is.
    """
    if "#" not in body:
        if body.count(",") != (ncols - 1) * nrows:
            raise ValueError("wrong column count")
        return
    counts = np.array([line.split("#", 1)[0].count(",") for line in body.splitlines()
                       if line.split("#", 1)[0].strip()])
    if np.any(counts != ncols - 1):
        raise ValueError("wrong column count")


def _locate_csv_error(text: str, source: str, columns: list[str], numeric: list[int]):
    rows = _data_lines(text)
    next(rows)  # header
    for number, fields in rows:
        if len(fields) != len(columns):
            raise InputError(f"{source}:{number}: expected {len(columns)} columns "
                             f"({','.join(columns)}), found {len(fields)}")
        for k in numeric:
            if not _is_number(fields[k]):
                raise InputError(f"{source}:{number}: column {columns[k]!r}: "
                                 f"{fields[k]!r} is not a number")


def _is_number(field: str) -> bool:
    """The float syntax np.loadtxt accepts (Python's float() also takes "1_0" and non-ASCII digits)."""
    if not field.isascii() or "_" in field:
        return False
    try:
        float(field)
    except ValueError:
        return False
    return True


# ---------------------------------------------------------------- JSON

def _read_json(text: str, source: str) -> InclusionSet:
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"{source}:{exc.lineno}:{exc.colno}: invalid JSON: {exc.msg}") from None
    except (ValueError, RecursionError) as exc:  # an integer of > 4300 digits; nesting too deep
        raise InputError(f"{source}: invalid JSON: {str(exc).split(';')[0]}") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("inclusions"), list):
        raise InputError(f"{source}: expected an object with a list \"inclusions\"")
    items = doc["inclusions"]
    if not items:
        raise InputError(f"{source}: \"inclusions\" is empty")
    centres = np.empty((len(items), 2))
    radii = np.empty(len(items))
    materials = []
    for k, item in enumerate(items):
        where = f"{source}: inclusions[{k}]"
        if not isinstance(item, dict):
            raise InputError(f"{where}: expected an object, got {type(item).__name__}")
        shape = item.get("shape", "disc")
        parse = SHAPES.get(shape) if isinstance(shape, str) else None
        if parse is None:
            raise InputError(f"{where}: unknown shape {shape!r} (known: {', '.join(SHAPES)})")
        centres[k], radii[k] = parse(item, where)
        material = item.get("material", DEFAULT_MATERIAL)
        if not isinstance(material, str) or not material:
            raise InputError(f"{where}.material: expected a non-empty string")
        materials.append(material)
    names, ids = material_index(materials)
    box = None
    domain = doc.get("domain")
    if domain is not None:
        if not isinstance(domain, dict):
            raise InputError(f"{source}: domain: expected an object like {{\"box\": [[x0, y0], [x1, y1]]}}")
        if "box" in domain:
            b = domain["box"]
            if not (isinstance(b, list) and len(b) == 2):
                raise InputError(f"{source}: domain.box: expected [[x0, y0], [x1, y1]]")
            lo, hi = _point(b[0], f"{source}: domain.box[0]"), _point(b[1], f"{source}: domain.box[1]")
            box = Box(lo[0], lo[1], hi[0], hi[1])
    return InclusionSet(centres, radii, ids, names, box, source, lambda i: f"{source}: inclusions[{i}]",
                        f"{source}: domain.box")


def _number(value, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputError(f"{where}: {value!r} is not a number")
    try:
        value = float(value)
    except OverflowError:  # a JSON integer beyond the float range
        raise InputError(f"{where}: an integer too large for a float") from None
    if not math.isfinite(value):
        raise InputError(f"{where}: {value} is not a finite number")
    return value


def _point(value, where: str):
    if not (isinstance(value, list) and len(value) == 2):
        raise InputError(f"{where}: expected [x, y], got {value!r}")
    return _number(value[0], f"{where}[0]"), _number(value[1], f"{where}[1]")
