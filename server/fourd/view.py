"""`View4`: the 4D view the mapping hands to the scene (the mapping -> scene arrow)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

Mode = Literal["projection", "slice"]


@dataclass(frozen=True, eq=False)
class View4:
    """A 4D orthonormal frame with what projection or slicing needs.

    `frame` rows are e1, e2, e3, n. Projection: the eye sits at `eye_distance * n` looking toward
    the origin, with image axes e1, e2, e3. Slicing: n is the hyperplane's unit normal,
    `slice_depth` the signed offset along it, and e1, e2, e3 the section's 3D axes.
    `rotation3` and `scale` are the hands' 3D view of the result: a transform for the screens,
    never new geometry.
    """

    frame: np.ndarray = field(default_factory=lambda: np.eye(4))
    mode: Mode = "projection"
    eye_distance: float = 4.0
    slice_depth: float = 0.0
    rotation3: np.ndarray = field(default_factory=lambda: np.eye(3))
    scale: float = 1.0

    @property
    def normal(self) -> np.ndarray:
        """n, the fourth row of the frame: the eye direction or the slicing normal."""
        return self.frame[3]

    @property
    def eye_4d(self) -> np.ndarray:
        """The 4D eye point, eye_distance * n."""
        return self.eye_distance * self.frame[3]
