"""Writers for inclusion sets (CSV and JSON), the inverse of the readers.

Floats are written with repr() so that reading back gives the same bits, and
the same set always gives the same bytes.
"""

from __future__ import annotations

import json
from pathlib import Path

from gdmesh.inclusions.model import InclusionSet
from gdmesh.io.atomic import atomic_output


def inclusions_to_csv(inc: InclusionSet) -> str:
    with_material = inc.material_names != ("inclusion",)
    lines = ["x,y,r,material" if with_material else "x,y,r"]
    if inc.box is not None:
        b = inc.box
        lines.insert(0, f"# box: {b.x0!r},{b.y0!r},{b.x1!r},{b.y1!r}")
    xs, ys, rs = ([repr(t) for t in v.tolist()] for v in (inc.centres[:, 0], inc.centres[:, 1], inc.radii))
    if with_material:
        for name in inc.material_names:  # the reader would cut or strip these: refuse, never corrupt
            if "," in name or "#" in name or name != name.strip() or "\n" in name or "\r" in name:
                raise ValueError(f"material name {name!r} cannot be written to CSV "
                                 "(a ',', '#', line break or surrounding space): write JSON")
        names = inc.materials
        lines += [f"{x},{y},{r},{m}" for x, y, r, m in zip(xs, ys, rs, names)]
    else:
        lines += [f"{x},{y},{r}" for x, y, r in zip(xs, ys, rs)]
    return "\n".join(lines) + "\n"


def inclusions_to_json(inc: InclusionSet) -> str:
    """One inclusion per line: readable, and json's C encoder (indent= falls back to Python's,
    2x slower on 10^6 discs)."""
    names = inc.material_names
    items = [json.dumps({"shape": "disc", "center": [x, y], "radius": r, "material": names[m]})
             for (x, y), r, m in zip(inc.centres.tolist(), inc.radii.tolist(), inc.material_ids.tolist())]
    head = "{\n" + (f' "domain": {json.dumps({"box": inc.box.as_list()})},\n' if inc.box is not None else "")
    return head + ' "inclusions": [\n  ' + ",\n  ".join(items) + "\n ]\n}\n"


def write_inclusions(inc: InclusionSet, path: str, fmt: str | None = None) -> None:
    """Write atomically; the format comes from ``fmt`` or the suffix (stdout: CSV)."""
    fmt = (fmt or Path(path).suffix.lstrip(".") or "csv").lower()
    if fmt not in ("csv", "json"):
        raise ValueError(f"unknown inclusion format {fmt!r}")
    text = inclusions_to_json(inc) if fmt == "json" else inclusions_to_csv(inc)
    with atomic_output(path) as f:
        f.write(text.encode("utf-8"))
