"""Coordinates local to the data: every stage computes in them, the writers map back.

The same geometry must give the same partition and mesh whatever its units and
origin. Doubles are scale-invariant only under powers of two, and only away
from overflow and underflow: squared distances of coordinates of 1e154
overflow, of 1e-200 underflow, and coordinates 1e9 sizes from the origin
cancel away the digits an area needs. So the input is moved into a frame:
``local = (world - origin) / unit``, ``unit`` a power of two near the data's
size (exact scaling), ``origin`` a multiple of ``unit`` near its centre (for
data far from the origin the subtraction is then exact, by Sterbenz's lemma).
Data of ordinary size near the origin keeps the identity frame, so its
numbers (and output bytes) are the input's own.

Supported: sizes (the box, or the inclusions' extent) from 1e-150 to 1e150
(areas, squares of lengths, must stay normal doubles when mapped back). An
offset is limited only by the input's own precision: coordinates 1e9 sizes
from the origin resolve 1e-7 of the size, and a mesh written there keeps that
rounding (the mesh is checked on the coordinates it writes, see ``snap``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gdmesh.errors import InputError

SIZE_RANGE = (1e-150, 1e150)
#: sizes within 2**-20..2**20 near the origin keep the identity frame (no bits are at stake there)
PLAIN_SIZE = (2.0**-20, 2.0**20)
#: data whose centre is farther than this many sizes from the origin is moved to it
PLAIN_OFFSET = 4.0


@dataclass(frozen=True)
class Frame:
    """``world = origin + unit * local``; ``unit`` is a power of two."""

    origin: tuple[float, ...]
    unit: float

    @classmethod
    def identity(cls, dim: int = 2) -> "Frame":
        return cls((0.0,) * dim, 1.0)

    @classmethod
    def of(cls, lo, hi, where: str = "the input") -> "Frame":
        """The frame of data spanning the box [lo, hi] (per axis): its size must be supported."""
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        size = float(np.max(hi - lo))
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            raise InputError(f"{where}: coordinates that are not finite numbers")
        if size == 0.0:
            size = float(np.max(np.abs(hi))) or 1.0  # (a point: its own magnitude)
        if not SIZE_RANGE[0] <= size <= SIZE_RANGE[1]:
            raise InputError(f"{where}: the data spans {size:.3g}; gdmesh supports sizes from "
                             f"{SIZE_RANGE[0]:g} to {SIZE_RANGE[1]:g} (their areas must be normal doubles): "
                             "change the unit of length")
        centre = 0.5 * lo + 0.5 * hi  # (no overflow near the range's top)
        far = float(np.max(np.abs(centre))) > PLAIN_OFFSET * size
        if PLAIN_SIZE[0] <= size <= PLAIN_SIZE[1] and not far:
            return cls.identity(len(lo))
        unit = 2.0 ** round(math.log2(size))
        origin = tuple(float(np.round(c / unit) * unit) if far else 0.0 for c in centre)
        return cls(origin, unit)

    @classmethod
    def of_discs(cls, centres, radii, box=None, where: str = "the input") -> "Frame":
        """The frame of discs (or balls) in ``box`` (a Box), or of their extent without one."""
        centres, radii = np.asarray(centres, float), np.asarray(radii, float)
        if box is not None:
            return cls.of(box.lower, box.upper, where)
        if not len(radii):
            return cls.identity(centres.shape[-1] if centres.ndim == 2 else 2)
        return cls.of((centres - radii[:, None]).min(axis=0), (centres + radii[:, None]).max(axis=0), where)

    def box_to_local(self, box):
        """A Box (or None) into the frame."""
        if box is None or self.is_identity:
            return box
        lo, hi = self.to_local(box.lower), self.to_local(box.upper)
        return type(box)(*lo, *hi)

    def box_to_world(self, box):
        """A local Box (or None) out of the frame."""
        if box is None or self.is_identity:
            return box
        lo, hi = self.to_world(box.lower), self.to_world(box.upper)
        return type(box)(*lo, *hi)

    @property
    def is_identity(self) -> bool:
        return self.unit == 1.0 and not any(self.origin)

    @property
    def dim(self) -> int:
        return len(self.origin)

    def to_local(self, x) -> np.ndarray:
        """Points (..., dim) into the frame."""
        x = np.asarray(x, float)
        return x if self.is_identity else (x - np.asarray(self.origin)) / self.unit

    def to_world(self, x) -> np.ndarray:
        """Points (..., dim) out of the frame."""
        x = np.asarray(x, float)
        return x if self.is_identity else np.asarray(self.origin) + self.unit * x

    def snap(self, x) -> np.ndarray:
        """Local points moved to what their world coordinates round to: what a file will hold,
        so that checks of a mesh judge the cells as written."""
        return x if self.is_identity else self.to_local(self.to_world(x))

    def parameter_to_world(self, s, tangent) -> np.ndarray:
        """Box-side boundary parameters ``s = tau . p`` (m, k), local, in world terms (tau . p_world),
        for the sides' unit tangents ``tangent`` (m, dim)."""
        s = np.asarray(s, float)
        if self.is_identity:
            return s
        return self.unit * s + (np.asarray(tangent, float) @ np.asarray(self.origin))[:, None]
