"""Optional controls (keyboard and mouse, forwarded by the screens) as plain command values.

The server builds a `Command` from a display-protocol `control` message (`Command.from_message`)
and hands it to `Mapper.apply`. Controls compose with the tracked view: the object transform they
build (a 4D rotation about the object's origin, then a translation) is applied to the object in
the scene, the scale multiplies the hands' scale, and mode / draw / object / freeze switch state.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from protocol.display import (
    CONTROL_DRAW_MODES,
    LIGHTING_MODES,
    MODES,
    ROTATION6_PLANES,
    SWITCHES,
)
from server.fourd.transforms import rotation

PLANES = ROTATION6_PLANES
AXES = "xyzw"
KINDS = ("rotate", "translate", "scale", "set_scale", "mode", "draw", "object", "lighting",
         "occlusion", "freeze", "reset")
DRAW_MODES = CONTROL_DRAW_MODES
# The viewer's keyboard says "solid" for polygon mode.
DRAW_SYNONYMS = {"solid": "polygon", "polygons": "polygon", "lines": "wireframe"}
# The lighting names the viewer's L key steps through (off, diffuse, specular, shadows, 3d).
# Any other non-empty name is passed on too, so a newer scene can add modes without a new
# mapper; the scene decides what an unknown one draws.
LIGHTING = LIGHTING_MODES
# The object names of the geometry core; "next" and "previous" step through them.
OBJECTS = ("tesseract", "3-sphere", "superquadric", "gaussian", "complex", "timeseries",
           "steiner", "flat-torus", "knotted-sphere")
# Limits on the keyboard scale, so a held key never makes the object vanish or explode.
SCALE_RANGE = (1e-3, 1e3)


class CommandError(ValueError):
    """A control command that cannot be applied; the message says which field and why."""


@dataclass(frozen=True)
class Command:
    """One optional-control command.

    kind:
      rotate    `plane` in xy xz xw yz yw zw, `amount` radians; axis plane[0] turns toward plane[1]
      translate `axis` in x y z w, `amount` in scene units along that axis of the scene
      scale     `amount` a factor > 0, multiplies the current keyboard scale
      set_scale `amount` > 0 becomes the keyboard scale (the viewer sends absolute values)
      mode      `value` projection | slice | toggle
      draw      `value` polygon | wireframe | toggle (solid is read as polygon)
      object    `value` the scene object's name, or next | previous (through OBJECTS)
      lighting  `value` passed on to the scene as it is (LIGHTING: off, diffuse, specular,
                shadows, 3d; any other non-empty name too)
      occlusion `value` on | off | toggle (4D occlusion: the nearer sheet hides the farther)
      freeze    `value` on | off | toggle (the tracked view holds while frozen)
      reset     back to the identity object transform and keyboard scale 1
    """

    kind: str
    plane: str = ""
    axis: str = ""
    amount: float = 0.0
    value: str = ""

    def __post_init__(self) -> None:
        if self.kind == "draw" and self.value in DRAW_SYNONYMS:
            object.__setattr__(self, "value", DRAW_SYNONYMS[self.value])
        if self.kind not in KINDS:
            raise CommandError(f"control kind {self.kind!r} unknown; expected one of {KINDS}")
        if not math.isfinite(self.amount):
            raise CommandError(f"control {self.kind}: amount must be finite, got {self.amount}")
        if self.kind == "rotate" and self.plane not in PLANES:
            raise CommandError(f"rotate: plane {self.plane!r} unknown; expected one of {PLANES}")
        if self.kind == "translate" and (len(self.axis) != 1 or self.axis not in AXES):
            raise CommandError(f"translate: axis {self.axis!r} unknown; expected x, y, z or w")
        if self.kind in ("scale", "set_scale") and not self.amount > 0.0:
            raise CommandError(f"scale: factor must be > 0, got {self.amount}")
        allowed = {"mode": (*MODES, "toggle"), "draw": (*DRAW_MODES, "toggle"),
                   "freeze": SWITCHES, "occlusion": SWITCHES}.get(self.kind)
        if allowed is not None and self.value not in allowed:
            raise CommandError(f"{self.kind}: value {self.value!r} unknown; expected {allowed}")
        if self.kind in ("object", "lighting") and not self.value:
            raise CommandError(f"{self.kind}: value must not be empty")

    @classmethod
    def from_message(cls, message: Mapping[str, Any]) -> Command:
        """A Command from a decoded message {"kind": ..., "plane"/"axis"/"amount"/"value": ...}.

        Unknown keys are ignored (forward compatibility); wrong types raise CommandError.
        """
        if not isinstance(message, Mapping):
            raise CommandError(f"control message must be a map, got {type(message).__name__}")
        kind = message.get("kind")
        if not isinstance(kind, str):
            raise CommandError(f"control message needs a string 'kind', got {kind!r}")
        fields: dict[str, Any] = {"kind": kind}
        for key in ("plane", "axis", "value"):
            if key in message:
                v = message[key]
                if not isinstance(v, str):
                    raise CommandError(f"control {kind}: {key!r} must be a string, got {v!r}")
                fields[key] = v
        if "amount" in message:
            v = message["amount"]
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise CommandError(f"control {kind}: 'amount' must be a number, got {v!r}")
            fields["amount"] = float(v)
        return cls(**fields)

    def to_message(self) -> dict[str, Any]:
        """The inverse of from_message: only the fields this kind uses."""
        out: dict[str, Any] = {"kind": self.kind}
        if self.kind == "rotate":
            out.update(plane=self.plane, amount=self.amount)
        elif self.kind == "translate":
            out.update(axis=self.axis, amount=self.amount)
        elif self.kind in ("scale", "set_scale"):
            out["amount"] = self.amount
        elif self.kind != "reset":
            out["value"] = self.value
        return out


def controls_from_display(message: Any) -> list[Command]:
    """The Controls in one display-protocol `control` message (or a map with its fields).

    Fields (absent or None = unchanged): rotation6 six increments in radians in the planes
    xy xz xw yz yw zw, translation a 4D increment, scale the absolute keyboard scale, mode
    (projection, slice, or toggle: the mapper flips the mode it holds), object, draw_mode,
    lighting, occlusion (on, off, toggle). Raises CommandError naming the field that is wrong.
    """
    def get(name: str) -> Any:
        if isinstance(message, Mapping):
            return message.get(name)
        return getattr(message, name, None)

    out: list[Command] = []
    rotation6 = get("rotation6")
    if rotation6 is not None:
        angles = np.asarray(rotation6, dtype=np.float64).reshape(-1)
        if angles.shape != (6,):
            raise CommandError(f"rotation6 needs 6 angles, got {angles.shape[0]}")
        out += [Command("rotate", plane=p, amount=float(a))
                for p, a in zip(PLANES, angles, strict=True) if a != 0.0]
    translation = get("translation")
    if translation is not None:
        offsets = np.asarray(translation, dtype=np.float64).reshape(-1)
        if offsets.shape != (4,):
            raise CommandError(f"translation needs 4 numbers, got {offsets.shape[0]}")
        out += [Command("translate", axis=a, amount=float(d))
                for a, d in zip(AXES, offsets, strict=True) if d != 0.0]
    scale = get("scale")
    if scale is not None:
        out.append(Command("set_scale", amount=float(scale)))
    for field_name, kind in (("mode", "mode"), ("object", "object"), ("draw_mode", "draw"),
                             ("lighting", "lighting"), ("occlusion", "occlusion")):
        value = get(field_name)
        if value is not None:
            if not isinstance(value, str):
                raise CommandError(f"{field_name} must be a string, got {value!r}")
            out.append(Command(kind, value=value))
    return out


def plane_rotation(plane: str, angle: float) -> np.ndarray:
    """The (4, 4) rotation by `angle` in a plane: column e_a goes to cos e_a + sin e_b."""
    if plane not in PLANES:
        raise CommandError(f"plane {plane!r} unknown; expected one of {PLANES}")
    return rotation(plane, angle).linear


class ObjectTransform:
    """The keyboard's transform of the object: x -> rotation @ x + translation, and a 3D scale."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        """Identity rotation, no translation, scale 1."""
        self.rotation = np.eye(4)
        self.translation = np.zeros(4)
        self.scale = 1.0
        self.revision = 0

    def rotate(self, plane: str, angle: float) -> None:
        """Turn the object about its origin in a plane of the scene's axes (after what it had)."""
        self.rotation = plane_rotation(plane, angle) @ self.rotation
        # Re-orthonormalise so a key held for hours stays a rotation (QR keeps the orientation
        # when the diagonal of R is made positive).
        q, r = np.linalg.qr(self.rotation)
        self.rotation = q * np.sign(np.diag(r))
        self.revision += 1

    def translate(self, axis: str, amount: float) -> None:
        """Move the object along a scene axis."""
        self.translation = self.translation.copy()
        self.translation[AXES.index(axis)] += amount
        self.revision += 1

    def set_scale(self, scale: float) -> None:
        """Set the keyboard scale, within SCALE_RANGE."""
        self.scale = min(max(scale, SCALE_RANGE[0]), SCALE_RANGE[1])
        self.revision += 1

    def multiply_scale(self, factor: float) -> None:
        """Scale the shown 3D result by factor, within SCALE_RANGE."""
        self.scale = min(max(self.scale * factor, SCALE_RANGE[0]), SCALE_RANGE[1])
        self.revision += 1

    def affine(self) -> np.ndarray:
        """The (5, 5) homogeneous matrix [[rotation, translation], [0, 1]] of the 4D transform."""
        out = np.eye(5)
        out[:4, :4] = self.rotation
        out[:4, 4] = self.translation
        return out
