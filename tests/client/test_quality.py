"""Render quality that holds a display's period (client.quality): the ladder's steps, and the
pictures a lower rung draws (EGL pixels)."""

from __future__ import annotations

import numpy as np
import pytest

from client.headless import Offscreen
from client.quality import MeshProbe, RenderQuality, Rung, ScaledTarget, ladder
from client.renderer import Renderer, RenderOptions
from client.stereo import compose_frame
from tests.client.test_render import BG, quad, scene_of

PERIOD = 1000.0 / 30


def frames(quality: RenderQuality, t0: float, seconds: float, cost, rate: float = 30.0
           ) -> list[int]:
    """Frames for `seconds` from t0 whose time `cost(rung)` gives: the rungs drawn at."""
    seen = []
    for k in range(int(seconds * rate)):
        quality.frame(cost(quality.rung), t0 + k / rate)
        seen.append(quality.index)
    return seen


def pixels_cost(full_ms: float):
    """A display whose frame is all filling pixels: full_ms at 4x MSAA, full size."""
    return lambda rung: full_ms * rung.fill_cost() / 4.0


def test_the_ladder_steps_from_the_window_s_samples_to_half_size():
    assert ladder(4) == (Rung(4, 1.0), Rung(2, 1.0), Rung(0, 1.0), Rung(0, 0.75),
                         Rung(0, 0.5))
    assert ladder(0) == ladder(1) == (Rung(0, 1.0), Rung(0, 0.75), Rung(0, 0.5))


def test_a_display_filling_too_many_pixels_steps_down_at_once_and_holds():
    quality = RenderQuality(ladder(4), PERIOD)
    seen = frames(quality, 0.0, 4.0, pixels_cost(80.0))  # 2.4 periods at full quality
    # 80 ms x 1 / 4 = 20 ms with no multisampling: that rung, in one step
    assert quality.rung == Rung(0, 1.0)
    assert seen.index(quality.index) < 10
    assert len(set(seen[-60:])) == 1  # steady costs, a steady rung: no hunting


def test_it_comes_back_up_when_the_frames_get_cheap_again():
    quality = RenderQuality(ladder(4), PERIOD)
    frames(quality, 0.0, 3.0, pixels_cost(200.0))
    assert quality.index == len(quality.rungs) - 1  # nothing fits: the bottom rung
    frames(quality, 3.0, 6.0, pixels_cost(12.0))  # a smaller object: 12 ms at 4x
    assert quality.index == 0


def test_a_step_that_buys_nothing_is_taken_back_and_not_tried_again():
    """Frames that cost vertices, not pixels: fewer pixels would only blur the picture."""
    quality = RenderQuality(ladder(4), PERIOD)
    seen = frames(quality, 0.0, 6.0, lambda rung: 60.0)
    assert quality.index == 0
    assert max(seen) > 0  # it tried once
    assert set(seen[-120:]) == {0}  # then stayed at the best rung
    assert not quality.adapting(6.0)  # and says its frame time is the mesh's to fix


def test_adapting_is_said_while_a_lower_rung_is_worth_trying():
    quality = RenderQuality(ladder(4), PERIOD)
    assert not quality.adapting(0.0)
    quality.frame(80.0, 0.0)
    assert quality.adapting(0.0)
    fixed = RenderQuality(ladder(4), None)  # no period to hold: never
    fixed.frame(80.0, 0.0)
    assert not fixed.adapting(0.0) and fixed.index == 0
    bottom = RenderQuality((Rung(0, 1.0),), PERIOD)
    bottom.frame(80.0, 0.0)
    assert not bottom.adapting(0.0)  # nothing lower: the server's mesh must be coarser


def test_the_mesh_probe_runs_only_where_the_pixels_may_be_the_cost():
    probe = MeshProbe(every_s=1.0, fresh_s=3.0)
    quality = RenderQuality(ladder(4), None)
    quality.frame(80.0, 0.0)
    assert not probe.due(quality, 0.0)  # no period to hold
    quality = RenderQuality(ladder(4), PERIOD)
    quality.frame(10.0, 0.0)
    assert not probe.due(quality, 0.0)  # inside the period at the best rung: no need
    quality.frame(80.0, 0.1)
    assert probe.due(quality, 0.1)  # short of the period
    probe.measured(6.0, 0.1)
    assert not probe.due(quality, 0.5)  # once a second at most
    assert probe.due(quality, 1.2)
    assert probe.mesh_ms(2.0) == 6.0 and probe.mesh_ms(3.5) is None  # fresh for 3 s


@pytest.mark.parametrize("rung", [Rung(2, 1.0), Rung(0, 1.0), Rung(0, 0.5)])
def test_a_lower_rung_draws_the_same_picture_scaled_and_sharp_overlays(gl, rung):
    size = (240, 240)
    scene = scene_of(quad("q", -0.5, 0.3, 0.8, 1.9, -0.6, colour=(1, 1, 1, 1)),
                     connected=False)  # "waiting for server": an overlay at full resolution
    renderer = Renderer(gl, RenderOptions(background=BG, legend=False))
    off = Offscreen(gl, size, samples=4)
    target = ScaledTarget(gl, size, rung)
    try:
        renderer.sync(scene)
        compose_frame(renderer, scene, scene_wall(), "mono", off.fbo, size, None)
        best = off.read().astype(int)
        compose_frame(renderer, scene, scene_wall(), "mono", off.fbo, size, None,
                      target=target)
        lower = off.read().astype(int)
    finally:
        target.release()
        off.release()
        renderer.release()
    assert target.size == (round(240 * rung.scale), round(240 * rung.scale))
    white_best, white_lower = best.min(axis=2) > 200, lower.min(axis=2) > 200
    assert white_best.sum() > 2000
    # the same picture, up to its edges (a coarser sampling of them)
    assert (white_best != white_lower).mean() < 0.03
    # the overlay's text is drawn at the window's resolution, not scaled up: its rows match
    text_rows = slice(105, 135)
    assert (np.abs(best[text_rows] - lower[text_rows]) > 60).mean() < 0.05


def scene_wall():
    from tests.client.conftest import FRONT

    return FRONT


def test_quad_buffer_stereo_takes_no_scaled_target(gl):
    target = ScaledTarget(gl, (64, 64), Rung(0, 0.5))
    renderer = Renderer(gl, RenderOptions(background=BG))
    try:
        with pytest.raises(ValueError, match="quad-buffer"):
            compose_frame(renderer, scene_of(), scene_wall(), "quad-buffer", target.fbo,
                          (64, 64), None, target=target)
    finally:
        target.release()
        renderer.release()
