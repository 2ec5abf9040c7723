"""Regenerate the documentation's pictures (docs/images/*.png) from the headless demo.

    .venv/bin/python docs/make_images.py

Runs the real tour (simulated walk, server, websocket, EGL viewer) at a small size and keeps
the contact sheet and a few scenes' tiles, each well under 200 KB.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

from PIL import Image

from hypercave.demo.scenes import select
from hypercave.demo.tour import run_headless_tour

IMAGES = Path(__file__).resolve().parent / "images"
KEPT = ("tesseract-projection", "tesseract-slice", "superquadric", "knotted-sphere")


def main() -> int:
    """Run the tour, write docs/images/contact-sheet.png and a tile per kept scene."""
    IMAGES.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        tiles = Path(tmp) / "tiles"
        result = run_headless_tour(select(None), 27.0, Path(tmp), size=(480, 270),
                                   tiles_dir=tiles)
        sheet = Image.open(result.sheet).convert("RGB")
        sheet.thumbnail((1200, 1200))
        sheet.quantize(colors=256).save(IMAGES / "contact-sheet.png", optimize=True)
        for key in KEPT:
            Image.open(tiles / f"{key}.png").convert("RGB").quantize(colors=160).save(
                IMAGES / f"{key}.png", optimize=True)
    for path in sorted(IMAGES.glob("*.png")):
        print(f"{path} {path.stat().st_size // 1024} KB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
