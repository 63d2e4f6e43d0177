"""Physical parameters of the RC truck (thesis equations 4.1–4.8).

Names follow the design file's ``plant.params`` mapping. Two of them need a word:

* ``Kv`` is the motor *voltage constant* in rad/s per volt, so the back-EMF in eq. 4.3 is ω/Kv.
* ``B`` is the viscous friction of eq. 4.4 in N·m·s/rad. The thesis writes that term as (Kv/J)·ω, reusing
  the symbol Kv, but a coefficient that turns rad/s into N·m is dimensionally a different quantity from
  the rad/s-per-volt constant of eq. 4.3, so ugvhdl gives it its own name.

``wheelbase`` is the L of eqs. 4.6–4.8 (not the inductance ``L`` of eq. 4.3), and ``N`` is the
motor-to-wheel ratio N_mw of eq. 4.1.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from numbers import Real

__all__ = ["PARAM_RANGE", "REFERENCE_PARAMS", "TruckParams", "TruckParamsError"]

_UNITS = {
    "R": "Ω",
    "L": "H",
    "Kt": "N·m/A",
    "Kv": "rad/s per V",
    "B": "N·m·s/rad",
    "J": "kg·m²",
    "N": "motor-to-wheel ratio",
    "r": "m",
    "M": "kg",
    "wheelbase": "m",
    "steer_limit": "rad",
}

#: The range (SI units) of every parameter but ``steer_limit``: far beyond any truck, and narrow enough that no
#: rate or gain of the model (a product of up to four parameters) can overflow or underflow float64.
PARAM_RANGE: tuple[float, float] = (1e-12, 1e12)

#: The values of designs/rc_truck.yaml's plant (L/R = 2 ms, effective mass 1.2 kg), for tests and benchmarks that
#: want the reference truck without a design file; the design file is authoritative and a test keeps them equal.
REFERENCE_PARAMS: Mapping[str, float] = {
    "R": 0.5,
    "L": 0.001,
    "Kt": 1.5,
    "Kv": 2.0,
    "B": 3.0,
    "J": 0.05,
    "N": 1.0,
    "r": 0.05,
    "M": 1.2,
    "wheelbase": 0.33,
    "steer_limit": math.radians(30.0),
}


class TruckParamsError(ValueError):
    """Bad truck parameters; ``problems`` lists (parameter name, sentence) so callers can point at each."""

    def __init__(self, problems: list[tuple[str, str]]) -> None:
        self.problems = tuple(problems)
        super().__init__(" ".join(msg for _, msg in self.problems))


def _problem(name: str, value: object) -> str | None:
    if isinstance(value, bool) or not isinstance(value, Real):
        return f"Truck parameter '{name}' must be a number ({_UNITS[name]}), got {value!r}."
    x = float(value)
    if not math.isfinite(x) or x <= 0.0:
        return f"Truck parameter '{name}' must be a positive finite number ({_UNITS[name]}), got {value!r}."
    if name == "steer_limit":
        if x >= math.pi / 2:
            return f"Truck parameter 'steer_limit' must be below π/2 rad (90°), got {value!r}."
    elif not PARAM_RANGE[0] <= x <= PARAM_RANGE[1]:
        return (
            f"Truck parameter '{name}' must be between {PARAM_RANGE[0]:g} and {PARAM_RANGE[1]:g} ({_UNITS[name]}), "
            f"got {x:g}."
        )
    return None


@dataclass(frozen=True)
class TruckParams:
    """The truck's constants, all positive floats in SI units (see the module docstring for their meaning)."""

    R: float
    L: float
    Kt: float
    Kv: float
    B: float
    J: float
    N: float
    r: float
    M: float
    wheelbase: float
    steer_limit: float

    def __post_init__(self) -> None:
        problems = []
        for f in fields(self):
            value = getattr(self, f.name)
            msg = _problem(f.name, value)
            if msg is not None:
                problems.append((f.name, msg))
            else:
                object.__setattr__(self, f.name, float(value))
        if problems:
            raise TruckParamsError(problems)

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """The parameter names, in declaration order."""
        return tuple(f.name for f in fields(cls))

    @classmethod
    def from_mapping(cls, m: Mapping[str, float]) -> TruckParams:
        """Build from a design file's ``plant.params`` mapping, reporting every problem at once.

        Raises :class:`TruckParamsError` (a ValueError) naming missing, unknown and invalid parameters.
        """
        if not isinstance(m, Mapping):
            raise TypeError(f"Truck parameters must be a mapping of name to number, got {type(m).__name__}.")
        names = cls.names()
        problems: list[tuple[str, str]] = []
        missing = [n for n in names if n not in m]
        problems.extend(
            (n, f"Truck parameter '{n}' ({_UNITS[n]}) is missing; give all of {', '.join(names)}.") for n in missing
        )
        for key in m:
            if key not in names:
                problems.append(
                    (str(key), f"Truck parameter {key!r} is unknown; the parameters are {', '.join(names)}.")
                )
        for n in names:
            if n in m:
                msg = _problem(n, m[n])
                if msg is not None:
                    problems.append((n, msg))
        if problems:
            raise TruckParamsError(problems)
        return cls(**{n: float(m[n]) for n in names})
