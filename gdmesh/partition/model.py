"""The generalized Delaunay partition as plainly shaped arrays.

Sites: 0..N-1 the discs (input order), then N..N+3 the box sides (box mode).
    T triangles, E channels:
triangle_sites   (T, 3) int   the three sites, counterclockwise around the circle
triangle_points  (T, 3, 2)    touching point on each of those sites (the corners)
triangle_center  (T, 2), triangle_radius (T,): the empty tangent circle
triangle_split   (T,)  int    -1, or the id of the co-circular polygon that was
                              split into this and other triangles (see split_*)
channel_sites    (E, 2) int   (a, b): a is a disc unless both are box sides
channel_triangles (E, 2) int  triangle at the start / end of the range; -1 marks
                              a hull end (the outer tangent) or a box corner
channel_range    (E, 2)       [alpha, beta] of the parameter s on site a (angle on
                              a disc; tau.p on a box side, see geometry/sites.py),
                              beta >= alpha
channel_corners  (E, 4, 2)    J(alpha,0), J(beta,0), J(beta,1), J(alpha,1)
triangle_channels (T, 3) int  channel across the side from corner k to corner k+1
triangle_neighbors (T, 3)     (derived) the triangle at that channel's other end, or -1
site_channels_indptr (V+1,), site_channels (2E,): channels of each site (CSR)
split_sites_indptr, split_sites: the sites of each co-circular polygon, CCW,
                              fanned from its smallest site index
The channel map is J(s, lam) = (1 - lam) proj_a(x(s)) + lam proj_b(x(s)),
see gdmesh.elements.maps.
All coordinates (sites, points, centres, radii, box-side parameters) are local to
the data: ``frame`` maps them back to the input's (gdmesh.geometry.frame; the
identity for data of ordinary size near the origin). Angles are the same in both.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from numba import njit

from gdmesh.geometry.frame import Frame
from gdmesh.geometry.sites import Sites


@dataclass
class Partition:
    sites: Sites
    triangle_sites: np.ndarray
    triangle_points: np.ndarray
    triangle_center: np.ndarray
    triangle_radius: np.ndarray
    triangle_split: np.ndarray
    channel_sites: np.ndarray
    channel_triangles: np.ndarray
    channel_range: np.ndarray
    channel_corners: np.ndarray
    triangle_channels: np.ndarray
    site_channels_indptr: np.ndarray
    site_channels: np.ndarray
    split_sites_indptr: np.ndarray
    split_sites: np.ndarray
    certificate: dict = field(default_factory=dict)
    frame: Frame = field(default_factory=Frame.identity)

    def in_world(self) -> "Partition":
        """This partition in the input's coordinates (itself where the frame is the identity): for
        output and inspection; geometry is computed in the frame."""
        f = self.frame
        if f.is_identity:
            return self
        s = self.sites
        sites = Sites.build(f.to_world(s.centres), s.radii * f.unit, f.box_to_world(s.box))
        rng = self.channel_range.copy()
        on = np.flatnonzero(self.channel_sites[:, 0] >= s.n_discs)  # on a box side, s = tau . p
        nrm = s.normals[self.channel_sites[on, 0] - s.n_discs]
        rng[on] = f.parameter_to_world(rng[on], np.stack([-nrm[:, 1], nrm[:, 0]], axis=1))
        return replace(self, sites=sites, triangle_points=f.to_world(self.triangle_points),
                       triangle_center=f.to_world(self.triangle_center), triangle_radius=self.triangle_radius * f.unit,
                       channel_range=rng, channel_corners=f.to_world(self.channel_corners), frame=Frame.identity())

    @property
    def triangle_neighbors(self) -> np.ndarray:
        """(T, 3): the triangle across side k (through its channel), -1 at a hull
        or corner end (the scipy.spatial.Delaunay convention)."""
        return _neighbors(self.triangle_channels, self.channel_triangles)

    @property
    def n_sites(self) -> int:
        return self.sites.n_sites

    @property
    def n_triangles(self) -> int:
        return len(self.triangle_sites)

    @property
    def n_channels(self) -> int:
        return len(self.channel_sites)


@njit(cache=True, nogil=True)
def _neighbors(triangle_channels, channel_triangles):
    out = np.full(triangle_channels.shape, -1, np.int64)
    for t in range(len(triangle_channels)):
        for k in range(3):
            c = triangle_channels[t, k]
            if c >= 0:
                a, b = channel_triangles[c, 0], channel_triangles[c, 1]
                out[t, k] = b if a == t else a
    return out
