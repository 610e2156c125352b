"""Points of the bisector of two sites, by the boundary parameter of the first.

For a channel between sites a and b, x(s) is the point of their bisector whose
nearest point on a has parameter s (gdp.md: rho along the ray from c_a; for
two box sides, the foot on side a moved along n_a). The channel map is then
J(s, lam) = (1 - lam) proj_a(x(s)) + lam proj_b(x(s)).
"""

from __future__ import annotations

import numpy as np

CHUNK = 1 << 15  # points per pass of channel_points


def bisector_point(sites, a, b, s):
    """x(s) (..., 2), and a mask where it is at infinity (hull ends).

    ``a`` must be a disc unless both a and b are box sides. At infinity (the
    asymptote of an unbounded edge) x is returned as c_a + u(s): callers use
    only its direction there. Each kind of pair is computed on its own rows.
    """
    a, b, s = np.broadcast_arrays(np.asarray(a), np.asarray(b), np.asarray(s, float))
    shape = s.shape
    a, b, s = a.reshape(-1), b.reshape(-1), s.reshape(-1)
    n_d = sites.n_discs
    x = np.empty((len(s), 2))
    at_inf = np.zeros(len(s), bool)
    a_disc, b_disc = a < n_d, b < n_d
    for rows, side in ((np.flatnonzero(a_disc & b_disc), False), (np.flatnonzero(a_disc & ~b_disc), True)):
        if not len(rows):
            continue
        ca, ra = sites.centres[a[rows]], sites.radii[a[rows]]
        ux, uy = np.cos(s[rows]), np.sin(s[rows])
        if side:
            # b a side: rho = (h + r_a) / (1 - n.u), h = n.c_a - b
            w = b[rows] - n_d
            nrm = sites.normals[w]
            num = nrm[:, 0] * ca[:, 0] + nrm[:, 1] * ca[:, 1] - sites.offsets[w] + ra
            den = 1.0 - (nrm[:, 0] * ux + nrm[:, 1] * uy)
        else:
            # b a disc: rho = (|d|^2 - (r_b - r_a)^2) / (2 ((r_b - r_a) - d.u)), d = c_a - c_b
            d = ca - sites.centres[b[rows]]
            dr = sites.radii[b[rows]] - ra
            num = d[:, 0] ** 2 + d[:, 1] ** 2 - dr * dr
            den = 2.0 * (dr - (d[:, 0] * ux + d[:, 1] * uy))
        inf = ~(den > 1e-300 * np.abs(num))
        with np.errstate(divide="ignore", invalid="ignore"):
            rho = np.where(inf, 1.0, num / np.where(inf, 1.0, den))
        x[rows, 0] = ca[:, 0] + rho * ux
        x[rows, 1] = ca[:, 1] + rho * uy
        at_inf[rows] = inf
    rows = np.flatnonzero(~a_disc & ~b_disc)
    if len(rows):
        wa, wb = a[rows] - n_d, b[rows] - n_d
        na, nb = sites.normals[wa], sites.normals[wb]
        tau = np.stack([-na[:, 1], na[:, 0]], axis=-1)
        foot = s[rows, None] * tau + sites.offsets[wa][:, None] * na
        # x = foot + t n_a with n_b.x - b_b = t
        t = (np.einsum("ij,ij->i", nb, foot) - sites.offsets[wb]) / (1.0 - np.einsum("ij,ij->i", na, nb))
        x[rows] = foot + t[:, None] * na
    return x.reshape(shape + (2,)), at_inf.reshape(shape)


def channel_points(sites, a, b, s):
    """The channel's two boundary points at parameter s: proj_a(x(s)), proj_b(x(s))."""
    a, b, s = np.broadcast_arrays(np.asarray(a), np.asarray(b), np.asarray(s, float))
    shape = s.shape
    a, b, s = a.reshape(-1), b.reshape(-1), s.reshape(-1)
    pa, pb = np.empty((len(s), 2)), np.empty((len(s), 2))
    # in chunks: the temporaries stay in cache (3x faster on millions of points)
    for k in range(0, len(s), CHUNK):
        sl = slice(k, k + CHUNK)
        pa[sl], pb[sl] = channel_points_flat(sites, a[sl], b[sl], s[sl])
    return pa.reshape(shape + (2,)), pb.reshape(shape + (2,))


def channel_points_flat(sites, a, b, s):
    """channel_points of flat arrays in one pass (callers chunk them)."""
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
