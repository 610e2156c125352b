"""Pictures of the partition, its generalized Voronoi diagram and meshes.

``geometry`` computes the arrays (numpy only); ``draw`` needs matplotlib
(the optional extra ``gdmesh[plot]``) and is imported on use.
"""

MAX_LABELS = 2000  # --labels draws one text per disc (a Python loop): refused above this
