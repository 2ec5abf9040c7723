"""Shared fixtures for the client tests: one EGL context, a renderer and offscreen targets."""

from __future__ import annotations

import numpy as np
import pytest

from client.offaxis import Wall

FRONT = Wall("front", (-1.5, 0.0, -1.5), (1.5, 0.0, -1.5), (-1.5, 3.0, -1.5))
LEFT = Wall("left", (-1.5, 0.0, 1.5), (-1.5, 0.0, -1.5), (-1.5, 3.0, 1.5))
RIGHT = Wall("right", (1.5, 0.0, -1.5), (1.5, 0.0, 1.5), (1.5, 3.0, -1.5))
FLOOR = Wall("floor", (-1.5, 0.0, 1.5), (1.5, 0.0, 1.5), (-1.5, 0.0, -1.5))


@pytest.fixture(scope="session")
def gl():
    """One headless EGL context for the whole client test session."""
    from client.headless import create_headless_context

    ctx = create_headless_context()
    yield ctx
    ctx.release()


def project_to_wall(wall: Wall, eye, point) -> tuple[float, float]:
    """Where the ray eye -> point meets the wall, in wall metres from its lower-left corner."""
    pa, pb, pc = (np.asarray(c, float) for c in wall.corners())
    vr = (pb - pa) / np.linalg.norm(pb - pa)
    vu = (pc - pa) / np.linalg.norm(pc - pa)
    vn = np.cross(vr, vu)
    eye, point = np.asarray(eye, float), np.asarray(point, float)
    t = ((pa - eye) @ vn) / ((point - eye) @ vn)
    hit = eye + t * (point - eye)
    return float((hit - pa) @ vr), float((hit - pa) @ vu)


def to_pixel(wall: Wall, size, uv) -> tuple[float, float]:
    """Wall metres (u right, v up) to image pixel coordinates (column, row from the top)."""
    w, h = size
    return uv[0] / wall.width * w, h - uv[1] / wall.height * h
