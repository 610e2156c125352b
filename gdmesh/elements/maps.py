"""The exact parametrizations of partition elements, vectorized.

Channel E between sites a and b (gdp.md, generalizing the paper's eq. (19)):
    J_E(s, lam) = (1 - lam) proj_a(x(s)) + lam proj_b(x(s)),  s in [alpha, beta], lam in [0, 1],
x(s) the bisector point whose foot on a has parameter s. Nodes placed by it lie
on the true geometry: lam = 0 on site a, lam = 1 on site b, and the ends
s = alpha, beta are exactly the sides of the neighbouring triangles.
Triangle: barycentric coordinates over its three touching points.
"""

from __future__ import annotations

import numpy as np

from gdmesh.geometry.bisector import CHUNK, channel_points_flat


def channel_map(part, channel, s, lam):
    """J_E(s, lam) for channels ``channel`` (broadcast with s and lam); returns (..., 2)."""
    channel, s, lam = np.broadcast_arrays(np.asarray(channel), np.asarray(s, float), np.asarray(lam, float))
    shape = s.shape
    channel, s, lam = channel.reshape(-1), s.reshape(-1), lam.reshape(-1)
    out = np.empty((len(s), 2))
    for k in range(0, len(s), CHUNK):  # cache-sized passes, as in channel_points
        sl = slice(k, k + CHUNK)
        sites = part.channel_sites[channel[sl]]
        pa, pb = channel_points_flat(part.sites, sites[:, 0], sites[:, 1], s[sl])
        out[sl] = (1.0 - lam[sl, None]) * pa + lam[sl, None] * pb  # exactly pa, pb at lam = 0, 1
    return out.reshape(shape + (2,))


def triangle_map(part, triangle, bary):
    """Points of triangles ``triangle`` (...) at barycentric coordinates ``bary`` (..., 3)."""
    p = part.triangle_points[np.asarray(triangle)]
    return np.einsum("...k,...kd->...d", np.asarray(bary, float), p)
