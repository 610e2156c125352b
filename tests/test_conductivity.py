"""gdmesh.conductivity and `gdmesh conductivity`: quadrature and shape functions, patch tests on
curved meshes, the square array against Perrins, McKenzie & McPhedran (1979) and against an
independent multipole solve (tests/rayleigh.py, no mesh), Keller's reciprocity, the
Hashin-Shtrikman bounds, convergence rates, and the command line."""

from __future__ import annotations

import json
import math
from functools import lru_cache

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import SAMPLES
from rayleigh import square_array

from gdmesh.cli import cli
from gdmesh.conductivity import BOUNDARY_CONDITIONS, hashin_shtrikman, mesh_conductivity
from gdmesh.conductivity.effective import mesh_blocks, wiener_bounds
from gdmesh.conductivity.fem import assemble, quadrature
from gdmesh.inclusions import read_inclusions
from gdmesh.inclusions.model import Box, InclusionSet
from gdmesh.mesh import build_mesh
from gdmesh.mesh.build import PART_INCLUSION
from gdmesh.mesh.quality import shape_derivatives, shape_functions
from gdmesh.mesh.reference import reference_nodes
from gdmesh.partition.build import build_partition

RESULTS = []  # (fraction, contrast, k) of every solve in this file, for the bounds test (run last)


def mesh_of(inc, order=2, size=None, layers=1):
    part = build_partition(inc.centres, inc.radii, inc.box)
    return build_mesh(part, order=order, size=size, layers=layers, material_ids=inc.material_ids,
                      material_names=inc.material_names)


def cell(fraction, scale=1.0):
    """The square array's cell: one centred disc of area ``fraction`` in [0, scale]^2."""
    r = scale * math.sqrt(fraction / math.pi)
    return InclusionSet.discs([[scale / 2, scale / 2]], [r], box=Box(0.0, 0.0, scale, scale))


@lru_cache(maxsize=None)
def unit_cell(fraction, contrast, order=2, size=None):
    inc = cell(fraction)
    res = mesh_conductivity(mesh_of(inc, order, size), inc.box, contrast)
    record(res, contrast)
    return res


def record(res, contrast):
    """Keep a square-array result for the bounds test, at the mesh's own inclusion fraction (at
    order 1 the inscribed polygons hold 4.5 % less inclusion than the discs: its k is below
    the discs' lower bound, and within the polygons')."""
    RESULTS.extend([(res.inclusion_fraction, contrast, res.kxx), (res.inclusion_fraction, contrast, res.kyy)])


@lru_cache(maxsize=None)
def multipole(fraction, contrast):
    return square_array(fraction, contrast)


# ---------------------------------------------------------------- building blocks


@pytest.mark.parametrize("kind", ["tri", "quad"])
def test_quadrature_is_exact_to_its_degree(kind):
    for degree in range(0, 14):
        pts, w = quadrature(kind, degree)
        for i in range(degree + 1):
            for j in range(degree + 1 - i):
                got = w @ (pts[:, 0] ** i * pts[:, 1] ** j)
                if kind == "tri":  # int_T u^i v^j = i! j! / (i + j + 2)!
                    exact = math.factorial(i) * math.factorial(j) / math.factorial(i + j + 2)
                else:
                    exact = (2 / (i + 1) if i % 2 == 0 else 0.0) * (2 / (j + 1) if j % 2 == 0 else 0.0)
                assert got == pytest.approx(exact, abs=1e-14), (degree, i, j)
        if kind == "tri":
            assert np.all(pts >= 0) and np.all(pts.sum(axis=1) <= 1)


