"""The point types the simulator's planners take and give.

Callers hand points over as tuples, lists or numpy arrays alike (an array is no `Sequence`
to a type checker), and results carry plain 3-tuples of floats.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

#: A point or vector given as a tuple, list or float array (only its first 3 values are used
#: where a 3-D point is meant).
Point = Sequence[float] | npt.NDArray[np.float64]


def as_xyz(v: Point) -> tuple[float, float, float]:
    """The first three values of `v` as plain floats."""
    return (float(v[0]), float(v[1]), float(v[2]))
