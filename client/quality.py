"""Render quality that holds a display's frame period: fewer samples, then fewer pixels.

A display that draws on the CPU (Mesa's llvmpipe), or a GPU with a large wall, can spend most
of a frame filling pixels: a translucent projection blends every layer, at every sample of the
multisampled target. No level of detail helps there (the server's frame budget coarsens the
mesh, which is not what costs). So the viewer steps down a ladder of rungs, each cheaper to
fill than the one above: the window's own multisampling, then fewer samples, then none, then
the picture drawn smaller and scaled up (`ScaledTarget`); overlays (status, legend, captions)
stay at the window's own resolution.

`RenderQuality` chooses the rung from the frames' own times (`render_ms`: the draw and the
GPU's work, to glFinish), against the period the display is to hold: the server's
`display_hz` (its level of detail is sized for it): down as soon as the frames pass the period,
as far as the pixels' cost says, back up once the frames predicted at the rung above fit well
inside it, `settle_s` apart (no hunting); see `RenderQuality`.
"""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass

import moderngl
import numpy as np


@dataclass(frozen=True)
class Rung:
    """One step of the ladder: multisampling samples and the scale of each side."""

    samples: int
    scale: float

    def label(self) -> str:
        """How the timing line names it."""
        return f"{self.samples}x MSAA" if self.scale == 1.0 else f"{self.scale:.2g} scale"

    def fill_cost(self) -> float:
        """The pixels' cost relative to one sample a pixel at full size (a prior for the ratio
        between rungs, before it is measured)."""
        return max(self.samples, 1) * self.scale ** 2


def ladder(samples: int) -> tuple[Rung, ...]:
    """The rungs for a window of `samples` samples, best first: its own, 2, none, 3/4, 1/2."""
    samples = samples if samples >= 2 else 0  # one sample is none
    rungs = [Rung(samples, 1.0)]
    rungs += [Rung(s, 1.0) for s in (2, 0) if s < samples]
    rungs += [Rung(0, 0.75), Rung(0, 0.5)]
    return tuple(rungs)


class RenderQuality:
    """The rung a display draws at; see the module docstring. Time is passed in (seconds).

    Down: to the best rung whose frames, predicted from the pixels' cost (`Rung.fill_cost`),
    fit `aim` of the period (the bottom one where none does). Up: back to the rung it came from
    once the frame there, predicted from the two rungs' measured ratio, fits `low` of the
    period (one rung at a time, on the prior, when no ratio is remembered). A step down that
    bought less than `pays` (the frame costs vertices or CPU, not pixels) is taken back and not
    tried again for `remember_s`.
    """

    def __init__(self, rungs: tuple[Rung, ...], period_ms: float | None = None, *,
                 high: float = 0.9, aim: float = 0.75, low: float = 0.6, window: int = 4,
                 settle_s: float = 0.25, pays: float = 1.15, remember_s: float = 10.0) -> None:
        self.rungs = rungs
        self.period_ms = period_ms  # None: no period to hold, the best rung
        self.high, self.aim, self.low = high, aim, low
        self.settle_s = settle_s
        self.pays, self.remember_s = pays, remember_s
        self.window = window  # the frames whose median is judged
        self.index = 0
        self._frames: deque[float] = deque(maxlen=window)
        self._changed_at = -math.inf
        self._last_ms = 0.0
        self._came: tuple[int, float] | None = None  # (the rung left for this one, its median)
        # this rung -> (the rung it came from, what that cost over this one, when measured)
        self._measured: dict[int, tuple[int, float, float]] = {}
        self._useless: dict[int, float] = {}  # rung -> until when stepping down from it is not

    @property
    def rung(self) -> Rung:
        """The rung to draw the next frame at."""
        return self.rungs[self.index]

    @property
    def behind(self) -> bool:
        """Whether the last frame took longer than `high` of the period to hold."""
        return self.period_ms is not None and self._last_ms > self.high * self.period_ms

    def adapting(self, now: float | None = None) -> bool:
        """Whether the last frame was behind with a rung below worth trying: the display is
        making its frames cheaper itself, and its frame time is no reason for a coarser mesh
        (the server's frame budget leaves such frames out)."""
        now = time.monotonic() if now is None else now
        return self.behind and self._may_step_down(now)

    def frame(self, render_ms: float, now: float | None = None) -> bool:
        """One frame took `render_ms` at the current rung; True when the rung changes."""
        now = time.monotonic() if now is None else now
        if not (math.isfinite(render_ms) and render_ms >= 0) or self.period_ms is None:
            return False
        self._frames.append(render_ms)
        self._last_ms = render_ms
        if len(self._frames) < self.window:
            return False
        median = float(np.median(self._frames))
        if self._came is not None:
            above, cost = self._came
            self._measured[self.index] = (above, cost / max(median, 1e-3), now)
            self._came = None
        if now - self._changed_at < self.settle_s:
            return False
        period = self.period_ms
        if median > self.high * period and self._may_step_down(now):
            here = self.rungs[self.index].fill_cost()
            below = range(self.index + 1, len(self.rungs))
            to = next((j for j in below
                       if median * self.rungs[j].fill_cost() / here <= self.aim * period),
                      len(self.rungs) - 1)
            self._came = (self.index, median)
            return self._move(to, now)
        measured = self._measured.get(self.index)
        if measured is not None and now - measured[2] <= self.remember_s:
            above, ratio, _ = measured
            if ratio < self.pays:  # the pixels were not the cost: back, and stay
                self._useless[above] = now + self.remember_s
                return self._move(above, now)
            if median * ratio < self.low * period:
                return self._move(above, now)
        elif self.index > 0:
            prior = self.rungs[self.index - 1].fill_cost() / self.rungs[self.index].fill_cost()
            if median * prior < self.low * period:
                return self._move(self.index - 1, now)
        return False

    def _may_step_down(self, now: float) -> bool:
        return self.index + 1 < len(self.rungs) and self._useless.get(self.index, -1.0) < now

    def _move(self, index: int, now: float) -> bool:
        self.index = index
        self._changed_at = now
        self._frames.clear()
        return True


