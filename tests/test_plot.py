"""gdmesh plot: pictures checked pixel by pixel against the geometry.

The points checked are computed here from the partition (disc centres, the
channel map J, the straight triangles of touching points, the bisector point
x(s)) and from the mesh nodes, never from the plotting code; they are mapped to
pixels by the affine map that square limits on a square picture give
(column (x - x0) k, row (y1 - y) k, k = pixels / unit, from the PNG's size).
Each check keeps a margin of a few pixels from every other element, so the
pixel's colour is certain; the checks are shown to fail when the element they
look for is not drawn.
"""

from __future__ import annotations

import io
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import SAMPLES, sample_files
from PIL import Image
from scipy.spatial import cKDTree

from gdmesh.cli import cli
from gdmesh.elements import channel_map
from gdmesh.geometry.bisector import bisector_point
from gdmesh.inclusions import read_inclusions
from gdmesh.mesh import build_mesh
from gdmesh.partition.build import build_partition
from gdmesh.plot import draw

MARGIN_PX = 3.0  # every checked point is this far from any other element
DPI = 100  # 800 x 800 pixels


def rgb(hex_colour):
    return np.array([int(hex_colour[i:i + 2], 16) for i in (1, 3, 5)], float)


_PARTS = {}


def partition_of(name, hull=False):
    key = (name, hull)
    if key not in _PARTS:
        inc = read_inclusions(str(SAMPLES / name))
        _PARTS[key] = build_partition(inc.centres, inc.radii, None if hull else inc.box)
    return _PARTS[key]


def square_limits(part):
    """Square limits around the domain (the picture is then square: the map is known)."""
    c, r = part.sites.centres, part.sites.radii
    if part.sites.box is not None:
        b = part.sites.box
        lo, hi = np.array([b.x0, b.y0]), np.array([b.x1, b.y1])
    else:
        lo, hi = (c - r[:, None]).min(axis=0), (c + r[:, None]).max(axis=0)
    mid, half = 0.5 * (lo + hi), 0.55 * float(np.max(hi - lo))
    return (mid[0] - half, mid[1] - half, mid[0] + half, mid[1] + half)


class Picture:
    """A PNG read back (RGBA, 0..255) with the data -> pixel map of its limits."""

    def __init__(self, png: bytes, limits):
        self.img = np.asarray(Image.open(io.BytesIO(png)).convert("RGBA")).astype(float)
        h, w, _ = self.img.shape
        assert w == h, "square limits give a square picture"
        self.x0, self.y0, self.x1, self.y1 = limits
        self.k = w / (self.x1 - self.x0)
        assert np.isclose(h / (self.y1 - self.y0), self.k)

    def pixel(self, xy):
        xy = np.atleast_2d(xy)
        col = np.floor((xy[:, 0] - self.x0) * self.k).astype(int)
        row = np.floor((self.y1 - xy[:, 1]) * self.k).astype(int)
        return row, col

    def colours(self, xy):
        row, col = self.pixel(xy)
        return self.img[row, col]

    def block_max(self, xy, f, half=1, img=None):
        """Per point: the largest f(pixels (n, 4)) in the (2 half + 1)^2 block around it
        (of ``img``, an array of the picture's shape, if given)."""
        img = self.img if img is None else img
        row, col = self.pixel(xy)
        return np.max([f(img[row + dr, col + dc]) for dr in range(-half, half + 1)
                       for dc in range(-half, half + 1)], axis=0)

    def nearest_in_block(self, xy, colour, half=1):
        """Per point: the smallest RGB distance to ``colour`` in the (2 half + 1)^2 block around it
        (only opaque pixels count)."""
        row, col = self.pixel(xy)
        best = np.full(len(row), np.inf)
        for dr in range(-half, half + 1):
            for dc in range(-half, half + 1):
                px = self.img[row + dr, col + dc]
                d = np.linalg.norm(px[:, :3] - rgb(colour), axis=1)
                best = np.minimum(best, np.where(px[:, 3] > 250, d, np.inf))
        return best


