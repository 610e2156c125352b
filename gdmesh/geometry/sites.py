"""Sites of the partition: the discs, then (box mode) the four box sides.

Every later stage refers to sites by index: 0..N-1 are the input inclusions
in input order, N..N+3 the box sides bottom, right, top, left (counterclockwise
around the box). A side is the line n.x = b with n its inward unit normal; for
points in the box its distance is n.x - b.

Parameter of a site's boundary (used by channel ranges): on a disc, the angle
s of the point c + r (cos s, sin s); on a side, s = tau.p with tau = n rotated
by +90 degrees, so s increases counterclockwise around the site, as the angle
does on a disc.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numba import njit

from gdmesh.geometry.grid import BucketGrid, bucket_grid
from gdmesh.inclusions.model import Box

SIDE_NAMES = ("bottom", "right", "top", "left")


@dataclass
class Sites:
    """centres (N,2), radii (N,) of the discs; normals (W,2), offsets (W,) of the sides (W = 0 or 4)."""

    centres: np.ndarray
    radii: np.ndarray
    normals: np.ndarray
    offsets: np.ndarray
    box: Box | None

    @classmethod
    def build(cls, centres, radii, box: Box | None) -> "Sites":
        if box is None:
            normals, offsets = np.zeros((0, 2)), np.zeros(0)
        else:
            normals = np.array([[0.0, 1.0], [-1.0, 0.0], [0.0, -1.0], [1.0, 0.0]])
            offsets = np.array([box.y0, -box.x1, -box.y1, box.x0])
        return cls(np.asarray(centres, float), np.asarray(radii, float), normals, offsets, box)

    @property
    def n_discs(self) -> int:
        return len(self.radii)

    @property
    def n_sites(self) -> int:
        return len(self.radii) + len(self.offsets)

    @cached_property
    def scale(self) -> float:
        """Size of the input, for absolute tolerances (computed once: the partition asks often)."""
        lo = (self.centres - self.radii[:, None]).min(axis=0)
        hi = (self.centres + self.radii[:, None]).max(axis=0)
        size = float(np.max(hi - lo))
        if self.box is not None:
            size = max(size, self.box.size)
        return size

    @cached_property
    def grid(self) -> BucketGrid:
        """A bucket grid over the disc centres (built once: the walks and the certificate search it)."""
        return bucket_grid(self.centres)

    @cached_property
    def magnitude(self) -> float:
        """Size of the coordinates: the input size, or the largest coordinate if
        larger (a point computed from them carries round-off of this size)."""
        mag = self.scale
        if self.n_discs:
            mag = max(mag, float(np.abs(self.centres).max()))
        if self.box is not None:
            b = self.box
            mag = max(mag, abs(b.x0), abs(b.x1), abs(b.y0), abs(b.y1))
        return mag

    def side_segments(self) -> np.ndarray:
        """(W, 2, 2): each side's end points, counterclockwise around the box."""
        if self.box is None:
            return np.zeros((0, 2, 2))
        b = self.box
        corners = np.array([[b.x0, b.y0], [b.x1, b.y0], [b.x1, b.y1], [b.x0, b.y1]])
        return np.stack([corners, np.roll(corners, -1, axis=0)], axis=1)

    def project(self, x: np.ndarray, site: np.ndarray) -> np.ndarray:
        """Nearest point of each site to x (x outside the site); broadcasts x (..., 2) with site (...)."""
        site = np.asarray(site)
        shape = np.broadcast_shapes(x.shape[:-1], site.shape)
        xf = np.broadcast_to(x, shape + (2,)).reshape(-1, 2)
        sf = np.broadcast_to(site, shape).reshape(-1)
        out = _project(np.ascontiguousarray(xf), np.ascontiguousarray(sf, np.int64), self.centres, self.radii,
                       self.normals, self.offsets, self.n_discs)
        return out.reshape(shape + (2,))

    def parameter(self, p: np.ndarray, site: np.ndarray) -> np.ndarray:
        """The boundary parameter s of points p lying on the sites (see module doc)."""
        site = np.asarray(site)
        shape = np.broadcast_shapes(p.shape[:-1], site.shape)
        pf = np.ascontiguousarray(np.broadcast_to(p, shape + (2,)).reshape(-1, 2))
        sf = np.ascontiguousarray(np.broadcast_to(site, shape).reshape(-1), np.int64)
        return _parameter(pf, sf, self.centres, self.normals, self.n_discs).reshape(shape)


def spatial_order(centres: np.ndarray) -> np.ndarray:
    """A permutation putting points in Morton (Z-curve) order on a 2^16 grid,
    so that points near in the plane are mostly near in memory."""
    if len(centres) < 2:
        return np.arange(len(centres))
    lo = centres.min(axis=0)
    span = float(np.max(centres.max(axis=0) - lo)) or 1.0
    q = np.minimum((centres - lo) * (65535.0 / span), 65535).astype(np.uint64)

    def spread(x):  # insert a zero bit between the 16 bits of x
        x = (x | (x << 8)) & 0x00FF00FF
        x = (x | (x << 4)) & 0x0F0F0F0F
        x = (x | (x << 2)) & 0x33333333
        return (x | (x << 1)) & 0x55555555

    return np.argsort(spread(q[:, 0]) | (spread(q[:, 1]) << np.uint64(1)), kind="stable")


@njit(cache=True, nogil=True, error_model="numpy")
def _project(x, site, centres, radii, normals, offsets, n):
    out = np.empty_like(x)
    for r in range(len(x)):
        k = site[r]
        if k < n:
            cx, cy = centres[k, 0], centres[k, 1]
            vx, vy = x[r, 0] - cx, x[r, 1] - cy
            norm = np.sqrt(vx * vx + vy * vy)
            scale = radii[k] / (norm if norm > 0 else 1.0)
            out[r, 0] = cx + scale * vx
            out[r, 1] = cy + scale * vy
        else:
            w = k - n
            h = x[r, 0] * normals[w, 0] + x[r, 1] * normals[w, 1] - offsets[w]
            out[r, 0] = x[r, 0] - h * normals[w, 0]
            out[r, 1] = x[r, 1] - h * normals[w, 1]
    return out


@njit(cache=True, nogil=True)
def _parameter(p, site, centres, normals, n):
    """The angle around a disc; on a side, tau . p with tau the inward normal turned by +90 degrees."""
    out = np.empty(len(p))
    for r in range(len(p)):
        k = site[r]
        if k < n:
            out[r] = np.arctan2(p[r, 1] - centres[k, 1], p[r, 0] - centres[k, 0])
        else:
            out[r] = p[r, 0] * -normals[k - n, 1] + p[r, 1] * normals[k - n, 0]
    return out
