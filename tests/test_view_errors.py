"""`fptfc-mj view` where no window can open: exit 2 with exactly one line (GLFW's own
warning folded into it), before anything is simulated."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("display", [":987", "nowhere:0", ""])
def test_a_display_that_does_not_answer_is_one_line_exit_2(tmp_path, display):
    pytest.importorskip("glfw")
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env.update(PYTHONPATH=str(ROOT), DISPLAY=display)
    done = subprocess.run([sys.executable, "-m", "fptfc_mj.cli", "view", "paper"], cwd=tmp_path,
                          env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    (line,) = done.stderr.strip().splitlines()
    assert line.startswith("fptfc-mj: error: no display: ")
    assert list(tmp_path.iterdir()) == []