def redness(px):
    """R - (G + B) / 2: 0 on the greys and white of the fills, negative on the blue, high on the red."""
    return px[:, 0] - 0.5 * (px[:, 1] + px[:, 2])


def luminance(px):
    return px[..., :3] @ np.array([0.299, 0.587, 0.114])


def picture(part, dpi=DPI, **kw):
    limits = square_limits(part)
    return Picture(draw.render_bytes(part, "png", dpi=dpi, limits=limits, **kw), limits)


# ---------------------------------------------------------------- points certainly inside an element


def dist_to_segments(q, p0, p1):
    """Distance of points q (n, 2) to segments p0 p1 (n, 2)."""
    d = p1 - p0
    t = np.clip(np.einsum("ij,ij->i", q - p0, d) / np.maximum(np.einsum("ij,ij->i", d, d), 1e-300), 0, 1)
    return np.linalg.norm(q - p0 - t[:, None] * d, axis=1)


def clearance_from_discs(part, q):
    """Distance of q (n, 2) to the nearest disc (negative inside one), brute force."""
    c, r = part.sites.centres, part.sites.radii
    return (np.linalg.norm(q[:, None, :] - c[None], axis=2) - r[None]).min(axis=1)


def inclusion_points(part, k):
    big = np.flatnonzero(part.sites.radii * k >= MARGIN_PX)
    return part.sites.centres[big]


def channel_points_inside(part, k):
    """J(mid, 1/2) of channels whose four boundary pieces are all MARGIN_PX away from it."""
    e = np.arange(part.n_channels)
    lo, hi = part.channel_range[:, 0], part.channel_range[:, 1]
    q = channel_map(part, e, 0.5 * (lo + hi), 0.5)
    cor = part.channel_corners  # J(alpha,0), J(beta,0), J(beta,1), J(alpha,1)
    ends = np.minimum(dist_to_segments(q, cor[:, 0], cor[:, 3]), dist_to_segments(q, cor[:, 1], cor[:, 2]))
    sides = clearance_from_discs(part, q)
    if part.sites.box is not None:
        b = part.sites.box
        sides = np.minimum(sides, np.min([q[:, 0] - b.x0, b.x1 - q[:, 0], q[:, 1] - b.y0, b.y1 - q[:, 1]], axis=0))
    ok = (np.minimum(ends, sides) * k >= MARGIN_PX)
    return q[ok]


def triangle_points_inside(part, k):
    """Incentres of the straight triangles of touching points with an inradius of MARGIN_PX or more."""
    p = part.triangle_points
    la = np.linalg.norm(p[:, 1] - p[:, 2], axis=1)
    lb = np.linalg.norm(p[:, 2] - p[:, 0], axis=1)
    lc = np.linalg.norm(p[:, 0] - p[:, 1], axis=1)
    per = la + lb + lc
    inc = (la[:, None] * p[:, 0] + lb[:, None] * p[:, 1] + lc[:, None] * p[:, 2]) / per[:, None]
    u, v = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    area = 0.5 * np.abs(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0])
    return inc[2 * area / per * k >= MARGIN_PX]


def voronoi_points(part, k, limits):
    """x(s) at mid-range of every edge, where it is MARGIN_PX from every disc and inside the picture."""
    a, b = part.channel_sites.T
    s = part.channel_range.mean(axis=1)
    x, at_inf = bisector_point(part.sites, a, b, s)
    x0, y0, x1, y1 = limits
    pad = MARGIN_PX / k
    inside = (x[:, 0] > x0 + pad) & (x[:, 0] < x1 - pad) & (x[:, 1] > y0 + pad) & (x[:, 1] < y1 - pad)
    ok = ~at_inf & inside
    ok[ok] = clearance_from_discs(part, x[ok]) * k >= MARGIN_PX
    # the points themselves, independently of bisector_point: as far from a as from b, and no
    # site nearer (so a wrong bisector cannot be drawn and then "confirmed" here)
    sites = part.sites
    xs, sa, sb = x[ok], a[ok], b[ok]
    every = np.arange(sites.n_sites)
    dist = sites.project(xs[:, None, :], every[None, :]) - xs[:, None, :]
    dist = np.linalg.norm(dist, axis=2)  # distance to each site's nearest point
    rows = np.arange(len(xs))
    da, db = dist[rows, sa], dist[rows, sb]
    assert np.allclose(da, db, rtol=0, atol=1e-9 * sites.scale)
    assert (dist.min(axis=1) >= da - 1e-9 * sites.scale).all()
    return xs


