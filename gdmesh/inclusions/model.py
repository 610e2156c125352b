"""The in-memory inclusion set: plain arrays, input order preserved."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

DEFAULT_MATERIAL = "inclusion"


@dataclass(frozen=True)
class Box:
    """Axis-aligned box domain [x0, x1] x [y0, y1]."""

    x0: float
    y0: float
    x1: float
    y1: float

    @property
    def area(self) -> float:
        return (self.x1 - self.x0) * (self.y1 - self.y0)

    @property
    def size(self) -> float:
        return max(self.x1 - self.x0, self.y1 - self.y0)

    @property
    def lower(self) -> tuple[float, float]:
        return (self.x0, self.y0)

    @property
    def upper(self) -> tuple[float, float]:
        return (self.x1, self.y1)

    def as_list(self) -> list[list[float]]:
        return [[self.x0, self.y0], [self.x1, self.y1]]


@dataclass
class InclusionSet:
    """N inclusions as arrays; inclusion i is the i-th item of the input file.

    centres        (N, 2) float64
    radii          (N,)   float64
    material_ids   (N,)   int32, index into ``material_names``
    material_names tuple of str, in order of first appearance in the input
    box            the domain box, or None for the convex hull of the inclusions
    source         the file name used in messages ("<stdin>" for standard input)
    locate         maps an inclusion index to "file:line" / "file: inclusions[k]"
    box_where      the place of the box in messages ("file:line" / "file: domain.box")
    """

    centres: np.ndarray
    radii: np.ndarray
    material_ids: np.ndarray
    material_names: tuple[str, ...]
    box: Box | None = None
    source: str = "<memory>"
    locate: callable = field(default=None, repr=False)
    box_where: str | None = None

    def __post_init__(self):
        self.centres = np.ascontiguousarray(self.centres, dtype=np.float64).reshape(-1, 2)
        self.radii = np.ascontiguousarray(self.radii, dtype=np.float64).reshape(-1)
        self.material_ids = np.ascontiguousarray(self.material_ids, dtype=np.int32).reshape(-1)
        if self.locate is None:
            self.locate = lambda i: f"{self.source}: inclusion {i}"

    def __len__(self) -> int:
        return len(self.radii)

    @classmethod
    def discs(cls, centres, radii, materials=None, box=None, source="<memory>"):
        """Build a disc set from arrays; ``materials`` is a sequence of names or None."""
        n = len(np.asarray(radii).reshape(-1))
        if materials is None:
            names, ids = (DEFAULT_MATERIAL,), np.zeros(n, np.int32)
        else:
            names, ids = material_index(materials)
        return cls(np.asarray(centres), np.asarray(radii), ids, names, box, source)

    @property
    def materials(self) -> np.ndarray:
        return np.asarray(self.material_names, dtype=object)[self.material_ids]

    def with_box(self, box: Box | None, box_where: str | None = None) -> "InclusionSet":
        return InclusionSet(self.centres, self.radii, self.material_ids, self.material_names,
                            box, self.source, self.locate, box_where)

def material_index(materials) -> tuple[tuple[str, ...], np.ndarray]:
    """Names in order of first appearance, and each item's index into them."""
    values = np.asarray(list(materials), dtype=object).astype(str)
    uniq, first, inverse = np.unique(values, return_index=True, return_inverse=True)
    order = np.argsort(first, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return tuple(uniq[order].tolist()), rank[inverse].astype(np.int32)
