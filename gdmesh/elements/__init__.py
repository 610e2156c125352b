"""Element maps: each channel and triangle of a partition as a map from a reference cell."""

from gdmesh.elements.maps import channel_map, channel_map_unit, triangle_map

__all__ = ["channel_map", "channel_map_unit", "triangle_map"]
