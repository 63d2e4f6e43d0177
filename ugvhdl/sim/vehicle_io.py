"""The truck's I/O in the closed loop: the bit-true models of :mod:`ugvhdl.vehicle.model` between the plant and
a bit-true backend, for a design with a ``vehicle:`` section.

Each sample the controller's raw ``steering`` and ``motor_voltage`` become pulse widths in whole ticks (or an
H-bridge's duty steps and direction pin), and the plant is driven by what a servo and an ESC make of them.
The encoder's counts of the sample period just ended (from the wheel angle the plant integrates, at this
strobe and the previous one; 0 at the first) replace the ideal ``velocity``/``wheel_speed``: scaled into the
input's format as the autopilot top scales them, and handed to the backend as the exact real value of that raw
integer, so every backend's gateway takes the same integer. The loop calls it for the bit-true backends only:
the float backend is the ideal reference (docs/design-format.md, *Vehicle*). A batch of trucks takes the
``_batch`` forms of the models, which equal the scalar ones truck by truck; one truck takes the scalar ones,
which are much faster on one value (the loop around a fast simulator must stay cheap).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..plant.model import Plant
from ..vehicle.model import (
    ENCODER_INPUTS,
    count_scale,
    counts_raw,
    counts_raw_batch,
    duty_map,
    encoder_counts,
    encoder_counts_batch,
    hbridge_duty,
    hbridge_duty_batch,
    hbridge_value,
    hbridge_value_batch,
    pulse_map,
    pulse_ticks,
    pulse_ticks_batch,
    pulse_value,
    pulse_value_batch,
)
from ..vehicle.spec import HBridge

__all__ = ["VehicleIO"]


class VehicleIO:
    """The servo, the throttle and the encoder of a batch of trucks, sample by sample."""

    def __init__(self, design: Any, plant: Plant) -> None:
        v, outs = design.vehicle, design.outputs
        self.plant, self.vehicle = plant, v
        self._steer = pulse_map(v.steering, outs["steering"].format)
        fmt = outs["motor_voltage"].format
        self._bridge = isinstance(v.throttle, HBridge)
        self._throttle = duty_map(v.throttle, fmt) if self._bridge else pulse_map(v.throttle, fmt)
        self.encoder = v.encoder
        self._scales = []
        if self.encoder is not None:
            for name in ENCODER_INPUTS:
                if name in design.inputs:
                    f = design.inputs[name].format
                    self._scales.append((name, count_scale(name, self.encoder, design.sample_period, f), 2.0**-f.frac))
        self._theta: np.ndarray | None = None  # the wheel angle at the previous strobe
        self._trace: dict[str, int] = {}

    def sense(self, state: Any, sensed: dict[str, np.ndarray]) -> None:
        """Put the encoder's inputs of this sample into ``sensed`` (in place), from the plant's wheel angle."""
        enc = self.encoder
        if enc is None:
            return
        theta = np.asarray(self.plant.wheel_angle(state), dtype=float)
        before = theta if self._theta is None else self._theta
        self._theta = theta
        if len(theta) == 1:
            c = encoder_counts(float(before[0]), float(theta[0]), enc)
            for name, scale, lsb in self._scales:
                sensed[name] = np.array([counts_raw(c, scale) * lsb])
        else:
            counts = encoder_counts_batch(before, theta, enc)
            c = int(counts[0])
            for name, scale, lsb in self._scales:
                # exact: the raw value times a power of two, which the gateway rounds back to the same integer
                sensed[name] = np.asarray(counts_raw_batch(counts, scale) * lsb, dtype=float)
        self._trace["io_encoder_counts"] = c

    def drive(self, outputs_raw: Any) -> dict[str, np.ndarray]:
        """The plant's driven values from the controller's raw outputs: what the servo and the ESC make of the
        pulses (or the H-bridge of its duty and pin)."""
        v, t = self.vehicle, self._trace
        steer_raw, raw = outputs_raw["steering"], outputs_raw["motor_voltage"]
        if len(steer_raw) == 1:
            steer = pulse_ticks(int(steer_raw[0]), self._steer)
            t["io_steering_ticks"] = steer
            if self._bridge:
                duty, pin = hbridge_duty(int(raw[0]), self._throttle)
                t["io_throttle_duty"], t["io_throttle_dir"] = duty, pin
                volts = hbridge_value(duty, pin, v.throttle)
            else:
                ticks = pulse_ticks(int(raw[0]), self._throttle)
                t["io_throttle_ticks"] = ticks
                volts = pulse_value(ticks, v.throttle)
            return {"steering": np.array([pulse_value(steer, v.steering)]), "motor_voltage": np.array([volts])}
        steers = pulse_ticks_batch(np.asarray(steer_raw), self._steer)
        t["io_steering_ticks"] = int(steers[0])
        if self._bridge:
            duties, pins = hbridge_duty_batch(np.asarray(raw), self._throttle)
            t["io_throttle_duty"], t["io_throttle_dir"] = int(duties[0]), int(pins[0])
            volts_b = hbridge_value_batch(duties, pins, v.throttle)
        else:
            ticks_b = pulse_ticks_batch(np.asarray(raw), self._throttle)
            t["io_throttle_ticks"] = int(ticks_b[0])
            volts_b = pulse_value_batch(ticks_b, v.throttle)
        return {"steering": pulse_value_batch(steers, v.steering), "motor_voltage": volts_b}

    def trace(self) -> dict[str, int]:
        """Truck 0's I/O columns of the sample just driven."""
        return dict(self._trace)
