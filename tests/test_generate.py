"""gdmesh generate: reproducibility, validity, fractions, distributions, errors,
and the vectorized RSA against a plain sequential reference."""

from __future__ import annotations

import math

import numpy as np
import pytest
from click.testing import CliRunner
from scipy.stats import truncnorm

from gdmesh.cli import cli
from gdmesh.errors import EXIT_JAMMED
from gdmesh.generate import JammedError, RadiusDistribution, achieved_fraction, draw_radii, generate
from gdmesh.generate.rsa import _round_layout, rsa
from gdmesh.inclusions import Box, close_pairs, read_inclusions, validate

UNIT = Box(0.0, 0.0, 1.0, 1.0)


def run(*args):
    return CliRunner().invoke(cli, ["generate", *args], catch_exceptions=False)


def check_packing(inc, rmin, rmax, gap=0.0, margin=0.0):
    """No overlap, every gap >= gap and side distance >= margin (to round-off), radii in range."""
    validate(inc)
    c, r, b = inc.centres, inc.radii, inc.box
    scale = float(np.abs(c).max() + r.max())
    tol = 1e-12 * scale
    assert r.min() >= rmin and r.max() <= rmax
    side = np.stack([c[:, 0] - r - b.x0, b.x1 - c[:, 0] - r, c[:, 1] - r - b.y0, b.y1 - c[:, 1] - r])
    assert side.min() >= margin - tol
    _, gaps = close_pairs(c, r, max_gap=gap + 10 * tol)
    assert len(gaps) == 0 or gaps.min() >= gap - tol


# ---------------------------------------------------------------- reproducibility

@pytest.mark.parametrize("suffix", ["csv", "json"])
@pytest.mark.parametrize("extra", [[], ["--method", "grow", "--fraction", "0.65"]], ids=["rsa", "grow"])
def test_same_arguments_same_bytes_other_seed_other_file(tmp_path, suffix, extra):
    base = ["--radius", "0.01:0.03", "--box", "0,0,1,1"] + (extra or ["-n", "300"])
    outs = []
    for k, seed in enumerate(["7", "7", "8"]):
        out = tmp_path / f"{k}.{suffix}"
        res = run(*base, "--seed", seed, "-o", str(out))
        assert res.exit_code == 0, res.output
        outs.append(out.read_bytes())
    assert outs[0] == outs[1]
    assert outs[0] != outs[2]


def test_output_reads_back_to_the_generated_set(tmp_path):
    dist = RadiusDistribution("uniform", 0.01, 0.03)
    inc = generate(UNIT, dist, seed=3, n=200)
    for suffix in ("csv", "json"):
        out = tmp_path / f"a.{suffix}"
        res = run("-n", "200", "--radius", "0.01:0.03", "--box", "0,0,1,1", "--seed", "3", "-o", str(out))
        assert res.exit_code == 0
        back = read_inclusions(str(out))
        assert back.box == UNIT
        np.testing.assert_array_equal(back.centres, inc.centres)
        np.testing.assert_array_equal(back.radii, inc.radii)


def test_stdout_is_csv_and_stderr_has_only_the_summary():
    res = CliRunner().invoke(cli, ["generate", "-n", "20", "--radius", "0.05", "--box", "0,0,1,1", "--seed", "1",
                                   "-o", "-"])
    assert res.exit_code == 0
    lines = res.stdout.splitlines()
    assert lines[0] == "# box: 0.0,0.0,1.0,1.0" and lines[1] == "x,y,r" and len(lines) == 22
    assert res.stderr.count("\n") == 1 and "20 discs, area fraction" in res.stderr  # no progress: not a terminal
    quiet = CliRunner().invoke(cli, ["-q", "generate", "-n", "20", "--radius", "0.05", "--box", "0,0,1,1",
                                     "--seed", "1", "-o", "-"])
    assert quiet.stderr == "" and quiet.stdout == res.stdout


def test_count_accepts_exponent_notation(tmp_path):
    out = tmp_path / "a.csv"
    assert run("-n", "1e3", "--radius", "0.002:0.006", "--box", "0,0,1,1", "--seed", "1", "-o", str(out)).exit_code == 0
    assert len(read_inclusions(str(out))) == 1000


# ---------------------------------------------------------------- validity

@pytest.mark.parametrize("method", ["rsa", "grow"])
@pytest.mark.parametrize("gap,margin", [(0.0, 0.0), (0.004, 0.0), (0.0, 0.03), (0.002, 0.01)])
def test_gap_margin_and_radius_bounds(method, gap, margin):
    box = Box(-1.0, 2.0, 1.5, 3.5)  # not at the origin, not square
    dist = RadiusDistribution("uniform", 0.01, 0.05)
    fraction = 0.3 if method == "rsa" else 0.55
    inc = generate(box, dist, seed=11, fraction=fraction, gap=gap, margin=margin, method=method)
    check_packing(inc, 0.01, 0.05, gap, margin)
    assert achieved_fraction(inc) >= fraction


