"""Random microstructures: non-overlapping discs in a box, reproducible from a seed.

``generate()`` draws the radii, sorts them large to small and places them with
random sequential addition (module ``rsa``) or, for denser packings, by growth
from an RSA start (module ``grow``). The seed feeds ``numpy.random.SeedSequence``;
its two spawned ``PCG64`` streams give the radii and the positions, so the radii
do not depend on the placement method.

Reproducibility: the same arguments give the same discs, bit for bit, with the
same versions of gdmesh, numpy and scipy; nothing depends on timing, threads or
the batch a trial fell into beyond the documented round rule. Uniform and
bimodal radii placed by RSA use only correctly rounded arithmetic (+ - * and
comparisons), so they also agree across machines; lognormal radii go through
exp and the normal quantile, whose last bits may differ between platforms.
"""

from __future__ import annotations

import math

import numpy as np

from gdmesh.errors import EXIT_JAMMED, GdmeshError, InputError
from gdmesh.generate.radii import RadiusDistribution, parse_distribution, parse_radius
from gdmesh.generate.rsa import MAX_ATTEMPTS, rsa as _rsa  # keeps gdmesh.generate.rsa the module
from gdmesh.inclusions.model import Box, InclusionSet

__all__ = ["generate", "draw_radii", "achieved_fraction", "JammedError", "RadiusDistribution",
           "parse_distribution", "parse_radius", "METHODS", "MAX_ATTEMPTS"]

METHODS = ("rsa", "grow")
#: upper bound on the number of discs one call makes (memory, and a typo guard)
MAX_DISCS = 10_000_000


class JammedError(GdmeshError):
    """The method could not place all discs: the packing jammed (exit code 3)."""

    exit_code = EXIT_JAMMED


def _streams(seed: int):
    radii_seq, place_seq = np.random.SeedSequence(seed).spawn(2)
    return np.random.Generator(np.random.PCG64(radii_seq)), np.random.Generator(np.random.PCG64(place_seq))


def draw_radii(dist: RadiusDistribution, rng: np.random.Generator, n: int | None = None,
               area: float | None = None) -> np.ndarray:
    """``n`` radii, or (``area``) radii until their total area first reaches ``area``.

    Returned sorted large to small (the placement priority).
    """
    if n is not None:
        r = dist.draw(rng, n)
    else:
        chunk = int(min(MAX_DISCS, max(1024, 1.1 * area / dist.mean_area())))
        parts, total = [], 0.0
        while True:
            part = dist.draw(rng, chunk)
            cum = total + np.cumsum(np.pi * part * part)
            hit = np.flatnonzero(cum >= area)
            if len(hit):
                parts.append(part[: hit[0] + 1])
                break
            parts.append(part)
            total = float(cum[-1])
        r = np.concatenate(parts)
    return np.sort(r)[::-1].copy()


def generate(box: Box, dist: RadiusDistribution, seed: int, n: int | None = None,
             fraction: float | None = None, gap: float = 0.0, margin: float = 0.0, method: str = "rsa",
             max_attempts: int = MAX_ATTEMPTS, progress=None) -> InclusionSet:
    """Non-overlapping discs in ``box``: ``n`` of them, or up to area ``fraction``.

    With ``fraction`` the radii are drawn until their total area first reaches
    ``fraction * box.area`` (the last disc overshoots a little). Gaps between
    discs are >= ``gap``, distances to the box sides >= ``margin``. Raises
    InputError for impossible requests and JammedError when the method jams.
    """
    if (n is None) == (fraction is None):
        raise InputError("give either a number of discs or an area fraction")
    if method not in METHODS:
        raise InputError(f"unknown method {method!r} (known: {', '.join(METHODS)})")
    inner_w, inner_h = box.x1 - box.x0 - 2 * margin, box.y1 - box.y0 - 2 * margin
    if 2 * dist.rmax > min(inner_w, inner_h):
        raise InputError(f"a disc of radius {dist.rmax:g} does not fit in the box"
                         + (f" with margin {margin:g}" if margin else ""))
    expected = n if n is not None else fraction * box.area / dist.mean_area()
    if expected > MAX_DISCS:
        raise InputError(f"that takes about {expected:.3g} discs; at most {MAX_DISCS} per call")
    radii_rng, place_rng = _streams(seed)
    radii = draw_radii(dist, radii_rng, n=n, area=None if fraction is None else fraction * box.area)
    wanted = float(np.sum(np.pi * radii**2)) / box.area
    if wanted * box.area > inner_w * inner_h:
        raise InputError(f"{len(radii)} discs of these radii cover {wanted:.3g} of the box: they cannot fit")
    if method == "grow":
        from gdmesh.generate.grow import grow

        res = grow(radii, box, place_rng, gap, margin, max_attempts, progress)
    else:
        res = _rsa(radii, box, place_rng, gap, margin, max_attempts, progress=progress)
    if res.jammed:
        raise JammedError(_jam_message(method, res, len(radii), box, fraction, wanted, max_attempts))
    return InclusionSet.discs(res.centres, res.radii, box=box, source="<generate>")


def _jam_message(method, res, total, box, fraction, wanted, max_attempts) -> str:
    reached = float(np.sum(np.pi * res.radii**2)) / box.area
    target = f"target {fraction:g}" if fraction is not None else f"{total} discs would cover {wanted:.4f}"
    if method == "rsa":
        return (f"RSA jammed at area fraction {reached:.4f} ({target}): {len(res.radii)} of {total} discs placed, "
                f"then {max_attempts} trial positions in a row failed. Random sequential addition cannot "
                f"pass its jamming limit (about 0.547 for equal discs); --method grow packs denser")
    if res.scale == 0.0:
        return (f"growth could not start: with gap and margin even the shrunken discs do not fit by RSA "
                f"({target}); ask for a smaller --gap or --margin, or fewer discs")
    return (f"growth jammed at area fraction {reached:.4f} ({target}), the radii at {res.scale:.4f} of their "
            f"drawn values. Random disc packings jam near 0.84 (less with a gap or a margin); "
            f"ask for a lower fraction")


def achieved_fraction(inc: InclusionSet) -> float:
    """Area fraction of the discs in their box."""
    return float(np.sum(math.pi * inc.radii**2)) / inc.box.area
