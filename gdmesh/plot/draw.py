"""Pictures of the partition with matplotlib: one collection per kind of element.

No pyplot: a Figure on the Agg canvas (no display, no global backend), one
PathCollection per kind, each of a few compound paths (many elements in one
path, cut into chunks that Agg's rasterizer can hold), so 10^5 discs draw
without a Python loop per element. A nonzero-winding fill of a compound path
of counterclockwise polygons has no antialiasing seams between neighbours.

The picture fills the whole canvas: the axes span the figure and the data
limits are the domain plus a margin, with the pixel size chosen so that
data -> pixel is one affine map with equal scales (see ``layout``).
The colours are the *_COLOR constants below (the tests check them pixel by pixel).
"""

from __future__ import annotations

import io

import numpy as np
from matplotlib import rc_context
from matplotlib.colors import to_rgba
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import PathCollection
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle
from matplotlib.path import Path

from gdmesh.plot import MAX_LABELS
from gdmesh.plot.geometry import channel_polygons, mesh_edge_polylines, triangle_polygons, voronoi_polylines

INCLUSION_COLOR = "#3c64a0"  # blue: the inclusions (discs)
CHANNEL_COLOR = "#c0c0c0"  # grey: the channels (the paper's shaded elements)
TRIANGLE_COLOR = "#ffffff"  # white: the triangles
VORONOI_COLOR = "#e0301e"  # red: the generalized Voronoi edges (--voronoi)
MESH_COLOR = "#202020"  # near black: mesh cell edges (--mesh)
BOX_COLOR = "#000000"  # black: the box outline (box domains)
LABEL_COLOR = "#000000"  # the site numbers (--labels)
# outside the domain the picture is transparent (PNG alpha 0), so white there is a triangle
_OWN_COLOURS = (INCLUSION_COLOR, CHANNEL_COLOR, TRIANGLE_COLOR, VORONOI_COLOR, MESH_COLOR, BOX_COLOR, LABEL_COLOR)

FORMATS = ("png", "svg", "pdf")
DPI = 150  # default resolution
FIG_INCHES = 8.0  # the longer side of the picture
MARGIN = 0.02  # around the domain, as a fraction of its longer side
SAGITTA_PX = 0.1  # largest distance of a sampled Voronoi edge from the true curve, in pixels
PIXEL_BUDGET = 1_000_000  # pixels of outline per compound path (Agg's cell pool holds about 4e6)
SPACING_FULL_WIDTH = 12.0  # mean disc spacing (px) above which lines have their full width
VORONOI_WIDTH = 1.4  # pixels (whatever the dpi; in points: pixels * 72 / dpi)
MESH_WIDTH = 1.0
BOX_WIDTH = 1.6
Z_TRIANGLE, Z_CHANNEL, Z_INCLUSION, Z_BOX, Z_VORONOI, Z_MESH, Z_LABEL = range(1, 8)

_METADATA = {  # no dates, no versions: the same input gives the same bytes (PNG: see _palette_png)
    "svg": {"Creator": None, "Date": None},
    "pdf": {"Creator": None, "Producer": None, "CreationDate": None},
}
_RC = {"svg.hashsalt": "gdmesh", "svg.fonttype": "path", "pdf.fonttype": 42, "path.simplify": True}


def domain_limits(sites) -> tuple:
    """(x0, y0, x1, y1): the box, or the discs' bounding box, plus MARGIN."""
    if sites.box is not None:
        b = sites.box
        lo, hi = np.array([b.x0, b.y0]), np.array([b.x1, b.y1])
    else:
        lo = (sites.centres - sites.radii[:, None]).min(axis=0)
        hi = (sites.centres + sites.radii[:, None]).max(axis=0)
    pad = MARGIN * float(np.max(hi - lo))
    return (float(lo[0] - pad), float(lo[1] - pad), float(hi[0] + pad), float(hi[1] + pad))


