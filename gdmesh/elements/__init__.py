"""Element maps: each channel and triangle of a partition as a map from a reference cell."""

from gdmesh.elements.maps import channel_map, triangle_map

__all__ = ["channel_map", "triangle_map"]