@pytest.mark.parametrize("fraction", [0.1, 0.3, 0.45])
def test_fraction_is_reached_with_at_most_one_disc_of_overshoot(fraction):
    dist = RadiusDistribution("uniform", 0.005, 0.015)
    inc = generate(UNIT, dist, seed=2, fraction=fraction)
    f = achieved_fraction(inc)
    assert fraction <= f < fraction + math.pi * inc.radii.max() ** 2
    # the radii are drawn until their area first reaches the target, in chunks or not
    drawn = dist.draw(np.random.default_rng(5), len(inc) + 5000)
    r = draw_radii(dist, np.random.default_rng(5), area=fraction)
    cum = np.cumsum(np.pi * drawn**2)
    k = int(np.searchsorted(cum, fraction))  # first index with cum >= fraction
    np.testing.assert_array_equal(r, np.sort(drawn[: k + 1])[::-1])


def test_discs_come_in_acceptance_order_largest_first():
    inc = generate(UNIT, RadiusDistribution("uniform", 0.005, 0.02), seed=4, n=500)
    assert inc.radii[0] == inc.radii.max()  # the first trial always fits
    # near-sorted: a disc can only be overtaken by smaller ones within its round
    assert np.corrcoef(np.arange(len(inc)), inc.radii)[0, 1] < -0.9


def test_benchmark_setting_10k_discs_at_45_percent():
    n = 10_000
    side = math.sqrt(n * math.pi * (1 + 0.4**2 / 12) / 0.45)
    inc = generate(Box(0, 0, side, side), RadiusDistribution("uniform", 0.8, 1.2), seed=1, fraction=0.45)
    check_packing(inc, 0.8, 1.2)
    assert abs(len(inc) - n) < 300


# ---------------------------------------------------------------- distributions

def test_uniform_radii_mean_and_spread():
    dist = RadiusDistribution("uniform", 1.0, 3.0)
    r = generate(Box(0, 0, 2000, 2000), dist, seed=5, n=20_000).radii
    se = (2 / math.sqrt(12)) / math.sqrt(len(r))
    assert abs(r.mean() - 2.0) < 4 * se
    assert abs(r.std() - 2 / math.sqrt(12)) < 0.02


def test_lognormal_is_log_normal_truncated_to_the_range():
    mu, sigma, rmin, rmax = math.log(0.01), 0.4, 0.006, 0.02
    dist = RadiusDistribution("lognormal", rmin, rmax, (mu, sigma))
    r = generate(Box(0, 0, 10, 10), dist, seed=6, n=20_000).radii
    assert r.min() >= rmin and r.max() <= rmax
    a, b = (math.log(rmin) - mu) / sigma, (math.log(rmax) - mu) / sigma
    law = truncnorm(a, b, loc=mu, scale=sigma)
    logs = np.log(r)
    assert abs(logs.mean() - law.mean()) < 4 * law.std() / math.sqrt(len(r))
    # the whole shape, not only the mean
    hist, edges = np.histogram(logs, bins=10, range=(math.log(rmin), math.log(rmax)))
    expect = len(r) * np.diff(law.cdf(edges))
    assert np.all(np.abs(hist - expect) < 5 * np.sqrt(expect) + 5)


def test_lognormal_far_in_the_upper_tail():
    # the range sits 3..4 sigma above the mean: the CDF inversion must not lose precision
    dist = RadiusDistribution("lognormal", 0.05, 0.06, (math.log(0.01), 0.45))
    r = dist.draw(np.random.default_rng(0), 5000)
    assert r.min() >= 0.05 and r.max() <= 0.06
    assert np.mean(r < 0.052) > 0.3  # most mass near the lower end, as the tail decays


def test_bimodal_proportion():
    dist = RadiusDistribution("bimodal", 0.01, 0.04, (0.01, 0.04, 0.8))
    r = generate(Box(0, 0, 10, 10), dist, seed=7, n=20_000).radii
    assert set(np.unique(r).tolist()) == {0.01, 0.04}
    p = np.mean(r == 0.01)
    assert abs(p - 0.8) < 4 * math.sqrt(0.8 * 0.2 / len(r))


def test_equal_radii_for_every_law():
    for kind, params in (("uniform", ()), ("lognormal", (0.0, 1.0)), ("bimodal", (0.02, 0.02, 0.5))):
        r = RadiusDistribution(kind, 0.02, 0.02, params).draw(np.random.default_rng(1), 100)
        assert np.all(r == 0.02)


