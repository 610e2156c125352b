"""gdmesh info: what an inclusion file holds."""

from __future__ import annotations

import json
import math

import click
import numpy as np
from scipy.spatial import cKDTree

from gdmesh.cli.options import box_option, input_argument, input_format_option, load_inclusions, print_data
from gdmesh.geometry.frame import Frame
from gdmesh.geometry.hull import disc_hull
from gdmesh.inclusions import close_pairs


def smallest_gap(centres, radii):
    """(gap, i, j) of the closest pair of surfaces, exact; None for N < 2."""
    n = len(radii)
    if n < 2:
        return None
    k = min(n, 9)
    tree = cKDTree(centres)
    me = tree.indices  # queries in the tree's own order share cache lines: 2x faster than input order
    dist, idx = tree.query(centres[me], k=k, workers=-1)  # exact neighbours, whatever the threads
    gaps = dist - radii[idx] - radii[me, None]
    gaps[idx == me[:, None]] = np.inf  # a disc is not its own neighbour
    bound = float(gaps.min())  # an upper bound; close_pairs then finds the true minimum
    slack = 1e-12 * (abs(bound) + float(np.abs(centres).max() + radii.max()))  # round-off between the two gap formulas
    pairs, g = close_pairs(centres, radii, max_gap=bound + slack)
    m = int(np.argmin(g))
    return float(g[m]), int(pairs[m, 0]), int(pairs[m, 1])


def summary(inc, check) -> dict:
    # lengths and areas in coordinates local to the data (no squares that under- or overflow)
    frame = Frame.of_discs(inc.centres, inc.radii, inc.box)
    c, r = frame.to_local(inc.centres), inc.radii / frame.unit
    area = float(np.sum(math.pi * r**2))
    if inc.box is not None:
        local = frame.box_to_local(inc.box).area
        domain = {"kind": "box", "box": inc.box.as_list(), "area": local * frame.unit ** 2}
    else:
        hull = disc_hull(c, r)
        local = hull.area(c, r)
        domain = {"kind": "hull", "area": local * frame.unit ** 2, "hull_arcs": int(len(hull.sites))}
    gap = smallest_gap(c, r)
    gap = gap and (gap[0] * frame.unit, *gap[1:])
    counts = np.bincount(inc.material_ids, minlength=len(inc.material_names))
    return {
        "source": inc.source,
        "inclusions": len(inc),
        "domain": domain,
        "area_fraction": area / local,
        "radius": {"min": float(inc.radii.min()), "max": float(inc.radii.max())},
        "smallest_gap": None if gap is None else {"gap": gap[0], "pair": [gap[1], gap[2]]},
        "touching_pairs": check.touching_pairs.tolist(),
        "touching_box": check.touching_box.tolist(),
        "materials": {name: int(n) for name, n in zip(inc.material_names, counts)},
    }


def format_text(s: dict) -> str:
    d = s["domain"]
    if d["kind"] == "box":
        (x0, y0), (x1, y1) = d["box"]
        dom = f"box [{x0:g}, {x1:g}] x [{y0:g}, {y1:g}] (area {d['area']:.6g})"
    else:
        dom = f"convex hull of the inclusions (area {d['area']:.6g}, {d['hull_arcs']} hull arcs)"
    lines = [
        f"source:          {s['source']}",
        f"inclusions:      {s['inclusions']}",
        f"domain:          {dom}",
        f"area fraction:   {s['area_fraction']:.6f}",
        f"radius:          {s['radius']['min']:.6g} .. {s['radius']['max']:.6g}",
    ]
    g = s["smallest_gap"]
    lines.append("smallest gap:    " + ("-" if g is None else f"{g['gap']:.6g} between {g['pair'][0]} and {g['pair'][1]}"))
    tp = s["touching_pairs"]
    lines.append(f"touching pairs:  {len(tp)}" + (": " + " ".join(f"{i}-{j}" for i, j in tp[:10]) + (" ..." if len(tp) > 10 else "") if tp else ""))
    if d["kind"] == "box":
        lines.append(f"touching box:    {len(s['touching_box'])}")
    lines.append("materials:       " + ", ".join(f"{k} ({v})" for k, v in s["materials"].items()))
    return "\n".join(lines) + "\n"


@click.command("info")
@input_argument
@box_option
@input_format_option
@click.option("--json", "as_json", is_flag=True, help="Print JSON instead of text.")
def command(input, box, input_format, as_json):
    """Summarize an inclusion file: count, domain, area fraction, radii, gaps, contacts."""
    inc, check = load_inclusions(input, box, input_format)
    s = summary(inc, check)
    print_data(json.dumps(s, indent=1) if as_json else format_text(s).removesuffix("\n"))
