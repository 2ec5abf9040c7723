"""Stereo modes: which eye goes to which part of the picture, and how one frame is composed.

`mono` uses the head centre; `left` / `right` drive one projector of a passive pair each;
`side-by-side` and `top-bottom` pack both eyes into one image (left eye left / on top);
`anaglyph` writes the left eye to red and the right eye to green and blue; `quad-buffer`
draws into the back-left and back-right buffers of a stereo GL context.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import moderngl
import numpy as np

from client.errors import StereoUnavailable, WallError
from client.offaxis import Wall, eye_in_front
from client.renderer import Renderer
from client.scene import ClientScene
from protocol.config import STEREO_MODES  # declared with the walls' table, which names them

ALL = (True, True, True, True)
RED = (True, False, False, True)
CYAN = (False, True, True, True)


@dataclass(frozen=True)
class EyePass:
    """One rendering pass: the eye, the viewport (x, y, w, h), a colour mask, a draw buffer."""

    eye: str  # "left" | "right" | "centre"
    viewport: tuple[int, int, int, int]
    color_mask: tuple[bool, bool, bool, bool] = ALL
    draw_buffer: str | None = None  # "back-left" | "back-right" for quad-buffer


def eye_passes(mode: str, width: int, height: int) -> list[EyePass]:
    """The passes that make one frame of `mode` in a width x height framebuffer."""
    full = (0, 0, width, height)
    if mode == "mono":
        return [EyePass("centre", full)]
    if mode in ("left", "right"):
        return [EyePass(mode, full)]
    if mode == "side-by-side":
        half = width // 2
        return [EyePass("left", (0, 0, half, height)),
                EyePass("right", (half, 0, width - half, height))]
    if mode == "top-bottom":
        half = height // 2
        # GL's y runs upward: the top half starts at y = height - half.
        return [EyePass("left", (0, height - half, width, half)),
                EyePass("right", (0, 0, width, height - half))]
    if mode == "anaglyph":
        return [EyePass("left", full, RED), EyePass("right", full, CYAN)]
    if mode == "quad-buffer":
        return [EyePass("left", full, ALL, "back-left"), EyePass("right", full, ALL, "back-right")]
    raise ValueError(f"unknown stereo mode {mode!r}; expected one of {', '.join(STEREO_MODES)}")


def resolve_mode(requested: str, fallback: str, quad_buffer_available: bool) -> tuple[str, str]:
    """The mode to use and a message for the user ('' when the requested one works)."""
    if requested not in STEREO_MODES:
        raise ValueError(f"unknown stereo mode {requested!r}; expected one of "
                         f"{', '.join(STEREO_MODES)}")
    if requested == "quad-buffer" and not quad_buffer_available:
        if fallback == "quad-buffer" or fallback not in STEREO_MODES:
            raise StereoUnavailable(
                "quad-buffer stereo is not offered by this GL context (no stereo visual); "
                "name another mode with --stereo-fallback (e.g. side-by-side or anaglyph)")
        return fallback, (f"quad-buffer stereo is not offered by this GL context (no stereo "
                          f"visual); falling back to {fallback}")
    return requested, ""


def compose_frame(renderer: Renderer, scene: ClientScene, wall: Wall, mode: str,
                  fbo: moderngl.Framebuffer, size: tuple[int, int], separation: float | None,
                  help_lines: list[str] | None = None,
                  set_draw_buffer: Callable[[str], None] | None = None) -> None:
    """Draw one complete frame of `scene` on `wall` in stereo `mode` into `fbo`."""
    width, height = size
    full = (0, 0, width, height)
    fbo.use()
    fbo.color_mask = ALL
    fbo.depth_mask = True
    passes = eye_passes(mode, width, height)
    if mode != "quad-buffer":
        renderer.clear(fbo, full)
    for p in passes:
        if p.draw_buffer is not None:
            if set_draw_buffer is None:
                raise StereoUnavailable("quad-buffer needs a stereo window context")
            buffer = p.draw_buffer
            renderer.after_bind = lambda buffer=buffer: set_draw_buffer(buffer)
            fbo.use()
            set_draw_buffer(buffer)
            fbo.color_mask = ALL
            renderer.clear(fbo, full)
        if p.color_mask != ALL:
            # Only the depth is cleared between the two eyes: colour writes are masked, so
            # clearing colour too would wipe the other eye's channels.
            fbo.color_mask = (False, False, False, False)
            fbo.clear(depth=1.0, viewport=p.viewport)
        fbo.color_mask = p.color_mask
        try:
            # A head behind the wall (it walked through the screen) is drawn from just in front
            # of it, so the picture goes on, with a note saying so.
            eye, behind = eye_in_front(wall, np.asarray(scene.eye(p.eye, separation)))
            renderer.draw_scene(scene, wall, eye, fbo, p.viewport)
            if behind:
                fbo.color_mask = ALL
                renderer.draw_text(fbo, p.viewport, [f"head behind wall {wall.name!r}: "
                                                     "drawn from its front"], "bottom-left")
        except WallError as exc:  # a broken head pose: show the reason, keep running
            fbo.color_mask = ALL
            renderer.draw_text(fbo, p.viewport, [str(exc)[:90]], "centre")
        fbo.color_mask = ALL
        renderer.draw_overlays(scene, fbo, p.viewport, help_lines)
    if set_draw_buffer is not None and mode == "quad-buffer":
        renderer.after_bind = None
        set_draw_buffer("back")
