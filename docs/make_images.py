"""Regenerate the documentation's pictures (docs/images/*.png): the headless demo's tour and
every shipped room on the simulated walk.

    .venv/bin/python docs/make_images.py

Runs the real tour (simulated walk, server, websocket, EGL viewer) and keeps the contact sheet
and a few scenes' tiles, each stop at its level of detail for the error bound: the frame
budget is relaxed to DOCS_DISPLAY_HZ, so the pictures show what a display that keeps up (a
GPU) shows, not the coarser meshes a CPU-drawn demo takes to keep 40 frames/s; then serves
each room of deploy/ (the desk, Murata's screen, the CAVE) staged by its own files, holds the
walk at the same moment in each, and keeps one picture per room (the CAVE's four walls
unfolded as a cross), each well under 300 KB.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

from PIL import Image

from hypercave.demo.rooms import ROOMS, render_walk, room_server_config, unfold
from hypercave.demo.scenes import select
from hypercave.demo.tour import run_headless_tour

IMAGES = Path(__file__).resolve().parent / "images"
KEPT = ("tesseract-projection", "tesseract-slice", "superquadric", "knotted-sphere")
#: The frame rate the pictures' viewer is held to: low enough that no stop is budget-bound.
DOCS_DISPLAY_HZ = 2.0
#: The moment of the walk every room's picture shows (script seconds): setting out on the loop.
ROOM_MOMENT_S = 10.0


def main() -> int:
    """Run the tour, write docs/images/contact-sheet.png and a tile per kept scene."""
    IMAGES.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        tiles = Path(tmp) / "tiles"
        result = run_headless_tour(select(None), 27.0, Path(tmp), size=(960, 540),
                                   tiles_dir=tiles, level_first=True,
                                   scene_keys={"display_hz": DOCS_DISPLAY_HZ})
        sheet = Image.open(result.sheet).convert("RGB")
        sheet.thumbnail((1920, 1920))  # tiles of 640 x 360 on the page, 960 x 540 apart
        sheet.quantize(colors=256).save(IMAGES / "contact-sheet.png", optimize=True)
        for key in KEPT:
            Image.open(tiles / f"{key}.png").convert("RGB").quantize(colors=160).save(
                IMAGES / f"{key}.png", optimize=True)
    for name, room in ROOMS.items():
        walls = render_walk(room, [ROOM_MOMENT_S], width=960 if name != "cave" else 480)
        picture = unfold(walls[ROOM_MOMENT_S], room_server_config(room).walls)
        Image.fromarray(picture).quantize(colors=200).save(IMAGES / f"room-{name}.png",
                                                           optimize=True)
    for path in sorted(IMAGES.glob("*.png")):
        print(f"{path} {path.stat().st_size // 1024} KB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
