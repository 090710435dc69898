"""Pixels drawn over the rendered frame: the layout of the panels, the legend, the clock,
the scale bar and the robot names.

Everything that does not change is drawn once with PIL into premultiplied patches; a frame
only blends those patches (numpy) and redraws the clock's few lines of text in its own small
box, so the per-frame cost stays a small fraction of the GL render.
"""

from __future__ import annotations

import functools
import importlib.util
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

LABEL_MIN_PX = 7.0
"""A robot's name is drawn only where the robot is at least this many px in radius."""
LABEL_MAX = 150
"""Most robot names drawn in one frame."""
FDI_LIST_MAX = 8
"""Attacked robots listed by name in the clock panel; more are counted."""
SIDE = 0.25
"""Width of each side strip (clock and legend left, inset right) over the frame width."""
SIDE_MIN_WIDTH = 640
"""Narrower frames have no side strips: the inset goes bottom right over the view."""
LEGEND_MIN_HEIGHT = 400
"""Lower frames have no legend (it would cover the robots)."""
PANEL_ALPHA = 0.86
"""Opacity of the legend and clock panels."""
USABLE_MIN = 0.25
"""Least fraction of the frame's width (and height) the robots are fitted into."""


def font(size: int) -> ImageFont.ImageFont:
    """DejaVu Sans (shipped with matplotlib) at ``size`` px, else PIL's default font."""
    try:
        return ImageFont.truetype(str(_dejavu()), size)
    except (ImportError, OSError, TypeError):
        try:
            return ImageFont.load_default(size=size)
        except (TypeError, OSError, ImportError):  # Pillow < 10.1 or no FreeType
            return ImageFont.load_default()


@functools.cache
def _dejavu() -> Path:
    """matplotlib's DejaVu Sans, found without importing matplotlib (1-2 s)."""
    spec = importlib.util.find_spec("matplotlib")
    if spec is None or not spec.submodule_search_locations:
        raise ImportError("matplotlib not found")
    return Path(spec.submodule_search_locations[0]) / "mpl-data" / "fonts" / "ttf" / \
        "DejaVuSans.ttf"


def rgb255(rgba) -> tuple[int, int, int]:
    return tuple(int(round(255 * c)) for c in rgba[:3])


@dataclass(frozen=True)
class Patch:
    """A premultiplied RGBA patch: ``rgb`` (h, w, 3) float32 = colour x alpha, ``keep``
    (h, w, 1) = 1 - alpha."""

    rgb: np.ndarray
    keep: np.ndarray

    @staticmethod
    def of(img: Image.Image) -> Patch:
        a = np.asarray(img.convert("RGBA"), np.float32) / 255.0
        return Patch(a[..., :3] * a[..., 3:], 1.0 - a[..., 3:])

    @property
    def shape(self) -> tuple[int, int]:
        return self.rgb.shape[:2]


def blend(frame: np.ndarray, patch: Patch, y: int, x: int) -> None:
    """Blend ``patch`` into the uint8 (H, W, 3) ``frame`` with its top-left at (y, x),
    clipped to the frame."""
    H, W = frame.shape[:2]
    h, w = patch.shape
    y0, x0 = max(0, y), max(0, x)
    y1, x1 = min(H, y + h), min(W, x + w)
    if y1 <= y0 or x1 <= x0:
        return
    sy, sx = slice(y0 - y, y1 - y), slice(x0 - x, x1 - x)
    region = frame[y0:y1, x0:x1].astype(np.float32) * (1.0 / 255.0)
    out = region * patch.keep[sy, sx] + patch.rgb[sy, sx]
    frame[y0:y1, x0:x1] = (out * 255.0 + 0.5).astype(np.uint8)


def overlap(a: tuple[int, int, int, int], b: tuple[int, int, int, int]) -> bool:
    """Whether the (x0, y0, x1, y1) boxes ``a`` and ``b`` share pixels."""
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