def test_radii_do_not_depend_on_the_method():
    """The radii are drawn before placement: RSA and grow at one fraction and seed place the
    same multiset of radii; a nearby target reuses the draw."""
    dist = RadiusDistribution("uniform", 0.01, 0.02)
    rsa = generate(UNIT, dist, seed=9, fraction=0.3)
    grow = generate(UNIT, dist, seed=9, fraction=0.3, method="grow")
    np.testing.assert_array_equal(np.sort(rsa.radii), np.sort(grow.radii))
    a = generate(UNIT, dist, seed=9, fraction=0.5, method="grow")
    c = generate(UNIT, dist, seed=9, fraction=0.5 * (1 - 1e-12), method="grow")
    assert len(a) > len(rsa)
    np.testing.assert_array_equal(np.sort(a.radii), np.sort(c.radii))


# ---------------------------------------------------------------- jamming and the denser method

def test_rsa_jams_below_the_target_exit_3_and_no_file(tmp_path):
    out = tmp_path / "a.csv"
    res = CliRunner().invoke(cli, ["generate", "--fraction", "0.6", "--radius", "0.02", "--box", "0,0,1,1",
                                   "--seed", "1", "--max-attempts", "20000", "-o", str(out)])
    assert res.exit_code == EXIT_JAMMED
    assert res.stderr.startswith("gdmesh: error: RSA jammed at area fraction 0.")
    assert "0.547" in res.stderr and "--method grow" in res.stderr
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_rsa_jamming_fraction_of_equal_discs():
    with pytest.raises(JammedError) as err:
        generate(Box(0, 0, 40, 40), RadiusDistribution("uniform", 0.5, 0.5), seed=3, fraction=0.6)
    reached = float(str(err.value).split("area fraction ")[1].split()[0])
    assert 0.50 < reached < 0.547  # the box walls lower the limit a little


def test_grow_reaches_beyond_rsa_jamming():
    dist = RadiusDistribution("uniform", 0.01, 0.01)
    inc = generate(UNIT, dist, seed=1, fraction=0.75, method="grow")
    check_packing(inc, 0.01, 0.01)
    assert achieved_fraction(inc) >= 0.75


def test_grow_polydisperse_dense_with_gap():
    inc = generate(UNIT, RadiusDistribution("uniform", 0.01, 0.04), seed=2, fraction=0.7, method="grow",
                   gap=0.0005, margin=0.005)
    check_packing(inc, 0.01, 0.04, 0.0005, 0.005)


def test_grow_jams_with_a_plain_message(tmp_path, monkeypatch):
    import gdmesh.generate.grow as grow

    monkeypatch.setattr(grow, "FIRE_ITERS", 300)  # jam sooner, same logic
    out = tmp_path / "a.json"
    res = CliRunner().invoke(cli, ["generate", "--fraction", "0.89", "--radius", "0.03", "--box", "0,0,1,1",
                                   "--seed", "1", "--method", "grow", "-o", str(out)])
    assert res.exit_code == EXIT_JAMMED
    assert "growth jammed at area fraction 0." in res.stderr and "0.84" in res.stderr
    assert not out.exists()


# ---------------------------------------------------------------- errors

@pytest.mark.parametrize("args,message", [
    (["-n", "5", "--radius", "0.2:0.1"], "RMIN must be <= RMAX"),
    (["-n", "5", "--radius", "0:0.1"], "> 0"),
    (["-n", "5", "--radius", "a:b"], "numbers"),
    (["-n", "5", "--radius", "0.1", "--box", "0,0,-1,1"], "x1 > x0"),
    (["-n", "5", "--radius", "0.1", "--box", "0,0,1"], "four numbers"),
    (["-n", "5", "--radius", "0.1", "--gap", "-0.1"], ">= 0"),
    (["-n", "5", "--radius", "0.1", "--margin", "inf"], ">= 0"),
    (["-n", "0", "--radius", "0.1"], "whole number >= 1"),
    (["-n", "2.5", "--radius", "0.1"], "whole number >= 1"),
    (["--fraction", "1", "--radius", "0.1"], "strictly between 0 and 1"),
    (["--fraction", "0", "--radius", "0.1"], "strictly between 0 and 1"),
    (["--radius", "0.1"], "exactly one of -n/--count and --fraction"),
    (["-n", "5", "--fraction", "0.2", "--radius", "0.1"], "exactly one of"),
    (["-n", "5", "--radius", "0.1", "--seed", "-3"], "x>=0"),
    (["-n", "5", "--radius", "0.01:0.1", "--distribution", "bimodal:0.05,0.2,0.5"], "R2=0.2 lies outside"),
    (["-n", "5", "--radius", "0.01:0.1", "--distribution", "bimodal:0.05,0.06,1.5"], "P must be in [0, 1]"),
    (["-n", "5", "--radius", "0.01:0.1", "--distribution", "bimodal:0.05"], "bimodal:R1,R2,P"),
    (["-n", "5", "--radius", "0.01:0.1", "--distribution", "lognormal:1,0"], "SIGMA must be > 0"),
    (["-n", "5", "--radius", "0.01:0.1", "--distribution", "lognormal:5,0.1"], "almost no mass"),
    (["-n", "5", "--radius", "0.01:0.1", "--distribution", "normal"], "unknown distribution"),
    (["-n", "5", "--radius", "0.1", "-o", "out.txt"], ".csv or .json"),
    (["-n", "5", "--radius", "0.1", "-o", "no/such/dir/a.csv"], "does not exist"),
    (["-n", "5", "--radius", "0.6"], "does not fit in the box"),
    (["-n", "5", "--radius", "0.3", "--margin", "0.25"], "with margin 0.25"),
    (["-n", "100", "--radius", "0.1"], "cannot fit"),
    (["-n", "1", "--radius", "0.1", "--method", "shake"], "'shake' is not one of"),
])
def test_bad_arguments_exit_2_with_a_clear_message(tmp_path, monkeypatch, args, message):
    monkeypatch.chdir(tmp_path)
    defaults = {"--box": "0,0,1,1", "--seed": "1", "-o": "out.csv"}
    full = list(args) + [x for k, v in defaults.items() if k not in args for x in (k, v)]
    res = CliRunner().invoke(cli, ["generate", *full])
    assert res.exit_code == 2, res.output
    assert message in res.stderr
    assert "Traceback" not in res.stderr and list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------- the vectorized rounds equal sequential addition

