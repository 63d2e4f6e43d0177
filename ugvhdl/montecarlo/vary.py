"""``--vary NAME=DIST`` on the command line, merged over the design's ``uncertainty:`` section."""

from __future__ import annotations

from collections.abc import Iterable

from ..plant.uncertainty import Distribution, check_distribution, parse_distribution, varied_names
from ..spec import Design
from ..spec.schema import did_you_mean, one_of
from ..spec.sensing import sensed_ranges

__all__ = ["merge_vary", "parse_vary"]


def parse_vary(texts: Iterable[str], design: Design) -> dict[str, Distribution]:
    """The ``--vary`` options as distributions; ValueError with one sentence per mistake (all of them)."""
    names = varied_names()
    out: dict[str, Distribution] = {}
    problems = []
    for text in texts:
        name, eq, dist = text.partition("=")
        name = name.strip()
        if not eq:
            problems.append(f"'{text}' must be NAME=DISTRIBUTION, such as M=±20% or x0=N(0,1).")
            continue
        if name not in names:
            hint = did_you_mean(name, list(names))
            if hint == ".":
                hint = f"; the names are {one_of(names, word='and')}."
            problems.append(f"'{name}' in '{text}' is neither a truck parameter nor an initial-pose name{hint}")
            continue
        try:
            d = parse_distribution(name, dist)
        except ValueError as exc:
            problems.append(str(exc))
            continue
        why = check_distribution(name, d, design.plant.params, design.plant.initial, sensed_ranges(design.inputs))
        if why is not None:
            problems.append(why)
            continue
        out[name] = d
    if problems:
        raise ValueError(" ".join(problems))
    return out


def merge_vary(design: Design, cli: dict[str, Distribution]) -> dict[str, Distribution]:
    """The design's uncertainty with the command line's entries replacing those of the same name."""
    return {**design.uncertainty, **cli}
