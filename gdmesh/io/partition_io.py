"""Partition files: JSON (readable) and NPZ (the same data as arrays, for large inputs).

Both are deterministic: the same partition gives the same bytes (the NPZ
archive is written with fixed time stamps, which numpy.savez does not do).
"""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path

import numpy as np

from gdmesh.geometry.sites import SIDE_NAMES
from gdmesh.io.atomic import atomic_output

ARRAYS = ("triangle_sites", "triangle_points", "triangle_center", "triangle_radius", "triangle_split",
          "channel_sites", "channel_triangles", "channel_range", "channel_corners", "triangle_channels",
          "site_channels_indptr", "site_channels", "split_sites_indptr", "split_sites")


def partition_arrays(part, materials=None) -> dict:
    """Every array of the partition file, by name."""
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


def _write_npz(f, arrays: dict) -> None:
    """An uncompressed .npz, deterministic (fixed member dates), streamed to the file ``f``.

    Integer arrays are written as int32, as scipy.spatial's indices: the partition's size
    limit (MAX_SITES sites, so at most 3 of them channels and 6 of them channel ends) keeps
    every index below 2^31. They are converted in slices, with no whole copy."""
    with zipfile.ZipFile(f, "w", zipfile.ZIP_STORED, allowZip64=True) as zf:
        for name, value in arrays.items():
            value = np.asanyarray(value)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            with zf.open(info, "w", force_zip64=True) as member:
                if value.dtype.kind not in "iU":  # written as they are (not in chunks of copies)
                    value = np.ascontiguousarray(value)
                    np.lib.format.write_array_header_1_0(member, np.lib.format.header_data_from_array_1_0(value))
                    member.write(memoryview(value.reshape(-1)).cast("B"))
                    continue
                if value.dtype.kind != "i":
                    np.lib.format.write_array(member, value, allow_pickle=False)
                    continue
                header = {"descr": np.lib.format.dtype_to_descr(np.dtype(np.int32)), "fortran_order": False,
                          "shape": value.shape}
                np.lib.format.write_array_header_1_0(member, header)
                flat = np.ascontiguousarray(value).reshape(-1)
                for start in range(0, len(flat), 1 << 22):
                    part = flat[start:start + (1 << 22)]
                    if len(part) and not (-2**31 <= part.min() and part.max() < 2**31):
                        raise ValueError(f"{name}: an index does not fit in int32")
                    member.write(part.astype(np.int32).tobytes())


def write_partition(part, path: str, fmt: str | None = None, materials=None) -> None:
    """Write atomically as JSON or NPZ (from ``fmt`` or the suffix; stdout: JSON)."""
    fmt = (fmt or Path(path).suffix.lstrip(".") or "json").lower()
    if fmt not in ("npz", "json"):
        raise ValueError(f"unknown partition format {fmt!r} (use .json or .npz)")
    with atomic_output(path) as f:
        if fmt == "json":
            f.write((json.dumps(partition_document(part, materials), separators=(",", ":")) + "\n").encode())
        elif path == "-":  # a pipe cannot seek: the archive is built in memory, the same bytes as a file's
            buf = io.BytesIO()
            _write_npz(buf, partition_arrays(part, materials))
            f.write(buf.getvalue())
        else:
            _write_npz(f, partition_arrays(part, materials))
