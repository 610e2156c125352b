"""Points of the bisector of two sites, by the boundary parameter of the first.

For a channel between sites a and b, x(s) is the point of their bisector whose
nearest point on a has parameter s (gdp.md: rho along the ray from c_a; for
two box sides, the foot on side a moved along n_a). The channel map is then
J(s, lam) = (1 - lam) proj_a(x(s)) + lam proj_b(x(s)).
"""

from __future__ import annotations

import numpy as np


def bisector_point(sites, a, b, s):
    """x(s) (..., 2), and a mask where it is at infinity (hull ends).

    ``a`` must be a disc unless both a and b are box sides. At infinity (the
    asymptote of an unbounded edge) x is returned as c_a + u(s): callers use
    only its direction there.
    """
    a, b, s = np.broadcast_arrays(np.asarray(a), np.asarray(b), np.asarray(s, float))
    n_d = sites.n_discs
    u = np.stack([np.cos(s), np.sin(s)], axis=-1)
    ai = np.where(a < n_d, a, 0)
    bi = np.where(b < n_d, b, 0)
    ca, ra = sites.centres[ai], sites.radii[ai]
    # b a disc: rho = (|d|^2 - (r_b - r_a)^2) / (2 ((r_b - r_a) - d.u)), d = c_a - c_b
    d = ca - sites.centres[bi]
    dr = sites.radii[bi] - ra
    num = np.einsum("...k,...k->...", d, d) - dr * dr
    den = 2.0 * (dr - np.einsum("...k,...k->...", d, u))
    if len(sites.offsets):
        wb = np.where(b < n_d, 0, b - n_d)
        n, off = sites.normals[wb], sites.offsets[wb]
        # b a side: rho = (h + r_a) / (1 - n.u), h = n.c_a - b
        side_num = np.einsum("...k,...k->...", n, ca) - off + ra
        side_den = 1.0 - np.einsum("...k,...k->...", n, u)
        num = np.where(b < n_d, num, side_num)
        den = np.where(b < n_d, den, side_den)
    at_inf = ~(den > 1e-300 * np.abs(num))
    with np.errstate(divide="ignore", invalid="ignore"):
        rho = np.where(at_inf, 1.0, num / np.where(at_inf, 1.0, den))
    x = ca + rho[..., None] * u
    both_sides = (a >= n_d) & (b >= n_d)
    if np.any(both_sides):
        wa = np.where(a >= n_d, a - n_d, 0)
        wb = np.where(b >= n_d, b - n_d, 0)
        na, nb = sites.normals[wa], sites.normals[wb]
        tau = np.stack([-na[..., 1], na[..., 0]], axis=-1)
        foot = s[..., None] * tau + sites.offsets[wa][..., None] * na
        # x = foot + t n_a with n_b.x - b_b = t
        with np.errstate(divide="ignore", invalid="ignore"):  # rows that are not two sides
            t = (np.einsum("...k,...k->...", nb, foot) - sites.offsets[wb]) / (1.0 - np.einsum("...k,...k->...", na, nb))
        x = np.where(both_sides[..., None], foot + t[..., None] * na, x)
        at_inf = at_inf & ~both_sides
    return x, at_inf


def channel_points(sites, a, b, s):
    """The channel's two boundary points at parameter s: proj_a(x(s)), proj_b(x(s))."""
    a, b, s = np.broadcast_arrays(np.asarray(a), np.asarray(b), np.asarray(s, float))
    x, at_inf = bisector_point(sites, a, b, s)
    pa = sites.project(x, a)
    pb = sites.project(x, b)
    if np.any(at_inf):
        # the outer common tangent: both touch points have the same normal u(s)
        u = np.stack([np.cos(s), np.sin(s)], axis=-1)
        bi = np.where(b < sites.n_discs, b, 0)
        ai = np.where(a < sites.n_discs, a, 0)
        pa = np.where(at_inf[..., None], sites.centres[ai] + sites.radii[ai][..., None] * u, pa)
        pb = np.where(at_inf[..., None], sites.centres[bi] + sites.radii[bi][..., None] * u, pb)
    return pa, pb
