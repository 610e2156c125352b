"""Inclusion sets: the vectorized in-memory model, readers, validation, writers."""

from gdmesh.inclusions.model import Box, InclusionSet
from gdmesh.inclusions.readers import read_inclusions
from gdmesh.inclusions.validate import close_pairs, validate
from gdmesh.inclusions.writers import write_inclusions

__all__ = ["Box", "InclusionSet", "read_inclusions", "validate", "close_pairs", "write_inclusions"]
