"""Samples as JSON lines (the output of `hypercave track --json`), for `hypercave map` and replays.

One object per line: {"seq": int, "t": float, "lost": int, "sensors": [{"address": 2,
"position_m": [x, y, z], "quaternion_wxyz": [w, x, y, z], "buttons": 0}, ...]}. `t` is taken as
both the receive time and the chassis time of the Sample. Non-finite numbers are let through:
rejecting those poses is the mapper's job, and it counts them.
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from server.tracking.sample import Sample, SensorPose


class SampleFormatError(ValueError):
    """A line that is not a sample; the message names the field."""


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise SampleFormatError(f"{where} must be a number, got {_short(value)}")
    try:
        return float(value)
    except OverflowError:  # an integer with hundreds of digits
        raise SampleFormatError(f"{where} is out of range, got {_short(value)}") from None


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _integer(value: Any, where: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise SampleFormatError(f"{where} must be an integer, got {_short(value)}")
    return value


def _vector(value: Any, n: int, where: str) -> np.ndarray:
    if not isinstance(value, list) or len(value) != n:
        raise SampleFormatError(f"{where} must be a list of {n} numbers, got {_short(value)}")
    return np.array([_number(v, where) for v in value], dtype=np.float64)


def sample_from_dict(obj: Any) -> Sample:
    """A Sample from one decoded JSON object; SampleFormatError when a field is wrong."""
    if not isinstance(obj, dict):
        raise SampleFormatError(f"a sample must be a JSON object, got {type(obj).__name__}")
    for key in ("seq", "t", "sensors"):
        if key not in obj:
            raise SampleFormatError(f"missing field {key!r}")
    seq = _integer(obj["seq"], "seq")
    t = _number(obj["t"], "t")
    lost = _integer(obj.get("lost", 0), "lost")
    sensors = obj["sensors"]
    if not isinstance(sensors, list):
        raise SampleFormatError(f"sensors must be a list, got {_short(sensors)}")
    poses = []
    for i, s in enumerate(sensors):
        where = f"sensors[{i}]"
        if not isinstance(s, dict):
            raise SampleFormatError(f"{where} must be an object, got {_short(s)}")
        for key in ("address", "position_m", "quaternion_wxyz"):
            if key not in s:
                raise SampleFormatError(f"{where}: missing field {key!r}")
        poses.append(SensorPose(
            address=_integer(s["address"], f"{where}.address"),
            position_m=_vector(s["position_m"], 3, f"{where}.position_m"),
            quaternion_wxyz=_vector(s["quaternion_wxyz"], 4, f"{where}.quaternion_wxyz"),
            buttons=_integer(s.get("buttons", 0), f"{where}.buttons"),
        ))
    return Sample(receive_time=t, chassis_time=t, sequence=seq, lost=lost, sensors=tuple(poses))


def sample_from_line(line: str) -> Sample:
    """A Sample from one JSON line; SampleFormatError for bad JSON or a wrong field."""
    try:
        obj = json.loads(line)
    except json.JSONDecodeError as exc:
        raise SampleFormatError(f"not JSON ({exc.msg} at column {exc.colno})") from None
    except RecursionError:
        raise SampleFormatError("not a sample: nested too deeply") from None
    return sample_from_dict(obj)


def sample_to_dict(sample: Sample) -> dict:
    """The JSON-line object of a Sample (t is its receive time)."""
    return {
        "seq": sample.sequence,
        "t": sample.receive_time,
        "lost": sample.lost,
        "sensors": [{"address": p.address, "position_m": np.asarray(p.position_m).tolist(),
                     "quaternion_wxyz": np.asarray(p.quaternion_wxyz).tolist(),
                     "buttons": p.buttons} for p in sample.sensors],
    }
