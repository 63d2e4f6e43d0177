"""The autopilot's I/O units in hardware (issue 24): pulses for the servo and ESC, the receiver's pulse capture,
the wheel encoder's decoder and the mode logic, each bit for bit the model of :mod:`ugvhdl.vehicle.model`."""

from .encoder import PIN_LATENCY, CountScaler, EncoderDecoder
from .mode import ModeLogic, PulseSelect
from .pulse import PulseCapture, PulseGenerator, PulseMapper, TickGenerator
from .top import AUTOPILOT_PINS, TELEMETRY_VERSION, AutopilotCore, AutopilotTop, telemetry_fields

__all__ = [
    "AUTOPILOT_PINS",
    "PIN_LATENCY",
    "TELEMETRY_VERSION",
    "AutopilotCore",
    "AutopilotTop",
    "CountScaler",
    "EncoderDecoder",
    "ModeLogic",
    "PulseCapture",
    "PulseGenerator",
    "PulseMapper",
    "PulseSelect",
    "TickGenerator",
    "telemetry_fields",
]
