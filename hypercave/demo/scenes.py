"""The demo's tour: the scenes of both papers, each a server configuration, and its timing.

Every scene is a server file (object, mode, parameters, the slice normal, the slice-depth
range the hands sweep) and a light mode, served by its own short-lived server process on the
simulated chassis' `walk` script, which starts over for every server, so every scene starts at
the home point of the walk (the identity view) and the hands, the head and the 4D light do
the rest. The superquadric's exponent g cannot change while a server runs, so its scene is a
sweep of steps, one server per g.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any

#: A virtual screen for the walking head: 4 m x 2.25 m (16:9), 6 m in front of the room origin,
#: centred at head height. It stages the scene as any room does (`server.room`): the walk stays
#: on the floor in front of it, and the object floats between home and the screen, sized to
#: its share of the view.
DEMO_WALL = {
    "lower_left": [-2.0, 0.475, -6.0],
    "lower_right": [2.0, 0.475, -6.0],
    "upper_left": [-2.0, 2.725, -6.0],
}
DEMO_MAX_CELLS = 120_000
#: The frame rate the demo's viewer is to keep: the level of detail coarsens until it draws a
#: frame inside 1 / DEMO_DISPLAY_HZ (`server.lod.FrameBudget`, from the viewer's render_ms).
DEMO_DISPLAY_HZ = 40.0
#: The headless viewer's display refresh (a desk monitor's): it presents at most this often.
DEMO_REFRESH_HZ = 60.0


@dataclass(frozen=True)
class TourScene:
    """One stop of the tour: what the server shows, and its label on the pictures."""

    key: str  # short name, used in file names
    label: str  # what the contact sheet says
    source: str  # where the scene comes from in the papers
    object_name: str
    mode: str = "projection"
    params: dict[str, Any] = field(default_factory=dict)
    slice_normal: tuple[float, float, float, float] | None = None
    slice_depth: tuple[float, float, float] | None = None  # (at_low, neutral, at_high)
    lighting: str = "specular"  # a light mode of protocol.display.LIGHTING_MODES
    cue: str = "4D light, diffuse + specular"  # what the picture shows, after its figure
    tile_at_s: float = 1.0  # the moment of the walk the contact sheet shows
    steps: tuple[dict[str, Any], ...] = ()  # a parameter sweep: one server per step

    @property
    def caption(self) -> str:
        """Which figure, and which cue it shows."""
        return f"{self.source}: {self.cue}"

    def step_params(self) -> list[dict[str, Any]]:
        """The parameters of each server of this scene (one unless it sweeps)."""
        if not self.steps:
            return [dict(self.params)]
        return [{**self.params, **step} for step in self.steps]


SCENES: tuple[TourScene, ...] = (
    TourScene("tesseract-projection", "Tesseract, 4D perspective projection",
          "Murata Fig. 7, Hanson Eq. 1-2", "tesseract", lighting="off", cue="hue: 4D depth"),
    TourScene("tesseract-slice", "Tesseract sliced along (1, 1, 1, 1)", "Murata Fig. 11",
          "tesseract", mode="slice", slice_normal=(1.0, 1.0, 1.0, 1.0),
          slice_depth=(-0.95, 0.0, 0.95), lighting="diffuse",
          cue="hue: slice depth, brightness: 4D light"),
    # seen along y, the graph stands up as a hill of height w over (x, z), each y a layer
    TourScene("gaussian", "3D Gaussian graph w = exp(-|x|^2)", "Murata Fig. 8",
          "gaussian", params={"extent": 1.5}, slice_normal=(0.0, -1.0, 0.0, 0.0),
          lighting="off", cue="hue: w"),
    TourScene("complex", "Complex function 1/z, projection", "Murata Fig. 9", "complex",
          lighting="off", cue="blue into yellow: x"),
    TourScene("timeseries", "Time series: a walking figure sliced in time", "Murata Fig. 14",
          "timeseries", mode="slice", slice_depth=(-0.6, 0.0, 0.6), tile_at_s=0.3,
          lighting="diffuse", cue="hue: slice depth (time)"),
    TourScene("superquadric", "Superquadric, 3-sphere (g = 2) to tesseract", "Hanson Fig. 6",
          "superquadric", steps=({"g": 2.0}, {"g": 3.0}, {"g": 5.0}, {"g": 10.0})),
    TourScene("steiner", "Steiner surface, thickened, and its 4D shadow", "Hanson Figs. 4, 8",
          "steiner", tile_at_s=1.5, lighting="shadows", cue="4D light and 4D shadow (Eq. 2)"),
    TourScene("flat-torus", "Flat torus, thickened, 4D light", "Hanson Figs. 5, 9", "flat-torus",
          tile_at_s=1.5),
    TourScene("knotted-sphere", "Knotted sphere (spun trefoil), 4D light", "Hanson Fig. 10",
          "knotted-sphere", tile_at_s=1.5, slice_normal=(0.0, -1.0, 0.0, 0.0)),
)


def scene_names() -> list[str]:
    """The keys of every scene, in tour order."""
    return [s.key for s in SCENES]


def select(keys: list[str] | None) -> list[TourScene]:
    """The scenes named (all when None); ValueError naming the unknown ones."""
    if not keys:
        return list(SCENES)
    by_key = {s.key: s for s in SCENES}
    unknown = [k for k in keys if k not in by_key]
    if unknown:
        raise ValueError(f"unknown scene(s) {', '.join(unknown)}; known: "
                         f"{', '.join(scene_names())}")
    return [by_key[k] for k in keys]


def server_tables(scene: TourScene, params: dict[str, Any], *, tracker: str,
                  listen: str = "127.0.0.1:0", size: tuple[int, int] = (1280, 720),
                  rate_hz: float = 80.0, scene_keys: dict[str, Any] | None = None
                  ) -> dict[str, Any]:
    """The server file (as TOML tables) of one step of a scene, on the demo wall with the
    tracker at `tracker` (the simulated chassis); `scene_keys` overrides [scene] keys (a
    bench forces a level of detail with `resolution`). The light mode is no file key: it is
    `serve --light` (`scene.lighting`)."""
    mapping: dict[str, Any] = {"mode_button_mask": 0}  # the tour chooses the mode per scene
    if scene.slice_depth is not None:
        low, neutral, high = scene.slice_depth
        mapping["slice_depth"] = {"at_low": low, "neutral": neutral, "at_high": high}
    table: dict[str, Any] = {
        "object": scene.object_name, "mode": scene.mode,
        # the demo's viewer draws on the CPU (llvmpipe, no GPU assumed) on the cores the server
        # uses: the server's default cap is more than it draws at the tracker rate
        "max_cells": DEMO_MAX_CELLS, "display_hz": DEMO_DISPLAY_HZ,
    }
    if params:
        table["params"] = dict(params)
    if scene.slice_normal is not None:
        table["slice_normal"] = list(scene.slice_normal)
    table.update(scene_keys or {})
    return {
        "server": {"listen": listen, "tracker": tracker, "rate_hz": float(rate_hz),
                   "status_interval_s": 0.25},
        "scene": table,
        "mapping": mapping,
        "walls": {"demo": {**DEMO_WALL, "size": [int(size[0]), int(size[1])]}},
    }


def toml_text(tables: dict[str, Any]) -> str:
    """Nested tables of strings, numbers, booleans and lists of them as TOML text."""
    return "\n".join(_toml_lines(tables, "")) + "\n"


def _toml_lines(tables: dict[str, Any], prefix: str) -> list[str]:
    values = [f"{k} = {_toml_value(v)}" for k, v in tables.items() if not isinstance(v, dict)]
    out = [f"[{prefix}]", *values] if prefix and (values or len(values) == len(tables)) \
        else values
    for key, value in tables.items():
        if isinstance(value, dict):
            out += _toml_lines(value, f"{prefix}.{key}" if prefix else key)
    return out


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)  # a JSON string is a TOML basic string
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"no TOML form for {value!r}")


@dataclass(frozen=True)
class Stop:
    """One server's stretch of the tour: the scene, its step's parameters, seconds."""

    scene: TourScene
    step: int
    params: dict[str, Any]
    seconds: float

    @property
    def label(self) -> str:
        """The scene label, with the swept parameter where it sweeps."""
        if not self.scene.steps:
            return self.scene.label
        swept = ", ".join(f"{k} = {v:g}" for k, v in self.scene.steps[self.step].items())
        return f"{self.scene.label}: {swept}"


def plan(scenes: list[TourScene], duration_s: float) -> list[Stop]:
    """Split `duration_s` evenly across the scenes (and a sweep's steps within its scene)."""
    if not duration_s > 0:
        raise ValueError(f"duration must be > 0 s, got {duration_s}")
    per_scene = duration_s / len(scenes)
    stops = []
    for scene in scenes:
        steps = scene.step_params()
        for i, params in enumerate(steps):
            stops.append(Stop(scene, i, params, per_scene / len(steps)))
    return stops