class MeshProbe:
    """How much of a frame its pixels do not cost: now and then, while the display is short of
    its period or below its best rung, the eyes are drawn once more into a target of
    1/`shrink` of each side (next to no pixels) and timed; that time, with the frame's upload,
    is the mesh's part (`stats.mesh_ms`: the server's budget charges only it to the cells)."""

    def __init__(self, every_s: float = 1.0, fresh_s: float = 3.0, shrink: int = 8) -> None:
        self.every_s, self.fresh_s, self.shrink = every_s, fresh_s, shrink
        self._last: tuple[float, float] | None = None  # (mesh ms, when)
        self._at = -math.inf

    def due(self, quality: RenderQuality, now: float) -> bool:
        """Whether to probe after this frame: a period to hold, frames short of it or a rung
        below the best, and `every_s` since the last probe."""
        if quality.period_ms is None or now - self._at < self.every_s:
            return False
        return quality.index > 0 or quality.behind

    def measured(self, mesh_ms: float, now: float) -> None:
        """A probe's result."""
        self._last = (mesh_ms, now)
        self._at = now

    def mesh_ms(self, now: float) -> float | None:
        """The last probe's mesh time while fresh, else None."""
        if self._last is None or now - self._last[1] > self.fresh_s:
            return None
        return self._last[0]


class ScaledTarget:
    """A framebuffer for the eyes at a rung below the window's own, and its way onto the
    window: resolved, then drawn scaled up with linear filtering."""

    def __init__(self, ctx: moderngl.Context, size: tuple[int, int], rung: Rung) -> None:
        self.ctx = ctx
        self.rung = rung
        self.out_size = (int(size[0]), int(size[1]))
        self.size = (max(1, round(size[0] * rung.scale)), max(1, round(size[1] * rung.scale)))
        samples = rung.samples if rung.samples >= 2 else 0
        self.texture = ctx.texture(self.size, 4)
        self.texture.filter = (moderngl.LINEAR, moderngl.LINEAR)
        self._plain = ctx.framebuffer([self.texture], ctx.depth_renderbuffer(self.size))
        self._multi = None
        if samples:
            self._multi = ctx.framebuffer([ctx.renderbuffer(self.size, 4, samples=samples)],
                                          ctx.depth_renderbuffer(self.size, samples=samples))
        self.fbo = self._multi or self._plain

    def fits(self, size: tuple[int, int], rung: Rung) -> bool:
        """Whether this target is the one for a window of `size` at `rung`."""
        return self.out_size == (int(size[0]), int(size[1])) and self.rung == rung

    def resolve(self) -> moderngl.Texture:
        """The picture as a texture (multisampling resolved)."""
        if self._multi is not None:
            self.ctx.copy_framebuffer(self._plain, self._multi)
        return self.texture

    def release(self) -> None:
        """Free the GL objects."""
        for fbo in (self._multi, self._plain):
            if fbo is not None:
                for attachment in (*fbo.color_attachments, fbo.depth_attachment):
                    attachment.release()
                fbo.release()
