"""Scenarios: YAML files parsed into frozen, validated objects (no simulator, no output)."""

from fptfc_mj.scenario.load import from_dict, load, robot_numbers
from fptfc_mj.scenario.schema import Scenario, to_dict

__all__ = ["Scenario", "from_dict", "load", "robot_numbers", "to_dict"]
