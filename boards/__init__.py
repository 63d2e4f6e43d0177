"""Board definitions (Amaranth platforms in the amaranth-boards style), chosen by name.

Designs name a board; :func:`get_board` maps the name to its platform class, so no code from a
design file is ever run.
"""

from __future__ import annotations

from ._common import BoardError, UgvhdlXilinxPlatform
from .icebreaker import IcebreakerPlatform
from .s3an_starter import S3ANStarterPlatform
from .ugv_autopilot import UgvAutopilotPlatform, load_pin_file
from .ulx3s import Ulx3sPlatform
from .xup_v2p import XupV2PPlatform

__all__ = [
    "BOARDS",
    "BoardError",
    "IcebreakerPlatform",
    "S3ANStarterPlatform",
    "UgvAutopilotPlatform",
    "UgvhdlXilinxPlatform",
    "Ulx3sPlatform",
    "XupV2PPlatform",
    "get_board",
    "load_pin_file",
]

#: Xilinx boards get an ISE project; the Lattice boards (open tool chain) are placed, routed and packed.
BOARDS: dict[str, type] = {
    "xup_v2p": XupV2PPlatform,
    "s3an_starter": S3ANStarterPlatform,
    "ugv_autopilot": UgvAutopilotPlatform,
    "icebreaker": IcebreakerPlatform,
    "ulx3s": Ulx3sPlatform,
}


def get_board(name: str) -> type:
    """The platform class of board ``name``; :class:`BoardError` naming the known boards if unknown."""
    try:
        return BOARDS[name]
    except (KeyError, TypeError):
        raise BoardError(f"Unknown board {name!r}; known boards: {', '.join(sorted(BOARDS))}.") from None