@pytest.mark.parametrize("kind", ["tri", "quad"])
@pytest.mark.parametrize("order", [1, 2, 3])
def test_shape_functions_interpolate_and_match_derivatives(kind, order):
    ref, _ = reference_nodes(kind, order)
    assert np.allclose(shape_functions(kind, order, ref), np.eye(len(ref)), atol=1e-12)
    x = quadrature(kind, 5)[0]
    N = shape_functions(kind, order, x)
    assert np.allclose(N.sum(axis=1), 1.0, atol=1e-13)
    assert np.allclose(N @ ref, x, atol=1e-13)  # the reference map is reproduced
    du, dv = shape_derivatives(kind, order, x)
    h = 1e-6
    fu = (shape_functions(kind, order, x + [h, 0]) - shape_functions(kind, order, x - [h, 0])) / (2 * h)
    fv = (shape_functions(kind, order, x + [0, h]) - shape_functions(kind, order, x - [0, h])) / (2 * h)
    assert np.allclose(du, fu, atol=1e-7) and np.allclose(dv, fv, atol=1e-7)


@pytest.mark.parametrize("order", [1, 2, 3])
def test_linear_field_patch_test_on_curved_cells(order):
    """u = a + b x + c y lies in the isoparametric space of any (curved) mesh, and sum_cells
    int c grad phi_i . grad u vanishes at every node whose cells all have one conductivity:
    all interior nodes for contrast 1, all but the boundary and the interfaces otherwise.
    A gradient taken with the straight-sided Jacobian fails this on the curved cells."""
    inc = read_inclusions(str(SAMPLES / "fig4_bimodal.json"))  # unequal discs, a split channel
    mesh = mesh_of(inc, order, layers=2)
    x, y = mesh.nodes.T
    u = 0.3 + 1.7 * x - 0.9 * y
    boundary = np.zeros(len(x), bool)
    boundary[np.concatenate([v.reshape(-1) for v in mesh.lines.values()])] = True
    for contrast in (1.0, 25.0):
        K, bad = assemble(mesh.nodes, mesh_blocks(mesh, contrast))
        assert bad == 0
        mixed = np.zeros(len(x), int)
        for b in mesh.blocks:
            for inside in (True, False):
                sel = (b.part == PART_INCLUSION) == inside
                mixed[np.unique(b.conn[sel])] |= 1 if inside else 2
        check = ~boundary & (mixed != 3 if contrast != 1.0 else True)
        r = K @ u
        scale = abs(K).sum(axis=1).A1 * np.abs(u).max()
        assert np.abs(r[check]).max() < 1e-12 * scale.max(), contrast
        assert check.sum() >= 100
        if contrast != 1.0:
            assert np.abs(r[~boundary & (mixed == 3)]).max() > 1e-6 * scale.max()  # the interfaces do feel it


@pytest.mark.parametrize("order", [1, 2, 3])
def test_homogeneous_is_exactly_one(order):
    """Contrast 1: u = x is the exact discrete solution, k = 1 to round-off, on the curved mesh of
    a non-square box (the geometry factors width / height and height / width)."""
    inc = read_inclusions(str(SAMPLES / "hex_lattice.csv"))  # box 6.5 x 5.33
    res = mesh_conductivity(mesh_of(inc, order), inc.box, 1.0)
    assert res.kxx == pytest.approx(1.0, abs=1e-12) and res.kyy == pytest.approx(1.0, abs=1e-12)
    assert res.bad_cells == 0


def test_flux_energy_equals_reactions():
    """The energy u^T K u equals the sum of the reactions at the high side's nodes and minus the
    sum at the low side's (the constant is in K's kernel and the free residual vanishes)."""
    res = unit_cell(0.3, 10.0, 2, 0.2)
    for axis in res.axes.values():
        assert axis.reaction_high == pytest.approx(axis.energy, rel=1e-10)
        assert axis.reaction_low == pytest.approx(-axis.energy, rel=1e-10)
        assert axis.u.min() >= -1e-12 and axis.u.max() <= 1 + 1e-12  # maximum principle (holds here)


