"""The block library: one module per block type, each one class with one datapath (see ``_base``)."""

from . import addsub, atan2, constant, gain, mission_planner, p_controller, pi_controller, saturate, wrap_angle  # noqa: F401 (they register their block types)
from ._base import BLOCK_TYPES, Block, Events

__all__ = ["BLOCK_TYPES", "Block", "Events"]
