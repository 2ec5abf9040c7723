"""Body to 4D view: tracker `Sample`s to `View4` (the S^3 map, the transported frame, the hands).

A pure state machine (Murata & Hashimoto §5, Tables 1-3), no sockets, no clock:

    mapper = Mapper(MappingConfig(...))      # or MappingConfig.from_dict(table)
    out = mapper.update(sample)              # per Sample -> MappingOutput
    mapper.apply(Command("rotate", plane="xw", amount=0.1))   # optional controls, any time
    for c in controls_from_display(msg): mapper.apply(c)      # a display-protocol `control`
    out = mapper.output()                    # the current view without a new sample

`MappingOutput.view` is the `View4`; beside it: the object's 4D transform (object_rotation,
object_translation, object_affine), object_name, draw_mode, lighting, tracking ("ok"/"lost"),
frozen, head pose and eye positions, the rejected count and whether 4D occlusion is on.
"""

from server.mapping.config import FULL_SCALE_M, MappingConfig
from server.mapping.controls import (
    Command,
    CommandError,
    ObjectTransform,
    controls_from_display,
    plane_rotation,
)
from server.mapping.filters import OneEuroConfig, PositionFilter
from server.mapping.hands import DistanceMap, rotation3_array
from server.mapping.mapper import Mapper
from server.mapping.output import MappingOutput, MappingStats
from server.mapping.sphere import geodesic_angle, radial_frame, sphere_normal, sphere_point
from server.mapping.transport import TransportedFrame, orthonormality_error

__all__ = [
    "FULL_SCALE_M",
    "Command",
    "CommandError",
    "DistanceMap",
    "Mapper",
    "MappingConfig",
    "MappingOutput",
    "MappingStats",
    "ObjectTransform",
    "OneEuroConfig",
    "PositionFilter",
    "TransportedFrame",
    "controls_from_display",
    "geodesic_angle",
    "orthonormality_error",
    "plane_rotation",
    "radial_frame",
    "rotation3_array",
    "sphere_normal",
    "sphere_point",
]
