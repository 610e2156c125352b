"""Curved conforming meshes built on the generalized Delaunay partition."""

from gdmesh.mesh.build import CellBlock, Mesh, MeshError, build_mesh

__all__ = ["CellBlock", "Mesh", "MeshError", "build_mesh"]
