"""Uncertain trucks: distributions of plant parameters and of the initial pose, sampled per run.

One text syntax serves the design's ``uncertainty:`` section and ``--vary NAME=TEXT`` on the command line:

* ``±20%`` (or ``+-20%``): uniform within 20 % of the nominal value;
* ``±0.5`` (or ``+-0.5``): uniform within 0.5 of the nominal value (angles may say ``±5 deg``);
* ``U(a, b)``: uniform from a to b;
* ``N(mu, sigma)``: normal with mean mu and standard deviation sigma (``N(0, 5 deg)`` for an angle).

The names are the plant parameters (``M``, ``R``, ...) and the initial pose ``x0``, ``y0``, ``heading0`` and
``velocity0``. Every run draws from its own generator (:func:`run_generator`), keyed by the seed and the run
number only, so a run's truck is the same whether it is simulated alone, in a batch or in another process.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from .params import TruckParams

__all__ = [
    "POSE_NAMES",
    "Distribution",
    "TruckSample",
    "check_distribution",
    "parse_distribution",
    "run_generator",
    "sample_trucks",
    "varied_names",
]

#: The initial pose as uncertainty names, mapped to the keys of the design's ``plant.initial``.
POSE_NAMES: Mapping[str, str] = {"x0": "x", "y0": "y", "heading0": "heading", "velocity0": "velocity"}
#: Names whose values are angles (they take ``deg``/``rad``).
_ANGLES = ("heading0", "steer_limit")
#: Stream numbers of :func:`run_generator`: one per use, so adding a use never shifts another's numbers.
STREAM_TRUCK = 0
STREAM_SENSORS = 1

_NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_VAL = rf"({_NUM})\s*(deg|rad)?"
_PLUSMINUS = re.compile(rf"\s*(?:±|\+-|\+/-)\s*{_VAL}\s*(%)?\s*", re.ASCII)
_CALL = re.compile(rf"\s*([NU])\s*\(\s*{_VAL}\s*,\s*{_VAL}\s*\)\s*", re.ASCII)
_SYNTAX = "'±20%', '±0.5', 'U(a, b)' or 'N(mu, sigma)'"


def run_generator(seed: int, run: int, stream: int) -> np.random.Generator:
    """The random generator of one run's ``stream`` (the truck, the sensors): depends on nothing else."""
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(run, stream))))


@dataclass(frozen=True)
class Distribution:
    """``kind`` 'rel' (±fraction of nominal), 'abs' (±half-width), 'uniform' (a, b) or 'normal' (mu, sigma)."""

    kind: str
    a: float
    b: float = 0.0
    text: str = ""

    def bounds(self, nominal: float) -> tuple[float, float]:
        """The smallest and largest value it gives (± 6 sigma for a normal)."""
        if self.kind == "rel":
            return nominal * (1 - self.a), nominal * (1 + self.a)
        if self.kind == "abs":
            return nominal - self.a, nominal + self.a
        if self.kind == "uniform":
            return self.a, self.b
        return self.a - 6 * self.b, self.a + 6 * self.b

    def draw(self, rng: np.random.Generator, nominal: float) -> float:
        """One value; uses exactly one number of ``rng`` whatever the kind (so streams stay aligned)."""
        if self.kind == "normal":
            return float(self.a + self.b * rng.standard_normal())
        u = float(rng.random())
        lo, hi = self.bounds(nominal)
        return lo + (hi - lo) * u


def _value(number: str, unit: str | None, angle: bool, name: str) -> float:
    v = float(number)
    if unit is not None:
        if not angle:
            raise ValueError(f"'{name}' is not an angle, so its values take no unit '{unit}'.")
        v = math.radians(v) if unit == "deg" else v
    return v


