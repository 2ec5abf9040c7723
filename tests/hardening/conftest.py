"""Shared helpers of the hardening tests: a record of what each test tried (docs/reliability.md)."""

from __future__ import annotations

import contextlib
from collections.abc import Callable

import pytest

from bench.bench_reliability import record
from server.app import ServerApp
from server.config import ServerConfig
from simulators.chassis import SimulatedChassis


@pytest.fixture
def rec(request) -> Callable[..., None]:
    """record(area, case, tried, outcome, ok=...) with this test as the source."""
    source = f"{request.node.path.name}::{request.node.name}"

    def write(area: str, case: str, tried: int, outcome: str, ok: bool = True, **fig) -> None:
        record(area, case, tried, outcome, ok=ok, source=source, **fig)

    return write


@contextlib.asynccontextmanager
async def tracked_server(chassis: SimulatedChassis | None = None, **overrides):
    """A simulated chassis over TCP feeding a whole ServerApp on 127.0.0.1 port 0."""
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