def layout(limits, dpi: int = DPI) -> tuple:
    """(limits, (W, H) pixels): the longer side FIG_INCHES * dpi pixels, the other
    rounded, and the limits widened about their centre so that x and y have
    exactly the same scale: pixel = ((x - x0) * k, (y1 - y) * k) from the top left."""
    x0, y0, x1, y1 = limits
    w, h = x1 - x0, y1 - y0
    longer = max(1, round(FIG_INCHES * dpi))
    W, H = (longer, max(1, round(longer * h / w))) if w >= h else (max(1, round(longer * w / h)), longer)
    k = min(W / w, H / h)
    cx, cy = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
    return (cx - 0.5 * W / k, cy - 0.5 * H / k, cx + 0.5 * W / k, cy + 0.5 * H / k), (W, H)


def compound_paths(verts: np.ndarray, codes: np.ndarray, px_per_unit: float) -> list:
    """One Path per chunk of consecutive elements; verts (n, m, 2), codes (m,) the same for all.

    A chunk holds at most PIXEL_BUDGET pixels of outline (an element longer than
    that is a chunk of its own): Agg rasterizes one path at a time."""
    n = len(verts)
    if not n:
        return []
    outline = np.hypot(*np.diff(verts, axis=1).transpose(2, 0, 1)).sum(axis=1) * px_per_unit
    total = np.cumsum(outline + 4.0)  # + a few cells per element for its corners
    cuts = np.searchsorted(total, np.arange(PIXEL_BUDGET, total[-1], PIXEL_BUDGET), side="right")
    bounds = np.unique(np.concatenate([[0], cuts, [n]]))
    return [Path(verts[i:j].reshape(-1, 2), np.tile(codes, j - i)) for i, j in zip(bounds[:-1], bounds[1:])]


def _closed(polys: np.ndarray):
    """Vertices and codes of closed polygons (n, m, 2)."""
    m = polys.shape[1]
    codes = np.full(m + 1, Path.LINETO, dtype=Path.code_type)
    codes[0], codes[-1] = Path.MOVETO, Path.CLOSEPOLY
    return np.concatenate([polys, polys[:, :1]], axis=1), codes


def _open(lines: np.ndarray):
    codes = np.full(lines.shape[1], Path.LINETO, dtype=Path.code_type)
    codes[0] = Path.MOVETO
    return lines, codes


def _circles(centres: np.ndarray, radii: np.ndarray):
    """Exact circles (matplotlib's cubic Bezier unit circle), counterclockwise."""
    unit = Path.unit_circle()
    return centres[:, None, :] + radii[:, None, None] * unit.vertices[None], unit.codes


def _fill(ax, verts_codes, color, z, k):
    paths = compound_paths(*verts_codes, k)
    if paths:
        ax.add_collection(PathCollection(paths, facecolors=color, edgecolors="none", linewidths=0,
                                         zorder=z), autolim=False)


def _stroke(ax, verts_codes, color, width, z, k):
    paths = compound_paths(*verts_codes, k)
    if paths:
        ax.add_collection(PathCollection(paths, facecolors="none", edgecolors=color, linewidths=width,
                                         capstyle="round", joinstyle="round", zorder=z), autolim=False)


