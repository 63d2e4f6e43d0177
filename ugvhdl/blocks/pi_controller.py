"""PI controller, equation 6.2: ``u = Kp e + Ki I``, with the integral ``I`` as the block's state.

``integration: trapezoidal`` (the default, as the thesis' text says) accumulates ``S += e + e_prev`` and uses
``I = S/2`` (an exact shift); ``integration: backward`` is the literal ``z/(z-1)`` of equation 6.2,
``S += e`` and ``I = S``. Ki is per sample: ``I`` sums the error over samples, and either rule's sum is
``∫e dt / T``, so a Ki per second (``ki: 0.02 /s``) is ``Ki·T`` per sample for both. The accumulator saturates
in its own format.
"""

from __future__ import annotations

from ..fixed import Overflow, Rounding
from ..spec.schema import Choice, FormatRef, Number
from ._base import Block, auto_gain_format


class PIController(Block):
    TYPE = "pi_controller"
    INPUTS = ("in",)
    PARAMS = {
        "format": FormatRef(),
        "kp": Number(),
        "ki": Number(rate=True),
        "integration": Choice("trapezoidal", "backward", default="trapezoidal"),
        "acc_format": FormatRef(required=False, default=None),
        "kp_format": FormatRef(required=False, default=None),
        "ki_format": FormatRef(required=False, default=None),
        "rounding": Choice(*(r.value for r in Rounding), default="truncate"),
        "overflow": Choice(*(o.value for o in Overflow), default="saturate"),
    }
    INPUT_FORMAT_PARAM = "format"
    IMPLICIT_FORMATS = {"acc_format": "format"}
    GAIN_FORMATS = ("kp_format", "ki_format")

    @property
    def trapezoidal(self) -> bool:
        return self.p["integration"] == "trapezoidal"

    def infer(self, in_formats):
        self.in_formats = dict(in_formats)
        fmt = self.p["format"]
        self.acc_fmt = self.p["acc_format"] or fmt
        self.kp_fmt = self.p["kp_format"] or auto_gain_format(self.p["kp"], self.gain_width)
        self.ki_fmt = self.p["ki_format"] or auto_gain_format(self.p["ki"], self.gain_width)
        self.kp = self.constant("kp", self.p["kp"], self.kp_fmt)
        self.ki = self.constant("ki", self.p["ki"], self.ki_fmt)
        self.out_formats = {"out": fmt}
        return self.out_formats

    def build(self, dp, ins):
        fmt, e = self.p["format"], ins["in"]
        acc, prev = dp.state("acc", self.acc_fmt), dp.state("prev", fmt)
        total = acc + e
        if self.trapezoidal:
            total = total + prev
        dp.count(f"{self.name}.acc", total.overflows(self.acc_fmt))
        acc_next = total.resize(self.acc_fmt, Rounding.TRUNCATE, Overflow.SATURATE).named("acc_next")
        dp.update("acc", acc_next)
        dp.update("prev", e)
        p_term = (e * self.const(dp, "kp")).named("p_term")
        i_term = acc_next * self.const(dp, "ki")
        if self.trapezoidal:
            i_term = i_term.shift(-1)
        dp.output("out", self.resize_out(dp, (p_term + i_term.named("i_term")).named("u")))
