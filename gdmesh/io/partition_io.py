"""Partition files: JSON (readable) and NPZ (the same data as arrays, for large inputs).

Both are deterministic: the same partition gives the same bytes (the NPZ
archive is written with fixed time stamps, which numpy.savez does not do).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from gdmesh.geometry.sites import SIDE_NAMES
from gdmesh.io.atomic import atomic_output, atomic_path, output_target
from gdmesh.io.npz import write_npz, write_npz_stream

ARRAYS = ("triangle_sites", "triangle_points", "triangle_center", "triangle_radius", "triangle_split",
          "channel_sites", "channel_triangles", "channel_range", "channel_corners", "triangle_channels",
          "site_channels_indptr", "site_channels", "split_sites_indptr", "split_sites")


def partition_arrays(part, materials=None) -> dict:
    """Every array of the partition file, by name, in the input's coordinates."""
    part = part.in_world()
    s = part.sites
    out = {"site_centres": s.centres, "site_radii": s.radii, "side_segments": s.side_segments()}
    if materials is not None:
        out["site_material"] = np.asarray(materials, dtype=str)
    for name in ARRAYS:
        out[name] = getattr(part, name)
    out["triangle_neighbors"] = part.triangle_neighbors

    out["certificate"] = np.array(json.dumps(part.certificate, sort_keys=True))
    return out


def partition_document(part, materials=None) -> dict:
    part = part.in_world()
    s = part.sites
    sites = [{"shape": "disc", "center": c, "radius": r} for c, r in zip(s.centres.tolist(), s.radii.tolist())]
    if materials is not None:
        for site, m in zip(sites, materials):
            site["material"] = str(m)
    sites += [{"shape": "segment", "points": seg, "role": "boundary", "name": name}
              for seg, name in zip(s.side_segments().tolist(), SIDE_NAMES)]
    triangles = [{"sites": st, "points": pt, "center": c, "radius": r, **({"split": sp} if sp >= 0 else {})}
                 for st, pt, c, r, sp in zip(part.triangle_sites.tolist(), part.triangle_points.tolist(),
                                             part.triangle_center.tolist(), part.triangle_radius.tolist(),
                                             part.triangle_split.tolist())]
    channels = [{"sites": st, "triangles": tr, "range": rg, "corners": co}
                for st, tr, rg, co in zip(part.channel_sites.tolist(), part.channel_triangles.tolist(),
                                          part.channel_range.tolist(), part.channel_corners.tolist())]
    ptr = part.split_sites_indptr
    splits = [part.split_sites[ptr[k]:ptr[k + 1]].tolist() for k in range(len(ptr) - 1)]
    return {"sites": sites, "triangles": triangles, "channels": channels, "splits": splits,
            "certificate": part.certificate}


def write_partition(part, path: str, fmt: str | None = None, materials=None) -> None:
    """Write atomically as JSON or NPZ (from ``fmt`` or the suffix; stdout: JSON)."""
    fmt = (fmt or Path(path).suffix.lstrip(".") or "json").lower()
    if fmt not in ("npz", "json"):
        raise ValueError(f"unknown partition format {fmt!r} (use .json or .npz)")
    if fmt == "npz" and output_target(path).kind == "file":  # (O_DIRECT wants a file of its own)
        with atomic_path(path) as tmp:
            write_npz(tmp, partition_arrays(part, materials))
        return
    with atomic_output(path) as f:
        if fmt == "json":
            f.write((json.dumps(partition_document(part, materials), separators=(",", ":")) + "\n").encode())
        else:  # (written forward: a pipe takes the same bytes as a file)
            write_npz_stream(f, partition_arrays(part, materials))
