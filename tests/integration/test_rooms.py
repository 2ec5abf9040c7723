"""What a visitor sees in every shipped room: the server staged by the room's files, on the
simulated walk for a whole period, read by a display over a real websocket; and every wall
rendered by the real viewer (EGL) at three moments of the walk."""

from __future__ import annotations

import asyncio

import numpy as np
import pytest

from hypercave.demo.rooms import ROOMS, render_walk, room_server_config
from protocol.display import Frame
from server.app import ServerApp
from server.room import wall_distance
from server.tracking.simulated import SimulatedSource
from simulators.motion import WALK_PERIOD_S
from tests.display_probe import DisplayProbe

TIME_SCALE = 4.0  # script seconds per real second: a whole period in 4 s


def _in_frusta(eye: np.ndarray, points: np.ndarray, walls: dict) -> np.ndarray:
    """Which points the eye sees through some wall (the ray from the eye through the point
    meets the wall's rectangle beyond the eye)."""
    seen = np.zeros(len(points), bool)
    for w in walls.values():
        ll, lr, ul = (np.asarray(w[k], float) for k in ("lower_left", "lower_right",
                                                        "upper_left"))
        u, v = lr - ll, ul - ll
        n = np.cross(u, v)
        d = points - eye
        denom = d @ n
        with np.errstate(divide="ignore", invalid="ignore"):
            t = ((ll - eye) @ n) / denom
            hit = eye + t[:, None] * d - ll
            a, b = hit @ u / (u @ u), hit @ v / (v @ v)
            seen |= (t > 0) & (a >= 0) & (a <= 1) & (b >= 0) & (b <= 1)
    return seen


class ViewProbe(DisplayProbe):
    """A display that measures, for every frame, where the eyes are and what they see."""

    def __init__(self, url: str, walls: dict) -> None:
        super().__init__(url, "visitor-view")
        self.walls = walls
        self.rows: list[tuple[float, float, bool]] = []  # (nearest wall m, share seen, inside)

    async def _apply(self, message, received, decoded) -> None:
        await super()._apply(message, received, decoded)
        if not isinstance(message, Frame):
            return
        s = self.state
        points = []
        for u in message.objects:
            if not u.visible or u.object_id not in s.positions:
                continue
            p = np.asarray(s.positions[u.object_id], float)
            m = np.asarray(s.transforms.get(u.object_id, np.eye(4)), float)
            points.append(p @ m[:3, :3].T + m[:3, 3])
        points = np.concatenate(points) if points else np.zeros((0, 3))
        eyes = [np.asarray(e, float) for e in message.eyes.values()] or [
            np.asarray(message.head.position_m, float)]
        nearest = min(wall_distance(w, e) for w in self.walls.values() for e in eyes)
        centre = np.mean(eyes, axis=0)
        if len(points) == 0:  # nothing to see (an empty slice) counts as nothing seen
            self.rows.append((nearest, 0.0, False))
            return
        share = float(np.mean(_in_frusta(centre, points, self.walls)))
        lo, hi = points.min(axis=0), points.max(axis=0)
        inside = any(bool(np.all(e > lo) and np.all(e < hi)) for e in eyes)
        self.rows.append((nearest, share, inside))


@pytest.mark.parametrize("room", ROOMS.values(), ids=lambda r: r.name)
async def test_the_visitor_stays_in_the_room_and_sees_the_object(room):
    cfg = room_server_config(room)
    staging = cfg.staging()
    floor = staging.floor()
    source = SimulatedSource("seated" if floor.seated else "walk", floor=floor,
                             time_scale=TIME_SCALE)
    app = ServerApp(cfg, source=source)
    await app.start()
    try:
        probe = ViewProbe(app.url, cfg.walls)
        await probe.connect()
        await asyncio.sleep(WALK_PERIOD_S / TIME_SCALE + 0.3)
        await probe.close()
    finally:
        await app.stop()
    rows = np.array(probe.rows, float)
    assert len(rows) > 150, "frames over a whole period"
    nearest, share, inside = rows.T
    assert nearest.min() >= 0.2, f"an eye {nearest.min():.2f} m from a wall plane"
    well_seen = float(np.mean(share >= 0.9))
    assert well_seen >= 0.9, f"90 % of the object on the walls in only {well_seen:.0%} of frames"
    assert not inside.any(), f"the eyes inside the object in {inside.mean():.0%} of frames"
    assert staging.why in str(probe.state.welcome.room["staging"]["why"])


def _object_pixels(image: np.ndarray, background: np.ndarray) -> np.ndarray:
    """Pixels that differ from the wall's background by more than a faint tint, legend
    excepted (its box sits in the upper right)."""
    diff = np.abs(image.astype(int) - background.astype(int)).sum(axis=2) > 30
    h, w = diff.shape
    diff[: int(0.8 * h), int(0.78 * w):] = False
    return diff


@pytest.mark.parametrize("room", ROOMS.values(), ids=lambda r: r.name)
def test_every_wall_shows_the_object_at_three_moments_of_the_walk(room):
    moments = [0.5, 4.0, 12.0]  # at home, at the far corner (the antipode), round the loop
    shots = render_walk(room, moments, width=240, samples=0)
    background = np.round(np.array(room_client_background(room)) * 255)
    for moment in moments:
        walls = shots[moment]
        shares = {name: float(_object_pixels(image, background).mean())
                  for name, image in walls.items()}
        # the object is on some wall, and fills none of them edge to edge
        assert max(shares.values()) > 0.01, (room.name, moment, shares)
        assert max(shares.values()) < 0.6, (room.name, moment, shares)
    # at home the visitor faces the object on the front wall
    front = room_server_config(room).staging().front
    assert float(_object_pixels(shots[0.5][front], background).mean()) > 0.01


def room_client_background(room) -> tuple[float, float, float]:
    """The background colour the room's viewers clear to."""
    from client.config import load_config

    return tuple(load_config(room.client_file).render.background)
