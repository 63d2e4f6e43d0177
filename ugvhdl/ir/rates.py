"""The connections between blocks of different rates (``rate: 1/k``, see :mod:`ugvhdl.spec.rates`).

Every block's outputs are registers that hold from one of its samples to the next, and one sample is in flight
at a time, so any two rates can be connected and every backend computes the same: a block reads the value its
source computed last, in this sample or an earlier one. Two kinds of crossing follow from the rates:

* ``sample`` (a down-sample): the reader computes on some of the samples its source computes on (a block at
  1/10 reads one on every sample); it reads the value of its own samples, and those between are not seen;
* ``hold`` (a zero-order hold, an up-sample): the reader computes on a sample its source skips (a block on
  every sample reads one at 1/10); it reads the value held since the source's last sample (0 before it).

A connection may say which one it is meant to be (``{from: slow, transition: hold}``); one that does not gets a
warning at the connection (the transition is made anyway), and one that says the wrong kind, or a kind where
both ends compute on the same samples, is an error. A constant (an output that is a constant of its block)
has no rate: reading it is no crossing.
"""

from __future__ import annotations

from ..blocks import HELD, Block
from ..errors import DesignError, DesignWarning
from ..spec.design import Design
from ..spec.rates import EVERY_SAMPLE, Rate

__all__ = ["check_rates", "transition"]

_KIND = {"sample": "a down-sample", "hold": "a zero-order hold (an up-sample)"}


def _at(rate: Rate) -> str:
    return "on every sample" if not rate.multirate else f"at {rate.text()}"


def transition(reader: Rate, writer: Rate) -> str | None:
    """The kind of rate crossing where a block at ``reader`` reads one at ``writer``: None for the same samples,
    ``sample`` where the reader computes on some of the writer's samples only, else ``hold``."""
    if reader == writer:
        return None
    return "sample" if writer.covers(reader) else "hold"


def check_rates(design: Design, blocks: dict[str, Block], edges: list) -> tuple[list[DesignError], list[DesignWarning]]:
    """The errors and warnings of the rate crossings of a graph's ``edges`` (after the formats pass: a block's
    datapath says which outputs are constants)."""
    errors: list[DesignError] = []
    warnings: list[DesignWarning] = []
    for b in blocks.values():
        for p in b.held_ports:
            if f"{HELD}{p}" in b.datapath.states:
                errors.append(
                    b.error(
                        f"its state '{HELD}{p}' has the name of the register that holds its output '{p}' between "
                        f"its samples at {b.rate.text()}; rename the state."
                    )
                )
    for e in edges:
        src = str(e.src)
        if e.src.block is None:
            writer, source = EVERY_SAMPLE, f"the input '{src}'"
        else:
            wb = blocks[e.src.block]
            if wb.datapath.outputs[e.src.port].kind == "const":
                continue  # a constant: the same value on every sample
            writer, source = wb.rate, f"'{src}'"
        if e.dst.block is None:
            reader, what = EVERY_SAMPLE, f"output '{e.dst.port}'"
        else:
            reader, what = blocks[e.dst.block].rate, f"input '{e.dst.port}' of block '{e.dst.block}'"
        kind, said = transition(reader, writer), e.conn.transition
        if said is None and kind is not None:
            does = (
                "it reads the value of its own samples only"
                if kind == "sample"
                else f"on the samples '{e.src.block}' skips it reads the value '{e.src.block}' computed last"
            )
            warnings.append(
                DesignWarning(
                    f"{what} ({reader.text()}) reads {source} ({writer.text()}): that is {_KIND[kind]}, so {does}; "
                    f"say so with {{from: {src}, transition: {kind}}}.",
                    e.conn.loc,
                )
            )
        elif said is not None and kind is None:
            errors.append(
                DesignError(
                    f"the connection of {what} says 'transition: {said}', but both compute on the same samples "
                    f"({reader.text()}); remove 'transition'.",
                    e.conn.loc,
                )
            )
        elif said is not None and said != kind:
            errors.append(
                DesignError(
                    f"the connection of {what} says 'transition: {said}', but {_at(reader)} it reads {source} "
                    f"({writer.text()}): that is {_KIND[kind]}; write 'transition: {kind}'.",
                    e.conn.loc,
                )
            )
    return errors, warnings