def sequential_reference(radii, box, rng, gap, margin, max_attempts, batch):
    """The same rounds and the same random numbers, decided one trial at a time by brute force."""
    n = len(radii)
    lo_x, lo_y = box.x0 + margin + radii, box.y0 + margin + radii
    span_x, span_y = box.x1 - box.x0 - 2 * (margin + radii), box.y1 - box.y0 - 2 * (margin + radii)
    pending = np.arange(n)
    px, py, pr, order = [], [], [], []
    since = 0
    while len(pending) and since < max_attempts:
        disc = _round_layout(pending, batch)
        u = rng.random((len(disc), 2))
        x = lo_x[disc] + u[:, 0] * span_x[disc]
        y = lo_y[disc] + u[:, 1] * span_y[disc]
        placed = set()
        for k in range(len(disc)):
            d = int(disc[k])
            if d in placed:
                continue
            since += 1
            r = radii[d]
            if all((xj - x[k]) ** 2 + (yj - y[k]) ** 2 >= (rj + (r + gap)) ** 2 for xj, yj, rj in zip(px, py, pr)):
                px.append(x[k]), py.append(y[k]), pr.append(r), order.append(d)
                placed.add(d)
                since = 0
        pending = np.array([d for d in pending if d not in placed], dtype=np.int64)
    return np.column_stack([px, py]), np.array(pr), np.array(order), len(pending) > 0


def five_to_one(n):
    return np.sort(np.random.default_rng(0).uniform(0.02, 0.1, n))[::-1]


def ten_to_one(n):
    return np.array([0.1] * 20 + [0.01] * (n - 20))  # many small discs per grid cell: slots overflow


@pytest.mark.parametrize("make,n,fraction_box,gap,margin,batch", [
    (five_to_one, 300, 4.0, 0.0, 0.0, 64),  # many rounds, conflicts inside rounds
    (five_to_one, 400, 1.2, 0.01, 0.02, 128),  # dense: jams, rounds with many trials per disc
    (five_to_one, 150, 3.0, 0.0, 0.0, 4096),  # one huge first round: long conflict chains
    (ten_to_one, 800, 1.8, 0.0, 0.0, 256),
])
def test_vectorized_rsa_equals_sequential_addition(monkeypatch, make, n, fraction_box, gap, margin, batch):
    import gdmesh.generate.rsa as rsa_module

    widest = []
    add = rsa_module._Grid.add
    monkeypatch.setattr(rsa_module._Grid, "add", lambda g, *a: (add(g, *a), widest.append(g.x.shape[1])))
    radii = make(n)
    side = math.sqrt(fraction_box * np.sum(np.pi * radii**2))
    box = Box(0.0, 0.0, side, side)
    got = rsa(radii, box, np.random.default_rng(42), gap, margin, max_attempts=3000, batch=batch)
    c, r, order, jammed = sequential_reference(radii, box, np.random.default_rng(42), gap, margin, 3000, batch)
    np.testing.assert_array_equal(got.order, order)
    np.testing.assert_array_equal(got.centres, c)
    np.testing.assert_array_equal(got.radii, r)
    assert got.jammed == jammed
    if make is ten_to_one:
        assert max(widest) > 4  # the slot arrays grew
