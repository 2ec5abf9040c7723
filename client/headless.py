"""Headless rendering: an EGL standalone context with an offscreen (multisampled) framebuffer."""

from __future__ import annotations

from pathlib import Path

import moderngl
import numpy as np
from PIL import Image

from client.errors import ClientError


def create_headless_context() -> moderngl.Context:
    """A standalone OpenGL 3.3+ context through EGL (Mesa's llvmpipe where there is no GPU)."""
    try:
        return moderngl.create_context(standalone=True, backend="egl", require=330)
    except Exception as exc:
        raise ClientError(f"cannot create a headless EGL context ({exc}); install Mesa's EGL "
                          "(libegl1 libegl-mesa0 libgl1-mesa-dri)") from exc


class Offscreen:
    """A width x height colour + depth target, multisampled where the context offers it."""

    def __init__(self, ctx: moderngl.Context, size: tuple[int, int], samples: int = 4) -> None:
        self.ctx = ctx
        self.size = (int(size[0]), int(size[1]))
        self.samples = max(0, min(int(samples), int(ctx.max_samples)))
        if self.samples < 2:
            self.samples = 0
        color = ctx.renderbuffer(self.size, 4, samples=self.samples)
        depth = ctx.depth_renderbuffer(self.size, samples=self.samples)
        self.fbo = ctx.framebuffer([color], depth)
        self._attachments = [color, depth]
        if self.samples:
            self._resolve_rb = ctx.renderbuffer(self.size, 4)
            self.resolved = ctx.framebuffer([self._resolve_rb])
        else:
            self.resolved = self.fbo

    def read(self) -> np.ndarray:
        """The picture as an (H, W, 3) uint8 array, top row first."""
        if self.samples:
            self.ctx.copy_framebuffer(self.resolved, self.fbo)
        data = self.resolved.read(components=3, alignment=1)
        w, h = self.size
        return np.frombuffer(data, np.uint8).reshape(h, w, 3)[::-1].copy()

    def save_png(self, path: str | Path) -> Path:
        """Write the current picture as a PNG."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        Image.fromarray(self.read(), "RGB").save(path)
        return path

    def release(self) -> None:
        """Free the framebuffers."""
        self.fbo.release()
        for a in self._attachments:
            a.release()
        if self.samples:
            self.resolved.release()
            self._resolve_rb.release()
