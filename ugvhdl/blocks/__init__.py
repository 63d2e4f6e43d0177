"""The block library: one module per block type, each one class with one datapath (see ``_base``)."""

from . import (  # noqa: F401 (importing a block module registers its type in BLOCK_TYPES)
    absolute,
    addsub,
    atan2,
    compare,
    constant,
    delay,
    discrete_tf,
    divide,
    expr,
    gain,
    integrator,
    lookup,
    matvec,
    minmax,
    mission_planner,
    mul,
    p_controller,
    pi_controller,
    pid,
    saturate,
    sin_cos,
    sqrt,
    switch,
    wrap_angle,
)
from ._base import BLOCK_TYPES, HELD, Block, Events

__all__ = ["BLOCK_TYPES", "HELD", "Block", "Events"]
