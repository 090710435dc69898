"""Where the project's files live: assets and scenarios, found from the package location."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
ASSETS = ROOT / "assets"
SCENARIOS = ROOT / "scenarios"


def asset(*parts: str) -> Path:
    """Path of a file under ``assets/``; raises FileNotFoundError naming what exists."""
    path = ASSETS.joinpath(*parts)
    if not path.exists():
        have = sorted(p.name for p in ASSETS.iterdir()) if ASSETS.exists() else []
        raise FileNotFoundError(f"no asset {'/'.join(parts)!r} under {ASSETS}; assets are: {have}")
    return path