def flat_colour_failures(pic, points, colour):
    """How many points do not have exactly ``colour`` (opaque)."""
    px = pic.colours(points)
    return int(np.sum((np.abs(px[:, :3] - rgb(colour)).max(axis=1) > 1) | (px[:, 3] < 255)))


# ---------------------------------------------------------------- the pixel checks


CASES = [("fig1_700.csv", False), ("fig1_700.csv", True), ("fig4_bimodal.json", False), ("unit_cell.json", False),
         ("hex_lattice.csv", True), ("square_lattice.csv", False), ("touching.csv", False)]


@pytest.mark.parametrize("name,hull", CASES)
def test_pixels_of_inclusions_channels_triangles(name, hull):
    part = partition_of(name, hull)
    pic = picture(part)
    sets = {"inclusion": (inclusion_points(part, pic.k), draw.INCLUSION_COLOR),
            "channel": (channel_points_inside(part, pic.k), draw.CHANNEL_COLOR),
            "triangle": (triangle_points_inside(part, pic.k), draw.TRIANGLE_COLOR)}
    for what, (pts, colour) in sets.items():
        if what == "triangle" and name == "unit_cell.json":
            assert len(pts) == 4  # the four corner triangles (disc, side, side)
        assert len(pts) > 0, what
        assert flat_colour_failures(pic, pts, colour) == 0, what
    # outside the domain: transparent (the picture's corners are outside the box and the hull)
    corners = np.array([[pic.x0 + 1e-9, pic.y0 + 1e-9], [pic.x1 - 1e-9, pic.y1 - 1e-9]])
    assert np.all(pic.colours(corners)[:, 3] == 0)


def test_pixel_checks_fail_without_the_element(monkeypatch):
    """The checks above see the difference: remove channels, then triangles, from the drawing."""
    part = partition_of("fig1_700.csv")
    k = picture(part).k
    ch = channel_points_inside(part, k)
    monkeypatch.setattr(draw, "channel_polygons", lambda part: [])
    pic = picture(part)
    assert flat_colour_failures(pic, ch, draw.CHANNEL_COLOR) == len(ch) > 100
    monkeypatch.setattr(draw, "triangle_polygons", lambda part: np.zeros((0, 3, 2)))
    pic = picture(part)
    tri = triangle_points_inside(part, pic.k)
    assert flat_colour_failures(pic, tri, draw.TRIANGLE_COLOR) == len(tri) > 100
    assert np.all(pic.colours(tri)[:, 3] == 0)  # transparent where no triangle is drawn


@pytest.mark.parametrize("name,hull", [("fig1_700.csv", False), ("fig1_700.csv", True), ("fig4_bimodal.json", False),
                                       ("bimodal_300.json", True), ("unit_cell.json", False)])
def test_pixels_on_voronoi_edges(name, hull):
    part = partition_of(name, hull)
    limits = square_limits(part)
    with_v = picture(part, voronoi=True)
    pts = voronoi_points(part, with_v.k, limits)
    assert len(pts) >= min(10, part.n_channels)
    # the line is 1.4 pixels wide: some pixel next to the point is at least half covered
    # (the fills around are grey or white, redness 0)
    assert np.all(with_v.block_max(pts, redness) > 0.5 * redness(rgb(draw.VORONOI_COLOR)[None])[0])
    assert np.all(picture(part).block_max(pts, redness) < 1)


