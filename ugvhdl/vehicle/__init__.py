"""The truck's I/O: the design's ``vehicle:`` section (:mod:`.spec`) and its bit-true integer models (:mod:`.model`)."""

from .spec import Encoder, Failsafe, HBridge, Link, PulseOutput, Quantity, Receiver, Vehicle, check_vehicle

__all__ = [
    "Encoder",
    "Failsafe",
    "HBridge",
    "Link",
    "PulseOutput",
    "Quantity",
    "Receiver",
    "Vehicle",
    "check_vehicle",
]
