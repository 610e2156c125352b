"""Effective conductivity of a box sample on its gdmesh mesh (the paper's problem (1)-(2))."""

from gdmesh.conductivity.effective import (BOUNDARY_CONDITIONS, Conductivity, effective_conductivity,
                                           hashin_shtrikman, mesh_conductivity)

__all__ = ["BOUNDARY_CONDITIONS", "Conductivity", "effective_conductivity", "hashin_shtrikman",
           "mesh_conductivity"]
