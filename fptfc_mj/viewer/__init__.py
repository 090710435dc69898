"""The live viewer and the run-folder replay in ``mujoco.viewer`` (``fptfc-mj view``), or in
a browser through MuJoCo Studio's web client (``--web``, :mod:`.web`)."""

from fptfc_mj.envs.window import display_problem

__all__ = ["display_problem"]
