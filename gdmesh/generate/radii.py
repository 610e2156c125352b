"""Radius distributions on [RMIN, RMAX], drawn reproducibly.

Every radius costs exactly one ``rng.random()`` double, whatever the
distribution (the lognormal is truncated by inverting its CDF, not by
rejection), so drawing in chunks gives the same radii as one big draw and the
radii do not depend on how many are drawn at a time.

* ``uniform``            r uniform on [RMIN, RMAX];
* ``lognormal:MU,SIGMA`` log(r) normal with mean MU and standard deviation
  SIGMA (natural log, r in the units of the box), truncated to [RMIN, RMAX];
* ``bimodal:R1,R2,P``    r = R1 with probability P, else R2 (both within
  [RMIN, RMAX]).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gdmesh.errors import InputError

KINDS = ("uniform", "lognormal", "bimodal")


@dataclass(frozen=True)
class RadiusDistribution:
    """A radius law on [rmin, rmax]; ``params`` as in the module docstring."""

    kind: str
    rmin: float
    rmax: float
    params: tuple[float, ...] = ()

    def __post_init__(self):
        if not (math.isfinite(self.rmin) and math.isfinite(self.rmax)) or self.rmin <= 0:
            raise InputError(f"--radius: radii must be finite and > 0 (got {self.rmin:g}:{self.rmax:g})")
        if self.rmin > self.rmax:
            raise InputError(f"--radius: RMIN must be <= RMAX (got {self.rmin:g}:{self.rmax:g})")
        if self.kind == "lognormal":
            mu, sigma = self.params
            if sigma <= 0:
                raise InputError(f"--distribution: lognormal SIGMA must be > 0 (got {sigma:g})")
            if self.rmin < self.rmax and self._lognormal_cdf_bounds()[2] < 1e-9:
                raise InputError(f"--distribution: lognormal:{mu:g},{sigma:g} puts almost no mass in "
                                 f"--radius {self.rmin:g}:{self.rmax:g} (MU and SIGMA are the mean and "
                                 f"standard deviation of log(r))")
        elif self.kind == "bimodal":
            r1, r2, p = self.params
            for name, r in (("R1", r1), ("R2", r2)):
                if not self.rmin <= r <= self.rmax:
                    raise InputError(f"--distribution: bimodal {name}={r:g} lies outside "
                                     f"--radius {self.rmin:g}:{self.rmax:g}")
            if not 0 <= p <= 1:
                raise InputError(f"--distribution: bimodal P must be in [0, 1] (got {p:g})")

    def _lognormal_cdf_bounds(self):
        from scipy.special import ndtr  # imported here: it slows down every gdmesh start-up

        mu, sigma = self.params
        za, zb = (math.log(self.rmin) - mu) / sigma, (math.log(self.rmax) - mu) / sigma
        # work in the lower tail, where ndtr keeps its relative precision
        flip = za + zb > 0
        if flip:
            za, zb = -zb, -za
        return float(ndtr(za)), float(ndtr(zb)), float(ndtr(zb) - ndtr(za)), flip

    def draw(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` radii, each from one ``rng.random()``; always within [rmin, rmax]."""
        return self.quantile(rng.random(n))

    def quantile(self, u: np.ndarray) -> np.ndarray:
        """The radii at probabilities ``u`` in [0, 1) (inverse CDF, vectorized)."""
        if self.kind == "uniform" or self.rmin == self.rmax:
            r = self.rmin + (self.rmax - self.rmin) * u
        elif self.kind == "lognormal":
            from scipy.special import ndtri

            mu, sigma = self.params
            fa, fb, _, flip = self._lognormal_cdf_bounds()
            z = ndtri(fa + (fb - fa) * u)
            r = np.exp(mu + sigma * (-z if flip else z))
        else:
            r1, r2, p = self.params
            r = np.where(u < p, r1, r2)
        return np.clip(r, self.rmin, self.rmax)  # round-off of exp/ndtri only

    def mean_area(self) -> float:
        """E[pi r^2], for estimating how many discs a fraction needs."""
        if self.kind == "uniform":
            a, b = self.rmin, self.rmax
            return math.pi * (a * a + a * b + b * b) / 3
        if self.kind == "bimodal":
            r1, r2, p = self.params
            return math.pi * (p * r1 * r1 + (1 - p) * r2 * r2)
        u = (np.arange(4096) + 0.5) / 4096  # midpoint rule over the quantiles
        return float(np.mean(math.pi * self.quantile(u) ** 2))


def parse_radius(text: str) -> tuple[float, float]:
    """"RMIN:RMAX" or "R" (equal discs) -> (rmin, rmax); raises ValueError."""
    parts = text.split(":")
    if len(parts) not in (1, 2):
        raise ValueError(f"expected RMIN:RMAX or R, got {text!r}")
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise ValueError(f"expected RMIN:RMAX or R (numbers), got {text!r}") from None
    rmin, rmax = values[0], values[-1]
    if not (math.isfinite(rmin) and math.isfinite(rmax)) or rmin <= 0:
        raise ValueError(f"radii must be finite and > 0, got {text!r}")
    if rmin > rmax:
        raise ValueError(f"RMIN must be <= RMAX, got {text!r}")
    return rmin, rmax


def parse_distribution(text: str, rmin: float, rmax: float) -> RadiusDistribution:
    """"uniform" | "lognormal:MU,SIGMA" | "bimodal:R1,R2,P" -> RadiusDistribution.

    Raises InputError naming what is wrong.
    """
    kind, _, rest = text.partition(":")
    kind = kind.strip().lower()
    counts = {"uniform": 0, "lognormal": 2, "bimodal": 3}
    if kind not in counts:
        raise InputError(f"--distribution: unknown distribution {kind!r} "
                         f"(known: uniform, lognormal:MU,SIGMA, bimodal:R1,R2,P)")
    want = counts[kind]
    fields = [f for f in rest.split(",")] if rest.strip() else []
    usage = {"uniform": "uniform", "lognormal": "lognormal:MU,SIGMA", "bimodal": "bimodal:R1,R2,P"}[kind]
    if len(fields) != want:
        raise InputError(f"--distribution: expected {usage}, got {text!r}")
    try:
        params = tuple(float(f) for f in fields)
    except ValueError:
        raise InputError(f"--distribution: expected {usage} with numbers, got {text!r}") from None
    if not all(math.isfinite(p) for p in params):
        raise InputError(f"--distribution: parameters must be finite numbers, got {text!r}")
    return RadiusDistribution(kind, rmin, rmax, params)