def test_default_quadrature_is_converged():
    """The default degree (4p + 4) against a degree-40 rule on the hardest case: the minimal mesh
    of the near-touching array, whose thin gap cells have a fast-varying Jacobian."""
    inc = cell(0.75)
    for order, tol in ((2, 1e-4), (3, 1e-7)):
        mesh = mesh_of(inc, order)
        k = mesh_conductivity(mesh, inc.box, 1e6).kxx
        k40 = mesh_conductivity(mesh, inc.box, 1e6, degree=40).kxx
        assert abs(k / k40 - 1) < tol


# ---------------------------------------------------------------- the square array


def test_multipole_reference_reproduces_rayleigh_formula():
    """The mesh-free reference: Rayleigh's closed form at small f, and its own truncation."""
    f, c = 0.1, 10.0
    T = (c + 1) / (c - 1)
    assert square_array(f, c) == pytest.approx(1 + 2 * f / (T - f - 0.305827 * f ** 4 / T), rel=1e-6)
    assert square_array(0.75, 1e6, 60) == pytest.approx(square_array(0.75, 1e6, 100), rel=1e-12)


def test_perrins_f03_contrast10():
    """Perrins et al.: 1.6520. The minimal order-2 mesh (32 cells) is within 0.07 %."""
    res = unit_cell(0.3, 10.0)
    assert res.cells == 32 and abs(res.kxx / 1.6520 - 1) < 0.005 and abs(res.kyy / 1.6520 - 1) < 0.005
    assert abs(res.kxx / multipole(0.3, 10.0) - 1) < 1e-3
    fine = unit_cell(0.3, 10.0, 2, 0.1)
    assert abs(fine.kxx / multipole(0.3, 10.0) - 1) < 1e-5  # 1.652036: the table's 1.6520 to its digits
    assert round(fine.kxx, 4) == 1.6520


def test_perrins_f05_perfect_conductor():
    """Perrins et al.: 3.080 for perfectly conducting discs (contrast 1e6 here)."""
    res = unit_cell(0.5, 1e6)
    assert abs(res.kxx / 3.080 - 1) < 0.01 and abs(res.kyy / 3.080 - 1) < 0.01
    fine = unit_cell(0.5, 1e6, 2, 0.1)
    assert abs(fine.kxx / multipole(0.5, 1e6) - 1) < 1e-5
    assert round(fine.kxx, 3) == 3.080


def test_keller_reciprocity():
    """Keller: k(c) k(1/c) = 1 for the square array (a symmetric cell)."""
    for order, size, tol in ((2, None, 0.005), (2, 0.1, 1e-5)):
        product = unit_cell(0.3, 10.0, order, size).kxx * unit_cell(0.3, 0.1, order, size).kxx
        assert abs(product - 1) < tol, (order, size, product)


def test_near_touching_f075_perfect_conductor():
    """f = 0.75 (gap 2.3 % of the period), contrast 1e6. The issue quotes 12.656 (McPhedran,
    Poladian & Milton); what the meshes converge to is 12.75090, and so does the mesh-free
    multipole solve (12.750903, converged in its truncation; 12.75112 for an infinite
    contrast): 0.75 % above the quoted figure. Reached: order 3, minimal mesh (40 cells, 289
    dofs) within 1.2e-4 of the multipole value; order 3 --size 0.1 (812 cells, 4225 dofs)
    within 1e-6. The test holds the multipole value tightly and the quoted one at 1 %."""
    ref = multipole(0.75, 1e6)
    assert ref == pytest.approx(12.750903, abs=2e-6)
    minimal = unit_cell(0.75, 1e6, 3)
    assert minimal.cells == 40 and abs(minimal.kxx / ref - 1) < 2e-4
    fine = unit_cell(0.75, 1e6, 3, 0.1)
    assert abs(fine.kxx / ref - 1) < 2e-6 and abs(fine.kyy / ref - 1) < 2e-6
    assert abs(fine.kxx / 12.656 - 1) < 0.01


