"""The `--transmitter X,Y,Z` option shared by `simulate` and `track` (not a sub-command)."""

from __future__ import annotations


def transmitter_transform(text: str | None):  # noqa: ANN201 - TrackerToRoom, lazily
    """The default TrackerToRoom, moved to the transmitter position 'X,Y,Z' (room metres)."""
    import math

    from protocol.motionstar import TrackerToRoom

    if not text:
        return TrackerToRoom()
    try:
        xyz = [float(v) for v in text.split(",")]
    except ValueError:
        xyz = []
    if len(xyz) != 3 or not all(math.isfinite(v) for v in xyz):
        raise ValueError(f"--transmitter {text!r}: expected X,Y,Z in metres, e.g. 0,1.5,-1")
    return TrackerToRoom(translation_m=xyz)
