"""What the viewer draws over the robots: :class:`Overlay` (the MP4's own decorations and
colours, placed from logged positions; its home is :mod:`fptfc_mj.envs.window`, where the
environments' ``human`` window uses it too) and the panel's words."""

from __future__ import annotations

from fptfc_mj.envs.window import FAR, LINE_PX, TRAIL_FPS, Overlay, attacked_between

__all__ = ["FAR", "LINE_PX", "TRAIL_FPS", "Overlay", "attacked_between", "speed_label"]


def speed_label(speed: float) -> str:
    """``speed`` (playback over real time) as shown, e.g. ``1x``, ``0.25x``."""
    return f"{speed:g}x"
