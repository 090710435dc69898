"""fptfc-mj: a MuJoCo testbed for finite-time prescribed-performance formation control.

Importing the package selects EGL for offscreen rendering before anything can import
mujoco or dm_control (MuJoCo reads ``MUJOCO_GL`` once, at import). A user who has set
``MUJOCO_GL`` keeps their choice.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

__version__ = "0.1.0"
