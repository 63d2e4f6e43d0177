"""What a plant senses and what drives it, by name: the interface between a plant model and the closed loop.

A design's ``inputs`` name signals the plant *senses* and its ``outputs`` the signals that *drive* it; the design
checker and the loop (``sim/loop.py``) know a plant only through a :class:`Plant` class registered in
:data:`PLANT_MODELS` under its ``plant.model`` name. A design reads only the sensed signals it declares (the
loop computes no other), and must drive every driven signal: a truck without a motor voltage does not move, so
a missing output is an error rather than a silent 0. A second plant model is one more class here.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from .params import TruckParams
from .state import TruckState
from .truck import RCTruck

__all__ = ["PLANT_MODELS", "Plant", "PlantSignal", "RCTruckPlant", "plant_model", "wrap_pi"]


@dataclass(frozen=True)
class PlantSignal:
    """A sensed or driven signal: its name (the design's input or output), unit and meaning.

    ``angle``: an angle, wrapped to (-π, π] as sensed (its sensor's noise may be given in ``deg``); ``trace``: for
    a driven signal, the column of ``trace.csv`` with its real value.
    """

    name: str
    unit: str
    doc: str
    angle: bool = False
    trace: str = ""


def wrap_pi(a: np.ndarray) -> np.ndarray:
    """Wrap angles into (-π, π]."""
    if a.shape == (1,):  # Python's float % is numpy's mod (floor-based, the same fmod and correction)
        return np.array([math.pi - (math.pi - float(a[0])) % (2 * math.pi)])
    return np.pi - np.mod(np.pi - a, 2 * np.pi)


class Plant(ABC):
    """A plant model for a batch of ``n`` vehicles and one sample period: the loop's whole view of it.

    The state is the model's own object; the loop only hands it back. ``sense`` gives the named sensed signals
    of a state, ``step`` advances every vehicle by one sample with the driven signals held.
    """

    MODEL: ClassVar[str]
    SENSED: ClassVar[tuple[PlantSignal, ...]]
    DRIVEN: ClassVar[tuple[PlantSignal, ...]]
    #: The state columns of ``trace.csv``, in order (a row's first columns after sample and time).
    TRACE: ClassVar[tuple[str, ...]]

    @classmethod
    def sensed_names(cls) -> tuple[str, ...]:
        return tuple(s.name for s in cls.SENSED)

    @classmethod
    def driven_names(cls) -> tuple[str, ...]:
        return tuple(s.name for s in cls.DRIVEN)

    @classmethod
    def signal(cls, name: str) -> PlantSignal | None:
        return next((s for s in (*cls.SENSED, *cls.DRIVEN) if s.name == name), None)

    @classmethod
    @abstractmethod
    def param_fields(cls) -> dict[str, Any]:
        """The schema fields (:mod:`ugvhdl.spec.schema`) of ``plant.params``, by name."""

    @classmethod
    @abstractmethod
    def initial_fields(cls) -> dict[str, Any]:
        """The schema fields of ``plant.initial`` (the initial pose), each with its default."""

    @classmethod
    def integration_problem(cls, params: Mapping[str, float], dt: float) -> str | None:
        """Why the model cannot be integrated with these (checked) parameters at the sample period, or None."""
        return None

    @classmethod
    @abstractmethod
    def create(cls, params: Mapping[str, float] | Sequence[Any], dt: float) -> Plant:
        """The model for the design's ``plant.params`` mapping, or one parameter set per vehicle (a batch)."""

    @abstractmethod
    def initial(self, n: int, pose: Mapping[str, Any]) -> Any:
        """The state of ``n`` vehicles at the initial pose (numbers, or arrays of ``n``)."""

    @abstractmethod
    def sense(self, state: Any, names: Sequence[str]) -> dict[str, np.ndarray]:
        """The true values of the sensed signals ``names`` (arrays of ``n``), in that order."""

    @abstractmethod
    def step(self, state: Any, driven: Mapping[str, np.ndarray]) -> Any:
        """Every vehicle one sample on, with the driven signals held (zero-order hold)."""

    def use(self, names: Sequence[str]) -> None:
        """Only the sensed signals ``names`` will be asked for: a model may skip what the others need."""
        return None

    def wheel_angle(self, state: Any) -> np.ndarray:
        """The angle (rad) each vehicle's encoder wheel has turned through since the start: what a wheel encoder
        counts (:mod:`ugvhdl.vehicle.model`). A model without a wheel has none."""
        raise NotImplementedError(f"The plant '{self.MODEL}' has no wheel for an encoder to count.")

    @abstractmethod
    def trace(self, state: Any, j: int = 0) -> dict[str, float]:
        """Vehicle ``j``'s state as the :attr:`TRACE` columns."""

    @abstractmethod
    def finite(self, state: Any) -> np.ndarray:
        """Per vehicle: whether its state is still within float64's range."""

    @abstractmethod
    def freeze(self, frozen: np.ndarray, before: Any, after: Any) -> Any:
        """``after``, with the ``frozen`` vehicles put back to ``before`` (they diverged and stay there)."""


class RCTruckPlant(Plant):
    """The RC truck of thesis chapter 4 (:class:`.RCTruck`) with its sensors and actuators.

    ``wheel_speed`` is the wheel's angular speed v/r (an encoder for odometry; the model's wheels roll without
    slip), ``yaw_rate`` the gyro's dψ/dt = v·sin α/wheelbase with the steering α held over the sample that has
    just ended (α clipped to the steering limit; 0 before the first sample).
    """

    MODEL = "rc_truck"
    SENSED = (
        PlantSignal("x", "m", "position east of the origin"),
        PlantSignal("y", "m", "position north of the origin"),
        PlantSignal("heading", "rad", "heading ψ, counter-clockwise from +x, wrapped to (-π, π] as a compass", True),
        PlantSignal("velocity", "m/s", "forward speed v"),
        PlantSignal("wheel_speed", "rad/s", "wheel speed v/r, for odometry"),
        PlantSignal("yaw_rate", "rad/s", "yaw rate dψ/dt from a gyro"),
    )
    DRIVEN = (
        PlantSignal("steering", "rad", "steering angle α, clipped to ±steer_limit", True, trace="steering_rad"),
        PlantSignal("motor_voltage", "V", "motor voltage V_in", trace="motor_voltage_v"),
    )
    TRACE = ("x", "y", "psi", "v", "i", "omega", "dist")
    _FIELDS = ("i", "omega", "v", "x", "y", "psi", "dist")  # TruckState's order

    def __init__(self, params: TruckParams | Sequence[TruckParams], dt: float) -> None:
        self.truck = RCTruck(params, dt)
        batch = self.truck.batch
        self._lim = self.truck._lim
        self._inv_r: float | np.ndarray = (
            1.0 / self.truck.params.r if batch is None else np.array([1.0 / p.r for p in batch])
        )
        self._inv_wb = self.truck._inv_wb if batch is None else self.truck._binv_wb
        self._alpha = np.zeros(1)

    @classmethod
    def param_fields(cls) -> dict[str, Any]:
        from ..spec.schema import Number
        from .params import PARAM_RANGE

        lo, hi = PARAM_RANGE
        return {
            name: Number(angle=True, positive=True, below=math.pi / 2)
            if name == "steer_limit"
            else Number(positive=True, minimum=lo, maximum=hi)
            for name in TruckParams.names()
        }

    @classmethod
    def initial_fields(cls) -> dict[str, Any]:
        from ..spec.schema import Number

        return {
            "x": Number(default=0.0),
            "y": Number(default=0.0),
            "heading": Number(angle=True, default=0.0),
            "velocity": Number(default=0.0),
        }

    @classmethod
    def integration_problem(cls, params: Mapping[str, float], dt: float) -> str | None:
        from .truck import TruckModelError

        try:
            RCTruck(TruckParams.from_mapping(params), dt)
        except TruckModelError as e:
            return str(e)
        return None

    @classmethod
    def create(cls, params: Mapping[str, float] | Sequence[Any], dt: float) -> RCTruckPlant:
        return cls(TruckParams.from_mapping(params) if isinstance(params, Mapping) else params, dt)

    def initial(self, n: int, pose: Mapping[str, Any]) -> TruckState:
        self._alpha = np.zeros(n)
        return TruckState.initial(n, x=pose["x"], y=pose["y"], psi=pose["heading"], v=pose["velocity"])

    def sense(self, state: TruckState, names: Sequence[str]) -> dict[str, np.ndarray]:
        out = {}
        for name in names:
            if name == "x":
                out[name] = state.x
            elif name == "y":
                out[name] = state.y
            elif name == "heading":
                out[name] = wrap_pi(state.psi)
            elif name == "velocity":
                out[name] = state.v
            elif name == "wheel_speed":
                out[name] = state.v * self._inv_r
            elif name == "yaw_rate":
                out[name] = state.v * np.sin(self._alpha) * self._inv_wb
            else:
                raise KeyError(f"The plant '{self.MODEL}' senses no signal '{name}'.")
        return out

    def step(self, state: TruckState, driven: Mapping[str, np.ndarray]) -> TruckState:
        steer = driven["steering"]
        if "yaw_rate" in self._needs:
            self._alpha = np.clip(np.asarray(steer, dtype=float), -self._lim, self._lim)
        return self.truck.step(state, driven["motor_voltage"], steer)

    #: The sensed signals asked for (:meth:`use`): the held steering is kept only for the yaw rate.
    _needs: frozenset[str] = frozenset({"yaw_rate"})

    def use(self, names: Sequence[str]) -> None:
        self._needs = frozenset(names)

    def wheel_angle(self, state: TruckState) -> np.ndarray:
        """The travelled distance over the tyre radius: the wheels roll without slip."""
        return state.dist * self._inv_r

    def trace(self, state: TruckState, j: int = 0) -> dict[str, float]:
        return {c: float(getattr(state, c)[j]) for c in self.TRACE}

    def finite(self, state: TruckState) -> np.ndarray:
        return np.logical_and.reduce([np.isfinite(getattr(state, c)) for c in self.TRACE])

    def freeze(self, frozen: np.ndarray, before: TruckState, after: TruckState) -> TruckState:
        return TruckState(*(np.where(frozen, getattr(before, c), getattr(after, c)) for c in self._FIELDS))


#: The plant models by their ``plant.model`` name.
PLANT_MODELS: dict[str, type[Plant]] = {RCTruckPlant.MODEL: RCTruckPlant}


def plant_model(name: str) -> type[Plant]:
    """The plant class of a ``plant.model`` name (a checked design's always exists)."""
    return PLANT_MODELS[name]
