"""Sensors between the truck and the controller: noise, bias, resolution, update rate and dropouts.

The loop (not the backend) applies them, so every backend sees the same sensed values. Each truck draws from
its own generator (:func:`ugvhdl.plant.uncertainty.run_generator`, keyed by the seed and the truck's run
number), in blocks of :data:`BLOCK` samples of one normal and one uniform number per sensor, whether or not a
sensor uses them: truck *r* sees the same readings alone (one Verilator model) or in a batch of any size.

Per sample ``k`` and sensor, a reading is taken when ``k`` is a multiple of the sensor's update interval; it is
lost with probability ``dropout`` (never the first), and the controller then sees the last reading again. A
reading is ``true + bias + noise·z``, rounded to the sensor's ``resolution`` (an angle is then wrapped to
(-π, π]). :attr:`SensorBank.fresh` says per signal whether sample ``k``'s value is a new reading (1) or an old
one seen again (0: a dropout, or no update due at this rate): what an input ``<signal>_valid`` gives the
controller (:mod:`ugvhdl.spec.sensing`). It takes no random draw, so asking for it changes no reading.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from ..plant.uncertainty import STREAM_SENSORS, run_generator
from ..spec.sensing import SensorSpec

__all__ = ["BLOCK", "SensorBank"]

#: Samples drawn at a time per truck (part of the reproducibility contract: changing it changes the draws).
BLOCK = 64


def _wrap(a: np.ndarray) -> np.ndarray:
    return np.pi - np.mod(np.pi - a, 2 * np.pi)


class SensorBank:
    """The sensors of a batch of trucks; ``runs`` are the trucks' run numbers (their random streams)."""

    def __init__(
        self, specs: Mapping[str, SensorSpec], seed: int, runs: Sequence[int], angles: Sequence[str] = ("heading",)
    ) -> None:
        """``angles``: the sensed signals that are angles (a reading of one is wrapped to (-π, π])."""
        self.specs = [specs[k] for k in specs]
        self.angles = frozenset(angles)
        self.n = len(runs)
        self._gens = [run_generator(seed, int(r), STREAM_SENSORS) for r in runs]
        self._held: dict[str, np.ndarray] = {}
        #: Per sensor of the last :meth:`apply`: True where that sample's value is a fresh reading.
        self.fresh: dict[str, np.ndarray] = {}
        self._z = self._u = np.empty((0, 0, 0))
        self._block = -1

    def _draw(self, block: int) -> None:
        s = len(self.specs)
        z = np.empty((BLOCK, s, self.n))
        u = np.empty((BLOCK, s, self.n))
        for j, g in enumerate(self._gens):
            z[:, :, j] = g.standard_normal((BLOCK, s))
            u[:, :, j] = g.random((BLOCK, s))
        self._z, self._u, self._block = z, u, block

    def apply(self, k: int, true: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """The sensed values of sample ``k`` (samples must come in order) from the true values."""
        block, row = divmod(k, BLOCK)
        if block != self._block:
            while self._block < block:  # draw every block in turn, so that a skipped block still counts
                self._draw(self._block + 1)
        out = dict(true)
        for i, spec in enumerate(self.specs):
            held = self._held.get(spec.name)
            if k % spec.every != 0 and held is not None:
                out[spec.name] = held
                self.fresh[spec.name] = np.zeros(self.n, dtype=bool)
                continue
            v = np.asarray(true[spec.name], dtype=float) + spec.bias + spec.noise * self._z[row, i]
            if spec.resolution > 0:
                v = spec.resolution * np.round(v / spec.resolution)
            if spec.name in self.angles:
                v = _wrap(v)
            if held is not None and spec.dropout > 0:
                lost = self._u[row, i] < spec.dropout
                v = np.where(lost, held, v)
                self.fresh[spec.name] = ~lost
            else:
                self.fresh[spec.name] = np.ones(self.n, dtype=bool)
            self._held[spec.name] = v
            out[spec.name] = v
        return out
