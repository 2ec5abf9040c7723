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
from client.quality import ScaledTarget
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
                  set_draw_buffer: Callable[[str], None] | None = None,
                  target: ScaledTarget | None = None) -> None:
    """Draw one complete frame of `scene` on `wall` in stereo `mode` into `fbo`. With `target`
    (a lower render quality: `client.quality`; not for quad-buffer) the eyes are drawn into it
    and scaled up into `fbo`; the overlays are drawn at fbo's own resolution either way."""
    if target is not None and mode == "quad-buffer":
        raise ValueError("quad-buffer stereo draws into the window's own back buffers")
    width, height = size
    eyes_fbo, (eyes_w, eyes_h) = (fbo, size) if target is None else (target.fbo, target.size)
    eyes_full = (0, 0, eyes_w, eyes_h)
    eyes_fbo.use()
    eyes_fbo.color_mask = ALL
    eyes_fbo.depth_mask = True
    passes = eye_passes(mode, eyes_w, eyes_h)
    notes: list[list[tuple[list[str], str]]] = []  # per pass: text lines and their anchor
    if mode != "quad-buffer":
        renderer.clear(eyes_fbo, eyes_full)
    for p, shown in zip(passes, eye_passes(mode, width, height), strict=True):
        if p.draw_buffer is not None:
            if set_draw_buffer is None:
                raise StereoUnavailable("quad-buffer needs a stereo window context")
            buffer = p.draw_buffer
            renderer.after_bind = lambda buffer=buffer: set_draw_buffer(buffer)
            fbo.use()
            set_draw_buffer(buffer)
            fbo.color_mask = ALL
            renderer.clear(fbo, eyes_full)
        if p.color_mask != ALL:
            # Only the depth is cleared between the two eyes: colour writes are masked, so
            # clearing colour too would wipe the other eye's channels.
            eyes_fbo.color_mask = (False, False, False, False)
            eyes_fbo.clear(depth=1.0, viewport=p.viewport)
        eyes_fbo.color_mask = p.color_mask
        notes.append([])
        try:
            # A head behind the wall (it walked through the screen) is drawn from just in front
            # of it, so the picture goes on, with a note saying so.
            eye, behind = eye_in_front(wall, np.asarray(scene.eye(p.eye, separation)))
            renderer.draw_scene(scene, wall, eye, eyes_fbo, p.viewport)
            if behind:
                notes[-1].append(([f"head behind wall {wall.name!r}: drawn from its front"],
                                  "bottom-left"))
        except WallError as exc:  # a broken head pose: show the reason, keep running
            notes[-1].append(([str(exc)[:90]], "centre"))
        eyes_fbo.color_mask = ALL
        if target is None:
            _overlays(renderer, scene, fbo, shown.viewport, notes[-1], help_lines)
    if set_draw_buffer is not None and mode == "quad-buffer":
        renderer.after_bind = None
        set_draw_buffer("back")
    if target is not None:
        fbo.color_mask = ALL
        renderer.draw_picture(fbo, (0, 0, width, height), target.resolve())
        for shown, texts in zip(eye_passes(mode, width, height), notes, strict=True):
            _overlays(renderer, scene, fbo, shown.viewport, texts, help_lines)


def _overlays(renderer: Renderer, scene: ClientScene, fbo: moderngl.Framebuffer,
              viewport: tuple[int, int, int, int], texts: list[tuple[list[str], str]],
              help_lines: list[str] | None) -> None:
    """One pass's notes, then the scene's overlays (status, legend, help), in its viewport."""
    for lines, anchor in texts:
        renderer.draw_text(fbo, viewport, lines, anchor)
    renderer.draw_overlays(scene, fbo, viewport, help_lines)
