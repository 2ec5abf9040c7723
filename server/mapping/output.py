"""What the mapper hands on per sample: the View4 plus what the scene and the screens need."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from server.fourd.transforms import Affine4
from server.fourd.view import View4

Tracking = Literal["ok", "lost"]


@dataclass(eq=False, slots=True)
class MappingOutput:
    """One sample's result: a value, never mutated once made (not frozen only because a frozen
    dataclass costs 1.5 us more per sample). Arrays are float64; the object transform's arrays
    are read-only and shared between outputs until a control changes them.

    view: the 4D view (frame e1, e2, e3, n; mode; eye distance; slice depth; rotation3; scale,
      where scale is the hands' scale times the keyboard's).
    object_rotation, object_translation: the keyboard's 4D transform of the object, applied as
      x -> object_rotation @ x + object_translation (rows: points @ R.T + t); object_affine is
      the same as one (5, 5) homogeneous matrix.
    tracking: "lost" once any of head, left or right has had no valid pose for longer than the
      hold time (the view then eases to neutral), else "ok".
    head_position_m, head_quaternion_wxyz, eye_left_m, eye_right_m: the head pose and the eyes
      in the room frame (filtered and predicted like the rest), for off-axis stereo.
    rejected: poses rejected so far (NaN, inf, out of range, bad quaternion, impossible jump).
    occlusion: 4D occlusion asked for (the nearer sheet of a solid hides the farther one).
    """

    view: View4
    sequence: int
    time: float
    object_rotation: np.ndarray
    object_translation: np.ndarray
    object_name: str
    draw_mode: Literal["polygon", "wireframe"]
    lighting: str
    tracking: Tracking
    frozen: bool
    head_position_m: np.ndarray
    head_quaternion_wxyz: np.ndarray
    eye_left_m: np.ndarray
    eye_right_m: np.ndarray
    rejected: int
    occlusion: bool = True

    @property
    def object_affine(self) -> np.ndarray:
        """The object transform as a (5, 5) homogeneous matrix [[R, t], [0, 1]]."""
        return Affine4(self.object_rotation, self.object_translation).matrix5()

    def to_json_dict(self) -> dict:
        """The `hypercave map` line: seq, mode, eye_4d, frame4, eye_distance, scale, ..."""
        v = self.view
        return {
            "seq": self.sequence,
            "mode": v.mode,
            "eye_4d": v.eye_4d.tolist(),
            "frame4": v.frame.tolist(),
            "eye_distance": v.eye_distance,
            "scale": v.scale,
            "slice_depth": v.slice_depth,
            "rotation3": v.rotation3.tolist(),
            "rejected": self.rejected,
        }


@dataclass
class MappingStats:
    """Counters since the mapper started (never reset by the view's own resets)."""

    samples: int = 0
    rejected: int = 0
    rejected_nonfinite: int = 0
    rejected_range: int = 0
    rejected_quaternion: int = 0
    rejected_jump: int = 0
    missing: int = 0  # a role sensor absent from a sample
    substeps: int = 0  # extra transport steps for large head moves
    controls: int = 0
    losses: int = 0  # times a role went from held to easing to neutral
