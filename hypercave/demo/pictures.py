"""The demo's pictures: labelled tiles, the contact sheet, the animated GIF, coverage."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont


def coverage(image: np.ndarray, tolerance: int = 24) -> float:
    """Fraction of pixels that differ from the background (the most common corner colour)."""
    corners = np.array([image[0, 0], image[0, -1], image[-1, 0], image[-1, -1]], dtype=int)
    values, counts = np.unique(corners, axis=0, return_counts=True)
    background = values[np.argmax(counts)]
    diff = np.abs(image.astype(int) - background).sum(axis=2)
    return float((diff > tolerance).mean())


def font(size: int) -> ImageFont.ImageFont:
    """Pillow's own scalable font (no system fonts needed)."""
    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1: the fixed bitmap font
        return ImageFont.load_default()


def label(image: Image.Image, title: str, subtitle: str = "") -> Image.Image:
    """A copy of `image` with a title bar along its top (and a subtitle at the bottom)."""
    out = image.convert("RGB").copy()
    draw = ImageDraw.Draw(out, "RGBA")
    size = max(11, out.width // 34)
    big, small = font(size), font(max(10, size * 3 // 4))
    pad = max(3, size // 4)
    if title:
        draw.rectangle((0, 0, out.width, size + 2 * pad), fill=(0, 0, 0, 170))
        draw.text((pad, pad), title, fill=(255, 255, 255), font=big)
    if subtitle:
        h = size * 3 // 4 + 2 * pad
        draw.rectangle((0, out.height - h, out.width, out.height), fill=(0, 0, 0, 140))
        draw.text((pad, out.height - h + pad), subtitle, fill=(200, 200, 210), font=small)
    return out


def contact_sheet(tiles: list[Image.Image], path: Path, columns: int = 3,
                  title: str = "") -> Path:
    """Tiles (already labelled) in a grid, with a title line above, written as PNG."""
    if not tiles:
        raise ValueError("a contact sheet needs at least one tile")
    w, h = tiles[0].size
    rows = -(-len(tiles) // columns)
    gap = 4
    head = 0 if not title else max(18, w // 18)
    sheet = Image.new("RGB", (columns * w + (columns + 1) * gap,
                              head + rows * h + (rows + 1) * gap), (22, 22, 28))
    draw = ImageDraw.Draw(sheet)
    if title:
        draw.text((gap + 2, 3), title, fill=(230, 230, 235), font=font(head - 6))
    for i, tile in enumerate(tiles):
        r, c = divmod(i, columns)
        sheet.paste(tile.resize((w, h)), (gap + c * (w + gap), head + gap + r * (h + gap)))
    path.parent.mkdir(parents=True, exist_ok=True)
    sheet.save(path, optimize=True)
    return path


def animated_gif(frames: list[Image.Image], path: Path, fps: float) -> Path:
    """Frames as a looping GIF (one shared adaptive palette per frame, small on disk)."""
    if not frames:
        raise ValueError("an animation needs at least one frame")
    path.parent.mkdir(parents=True, exist_ok=True)
    paletted = [f.convert("RGB").quantize(colors=128, method=Image.Quantize.MEDIANCUT)
                for f in frames]
    paletted[0].save(path, save_all=True, append_images=paletted[1:],
                     duration=int(round(1000.0 / fps)), loop=0, optimize=True, disposal=1)
    return path
