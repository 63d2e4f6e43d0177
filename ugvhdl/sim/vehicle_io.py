"""The truck's I/O in the closed loop: the bit-true models of :mod:`ugvhdl.vehicle.model` between the plant and
a bit-true backend, for a design with a ``vehicle:`` section.

Each sample the controller's raw ``steering`` and ``motor_voltage`` become pulse widths in whole ticks (or an
H-bridge's duty steps and direction pin), and the plant is driven by what a servo and an ESC make of them.
The encoder's counts of the sample period just ended (from the wheel angle the plant integrates, at this
strobe and the previous one; 0 at the first) replace the ideal ``velocity``/``wheel_speed``: scaled into the
input's format as the autopilot top scales them, and handed to the backend as the exact real value of that raw
integer, so every backend's gateway takes the same integer. The loop calls it for the bit-true backends only:
the float backend is the ideal reference (docs/design-format.md, *Vehicle*).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from ..plant.model import Plant
from ..vehicle.model import (
    ENCODER_INPUTS,
    count_scale,
    counts_raw,
    duty_map,
    encoder_counts,
    hbridge_duty,
    hbridge_value,
    pulse_map,
    pulse_ticks,
    pulse_value,
)
from ..vehicle.spec import HBridge, PulseOutput

__all__ = ["VehicleIO"]


def _pulse(out: PulseOutput, fmt: Any) -> Callable[[int], tuple[float, tuple[int, ...]]]:
    m = pulse_map(out, fmt)

    def drive(raw: int) -> tuple[float, tuple[int, ...]]:
        ticks = pulse_ticks(raw, m)
        return pulse_value(ticks, out), (ticks,)

    return drive


def _bridge(out: HBridge, fmt: Any) -> Callable[[int], tuple[float, tuple[int, ...]]]:
    m = duty_map(out, fmt)

    def drive(raw: int) -> tuple[float, tuple[int, ...]]:
        duty, pin = hbridge_duty(raw, m)
        return hbridge_value(duty, pin, out), (duty, pin)

    return drive


class VehicleIO:
    """The servo, the throttle and the encoder of a batch of ``n`` trucks, sample by sample."""

    def __init__(self, design: Any, plant: Plant, n: int) -> None:
        v, outs = design.vehicle, design.outputs
        self.plant = plant
        throttle = v.throttle
        self._drives = {
            "steering": (_pulse(v.steering, outs["steering"].format), ("io_steering_ticks",)),
            "motor_voltage": (
                _bridge(throttle, outs["motor_voltage"].format)
                if isinstance(throttle, HBridge)
                else _pulse(throttle, outs["motor_voltage"].format),
                ("io_throttle_duty", "io_throttle_dir") if isinstance(throttle, HBridge) else ("io_throttle_ticks",),
            ),
        }
        self.encoder = v.encoder
        self._scales = []
        if self.encoder is not None:
            for name in ENCODER_INPUTS:
                if name in design.inputs:
                    fmt = design.inputs[name].format
                    scale = count_scale(name, self.encoder, design.sample_period, fmt)
                    self._scales.append((name, scale, 2.0**-fmt.frac))
        self._theta: np.ndarray | None = None  # the wheel angle at the previous strobe
        self._counts = [0] * n
        self._trace: dict[str, int] = {}

    def sense(self, state: Any, sensed: dict[str, np.ndarray]) -> None:
        """Put the encoder's inputs of this sample into ``sensed`` (in place), from the plant's wheel angle."""
        if self.encoder is None:
            return
        theta = np.asarray(self.plant.wheel_angle(state), dtype=float)
        before = theta if self._theta is None else self._theta
        self._theta = theta
        self._counts = [encoder_counts(float(a), float(b), self.encoder) for a, b in zip(before, theta, strict=True)]
        for name, scale, lsb in self._scales:
            # exact: the raw value times a power of two, which the gateway rounds back to the same integer
            sensed[name] = np.array([counts_raw(c, scale) * lsb for c in self._counts])
        self._trace["io_encoder_counts"] = self._counts[0]

    def drive(self, outputs_raw: Any) -> dict[str, np.ndarray]:
        """The plant's driven values from the controller's raw outputs: what the servo and the ESC make of the
        pulses (or the H-bridge of its duty and pin)."""
        held = {}
        for name, (drive, columns) in self._drives.items():
            got = [drive(int(r)) for r in outputs_raw[name]]
            held[name] = np.array([value for value, _ in got])
            for col, x in zip(columns, got[0][1], strict=True):
                self._trace[col] = x
        return held

    def trace(self) -> dict[str, int]:
        """Truck 0's I/O columns of the sample just driven."""
        return dict(self._trace)
