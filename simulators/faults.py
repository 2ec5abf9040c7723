"""Faults on demand: parsed from a spec string or injected by code, fired before data packets.

Spec: comma-separated `KIND[=VALUE][@AT][~EVERY]`, AT and EVERY in seconds of simulator
uptime. Kinds and their VALUE:

- `drop=N`        drop the next N data packets (the sequence numbers still advance);
- `stall=S`       send nothing for S seconds, then go on;
- `garbage=N`     write N random bytes between two packets;
- `disconnect`    write half a packet, then close the connection;
- `bad=ADDR`      one record of sensor ADDR sent as format 15 (bad data);
- `missing=ADDR:S` sensor ADDR sends no record for S seconds.

Example: `--faults "garbage=40@3~10,disconnect@7~10,stall=2@12"`.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

KINDS = ("drop", "stall", "garbage", "disconnect", "bad", "missing")
_DEFAULTS = {"drop": "1", "stall": "1.0", "garbage": "37", "disconnect": "", "bad": "0",
             "missing": "0:2.0"}
_ITEM = re.compile(r"^(?P<kind>[a-z]+)(?:=(?P<value>[0-9.:]+))?(?:@(?P<at>[0-9.]+))?"
                   r"(?:~(?P<every>[0-9.]+))?$")


class FaultSpecError(ValueError):
    """A --faults spec that cannot be parsed."""


@dataclass(frozen=True)
class Fault:
    """One fault: `kind`, its amount `value`, `extra` (seconds, for `missing`), when, how often.

    For `bad` and `missing`, address 0 means the last sensor.
    """

    kind: str
    value: float = 0.0
    extra: float = 0.0
    at: float | None = None
    every: float | None = None


def parse_faults(spec: str) -> list[Fault]:
    """Parse a fault spec (see the module docstring); FaultSpecError says what is wrong."""
    out = []
    for item in filter(None, (s.strip() for s in (spec or "").split(","))):
        m = _ITEM.match(item)
        if not m or m["kind"] not in KINDS:
            raise FaultSpecError(f"cannot read fault {item!r}: expected KIND[=VALUE][@AT][~EVERY]"
                                 f" with KIND one of {', '.join(KINDS)}")
        kind = m["kind"]
        raw = m["value"] if m["value"] is not None else _DEFAULTS[kind]
        parts = raw.split(":") if raw else []
        try:
            value = float(parts[0]) if parts else 0.0
            extra = float(parts[1]) if len(parts) > 1 else (2.0 if kind == "missing" else 0.0)
            at = float(m["at"]) if m["at"] else None
            every = float(m["every"]) if m["every"] else None
        except ValueError as exc:
            raise FaultSpecError(f"cannot read numbers in fault {item!r}") from exc
        if every is not None and every <= 0:
            raise FaultSpecError(f"fault {item!r}: the repeat period must be > 0")
        out.append(Fault(kind, value, extra, at, every))
    return out


class FaultSchedule:
    """Faults due at given uptimes (each once, or every EVERY s) plus faults injected by code."""

    def __init__(self, faults: list[Fault] | tuple[Fault, ...] = ()) -> None:
        self._timed = [[f, f.at if f.at is not None else 0.0] for f in faults]
        self._now: list[Fault] = []
        self.fired: dict[str, int] = {k: 0 for k in KINDS}

    def inject(self, kind: str, value: float | None = None, extra: float | None = None) -> None:
        """Fire a fault before the next data packet."""
        if kind not in KINDS:
            raise FaultSpecError(f"unknown fault kind {kind!r}; one of {', '.join(KINDS)}")
        default = parse_faults(kind)[0]
        self._now.append(Fault(kind, default.value if value is None else float(value),
                               default.extra if extra is None else float(extra)))

    def due(self, uptime: float) -> list[Fault]:
        """The faults to fire now (injected first, then timed ones whose time has come)."""
        out, self._now = self._now, []
        for entry in self._timed:
            fault, when = entry
            if when is not None and uptime >= when:
                out.append(fault)
                # The next firing lies strictly ahead, however long nobody streamed.
                entry[1] = (when + fault.every * (math.floor((uptime - when) / fault.every) + 1)
                            if fault.every else None)
        for f in out:
            self.fired[f.kind] += 1
        return out
