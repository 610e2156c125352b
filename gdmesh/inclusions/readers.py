"""Readers for inclusion files (CSV and JSON) into one InclusionSet.

Both readers fill the same arrays; every name a file may use lives in one table
per format (CSV: CSV_SHAPES, CSV_OPTIONAL, CSV_DIRECTIVES; JSON: SHAPES,
JSON_ITEM_KEYS, JSON_DOMAIN, JSON_TOP_KEYS), so a new shape or domain option
touches only those tables, and any other name is refused by name and place,
with the nearest known one ("did you mean 'box'?"): a misspelt key must never
silently change what a file means.
Valid input takes a fast path (a CSV of plain numbers: a compiled scan,
plain_csv.py; else np.loadtxt, or json); when it fails, a slow line-by-line
pass finds the exact place to name in the message.
"""

from __future__ import annotations

import difflib
import io
import json
import math
import re
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gdmesh.errors import InputError
from gdmesh.inclusions.model import DEFAULT_MATERIAL, Box, InclusionSet, material_index
from gdmesh.inclusions.plain_csv import plain_rows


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


def _json_box(value, where: str) -> Box:
    """[[x0, y0], [x1, y1]] -> Box."""
    if not (isinstance(value, list) and len(value) == 2):
        raise InputError(f"{where}: expected [[x0, y0], [x1, y1]]")
    lo, hi = _point(value[0], f"{where}[0]"), _point(value[1], f"{where}[1]")
    return Box(lo[0], lo[1], hi[0], hi[1])


def _disc_from_json(item: dict, where: str):
    """A JSON disc item -> (centre (2,), radius)."""
    centre = item.get("center")
    if centre is None:
        centre = item.get("centre")
    elif "centre" in item:
        raise InputError(f"{where}: give one of \"center\" and \"centre\", not both")
    if centre is None:
        raise InputError(f"{where}: a disc needs \"center\": [x, y]")
    if "radius" not in item:
        raise InputError(f"{where}: a disc needs \"radius\"")
    return _point(centre, f"{where}.center"), _number(item["radius"], f"{where}.radius")


@dataclass(frozen=True)
class JsonShape:
    """A JSON shape: the parser of one item (-> centre, radius) and the keys it reads."""

    parse: callable
    keys: tuple[str, ...]


# ---------------------------------------------------------------- the names each format knows

# CSV: the numeric columns of each shape, the optional columns, and the directives
# ("# NAME: value" comments before the header row) with the parsers of their values
CSV_SHAPES = {"disc": ("x", "y", "r")}
CSV_OPTIONAL = ("material",)
CSV_DIRECTIVES = {"box": parse_box}

# JSON: shape name -> JsonShape; the keys every item may have besides its shape's; the
# domain's options (the same as the CSV directives) with their parsers; the top level
SHAPES = {"disc": JsonShape(_disc_from_json, ("center", "centre", "radius"))}
JSON_ITEM_KEYS = ("shape", "material")
JSON_DOMAIN = {"box": _json_box}
FREE_FORM_KEY = "metadata"  # the user's own data, any JSON value, never read (JSON has no comments)
JSON_TOP_KEYS = ("inclusions", "domain", FREE_FORM_KEY)


def unknown_name(what: str, name: str, known, context: str = "") -> str:
    """"unknown key 'domian' (did you mean 'domain'?)": the nearest known name if one is close
    (difflib's ratio >= 0.6, letter case aside), else the list of the known ones. The same
    words in both formats: column, directive (CSV), key (JSON), shape."""
    known = list(known)
    lower = {k.lower(): k for k in known}
    close = difflib.get_close_matches(name.lower(), list(lower), n=1, cutoff=0.6)
    hint = f"did you mean {lower[close[0]]!r}?" if close else f"known: {', '.join(known)}"
    return f"unknown {what} {name!r}{context} ({hint})"


def _close_to(name: str, known) -> bool:
    lower = [k.lower() for k in known]
    return bool(difflib.get_close_matches(name.lower(), lower, n=1, cutoff=0.6))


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


DIRECTIVE = re.compile(r"#[ \t]*([A-Za-z][\w-]*)[ \t]*:(.*)")  # "# NAME: value" (where a line starts)
BLANKISH = re.compile(r"^[^\S\n]+(?=#|$)", re.MULTILINE)  # the spaces of a blank line or before a comment


