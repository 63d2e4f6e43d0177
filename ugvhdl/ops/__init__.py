"""The operation-level IR: a block's datapath as fixed-point operations, and the passes over it.

``graph`` builds it (:class:`Datapath`, :class:`Val` with operators, :func:`select`, :func:`clamp`);
``interpret`` runs it as the float64 reference and as the bit-true model; ``join`` makes the whole controller
one datapath; ``lower`` splits what one multiplier cannot do; ``schedule`` places its registers for a clock;
``emit`` builds the scheduled datapath as Amaranth hardware.
"""

from .emit import emit
from .graph import BIT, Datapath, Op, State, Val, clamp, select
from .interpret import FixedModel, FloatModel
from .join import Joined, dump, join
from .lower import lower, split_product
from .schedule import Schedule, schedule

__all__ = [
    "BIT",
    "Datapath",
    "FixedModel",
    "FloatModel",
    "Joined",
    "Op",
    "Schedule",
    "State",
    "Val",
    "clamp",
    "dump",
    "emit",
    "join",
    "lower",
    "schedule",
    "select",
    "split_product",
]