def test_convergence_with_size_and_order():
    """Error against the multipole value: smaller at every refinement, order 3 below order 2 at
    every size, and an order-2 rate of at least h^3 (about h^3.5 is measured)."""
    ref = multipole(0.3, 10.0)
    sizes = (0.2, 0.1, 0.05)
    err = {p: [abs(unit_cell(0.3, 10.0, p, h).kxx / ref - 1) for h in sizes] for p in (2, 3)}
    for p in (2, 3):
        assert all(a > b for a, b in zip(err[p], err[p][1:])), err
    assert all(e3 < e2 for e2, e3 in zip(err[2], err[3])), err
    rate = math.log(err[2][0] / err[2][-1]) / math.log(sizes[0] / sizes[-1])
    assert rate > 3.0, (rate, err)
    minimal = [abs(unit_cell(0.3, 10.0, p).kxx / ref - 1) for p in (1, 2, 3)]
    assert minimal[0] > minimal[1] > minimal[2], minimal


def test_lattice_blocks_and_geometry_factors():
    """A block of square cells has the cell's conductivity under the same conditions: 6 x 6 discs
    (samples/square_lattice.csv, co-circular quadruples; two layers: one layer across a gap
    between two discs is half the resolution of the cell's one layer to its wall, and is
    0.8 % off), two cells side by side in a 2 x 1 box (kxx in series, kyy in parallel: the
    width / height factors), and a cell scaled by 3."""
    f = math.pi * 0.375 ** 2
    inc = read_inclusions(str(SAMPLES / "square_lattice.csv"))
    res = mesh_conductivity(mesh_of(inc, layers=2), inc.box, 10.0)
    record(res, 10.0)
    assert abs(res.kxx / multipole(f, 10.0) - 1) < 1e-3 and abs(res.kyy / multipole(f, 10.0) - 1) < 1e-3
    pair = InclusionSet.discs([[0.5, 0.5], [1.5, 0.5]], [math.sqrt(0.3 / math.pi)] * 2, box=Box(0, 0, 2, 1))
    two = mesh_conductivity(mesh_of(pair, 2, 0.1), pair.box, 10.0)
    one = unit_cell(0.3, 10.0, 2, 0.1)
    assert two.kxx == pytest.approx(one.kxx, rel=1e-5) and two.kyy == pytest.approx(one.kyy, rel=1e-5)
    big = cell(0.3, scale=3.0)
    scaled = mesh_conductivity(mesh_of(big, 2, 0.3), big.box, 10.0)
    assert scaled.kxx == pytest.approx(one.kxx, rel=1e-9)


def test_random_sample_every_material_and_bounds():
    """fig4_bimodal.json (materials 'large' and 'small', both get the contrast; a split channel):
    within the Wiener bounds (rigorous for any sample under these conditions, unlike HS), the
    inclusions count at both contrasts, and the minimal mesh is within 1 % of a refined one."""
    inc = read_inclusions(str(SAMPLES / "fig4_bimodal.json"))
    assert len(inc.material_names) == 2
    for contrast in (100.0, 0.01):
        coarse = mesh_conductivity(mesh_of(inc), inc.box, contrast)
        fine = mesh_conductivity(mesh_of(inc, 3, 0.5), inc.box, contrast)
        for res in (coarse, fine):
            lo, hi = wiener_bounds(res.inclusion_fraction, contrast)
            assert lo < res.kxx < hi and lo < res.kyy < hi
        assert abs(coarse.kxx / fine.kxx - 1) < 0.01 and abs(coarse.kyy / fine.kyy - 1) < 0.01
        assert (fine.kxx - 1) * (contrast - 1) > 0 and abs(fine.kxx - 1) > 0.05


