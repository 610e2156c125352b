"""Site geometry: distances, projections, tangent circles, the hull of discs."""
