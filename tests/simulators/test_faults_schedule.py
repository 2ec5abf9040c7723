"""Fault specs and schedules; the monotonic grid keeps its count."""

import asyncio
import time

import pytest

from simulators.faults import Fault, FaultSchedule, FaultSpecError, parse_faults
from simulators.schedule import Ticker


def test_parse_fault_spec():
    got = parse_faults("drop=3@2~5, garbage=40@3,disconnect@7,stall=1.5,bad=3,missing=4:2.5@6")
    assert got == [Fault("drop", 3, 0, 2, 5), Fault("garbage", 40, 0, 3, None),
                   Fault("disconnect", 0, 0, 7, None), Fault("stall", 1.5, 0, None, None),
                   Fault("bad", 3, 0, None, None), Fault("missing", 4, 2.5, 6, None)]
    assert parse_faults("") == []


@pytest.mark.parametrize("spec", ["explode", "drop=x", "drop@", "garbage=1~0"])
def test_bad_fault_spec_is_refused(spec):
    with pytest.raises(FaultSpecError):
        parse_faults(spec)


def test_schedule_fires_once_or_every_period_and_injected_first():
    s = FaultSchedule(parse_faults("drop@1,garbage@2~3"))
    assert s.due(0.5) == []
    assert [f.kind for f in s.due(1.0)] == ["drop"]
    assert s.due(1.5) == []
    assert [f.kind for f in s.due(2.1)] == ["garbage"]
    assert s.due(4.9) == []
    # Idle for a long time: it fires once, not once per missed period.
    assert [f.kind for f in s.due(30.0)] == ["garbage"]
    assert s.due(30.1) == []
    s.inject("bad", 3)
    assert s.due(30.2) == [Fault("bad", 3.0, 0.0)]
    assert s.fired["garbage"] == 2


async def test_ticker_keeps_the_grid_over_two_seconds():
    ticker = Ticker(80.0)
    start = ticker.t0
    late = []
    n = 0
    while time.monotonic() - start < 2.0:
        due = await ticker.wait()
        late.append(time.monotonic() - due)
        n += 1
        if n == 40:
            time.sleep(0.05)  # a hiccup: the following ticks catch up, the count holds
    assert abs(n - 160) <= 2
    assert min(late) >= 0
    await asyncio.sleep(0)
