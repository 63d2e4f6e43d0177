"""The truck's I/O: the design's ``vehicle:`` section (:mod:`.spec`) and its bit-true integer models (:mod:`.model`)."""

from .model import (
    AUTO,
    HOLD,
    MANUAL,
    ModeState,
    PulseMap,
    encoder_counts,
    encoder_phases,
    mode_step,
    pulse_map,
    pulse_ticks,
    pulse_value,
    select_pulse,
)
from .spec import Encoder, Failsafe, HBridge, Link, PulseOutput, Quantity, Receiver, Vehicle, check_vehicle

__all__ = [
    "AUTO",
    "HOLD",
    "MANUAL",
    "Encoder",
    "Failsafe",
    "HBridge",
    "Link",
    "ModeState",
    "PulseMap",
    "PulseOutput",
    "Quantity",
    "Receiver",
    "Vehicle",
    "check_vehicle",
    "encoder_counts",
    "encoder_phases",
    "mode_step",
    "pulse_map",
    "pulse_ticks",
    "pulse_value",
    "select_pulse",
]
