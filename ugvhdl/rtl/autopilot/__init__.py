"""The autopilot's I/O units in hardware (issue 24): pulses for the servo and ESC, an H-bridge's PWM, the receiver's
pulse capture, the wheel encoder's decoder and the mode logic, each bit for bit its model in
:mod:`ugvhdl.vehicle.model`."""

from .encoder import PIN_LATENCY, CountScaler, EncoderDecoder
from .hbridge import DutyMapper, HBridgeOutput, HBridgePwm
from .mode import ModeLogic, PulseSelect
from .pulse import PulseCapture, PulseGenerator, PulseMapper, TickGenerator
from .top import AUTOPILOT_PINS, TELEMETRY_VERSION, AutopilotCore, AutopilotTop, autopilot_pins, telemetry_fields

__all__ = [
    "AUTOPILOT_PINS",
    "PIN_LATENCY",
    "TELEMETRY_VERSION",
    "AutopilotCore",
    "AutopilotTop",
    "CountScaler",
    "DutyMapper",
    "EncoderDecoder",
    "HBridgeOutput",
    "HBridgePwm",
    "ModeLogic",
    "PulseCapture",
    "PulseGenerator",
    "PulseMapper",
    "PulseSelect",
    "TickGenerator",
    "autopilot_pins",
    "telemetry_fields",
]