def render(part, *, voronoi: bool = False, mesh=None, labels: bool = False, dpi: int = DPI,
           limits=None) -> Figure:
    """The partition as a matplotlib Figure (Agg canvas): triangles white,
    channels grey, inclusions blue; with ``voronoi`` the generalized Voronoi
    edges, with ``mesh`` (a gdmesh Mesh) its curved cell edges, with ``labels``
    the disc numbers. ``limits`` (x0, y0, x1, y1) default to ``domain_limits``;
    they are widened to the picture's aspect by ``layout``."""
    sites = part.sites
    limits, (W, H) = layout(limits or domain_limits(sites), dpi)
    x0, y0, x1, y1 = limits
    k = W / (x1 - x0)  # pixels per unit
    fig = Figure(figsize=(W / dpi, H / dpi), dpi=dpi, facecolor="none")
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
    ax.set_axis_off()
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    n_discs = sites.n_discs
    c = sites.centres
    seen = np.count_nonzero((c[:, 0] >= x0) & (c[:, 0] <= x1) & (c[:, 1] >= y0) & (c[:, 1] <= y1))
    spacing = k * np.sqrt((x1 - x0) * (y1 - y0) / max(seen, 1))
    pt = min(1.0, spacing / SPACING_FULL_WIDTH) * 72.0 / dpi  # line widths: pixels -> points, thinner when dense
    _fill(ax, _closed(triangle_polygons(part)), TRIANGLE_COLOR, Z_TRIANGLE, k)
    for polys in channel_polygons(part):
        _fill(ax, _closed(polys), CHANNEL_COLOR, Z_CHANNEL, k)
    _fill(ax, _circles(sites.centres, sites.radii), INCLUSION_COLOR, Z_INCLUSION, k)
    if sites.box is not None:
        b = sites.box
        ax.add_patch(Rectangle((b.x0, b.y0), b.x1 - b.x0, b.y1 - b.y0, fill=False, edgecolor=BOX_COLOR,
                               linewidth=BOX_WIDTH * pt, zorder=Z_BOX))
    if voronoi:
        w, h = x1 - x0, y1 - y0
        for lines in voronoi_polylines(part, (x0 - w, y0 - h, x1 + w, y1 + h), SAGITTA_PX / k):
            _stroke(ax, _open(lines), VORONOI_COLOR, VORONOI_WIDTH * pt, Z_VORONOI, k)
    if mesh is not None:
        _stroke(ax, _open(mesh_edge_polylines(mesh)), MESH_COLOR, MESH_WIDTH * pt, Z_MESH, k)
    if labels:
        if n_discs > MAX_LABELS:
            raise ValueError(f"labels: at most {MAX_LABELS} discs (got {n_discs})")
        sizes = np.clip(sites.radii * k * 72.0 / dpi, 3.0, 10.0)  # about the radius, in points
        for i, ((cx, cy), fs) in enumerate(zip(sites.centres.tolist(), sizes.tolist())):
            ax.text(cx, cy, str(i), fontsize=fs, color=LABEL_COLOR, ha="center", va="center",
                    zorder=Z_LABEL, clip_on=True)
    return fig


def _palette_png(fig: Figure, stream) -> None:
    """An 8-bit palette PNG of the rendered canvas: the picture's own colours (the
    *_COLOR constants, transparent) and then the most frequent others, 256 in
    all, exactly; any other colour (antialiased edge pixels) as the nearest of
    them. About six times smaller than RGBA, and no thin line or label is lost."""
    from PIL import Image  # a dependency of matplotlib
    from scipy.spatial import cKDTree

    fig.canvas.draw()
    rgba = np.ascontiguousarray(np.asarray(fig.canvas.buffer_rgba()))
    h, w, _ = rgba.shape
    colours, inverse, count = np.unique(rgba.reshape(-1, 4).view(np.uint32).ravel(), return_inverse=True,
                                        return_counts=True)
    as_rgba = colours.view(np.uint8).reshape(-1, 4)
    if len(colours) > 256:
        own = np.array([list(to_rgba(c, 1.0)) for c in _OWN_COLOURS] + [[0.0, 0.0, 0.0, 0.0]])
        own = np.round(own * 255).astype(np.uint8)
        first = np.isin(colours, np.ascontiguousarray(own).view(np.uint32).ravel())
        keep = np.sort(np.lexsort((-count, ~first))[:256])  # own colours first, then by frequency
        _, nearest = cKDTree(as_rgba[keep].astype(float)).query(as_rgba.astype(float))
        inverse, as_rgba = nearest[inverse], as_rgba[keep]
    im = Image.fromarray(inverse.reshape(h, w).astype(np.uint8), mode="P")
    im.putpalette(as_rgba[:, :3].tobytes(), rawmode="RGB")
    im.save(stream, format="PNG", transparency=as_rgba[:, 3].tobytes())


def save(fig: Figure, stream, fmt: str) -> None:
    """Write the figure to a binary stream as png, svg or pdf, reproducibly."""
    if fmt not in FORMATS:
        raise ValueError(f"format {fmt!r}: use one of {', '.join(FORMATS)}")
    with rc_context(_RC):
        if fmt == "png":
            _palette_png(fig, stream)
        else:
            fig.savefig(stream, format=fmt, dpi=fig.dpi, metadata=_METADATA[fmt])


def render_bytes(part, fmt: str = "png", **kwargs) -> bytes:
    """``render`` then ``save`` into bytes."""
    buf = io.BytesIO()
    save(render(part, **kwargs), buf, fmt)
    return buf.getvalue()
