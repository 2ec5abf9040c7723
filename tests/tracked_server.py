"""A simulated chassis over TCP feeding a whole ServerApp, both on 127.0.0.1 port 0."""

from __future__ import annotations

import contextlib

from server.app import ServerApp
from server.config import ServerConfig
from simulators.chassis import SimulatedChassis


@contextlib.asynccontextmanager
async def tracked_server(chassis: SimulatedChassis | None = None, **overrides):
    """Yield (chassis, app): the chassis ('walk' at 80 Hz unless given) and the started server,
    configured by ServerConfig `overrides`; both closed on the way out."""
    chassis = chassis or SimulatedChassis("walk", rate_hz=80.0)
    port = await chassis.start("127.0.0.1", 0)
    cfg = ServerConfig(tracker=f"tcp://127.0.0.1:{port}", listen="127.0.0.1:0",
                       status_interval_s=0.25, **overrides)
    app = ServerApp(cfg)
    await app.start()
    try:
        yield chassis, app
    finally:
        await app.stop()
        await chassis.close()
