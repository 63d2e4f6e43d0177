"""PI controller, equation 6.2: ``u = Kp e + Ki I``, with the integral ``I`` as the block's state.

``integration: trapezoidal`` (the default, as the thesis' text says) accumulates ``S += e + e_prev`` and uses
``I = S/2`` (an exact shift); ``integration: backward`` is the literal ``z/(z-1)`` of equation 6.2,
``S += e`` and ``I = S``. Ki is per sample: ``I`` sums the error over samples, and either rule's sum is
``∫e dt / T``, so a Ki per second (``ki: 0.02 /s``) is ``Ki·T`` per sample for both. The accumulator saturates
in its own format.
"""

from __future__ import annotations

import numpy as np
from amaranth.hdl import Signal

from ..fixed import Fixed, Overflow, Rounding, add, mul, overflows, resize, shift
from ..spec.schema import Choice, FormatRef, Number
from ._base import Block, auto_gain_format, const_raw, register


class PIController(Block):
    TYPE = "pi_controller"
    INPUTS = ("in",)
    STATE = ("acc", "prev")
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
        self.state_formats = {"acc": self.acc_fmt, "prev": fmt}
        return self.out_formats

    @property
    def latency(self) -> int:
        return 3

    # float ------------------------------------------------------------------------------------------------

    def float_state(self, n):
        return {"acc": np.zeros(n), "prev": np.zeros(n)}

    def float_step(self, ins, state):
        e = ins["in"]
        acc = state["acc"] + e + (state["prev"] if self.trapezoidal else 0.0)
        integral = acc / 2 if self.trapezoidal else acc
        return {"out": self.p["kp"] * e + self.p["ki"] * integral}, {"acc": acc, "prev": e}

    # bit-true ---------------------------------------------------------------------------------------------

    def fixed_state(self, n):
        return {"acc": np.zeros(n, dtype=np.int64), "prev": np.zeros(n, dtype=np.int64)}

    def _acc_sum(self, e, acc, prev):
        fmt = self.p["format"]
        s, sf = add(acc, self.acc_fmt, e, fmt)
        if self.trapezoidal:
            s, sf = add(s, sf, prev, fmt)
        return s, sf

    def fixed_step(self, ins, state, events):
        fmt = self.p["format"]
        e = ins["in"]
        s, sf = self._acc_sum(e, state["acc"], state["prev"])
        events.count(f"{self.name}.acc", overflows(s, sf, self.acc_fmt))
        acc = resize(s, sf, self.acc_fmt, Rounding.TRUNCATE, Overflow.SATURATE)
        p, pf = mul(e, fmt, self.kp, self.kp_fmt)
        i, if_ = mul(acc, self.acc_fmt, self.ki, self.ki_fmt)
        if self.trapezoidal:
            i, if_ = shift(i, if_, -1)
        u, uf = add(p, pf, i, if_)
        rnd, ovf = Rounding(self.p["rounding"]), Overflow(self.p["overflow"])
        events.count(f"{self.name}.out", overflows(u, uf, fmt, rnd))
        return {"out": resize(u, uf, fmt, rnd, ovf)}, {"acc": acc, "prev": np.asarray(e)}

    # hardware ---------------------------------------------------------------------------------------------

    def elaborate(self, m, ins, valid):
        fmt = self.p["format"]
        e = ins["in"]
        acc = Signal(Fixed(self.acc_fmt), name="acc")
        prev = Signal(Fixed(fmt), name="prev")
        total = acc + e
        if self.trapezoidal:
            total = total + prev
        with m.If(valid):
            m.d.sync += [
                acc.eq(total.resize(self.acc_fmt, Rounding.TRUNCATE, Overflow.SATURATE)),
                prev.eq(e),
            ]
        # Stage 1: the error, aligned with the updated accumulator. Stage 2: the products. Stage 3: the sum.
        e1 = register(m, e, "e1")
        p2 = register(m, e1 * const_raw(self.kp_fmt, self.kp), "p_term")
        i_prod = acc * const_raw(self.ki_fmt, self.ki)
        i2 = register(m, i_prod.shift(-1) if self.trapezoidal else i_prod, "i_term")
        u = (p2 + i2).resize(fmt, Rounding(self.p["rounding"]), Overflow(self.p["overflow"]))
        return {"out": register(m, u, "out")}, {"acc": acc, "prev": prev}