@dataclass(frozen=True)
class Layout:
    """Where the overlays go in a W x H frame.

    Attributes:
        width, height: frame size, px.
        pad: margin, px.
        side: width of each side strip, px (0 when the frame is too narrow for strips).
        usable: fractions of the width and height the robots are fitted into.
    """

    width: int
    height: int
    pad: int
    side: int
    usable: tuple[float, float]

    @staticmethod
    def of(width: int, height: int) -> Layout:
        pad = max(4, int(round(height / 72)))
        side = int(round(SIDE * width)) if width >= max(SIDE_MIN_WIDTH, 1.2 * height) else 0
        # the robots keep USABLE_MIN of each side (the margins grow with the height: a
        # frame far taller than wide would have no width left for the robots)
        usable = (max(USABLE_MIN, (width - 2 * side - 2 * pad) / width),
                  max(USABLE_MIN, (height - 2 * pad) / height))
        return Layout(width, height, pad, side, usable)

    @property
    def text_px(self) -> int:
        return max(10, int(round(self.height / 36)))


def legend(rows: list[tuple[str, str, tuple]], fnt, small, pad: int) -> Patch:
    """A legend panel: (label, "disc" | "ring" | "line" | "outline" | "square", rgba) per
    row."""
    s = fnt.size if hasattr(fnt, "size") else 12
    line_h = int(round(s * 1.35))
    sw = int(round(s * 0.9))
    text_w = max(int(small.getlength(r[0])) for r in rows)
    w = pad * 3 + sw + text_w
    h = pad * 2 + line_h * len(rows)
    img = Image.new("RGBA", (w, h), (255, 255, 255, int(255 * PANEL_ALPHA)))
    d = ImageDraw.Draw(img)
    d.rectangle([0, 0, w - 1, h - 1], outline=(120, 120, 120, 255))
    for j, (label, kind, rgba) in enumerate(rows):
        y = pad + j * line_h + (line_h - sw) // 2
        box = [pad, y, pad + sw, y + sw]
        col = rgb255(rgba) + (255,)
        if kind == "disc":
            d.ellipse(box, fill=col, outline=(60, 60, 60, 255))
        elif kind == "square":
            d.rectangle(box, fill=col, outline=(150, 150, 150, 255))
        elif kind in ("ring", "outline"):
            d.ellipse(box, outline=col, width=max(2, sw // (4 if kind == "outline" else 6)))
        else:
            d.line([pad, y + sw // 2, pad + sw, y + sw // 2], fill=col, width=max(2, sw // 5))
        d.text((pad * 2 + sw, pad + j * line_h + line_h // 2), label, fill=(20, 20, 20, 255),
               font=small, anchor="lm")
    return Patch.of(img)


class Clock:
    """The top-left panel: time, an incomplete run's notice, attacked and touching robots.

    Args:
        lines: the longest texts each line may hold, as (font, text), to size the box.
        pad: margin, px.
        max_width: widest the box may be, px.
    """

    def __init__(self, lines: list[tuple[object, str]], pad: int, max_width: int):
        self.pad = pad
        s = max(getattr(f, "size", 12) for f, _ in lines)
        self.line_h = int(round(s * 1.35))
        w = max(int(f.getlength(text)) for f, text in lines) + 2 * pad + 2
        self.w = min(w, max_width)
        self.h = len(lines) * self.line_h + 2 * pad
        base = Image.new("RGBA", (self.w, self.h), (255, 255, 255, int(255 * PANEL_ALPHA)))
        ImageDraw.Draw(base).rectangle([0, 0, self.w - 1, self.h - 1],
                                       outline=(120, 120, 120, 255))
        self.base = base

    def patch(self, texts: list[tuple[object, str, tuple[int, int, int]]]) -> Patch:
        img = self.base.copy()
        d = ImageDraw.Draw(img)
        y = self.pad
        for fnt, text, fill in texts:
            d.text((self.pad, y), text, fill=fill + (255,), font=fnt)
            y += self.line_h
        return Patch.of(img)


class ScaleBar:
    """A bar of a round length with its label, cached per length."""

    def __init__(self, fnt, target_px: int):
        self.font, self.target_px = fnt, target_px
        self._cache: dict[tuple[float, int], Patch] = {}

    def _geometry(self, length_m: float, px: int) -> tuple[str, int, int, int, int]:
        """The label, the patch's margin, the width its bar and label share, and the
        patch's width and height, px."""
        s = getattr(self.font, "size", 12)
        text = f"{length_m:g} m" if length_m >= 0.1 else f"{1000 * length_m:g} mm"
        pad = max(3, s // 3)
        inner = max(px, int(self.font.getlength(text)))
        return text, pad, inner, inner + 2 * pad, s + 3 * pad + max(4, s // 3)

    def shape(self, length_m: float, px: int) -> tuple[int, int]:
        """(height, width) of :meth:`patch`, px."""
        _, _, _, w, h = self._geometry(length_m, px)
        return h, w

    def patch(self, length_m: float, px: int) -> Patch:
        key = (length_m, px)
        if key not in self._cache:
            s = getattr(self.font, "size", 12)
            text, pad, inner, w, h = self._geometry(length_m, px)
            img = Image.new("RGBA", (w, h), (255, 255, 255, int(255 * PANEL_ALPHA)))
            d = ImageDraw.Draw(img)
            # bar and label centred on each other (a label wider than its bar is not cut)
            x = pad + (inner - px) // 2
            d.text((pad + inner / 2, pad), text, fill=(20, 20, 20, 255), font=self.font,
                   anchor="mt")
            y = h - pad - max(4, s // 3)
            bar_h = max(4, s // 3)
            d.rectangle([x, y, x + px - 1, y + bar_h - 1], fill=(20, 20, 20, 255))
            half = px // 2
            if half >= 2:                # the white half has room inside the black outline
                d.rectangle([x + 1, y + 1, x + half - 1, y + bar_h - 2],
                            fill=(255, 255, 255, 255))
            self._cache[key] = Patch.of(img)
            if len(self._cache) > 64:
                self._cache.pop(next(iter(self._cache)))
        return self._cache[key]


class Labels:
    """Robot names (the scene's: ``leader_1``, ``follower_4``) beside the robots, only where
    they fit (robots large enough on screen, labels that do not overlap each other or the
    panels)."""

    def __init__(self, fnt, names: list[str]):
        self.font, self.names = fnt, names
        self._cache: dict[str, Patch] = {}

    def _glyph(self, n: str) -> Patch:
        if n not in self._cache:
            text = str(n)
            s = getattr(self.font, "size", 12)
            w, h = int(self.font.getlength(text)) + 4, s + 6
            img = Image.new("RGBA", (w, h), (0, 0, 0, 0))
            ImageDraw.Draw(img).text((2, h - 2), text, fill=(25, 25, 25, 255), font=self.font,
                                     anchor="ld", stroke_width=2,
                                     stroke_fill=(255, 255, 255, 255))
            self._cache[n] = Patch.of(img)
        return self._cache[n]

    def draw(self, frame: np.ndarray, uv: np.ndarray, radius_px: float,
             blocked: list[tuple[int, int, int, int]]) -> int:
        """Draw the names that fit next to the (R, 2) pixel positions ``uv``; ``blocked``:
        (x0, y0, x1, y1) boxes to keep clear. Returns how many were drawn."""
        if radius_px < LABEL_MIN_PX:
            return 0
        H, W = frame.shape[:2]
        off = radius_px * 0.75 + 2
        taken = list(blocked)
        drawn = 0
        for n, (u, v) in zip(self.names, uv):
            if drawn >= LABEL_MAX or not np.isfinite(u):
                continue
            g = self._glyph(n)
            h, w = g.shape
            x, y = int(u + off), int(v - off) - h
            box = (x, y, x + w, y + h)
            if x < 0 or y < 0 or x + w > W or y + h > H:
                continue
            if any(overlap(box, b) for b in taken):
                continue
            blend(frame, g, y, x)
            taken.append(box)
            drawn += 1
        return drawn