def test_hashin_shtrikman_bounds_hold_for_every_result():
    """Every conductivity computed in this file lies within the 2D Hashin-Shtrikman bounds
    (square arrays are isotropic in 2D). Runs last in the file (pytest keeps file order)."""
    assert hashin_shtrikman(0.3, 10.0)[0] == pytest.approx(1 + 0.3 / (1 / 9 + 0.35))
    lo, hi = hashin_shtrikman(0.3, 0.1)
    lo10, hi10 = hashin_shtrikman(0.3, 10.0)
    assert lo == pytest.approx(1 / hi10) and hi == pytest.approx(1 / lo10)  # Keller duality of the bounds
    assert wiener_bounds(0.3, 10.0) == pytest.approx((1 / (0.7 + 0.03), 3.7))
    if len(RESULTS) < 20:  # run alone: make the results
        for f, c in ((0.3, 10.0), (0.3, 0.1), (0.5, 1e6), (0.75, 1e6)):
            unit_cell(f, c)
    assert len(RESULTS) >= 8
    for f, c, k in RESULTS:
        lo, hi = hashin_shtrikman(f, c)
        assert lo <= k <= hi, (f, c, k, lo, hi)


# ---------------------------------------------------------------- the command line


def run(*args):
    result = CliRunner().invoke(cli, [str(a) for a in args], prog_name="gdmesh")
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception  # an escaped exception is a traceback for the user
    return result


def test_cli_json_and_table():
    args = ("conductivity", SAMPLES / "unit_cell.csv", "--contrast", "10", "--order", "2", "--size", "0.1")
    r = run(*args, "--json")
    assert r.exit_code == 0, r.stderr
    out = json.loads(r.stdout)
    k = out["effective_conductivity"]
    assert k[0][1] is None and k[1][0] is None
    assert k[0][0] == unit_cell(0.3, 10.0, 2, 0.1).kxx and k[1][1] == unit_cell(0.3, 10.0, 2, 0.1).kyy
    assert out["cells"] == 700 and out["dofs"] == 1829 and out["boundary_conditions"] == BOUNDARY_CONDITIONS
    assert out["area_fraction"] == pytest.approx(0.3)
    assert run(*args, "--json").stdout == r.stdout  # same input, same bytes
    t = run(*args)
    assert t.exit_code == 0 and f"kxx  {k[0][0]:.10g}" in t.stdout and "undefined" in t.stdout
    assert t.stderr == ""  # messages only with -v
    v = run("-v", *args)
    assert "dofs" in v.stderr and v.stdout == t.stdout


@pytest.mark.parametrize("option", [("--layers", "2"), ("--max-angle", "15")])
def test_cli_layers_and_max_angle_change_the_mesh(option):
    """Each option on its own reaches the mesh (more cells) and leaves k to the discretization error."""
    base = json.loads(run("conductivity", SAMPLES / "unit_cell.json", "--contrast", "5", "--json").stdout)
    more = json.loads(run("conductivity", SAMPLES / "unit_cell.json", "--contrast", "5", "--json", *option).stdout)
    assert more["cells"] > base["cells"]
    assert more["effective_conductivity"][0][0] == pytest.approx(base["effective_conductivity"][0][0], rel=1e-3)


def test_cli_errors(tmp_path):
    nobox = tmp_path / "nobox.csv"
    nobox.write_text("x,y,r\n0,0,1\n3,0,1\n")
    r = run("conductivity", nobox, "--contrast", "10")
    assert r.exit_code == 2 and "box" in r.stderr and "Traceback" not in r.stderr and r.stdout == ""
    assert run("conductivity", nobox, "--contrast", "10", "--box", "-2,-2,5,2").exit_code == 0
    for bad in ("0", "-1", "nan", "inf", "x"):
        r = run("conductivity", SAMPLES / "unit_cell.csv", "--contrast", bad)
        assert r.exit_code == 2 and "--contrast" in r.stderr and "Traceback" not in r.stderr, bad
    assert run("conductivity", SAMPLES / "unit_cell.csv").exit_code == 2  # --contrast is required
    for opt, val in (("--order", "4"), ("--size", "0"), ("--layers", "0"), ("--max-angle", "95")):
        r = run("conductivity", SAMPLES / "unit_cell.csv", "--contrast", "2", opt, val)
        assert r.exit_code == 2 and opt in r.stderr, opt
    r = run("conductivity", tmp_path / "missing.csv", "--contrast", "2")
    assert r.exit_code == 2 and "Traceback" not in r.stderr
