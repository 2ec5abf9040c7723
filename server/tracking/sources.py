"""Pick a tracker source from a spec string: `sim[:SCRIPT]`, `tcp://HOST[:PORT]` or `browser`."""

from __future__ import annotations

from collections.abc import AsyncIterator
from typing import Protocol
from urllib.parse import urlsplit

from protocol.motionstar import TrackerToRoom
from protocol.motionstar.codes import TCP_PORT
from server.tracking.counters import TrackerCounters
from server.tracking.sample import Sample
from simulators.motion import Floor


class TrackerSource(Protocol):
    """What the server consumes: an async stream of Samples, counters, and close()."""

    counters: TrackerCounters

    def samples(self) -> AsyncIterator[Sample]:
        """Samples until closed."""
        ...

    async def close(self) -> None:
        """Stop the stream."""
        ...


def parse_host_port(text: str, default_port: int = TCP_PORT) -> tuple[str, int]:
    """'HOST:PORT', 'HOST' or 'tcp://HOST:PORT' -> (host, port); ValueError when unreadable."""
    raw = text if "://" in text else f"tcp://{text}"
    try:
        parts = urlsplit(raw)
        port = parts.port or default_port
    except ValueError as exc:
        raise ValueError(f"cannot read {text!r} as HOST:PORT") from exc
    if not parts.hostname:
        raise ValueError(f"cannot read {text!r} as HOST:PORT (no host)")
    return parts.hostname, port


def open_source(spec: str, *, rate_hz: float = 80.0, sensors: int = 3, seed: int = 0,
                noise_m: float = 0.0, transform: TrackerToRoom | None = None,
                floor: Floor | None = None) -> TrackerSource:
    """`sim`, `sim:walk|still|orbit|seated|FILE.csv` -> SimulatedSource moving on `floor`
    (plain `sim`: `seated` at a desk, else `walk`); `tcp://HOST:PORT` -> client; `browser` ->
    the poses of an authorised headset's page (`BrowserSource`)."""
    if spec == "sim" or spec.startswith("sim:"):
        from server.tracking.simulated import SimulatedSource

        script = spec[4:] or ("seated" if floor is not None and floor.seated else "walk")
        return SimulatedSource(script, rate_hz=rate_hz, sensors=sensors, seed=seed,
                               noise_m=noise_m, floor=floor)
    if spec.startswith("tcp://"):
        from server.tracking.client import TrackerClient

        host, port = parse_host_port(spec)
        return TrackerClient(host, port, rate_hz=rate_hz, transform=transform)
    if spec == "browser":
        from server.tracking.browser import BrowserSource

        return BrowserSource()
    raise ValueError(f"unknown tracker {spec!r}: use sim, sim:SCRIPT, tcp://HOST:PORT or "
                     "browser")