def test_voronoi_edges_to_infinity_reach_the_border():
    """Hull mode: the unbounded edges are drawn up to the picture's border, where x(s) is exact."""
    part = partition_of("hex_lattice.csv", hull=True)
    limits = square_limits(part)
    pic = picture(part, voronoi=True)
    open_ch = np.flatnonzero((part.channel_triangles < 0).any(axis=1))
    assert len(open_ch) >= 6
    found = 0
    for e in open_ch:  # points of the edge outside the hull but inside the picture
        s = np.linspace(*part.channel_range[e], 2001)[1:-1]
        x, _ = bisector_point(part.sites, part.channel_sites[e, 0], part.channel_sites[e, 1], s)
        pad = 2 * MARGIN_PX / pic.k
        ok = ((x[:, 0] > limits[0] + pad) & (x[:, 0] < limits[2] - pad) & (x[:, 1] > limits[1] + pad)
              & (x[:, 1] < limits[3] - pad))
        x = x[ok]
        x = x[clearance_from_discs(part, x) * pic.k > 20]  # well outside the hull
        if len(x):
            assert np.all(pic.block_max(x[::10], redness) > 0.5 * redness(rgb(draw.VORONOI_COLOR)[None])[0])
            found += 1
    assert found >= 6


def test_mesh_edges_are_curves_through_their_nodes():
    """Order 2: the arc of an inclusion cell goes through its mid node, and its point at
    t = 1/4 (0.375 x0 - 0.125 x1 + 0.75 xm, the quadratic's own formula) is drawn;
    the straight chord there is not."""
    part = partition_of("unit_cell.json")
    mesh = build_mesh(part, order=2)
    pic = picture(part, dpi=150, mesh=mesh)
    conn = np.concatenate([b.conn[b.part == 0] for b in mesh.blocks if b.kind == "tri"])
    c, r = part.sites.centres[0], part.sites.radii[0]
    x1, x2, xm = [], [], []
    for i, j, m in ((0, 1, 3), (1, 2, 4), (2, 0, 5)):  # Gmsh's triangle6: the edge (i, j) has mid node m
        p, q = mesh.nodes[conn[:, i]], mesh.nodes[conn[:, j]]
        on = np.isclose(np.linalg.norm(p - c, axis=1), r) & np.isclose(np.linalg.norm(q - c, axis=1), r)
        x1.append(p[on]), x2.append(q[on]), xm.append(mesh.nodes[conn[on, m]])
    x1, x2, xm = (np.concatenate(v) for v in (x1, x2, xm))
    assert len(x1) >= 8
    assert np.allclose(np.linalg.norm(xm - c, axis=1), r)  # the mid node is on the circle too
    quarter = 0.375 * x1 - 0.125 * x2 + 0.75 * xm
    chord = 0.75 * x1 + 0.25 * x2
    assert np.all(np.linalg.norm(quarter - chord, axis=1) * pic.k > 6)
    # coverage by the (dark, thin) mesh line: how far a pixel went from the picture without the mesh
    # towards MESH_COLOR, by luminance
    plain = picture(part, dpi=150)
    l0, l1, lm = (luminance(x) for x in (plain.img, pic.img, rgb(draw.MESH_COLOR)))
    cover = (l0 - l1) / np.maximum(l0 - lm, 1.0)
    assert np.all(pic.block_max(np.concatenate([xm, quarter]), lambda c: c, img=cover) > 0.5)
    assert np.all(pic.block_max(chord, lambda c: c, half=2, img=cover) < 0.05)
    assert flat_colour_failures(pic, chord, draw.INCLUSION_COLOR) == 0


def test_mesh_edges_are_drawn_once_each():
    from gdmesh.plot.geometry import mesh_edge_polylines

    part = partition_of("fig4_bimodal.json")
    for order in (1, 2, 3):
        mesh = build_mesh(part, order=order)
        lines = mesh_edge_polylines(mesh)
        # Euler for a planar mesh of a simply connected domain: V - E + F = 1
        n_vertices = len(np.unique(np.concatenate([b.conn[:, :3 if b.kind == "tri" else 4].ravel()
                                                   for b in mesh.blocks])))
        assert n_vertices - len(lines) + mesh.n_cells == 1
        dist, _ = cKDTree(mesh.nodes).query(lines[:, [0, -1]].reshape(-1, 2))
        assert dist.max() < 1e-12  # every edge ends at mesh nodes


