"""The design's ``sensors:`` and ``uncertainty:`` sections: what the controller really sees, and which truck.

``sensors:`` maps an input of the design (a signal the plant senses: ``x``, ``y``, ``heading``, ``velocity``,
``wheel_speed``, ``yaw_rate`` for the rc_truck) to its sensor model; every key is optional::

    sensors:
      x: {noise: 0.5, resolution: 0.1, rate: 1.0, dropout: 0.01}   # GPS: 0.5 m, 10 cm steps, 1 Hz
      heading: {noise: 2 deg, bias: 1 deg}

``uncertainty:`` maps a plant parameter or an initial-pose name (``x0``, ``y0``, ``heading0``,
``velocity0``) to a distribution (:mod:`ugvhdl.plant.uncertainty`)::

    uncertainty:
      M: ±20%
      x0: N(0, 1)

Both are checked here, with located errors, so that design.py only calls :func:`check_sensors` and
:func:`check_uncertainty`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from .. import limits
from ..errors import Location
from ._yaml import Node
from .schema import INVALID, Context, Number, Record, describe, did_you_mean, one_of

__all__ = [
    "VALID_SUFFIX",
    "SensorSpec",
    "check_sensors",
    "check_uncertainty",
    "input_names",
    "sensed_ranges",
    "validity_of",
]

#: An input named ``<signal>_valid`` is the validity flag of the sensed ``<signal>``: 1 in a sample with a fresh
#: reading, 0 when the reading was lost (a dropout) or the sensor has not updated since (a slower rate).
VALID_SUFFIX = "_valid"


def validity_of(name: str, sensed: tuple[str, ...]) -> str | None:
    """The sensed signal whose validity flag the input ``name`` is, or None if it is no such flag."""
    if name.endswith(VALID_SUFFIX) and name[: -len(VALID_SUFFIX)] in sensed:
        return name[: -len(VALID_SUFFIX)]
    return None


def input_names(sensed: tuple[str, ...]) -> tuple[str, ...]:
    """Every name an input may have: the sensed signals, then their validity flags."""
    return sensed + tuple(n + VALID_SUFFIX for n in sensed)


@dataclass(frozen=True)
class SensorSpec:
    """One sensed input: ``noise`` σ and ``bias`` (in the signal's unit; radians for the heading),
    ``resolution`` (the sensor's own step, 0 for none), an update every ``every`` samples (the value holds
    between updates) and the probability ``dropout`` that an update is lost (the last value is seen again)."""

    name: str
    noise: float = 0.0
    bias: float = 0.0
    resolution: float = 0.0
    every: int = 1
    dropout: float = 0.0
    rate_hz: float | None = None
    loc: Location | None = None

    def to_json(self) -> dict[str, Any]:
        return {
            "noise": self.noise,
            "bias": self.bias,
            "resolution": self.resolution,
            "rate_hz": self.rate_hz,
            "dropout": self.dropout,
        }


def _sensor_fields(angle: bool) -> dict[str, Number]:
    return {
        "noise": Number(minimum=0.0, angle=angle, default=0.0),
        "bias": Number(angle=angle, default=0.0),
        "resolution": Number(minimum=0.0, angle=angle, default=0.0),
        "rate": Number(positive=True, default=None),
        "dropout": Number(minimum=0.0, below=1.0, default=0.0),
    }


def check_sensors(
    node: Node,
    ctx: Context,
    inputs: tuple[str, ...],
    sample_period: Any,
    plant: Any = None,
    ports: dict[str, Any] | None = None,
) -> dict[str, SensorSpec]:
    """The sensors of ``node`` (the value of ``sensors:``), reporting every mistake at its place; ``inputs`` are
    the sensed signals the design reads, ``plant`` the plant class (its angles take ``deg``), ``ports`` the
    checked input gateways (a sensor's errors must fit their formats)."""
    angles = {s.name for s in plant.SENSED if s.angle} if plant is not None else {"heading"}
    sensed = plant.sensed_names() if plant is not None else inputs
    if not isinstance(node.value, dict):
        ctx.error(
            f"'sensors' must be a mapping of the inputs {one_of(inputs, word='and')} to their sensor models, "
            f"not {describe(node)}.",
            node.loc,
        )
        return {}
    out: dict[str, SensorSpec] = {}
    for name, snode in node.value.items():
        flag_of = validity_of(name, tuple(sensed)) if isinstance(name, str) else None
        if flag_of is not None:
            ctx.error(
                f"'sensors' names '{name}', the validity flag of '{flag_of}'; the flag follows the sensor of "
                f"'{flag_of}' (its rate and dropouts), so give that one instead.",
                node.key_locs[name],
            )
            continue
        if name in sensed and name not in inputs:
            ctx.error(
                f"'sensors' names '{name}', which the plant senses but the design does not read; declare it under "
                f"'inputs' or remove its sensor.",
                node.key_locs[name],
            )
            continue
        if name not in inputs:
            ctx.error(
                f"'sensors' names '{name}', which is not an input{_hint(name, inputs, 'inputs')}", node.key_locs[name]
            )
            continue
        fields = _sensor_fields(angle=name in angles)
        v = Record(fields, expected="a mapping of 'noise', 'bias', 'resolution', 'rate' and 'dropout'").check(
            snode, ctx, f"'sensors.{name}'"
        )
        if v is INVALID:
            continue
        port = (ports or {}).get(name)
        if port is not None and not _errors_fit(name, v, snode, port, name in angles, ctx):
            continue
        every = 1
        rate = v["rate"]
        if rate is not None and isinstance(sample_period, float):
            samples = 1.0 / (rate * sample_period)
            every = round(samples)
            if every < 1 or abs(samples - every) > 1e-9 * samples:
                ctx.error(
                    f"'sensors.{name}.rate' must give an update every whole number of samples, but {rate:g} Hz "
                    f"at a sample period of {sample_period:g} s is one every {samples:.6g} samples.",
                    snode.value["rate"].loc,
                )
                continue
        out[name] = SensorSpec(name, v["noise"], v["bias"], v["resolution"], every, v["dropout"], rate, snode.where)
    return out


def _errors_fit(name: str, v: dict[str, Any], snode: Node, port: Any, angle: bool, ctx: Context) -> bool:
    """Whether the sensor's noise, bias and resolution are within the full range of its input's format
    (:data:`ugvhdl.limits.MAX_SENSOR_ERROR_SPAN` of it); each one that is not is reported at its value."""
    fmt = port.format
    bound = limits.MAX_SENSOR_ERROR_SPAN * (fmt.max_real - fmt.min_real)
    unit = " rad" if angle else ""
    ok = True
    for key in ("noise", "bias", "resolution"):
        if abs(v[key]) > bound:
            within = f"within ±{bound:g}{unit}" if key == "bias" else f"at most {bound:g}{unit}"
            ctx.error(
                f"'sensors.{name}.{key}' must be {within}, the full range of the input's format "
                f"{_format_name(port)} (a reading off by more cannot fit it), not {v[key]:g}{unit}.",
                snode.value[key].loc,
            )
            ok = False
    return ok


def _format_name(port: Any) -> str:
    """An input's format for a message: its name in ``formats:`` with what it is, or the format itself."""
    fmt, text = port.format, port.format_text
    return f"'{text}' ({fmt})" if text and text != str(fmt) else str(fmt)


def _hint(name: str, options: tuple[str, ...], noun: str) -> str:
    hint = did_you_mean(name, list(options))
    return hint if hint != "." else f"; the {noun} are {one_of(options, word='and')}."


def sensed_ranges(inputs: dict[str, Any]) -> dict[str, tuple[str, float, float]]:
    """For each input that senses a pose value, its format for a message and its range: a varied start must
    stay where the controller can sense it (the heading is wrapped, so it is not limited)."""
    out = {}
    for state in ("x", "y", "velocity"):
        port = inputs.get(state)
        if port is not None:
            out[state] = (_format_name(port), port.format.min_real, port.format.max_real)
    return out


def check_uncertainty(node: Node, ctx: Context, plant: Any, inputs: dict[str, Any] | None = None) -> dict[str, Any]:
    """The distributions of ``node`` (the value of ``uncertainty:``) by name; ``plant`` is the checked
    PlantSpec (None when it was wrong: then the nominal values cannot be checked against the ranges), ``inputs``
    the checked input gateways (a varied start must fit their formats)."""
    from ..plant.uncertainty import check_distribution, parse_distribution, varied_names

    names = varied_names()
    if not isinstance(node.value, dict):
        ctx.error(
            f"'uncertainty' must be a mapping of plant parameters and initial-pose names to distributions "
            f"such as '±20%', not {describe(node)}.",
            node.loc,
        )
        return {}
    out: dict[str, Any] = {}
    for name, dnode in node.value.items():
        if name not in names:
            ctx.error(
                f"'uncertainty' names '{name}', which is neither a truck parameter nor an initial-pose name"
                f"{_hint(name, names, 'names')}",
                node.key_locs[name],
            )
            continue
        text = dnode.text if dnode.text is not None else dnode.value
        if not isinstance(dnode.value, str | int | float) or isinstance(dnode.value, bool):
            ctx.error(f"'uncertainty.{name}' must be a distribution such as '±20%', not {describe(dnode)}.", dnode.loc)
            continue
        try:
            dist = parse_distribution(name, str(text))
        except ValueError as exc:
            ctx.error(f"'uncertainty.{name}': {exc}", dnode.loc)
            continue
        if plant is not None:
            why = check_distribution(name, dist, plant.params, plant.initial, sensed_ranges(inputs or {}))
            if why is not None:
                ctx.error(f"'uncertainty.{name}': {why}", dnode.loc)
                continue
        out[name] = dist
    return out