def parse_distribution(name: str, text: str) -> Distribution:
    """The distribution ``text`` for the varied quantity ``name``, or ValueError with a sentence."""
    angle = name in _ANGLES
    m = _PLUSMINUS.fullmatch(text)
    if m is not None:
        number, unit, percent = m.groups()
        if percent and unit:
            raise ValueError(f"'{text}' for '{name}' gives both a percentage and a unit; give one.")
        width = float(number)
        if not math.isfinite(width) or width < 0:
            raise ValueError(f"the width in '{text}' for '{name}' must be a finite number of at least 0.")
        if percent:
            if width >= 100:
                raise ValueError(f"'{text}' for '{name}' must be below ±100% (the value would reach zero).")
            return Distribution("rel", width / 100.0, text=text)
        return Distribution("abs", _value(number, unit, angle, name), text=text)
    m = _CALL.fullmatch(text)
    if m is not None:
        kind, n1, u1, n2, u2 = m.groups()
        a, b = _value(n1, u1, angle, name), _value(n2, u2, angle, name)
        if not (math.isfinite(a) and math.isfinite(b)):
            raise ValueError(f"the numbers in '{text}' for '{name}' must be finite.")
        if kind == "U":
            if b < a:
                raise ValueError(f"U(a, b) for '{name}' needs a <= b, not '{text}'.")
            return Distribution("uniform", a, b, text)
        if b < 0:
            raise ValueError(f"the standard deviation in '{text}' for '{name}' must be at least 0.")
        return Distribution("normal", a, b, text)
    raise ValueError(f"'{text}' for '{name}' is not a distribution; write {_SYNTAX}.")


def varied_names() -> tuple[str, ...]:
    """Every name that can be varied, in the order the draws are made."""
    return (*TruckParams.names(), *POSE_NAMES)


def check_distribution(
    name: str,
    dist: Distribution,
    params: Mapping[str, float],
    initial: Mapping[str, float],
    sensed: Mapping[str, tuple[str, float, float]] | None = None,
):
    """None, or why ``dist`` cannot vary ``name`` of a truck with these nominal values (a sentence).

    ``sensed`` gives, for a pose name, the input's format and its range (``"x": ("'position' (s12.4)", -128,
    127.9375)``): a start the controller cannot sense is refused (x0=N(0,1e300) overflowed the figures)."""
    if name not in varied_names():
        return None  # the caller reports unknown names with its own hint
    spread = " (within 6 standard deviations)" if dist.kind == "normal" else ""
    if name in POSE_NAMES:
        state = POSE_NAMES[name]
        if sensed is None or state not in sensed:
            return None
        label, fmin, fmax = sensed[state]
        lo, hi = dist.bounds(initial[state])
        if fmin <= lo and hi <= fmax:
            return None
        return (
            f"'{dist.text}' lets '{name}' reach {lo if lo < fmin else hi:g}{spread}, outside the format of input "
            f"'{state}', {label}: {fmin:g} to {fmax:g}; the controller could not sense such a start."
        )
    lo, hi = dist.bounds(params[name])
    if lo <= 0:
        return f"'{dist.text}' lets truck parameter '{name}' reach {lo:g}{spread}; it must stay positive."
    if name == "steer_limit" and hi >= math.pi / 2:
        return f"'{dist.text}' lets 'steer_limit' reach {math.degrees(hi):g} deg; it must stay below 90 deg."
    return None


@dataclass
class TruckSample:
    """The trucks of a batch: per-truck parameters, initial pose, and the values drawn for each varied name."""

    params: list[TruckParams]
    initial: dict[str, np.ndarray]  # x, y, heading, velocity -> (n,)
    drawn: dict[str, np.ndarray]  # varied name -> (n,) values

    @property
    def n(self) -> int:
        return len(self.params)


def sample_trucks(
    params: Mapping[str, float],
    initial: Mapping[str, float],
    vary: Mapping[str, Distribution],
    seed: int,
    runs: Sequence[int],
) -> TruckSample:
    """Draw the truck of every run in ``runs`` (the design's nominal values where nothing varies)."""
    names = [n for n in varied_names() if n in vary]
    plist: list[TruckParams] = []
    pose = {k: np.empty(len(runs)) for k in POSE_NAMES.values()}
    drawn = {n: np.empty(len(runs)) for n in names}
    # the nominal truck, checked once: where no parameter varies every run has it (a frozen object)
    nominal_truck = None if any(n not in POSE_NAMES for n in names) else TruckParams.from_mapping(params)
    for j, run in enumerate(runs):
        p = dict(params)
        init = dict(initial)
        if names:
            rng = run_generator(seed, run, STREAM_TRUCK)
        for name in names:
            nominal = p[name] if name in p else init[POSE_NAMES[name]]
            v = vary[name].draw(rng, nominal)
            drawn[name][j] = v
            if name in POSE_NAMES:
                init[POSE_NAMES[name]] = v
            else:
                p[name] = v
        plist.append(nominal_truck if nominal_truck is not None else TruckParams.from_mapping(p))
        for k in pose:
            pose[k][j] = init[k]
    return TruckSample(plist, pose, drawn)