def test_labels_and_window():
    part = partition_of("fig4_bimodal.json")
    x0, y0 = part.sites.centres[0] - 1.2
    limits = (x0, y0, x0 + 2.4, y0 + 2.4)  # a square detail around disc 0
    png = draw.render_bytes(part, "png", dpi=DPI, limits=limits, labels=True)
    pic = Picture(png, limits)
    c = part.sites.centres[[0]]
    assert pic.nearest_in_block(c, draw.LABEL_COLOR, half=6)[0] < 60
    plain = Picture(draw.render_bytes(part, "png", dpi=DPI, limits=limits), limits)
    assert plain.nearest_in_block(c, draw.LABEL_COLOR, half=6)[0] > 150
    assert flat_colour_failures(plain, c, draw.INCLUSION_COLOR) == 0


def test_box_outline():
    part = partition_of("hex_lattice.csv")
    pic = picture(part)
    b = part.sites.box
    ys = np.linspace(b.y0, b.y1, 50)[1:-1]
    sides = np.concatenate([np.column_stack([np.full_like(ys, x), ys]) for x in (b.x0, b.x1)])

    def dark(px):  # black and mostly opaque (half of the line lies over the transparent outside)
        return np.where(px[:, 3] > 200, 255 - luminance(px), 0)

    assert np.all(pic.block_max(sides, dark) > 220)
    hull = Picture(draw.render_bytes(partition_of("hex_lattice.csv", hull=True), "png", dpi=DPI,
                                     limits=square_limits(part)), square_limits(part))
    assert np.all(hull.block_max(sides, dark) < 50)  # no box, no outline


# ---------------------------------------------------------------- files, formats, reproducibility


def run(*args, input=None):
    result = CliRunner().invoke(cli, [str(a) for a in args], input=input, prog_name="gdmesh")
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception
    return result


@pytest.mark.parametrize("path", sample_files(), ids=lambda p: p.name)
def test_plot_every_sample(tmp_path, path):
    out = tmp_path / "p.png"
    result = run("plot", path, "--voronoi", "--dpi", 40, "-o", out)
    assert result.exit_code == 0, result.stderr
    assert result.stdout == ""
    img = np.asarray(Image.open(out).convert("RGBA"))
    assert max(img.shape[:2]) == 320
    px = img.reshape(-1, 4)
    present = np.unique(px[px[:, 3] > 128, :3], axis=0).astype(float)
    for colour in (draw.INCLUSION_COLOR, draw.CHANNEL_COLOR, draw.VORONOI_COLOR, draw.BOX_COLOR):
        assert np.linalg.norm(present - rgb(colour), axis=1).min() < 30, colour


@pytest.mark.parametrize("fmt", ["png", "svg", "pdf"])
def test_same_input_same_bytes(fmt):
    part = partition_of("fig4_bimodal.json")
    mesh = build_mesh(part, order=2)
    one = draw.render_bytes(part, fmt, voronoi=True, mesh=mesh, labels=True, dpi=50)
    two = draw.render_bytes(part, fmt, voronoi=True, mesh=mesh, labels=True, dpi=50)
    assert one == two
    head = {"png": b"\x89PNG", "svg": b"<?xml", "pdf": b"%PDF"}[fmt]
    assert one.startswith(head)
    for stamp in (b"CreationDate", b"<dc:date>", b"Matplotlib v", b"matplotlib version"):
        assert stamp not in one


def test_same_bytes_across_processes(tmp_path):
    """SVG ids are salted hashes: the fixed salt makes two processes agree; also PNG and PDF."""
    exe = Path(sys.executable).parent / "gdmesh"
    for fmt in ("svg", "png", "pdf"):
        outs = []
        for i in range(2):
            out = tmp_path / f"{i}.{fmt}"
            subprocess.run([str(exe), "plot", str(SAMPLES / "fig4_bimodal.json"), "--voronoi", "--labels",
                            "--dpi", "40", "-o", str(out)], check=True)
            outs.append(out.read_bytes())
        assert outs[0] == outs[1], fmt


