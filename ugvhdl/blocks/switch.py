"""Switch: ``out = a`` where the control input passes its criterion, else ``b`` (Simulink's Switch).

The criterion is ``cond != 0`` (``nonzero``, the default: a comparison's one-bit output drives it directly),
``cond >= threshold`` (``at_least``) or ``cond > threshold`` (``above``); the threshold is quantised into the
control input's format. ``a`` and ``b`` are brought to the smallest format that holds both (exact: sign
extension and zero fill), so the output is one of them unchanged unless the block resizes it.

Error bound vs the float model: 0 for the same input values (the comparison and the multiplexer are exact);
with an output resize, less than one LSB of ``format`` (``truncate``) or half of one (``round``,
``convergent``) when nothing overflows. Near the threshold the two models may switch on different samples if
their control values differ, as any comparison does; the threshold itself is quantised (a warning when that
moves it by more than 10 %).
"""

from __future__ import annotations

from ..ops import select
from ..spec.schema import Choice, Number
from ._base import Block, output_resize_params


class Switch(Block):
    TYPE = "switch"
    INPUTS = ("cond", "a", "b")
    PARAMS = {
        "criterion": Choice("nonzero", "at_least", "above", default="nonzero"),
        "threshold": Number(required=False, default=None),
        **output_resize_params(),
    }

    def infer(self, in_formats):
        self.in_formats = dict(in_formats)
        crit, thr = self.p["criterion"], self.p["threshold"]
        if crit == "nonzero" and thr is not None:
            raise self.error(
                "its threshold is used only with the criterion 'at_least' or 'above'; remove it or name one of "
                "those criteria.",
                "threshold",
            )
        if crit != "nonzero":
            self.constant("threshold", 0.0 if thr is None else thr, in_formats["cond"], "threshold")
        self.data_format = in_formats["a"].union(in_formats["b"])
        self.out_formats = {"out": self.p["format"] or self.data_format}
        return self.out_formats

    def build(self, dp, ins):
        cond, crit = ins["cond"], self.p["criterion"]
        if crit == "nonzero":
            passes = cond != dp.const(0, cond.format)
        else:
            thr = self.const(dp, "threshold")
            passes = cond >= thr if crit == "at_least" else cond > thr
        f = self.data_format
        out = select(passes.named("passes"), ins["a"].resize(f), ins["b"].resize(f)).named("chosen")
        dp.output("out", self.resize_out(dp, out))
