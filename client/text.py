"""Text for the screen (status, help, legend labels), rendered into RGBA images with Pillow."""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from client.colormap import DEFAULT_MAP, legend_bar


@lru_cache(maxsize=8)
def _font(size: int) -> ImageFont.ImageFont | ImageFont.FreeTypeFont:
    try:  # Pillow >= 10.1 ships a scalable default font when FreeType is available
        return ImageFont.load_default(size=size)
    except TypeError:  # older Pillow: the fixed bitmap font
        return ImageFont.load_default()


def text_image(lines: list[str] | str, size: int = 16, colour=(255, 255, 255, 255),
               background=(0, 0, 0, 160), pad: int = 6) -> np.ndarray:
    """An RGBA uint8 image (rows top to bottom) with the lines on a translucent panel."""
    if isinstance(lines, str):
        lines = lines.splitlines() or [""]
    font = _font(size)
    probe = ImageDraw.Draw(Image.new("RGBA", (1, 1)))
    boxes = [probe.textbbox((0, 0), line or " ", font=font) for line in lines]
    line_h = max(b[3] for b in boxes) + 2
    width = max(b[2] for b in boxes) + 2 * pad
    height = line_h * len(lines) + 2 * pad
    img = Image.new("RGBA", (width, height), background)
    draw = ImageDraw.Draw(img)
    for i, line in enumerate(lines):
        draw.text((pad, pad + i * line_h), line, font=font, fill=colour)
    return np.asarray(img, dtype=np.uint8).copy()


def legend_image(name: str, lo: float, hi: float, color_map: str = DEFAULT_MAP, size: int = 14,
                 bar_height: int = 160, bar_width: int = 18) -> np.ndarray:
    """A colour-map legend: the bar of `color_map` with the scalar's name and the range's ends."""
    font = _font(size)
    labels = [f"{hi:.3g}", f"{lo:.3g}"]
    probe = ImageDraw.Draw(Image.new("RGBA", (1, 1)))
    text_w = max(probe.textbbox((0, 0), s, font=font)[2] for s in [*labels, name])
    text_h = probe.textbbox((0, 0), "Ag", font=font)[3]
    pad = 6
    width = pad * 3 + bar_width + text_w
    height = pad * 3 + text_h + bar_height
    img = Image.new("RGBA", (width, height), (0, 0, 0, 160))
    bar = Image.fromarray(legend_bar(bar_height, bar_width, color_map), "RGBA")
    img.paste(bar, (pad, 2 * pad + text_h))
    draw = ImageDraw.Draw(img)
    draw.text((pad, pad), name, font=font, fill=(255, 255, 255, 255))
    x = 2 * pad + bar_width
    draw.text((x, 2 * pad + text_h), labels[0], font=font, fill=(255, 255, 255, 255))
    draw.text((x, height - pad - text_h), labels[1], font=font, fill=(255, 255, 255, 255))
    return np.asarray(img, dtype=np.uint8).copy()
