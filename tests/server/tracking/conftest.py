"""A simulated chassis on 127.0.0.1, port 0, for the client tests."""

import pytest

from simulators.chassis import SimulatedChassis


@pytest.fixture
async def chassis():
    c = SimulatedChassis("walk", rate_hz=80, record_sends=True)
    await c.start()
    yield c
    await c.close()
