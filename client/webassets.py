"""What the browser client takes from the Python viewer instead of a copy by hand: the key
table, steps and help (`client.controls`), which scalars light and colour (`client.messages`),
the look (`client.renderer`: its shaders, in GLSL ES 3.0 for WebGL 2, the headlight, the
background), how it holds its frame period (`client.quality`: the canvas has no multisampling
rungs, only its scales) and the default wall (`client.config.DESK_WALL`).

`make` writes them next to the bundle (`python -m client.webassets client/web/dist/client.json`)
and the server serves that file with the page, so the two viewers draw from one source.
"""

from __future__ import annotations

import dataclasses
import json
import re
import sys
from pathlib import Path
from typing import Any

from client import controls, messages, quality, renderer, scene
from client.config import DESK_WALL

#: Colouring variants the page draws with (GRID is the Python viewer's floor grid only).
WEB_VARIANTS = ("LIT", "HUE", "LIT3D")


def gles(source: str) -> str:
    """A desktop GLSL 330 shader as WebGL 2 takes it: no #version line (three.js writes
    `#version 300 es` itself), default precisions, and the matrices three.js provides."""
    body = re.sub(r"^\s*#version 330\s*\n", "", source)
    body = re.sub(r"^uniform mat4 (mvp|model);.*\n", "", body, flags=re.M)
    header = ("precision highp float;\nprecision highp int;\n"
              "uniform mat4 projectionMatrix;\nuniform mat4 viewMatrix;\n"
              "uniform mat4 modelMatrix;\n"
              "#define mvp (projectionMatrix * viewMatrix * modelMatrix)\n"
              "#define model modelMatrix\n")
    return header + body


def web_quality() -> dict[str, Any]:
    """`client.quality.RenderQuality`'s policy for a canvas: its scales (the ladder's rungs
    without multisampling) and thresholds, times in ms as the page counts them."""
    q = quality.RenderQuality(quality.ladder(0))
    return {"scales": [r.scale for r in q.rungs], "high": q.high, "aim": q.aim, "low": q.low,
            "window": q.window, "settleMs": 1000.0 * q.settle_s, "pays": q.pays,
            "rememberMs": 1000.0 * q.remember_s}


def web_assets() -> dict[str, Any]:
    """The Python viewer's tables, look, shaders and render-quality policy as JSON-ready
    data."""
    options = renderer.RenderOptions()
    wall = DESK_WALL
    return {
        "controls": {
            "rotation_keys": {k: list(v) for k, v in controls.ROTATION_KEYS.items()},
            "translation_keys": {k: list(v) for k, v in controls.TRANSLATION_KEYS.items()},
            "rotation_step": float(controls.ROTATION_STEP),
            "translation_step": controls.TRANSLATION_STEP,
            "scale_step": controls.SCALE_STEP,
            "drag_radians_per_pixel": controls.DRAG_RADIANS_PER_PIXEL,
            "drag_scale_doubling_px": controls.DRAG_SCALE_DOUBLING_PX,
            "help_lines": list(controls.HELP_LINES),
        },
        "scene": {
            "intensity_names": list(messages.INTENSITY_NAMES),
            "scalar_preference": {k: list(v) for k, v in messages.SCALAR_PREFERENCE.items()},
            "transparent_opacity": scene.TRANSPARENT_OPACITY,
        },
        "look": {
            **{f.name: getattr(options, f.name) for f in dataclasses.fields(options)},
            "headlight_offset": list(renderer.HEADLIGHT_OFFSET),
            "lit3d_ambient": renderer.LIT3D_AMBIENT,
            "lit3d_grey": list(renderer.LIT3D_GREY),
        },
        "shaders": {v: {"vertex": gles(renderer.mesh_vertex_shader(v)),
                        "fragment": gles(renderer.mesh_fragment_shader(v))}
                    for v in WEB_VARIANTS},
        "quality": web_quality(),
        "desk_wall": {"name": wall.name, "lower_left": list(wall.lower_left),
                      "lower_right": list(wall.lower_right), "upper_left": list(wall.upper_left)},
    }


def main(argv: list[str] | None = None) -> int:
    """Write `web_assets()` as JSON to the path given (the build's dist/client.json)."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        print("usage: python -m client.webassets OUT.json", file=sys.stderr)
        return 2
    out = Path(args[0])
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(web_assets(), indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
