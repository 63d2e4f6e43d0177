"""The block library: one module per block type, each one class with one datapath (see ``_base``)."""

from . import (  # noqa: F401 (importing a block module registers its type in BLOCK_TYPES)
    addsub,
    atan2,
    constant,
    divide,
    gain,
    lookup,
    matvec,
    mission_planner,
    p_controller,
    pi_controller,
    saturate,
    sin_cos,
    sqrt,
    wrap_angle,
)
from ._base import BLOCK_TYPES, Block, Events

__all__ = ["BLOCK_TYPES", "Block", "Events"]
