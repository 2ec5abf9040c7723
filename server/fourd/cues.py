"""The papers' colour cues: which value of a shape sets its hue, with which colour map.

Murata & Hashimoto colour the Gaussian graph by w (Fig. 8), 1/z "blue into yellow as the value
x changes" (Fig. 9), and every slice by its depth: "the hue of the image corresponds to the
depth of slice" (Figs. 11-14, 18). The scene sends these to the screens; `hypercave export
--color cue` writes them as vertex colours. The maps are the protocol's
(`protocol.display.colormaps`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from server.fourd.shapes.base import Shape


@dataclass(frozen=True)
class Cue:
    """A colour cue of the papers: the shape's scalar that sets the hue, the name the legend
    shows, and the colour map."""

    scalar: str
    label: str
    color_map: str = "hue"
    descending: bool = False  # the map's low end at the scalar's highest value


#: Shapes their paper colours by one of their own values. Slices are hued by SLICE_CUE whatever
#: the shape; the rest of a projection by 4D depth (DEPTH_CUE).
SHAPE_CUES = {"gaussian": Cue("value", "w"),
              "complex": Cue("x", "x", "blue-yellow", descending=True)}
SLICE_CUE = Cue("", "slice depth")
DEPTH_CUE = Cue("depth4", "depth")


def shape_cue(shape: Shape | None) -> Cue | None:
    """The cue the shape's paper colours it by, if it is one of SHAPE_CUES."""
    return SHAPE_CUES.get(shape.name) if shape is not None else None


def cue_range(shape: Shape, cue: Cue) -> tuple[float, float] | None:
    """(value at the map's low end, at its high end) over the whole object, so a hue stays put
    as the view turns; None when no part carries the cue's scalar."""
    values = [m.scalars[cue.scalar] for m in shape.meshes.values() if cue.scalar in m.scalars]
    if not values:
        return None
    lo = float(min(np.min(v) for v in values))
    hi = float(max(np.max(v) for v in values))
    return (hi, lo) if cue.descending else (lo, hi)