def _read_csv(text: str, source: str, ascii_bytes: bytes | None = None) -> InclusionSet:
    """``ascii_bytes``: the file's bytes if they are its text (ASCII), for the compiled fast path."""
    rows = _data_lines(text)
    header_line, header = next(rows, (None, None))
    if header is None:
        _csv_directives(text, source, None)  # (a misspelt directive is the better message)
        raise InputError(f"{source}: no header row (only comments and blank lines)")
    directives = _csv_directives(text, source, header_line)
    box, box_where = directives.get("box", (None, None))
    columns = [h.lower() for h in header]
    shape = next((s for s, cols in CSV_SHAPES.items() if set(cols) <= set(columns)), None)
    known = set(CSV_OPTIONAL).union(*CSV_SHAPES.values()) if shape is None else \
        set(CSV_SHAPES[shape]) | set(CSV_OPTIONAL)
    for name, original in zip(columns, header):
        if name not in known:
            raise InputError(f"{source}:{header_line}: " + unknown_name("column", original, sorted(known)))
    if shape is None:
        wanted = " or ".join(",".join(c) for c in CSV_SHAPES.values())
        raise InputError(f"{source}:{header_line}: the header must name the columns {wanted} "
                         f"(got {','.join(header)})")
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


def _csv_directives(text: str, source: str, header_line: int | None) -> dict:
    """name -> (value, "file:line") of the directives ("# box: x0,y0,x1,y1") before the header row.

    A comment "# NAME: ..." on a line of its own is a directive if NAME is a known one (it
    must then come before the header, once), refused if NAME is close to one (# bbox:,
    # Box:), and otherwise a comment like any other (# source: micrograph 12). Only the
    comments are looked at (no split of the lines: 10^6 rows without one cost 5 ms).
    """
    found, line, counted = {}, 1, 0
    for at in _hashes(text):
        match = DIRECTIVE.match(text, at)
        start = text.rfind("\n", 0, at) + 1
        if match is None or text[start:at].strip():  # (a comment after data on the line: not a directive)
            continue
        line += text.count("\n", counted, at)
        counted = at
        name, where = match.group(1), f"{source}:{line}"
        if name not in CSV_DIRECTIVES:
            if _close_to(name, CSV_DIRECTIVES):
                raise InputError(f"{where}: " + unknown_name("directive", name, CSV_DIRECTIVES)
                                 + "; a plain comment has no ':' after its first word")
            continue
        if header_line is not None and line > header_line:
            raise InputError(f"{where}: the directive '# {name}:' must come before the header row "
                             f"(line {header_line})")
        if name in found:
            raise InputError(f"{where}: a second '# {name}:' directive (the first is {found[name][1]})")
        found[name] = (CSV_DIRECTIVES[name](match.group(2).strip(), where), where)
    return found


def _hashes(text: str):
    """The places of every '#' (str.find: 20 times faster than a regular expression's scan)."""
    at = text.find("#")
    while at >= 0:
        yield at
        at = text.find("#", at + 1)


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
    if isinstance(doc, dict):
        _known_keys(doc, JSON_TOP_KEYS, f"{source}: top level")
    if not isinstance(doc, dict) or not isinstance(doc.get("inclusions"), list):
        raise InputError(f"{source}: expected an object with a list \"inclusions\"")
    domain = doc.get("domain")
    domain = {} if domain is None else domain
    if not isinstance(domain, dict):
        raise InputError(f"{source}: domain: expected an object like {{\"box\": [[x0, y0], [x1, y1]]}}")
    _known_keys(domain, JSON_DOMAIN, f"{source}: domain")
    options = {name: parse(domain[name], f"{source}: domain.{name}") for name, parse in JSON_DOMAIN.items()
               if name in domain}
    items = doc["inclusions"]
    if not items:
        raise InputError(f"{source}: \"inclusions\" is empty")
    centres = np.empty((len(items), 2))
    radii = np.empty(len(items))
    materials = []
    known = {name: (shape.parse, frozenset(JSON_ITEM_KEYS + shape.keys)) for name, shape in SHAPES.items()}
    for k, item in enumerate(items):
        where = f"{source}: inclusions[{k}]"
        if not isinstance(item, dict):
            raise InputError(f"{where}: expected an object, got {type(item).__name__}")
        shape = item.get("shape", "disc")
        parse, keys = known.get(shape, (None, None)) if isinstance(shape, str) else (None, None)
        if parse is None:
            raise InputError(f"{where}: " + unknown_name("shape", str(shape), SHAPES))
        if not keys.issuperset(item):
            _known_keys(item, JSON_ITEM_KEYS + SHAPES[shape].keys, where, f" for a {shape}")
        centres[k], radii[k] = parse(item, where)
        material = item.get("material", DEFAULT_MATERIAL)
        if not isinstance(material, str) or not material:
            raise InputError(f"{where}.material: expected a non-empty string")
        materials.append(material)
    names, ids = material_index(materials)
    return InclusionSet(centres, radii, ids, names, options.get("box"), source,
                        lambda i: f"{source}: inclusions[{i}]", f"{source}: domain.box")


def _known_keys(obj: dict, known, where: str, context: str = "") -> None:
    """Refuse the first key of ``obj`` not in ``known``, by name, with the nearest known one."""
    for key in obj:
        if key not in known:
            raise InputError(f"{where}: " + unknown_name("key", key, known, context))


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