@pytest.mark.parametrize("fmt,head", [("svg", b"<?xml"), ("pdf", b"%PDF"), ("png", b"\x89PNG")])
def test_stdout(fmt, head, tmp_path):
    result = run("plot", SAMPLES / "unit_cell.csv", "--format", fmt, "--dpi", 30, "-o", "-")
    assert result.exit_code == 0, result.stderr
    assert result.stdout_bytes.startswith(head)
    file = tmp_path / f"p.{fmt}"
    assert run("plot", SAMPLES / "unit_cell.csv", "--dpi", 30, "-o", file).exit_code == 0
    assert file.read_bytes() == result.stdout_bytes


def test_stdin_and_mesh_order(tmp_path):
    text = (SAMPLES / "fig4_bimodal.json").read_text()
    out = tmp_path / "m.png"
    result = run("-v", "plot", "-", "--mesh", "--order", 3, "--dpi", 30, "-o", out, input=text)
    assert result.exit_code == 0, result.stderr
    assert "mesh cells" in result.stderr and out.exists()


def test_bad_command_lines_leave_no_file(tmp_path):
    good = SAMPLES / "unit_cell.csv"
    overlapping = tmp_path / "bad.csv"
    overlapping.write_text("x,y,r\n0,0,1\n1,0,1\n")
    many = tmp_path / "many.csv"
    g = np.arange(45) * 0.02 + 0.01
    xy = np.array(np.meshgrid(g, g)).reshape(2, -1).T.tolist()
    many.write_text("# box: 0,0,1,1\nx,y,r\n" + "".join(f"{x!r},{y!r},0.005\n" for x, y in xy))
    cases = [
        (["plot", good, "-o", tmp_path / "x.jpg"], "suffix"),
        (["plot", good, "-o", "-"], "--format"),
        (["plot", good, "--dpi", 0, "-o", tmp_path / "x.png"], "dpi"),
        (["plot", good, "--dpi", "many", "-o", tmp_path / "x.png"], "dpi"),
        (["plot", good, "--order", 2, "-o", tmp_path / "x.png"], "--mesh"),
        (["plot", good, "--window", "0,0,1", "-o", tmp_path / "x.png"], "window"),
        (["plot", good, "--window", "1,0,0,1", "-o", tmp_path / "x.png"], "x1 > x0"),
        (["plot", overlapping, "-o", tmp_path / "x.png"], "overlap"),
        (["plot", tmp_path / "missing.csv", "-o", tmp_path / "x.png"], "missing"),
        (["plot", many, "--labels", "-o", tmp_path / "x.png"], "at most 2000"),
        (["plot", SAMPLES / "unit_cell.json", "--box", "0,0,0.1,0.1", "-o", tmp_path / "x.png"], "box"),
    ]
    for args, words in cases:
        result = run(*args)
        assert result.exit_code == 2, (args, result.stderr)
        assert words in result.stderr.lower() or words in result.stderr, (args, result.stderr)
        assert "Traceback" not in result.stderr and result.stdout == ""
        assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.csv", "many.csv"], args


def test_a_failure_while_writing_leaves_no_file(tmp_path, monkeypatch):
    from gdmesh.errors import CertificateError

    def broken(fig, stream, fmt):
        stream.write(b"half a picture")
        raise CertificateError("simulated failure")

    monkeypatch.setattr(draw, "save", broken)
    result = run("plot", SAMPLES / "unit_cell.csv", "-o", tmp_path / "x.png")
    assert result.exit_code == 1 and "simulated failure" in result.stderr
    assert list(tmp_path.iterdir()) == []


def test_missing_matplotlib_is_one_clear_line(tmp_path, monkeypatch):
    for mod in [m for m in sys.modules if m == "matplotlib" or m.startswith("matplotlib.")] + ["gdmesh.plot.draw"]:
        monkeypatch.delitem(sys.modules, mod, raising=False)
    monkeypatch.delattr(sys.modules["gdmesh.plot"], "draw", raising=False)
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib now raises ImportError
    result = run("plot", SAMPLES / "unit_cell.csv", "-o", tmp_path / "x.png")
    assert result.exit_code == 2
    assert result.stderr == 'gdmesh: error: gdmesh plot needs matplotlib: pip install "gdmesh[plot]"\n'
    assert list(tmp_path.iterdir()) == []
