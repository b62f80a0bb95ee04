"""Text on frames (PIL with matplotlib's bundled DejaVu fonts, so output is the same everywhere)."""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from PIL import Image, ImageDraw, ImageFont


@lru_cache(maxsize=16)
def font(size_px: int, bold: bool = False) -> ImageFont.FreeTypeFont:
    from matplotlib import font_manager

    props = font_manager.FontProperties(family="DejaVu Sans", weight="bold" if bold else "normal")
    return ImageFont.truetype(font_manager.findfont(props, fallback_to_default=True), size_px)


def to_rgb8(colour) -> tuple[int, int, int]:
    return tuple(int(round(255 * float(c))) for c in colour)


def draw_text(
    draw: ImageDraw.ImageDraw,
    xy: tuple[float, float],
    text: str,
    size_px: int,
    fill=(30, 30, 30),
    bold: bool = False,
    anchor: str = "la",
    box=None,
) -> None:
    """Text at ``xy`` (PIL anchor), optionally on a rounded box of colour ``box``."""
    f = font(size_px, bold)
    if box is not None:
        left, top, right, bottom = draw.textbbox(xy, text, font=f, anchor=anchor)
        pad = max(2, size_px // 4)
        draw.rounded_rectangle((left - pad, top - pad, right + pad, bottom + pad), radius=pad, fill=box)
    draw.text(xy, text, font=f, fill=fill, anchor=anchor)


def label_panel(
    image: np.ndarray,
    title: str,
    colour,
    status: str,
    status_colour,
    frame_text: str,
    time_text: str,
) -> np.ndarray:
    """(H, W, 3) uint8 panel -> the same with the title (top left, with a colour swatch), frame
    and time (top right) and the observed/predicted status (bottom left). Draws in place when
    ``image`` is writable."""
    h, w = image.shape[:2]
    s = max(10, round(h / 26))
    m = s // 2 + 2
    # Draw on the top and bottom bands only: copying whole frames through PIL costs more than the text.
    top_h, bottom_h = min(h, m + 2 * s + 8), min(h, 2 * s + m)
    out = image if image.flags.writeable else np.array(image)
    top = Image.fromarray(out[:top_h])
    d = ImageDraw.Draw(top)
    d.rounded_rectangle((m, m + 2, m + s, m + s + 2), radius=s // 4, fill=to_rgb8(colour))
    draw_text(d, (m + s + s // 2, m), title, s, bold=True)
    draw_text(d, (w - m, m), frame_text, round(s * 0.8), anchor="ra", fill=(60, 60, 60))
    draw_text(d, (w - m, m + s + 2), time_text, round(s * 0.8), anchor="ra", fill=(60, 60, 60))
    out[:top_h] = np.asarray(top)
    bottom = Image.fromarray(out[h - bottom_h :])
    d = ImageDraw.Draw(bottom)
    draw_text(
        d,
        (m + s // 4, bottom_h - m - s // 4),
        status,
        round(s * 0.85),
        anchor="ld",
        fill=(255, 255, 255),
        box=to_rgb8(status_colour),
        bold=True,
    )
    out[h - bottom_h :] = np.asarray(bottom)
    return out
