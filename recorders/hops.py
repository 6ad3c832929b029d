"""How far apart the expert asks along an approach: the bounds of its navigation hops.

A module of its own, free of the simulator, so that the command line can state the defaults
without loading PyBullet.
"""

MAX_HOP_M = 1.6
"""The default longest hop along the planned path (the paper's scale: 1–2 m)."""
MIN_HOP_M = 0.6
"""The shortest drawn hop (a last hop, to where the target is in reach, may be shorter)."""
