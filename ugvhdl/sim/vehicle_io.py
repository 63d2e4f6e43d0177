"""The truck's I/O in the closed loop: the models of :mod:`ugvhdl.vehicle.model` between the plant and the
backend, for a design with a ``vehicle:`` section.

Each sample the controller's ``steering`` and ``motor_voltage`` become pulse widths in whole ticks (or an
H-bridge's duty steps and direction pin), and the plant is driven by what a servo and an ESC make of them.
The encoder's counts of the sample period just ended (from the wheel angle the plant integrates, at this
strobe and the previous one; 0 at the first) replace the ideal ``velocity``/``wheel_speed``.

A bit-true backend's raw outputs take the autopilot top's integer pulse map, and its speed inputs are the
counts scaled into the input's format as the top scales them, handed over as the exact real value of that raw
integer, so every bit-true backend's gateway takes the same integer. The float reference flies through the same
ticks and counts in real arithmetic (the map's line without its fixed-point factors, counts times the speed of
one count), so that what it differs from a bit-true run in is the formats' quantisation alone.

A batch of trucks takes the ``_batch`` forms of the integer models, which equal the scalar ones truck by truck;
one truck takes the scalar ones, much faster on one value (the loop around a fast simulator must stay cheap).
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
    hbridge_duty_real,
    hbridge_value,
    hbridge_value_batch,
    pulse_map,
    pulse_ticks,
    pulse_ticks_batch,
    pulse_ticks_real,
    pulse_value,
    pulse_value_batch,
    wheel_speed,
)
from ..vehicle.spec import HBridge

__all__ = ["VehicleIO"]


class VehicleIO:
    """The servo, the throttle and the encoder of a batch of trucks, sample by sample; ``bit_true``: the
    backend's raw integers (else its real outputs, for the float reference)."""

    def __init__(self, design: Any, plant: Plant, bit_true: bool) -> None:
        v, outs = design.vehicle, design.outputs
        self.plant, self.vehicle, self.bit_true = plant, v, bit_true
        self._steer = pulse_map(v.steering, outs["steering"].format)
        fmt = outs["motor_voltage"].format
        self._bridge = isinstance(v.throttle, HBridge)
        self._throttle = duty_map(v.throttle, fmt) if self._bridge else pulse_map(v.throttle, fmt)
        self.encoder = enc = v.encoder
        #: per speed input the encoder supplies: its count scale (bit-true) and the speed of one count (float)
        self._scales = []
        if enc is not None:
            for name in ENCODER_INPUTS:
                if name in design.inputs:
                    f = design.inputs[name].format
                    per_count = wheel_speed(1, enc, design.sample_period) * (enc.radius if name == "velocity" else 1)
                    scale = count_scale(name, enc, design.sample_period, f)
                    self._scales.append((name, scale, 2.0**-f.frac, per_count))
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
            for name, scale, lsb, per_count in self._scales:
                sensed[name] = np.array([counts_raw(c, scale) * lsb if self.bit_true else c * per_count])
        else:
            counts = encoder_counts_batch(before, theta, enc)
            c = int(counts[0])
            for name, scale, lsb, per_count in self._scales:
                # exact: the raw value times a power of two, which the gateway rounds back to the same integer
                real = counts_raw_batch(counts, scale) * lsb if self.bit_true else counts * per_count
                sensed[name] = np.asarray(real, dtype=float)
        self._trace["io_encoder_counts"] = c

    def drive(self, res: Any) -> dict[str, np.ndarray]:
        """The plant's driven values from the controller's outputs: what the servo and the ESC make of the
        pulses (or the H-bridge of its duty and pin)."""
        if not self.bit_true:
            return self._drive_real(res.outputs)
        v, t = self.vehicle, self._trace
        steer_raw, raw = res.outputs_raw["steering"], res.outputs_raw["motor_voltage"]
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
        if self._bridge:
            duties, pins = hbridge_duty_batch(np.asarray(raw), self._throttle)
        else:
            ticks_b = pulse_ticks_batch(np.asarray(raw), self._throttle)
        return self._values(steers, *((duties, pins) if self._bridge else (ticks_b,)))

    def _drive_real(self, outputs: Any) -> dict[str, np.ndarray]:
        v = self.vehicle
        steers = pulse_ticks_real(outputs["steering"], v.steering)
        if self._bridge:
            return self._values(steers, *hbridge_duty_real(outputs["motor_voltage"], v.throttle))
        return self._values(steers, pulse_ticks_real(outputs["motor_voltage"], v.throttle))

    def _values(self, steers: np.ndarray, *throttle: np.ndarray) -> dict[str, np.ndarray]:
        """What the servo and the throttle make of a batch's ticks (duty and pin), and truck 0's columns."""
        v, t = self.vehicle, self._trace
        t["io_steering_ticks"] = int(steers[0])
        if self._bridge:
            duties, pins = throttle
            t["io_throttle_duty"], t["io_throttle_dir"] = int(duties[0]), int(pins[0])
            volts = hbridge_value_batch(duties, pins, v.throttle)
        else:
            (ticks,) = throttle
            t["io_throttle_ticks"] = int(ticks[0])
            volts = pulse_value_batch(ticks, v.throttle)
        return {"steering": pulse_value_batch(steers, v.steering), "motor_voltage": volts}

    def trace(self) -> dict[str, int]:
        """Truck 0's I/O columns of the sample just driven."""
        return dict(self._trace)
