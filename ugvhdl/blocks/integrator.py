"""Discrete integrator with limits and a reset input: ``y[n] = clamp(y[n−1] + k·in[n], lower, upper)``.

``integration: backward`` (the default) outputs the new value, so the sample's own input counts;
``forward`` outputs the value before it is added (``k·T/(z−1)``, one sample later). The state ``y`` is held
in ``format``: the product ``k·in`` is added at full precision and the sum rounded into ``format`` with
``rounding`` and saturated (an overflow event), then clamped to the limits (quantised into ``format``; a
limited sample is an overflow event too). ``k`` is per sample, or per second with ``/s`` (times the sample
period); ``k = 1`` with no ``gain_format`` needs no multiplier. Where the optional ``reset`` input is nonzero,
the output of that sample and the new state are ``init``.

Error bound vs the float model (the same input values, the float state unlimited by ``format``): after ``n``
samples since the start or a reset, ``|y_fixed − y_float| <= |init − init_q| + n·(q + |k − k_q|·max|in|)``
(:meth:`Integrator.error_bound`), where ``q`` is one LSB of ``format`` for ``truncate`` and half of one for
``round``/``convergent``, and ``k_q`` the quantised gain; the clamp to the limits does not increase it (it is
non-expansive), beyond the limits' own quantisation of at most half an LSB.
"""

from __future__ import annotations

from ..fixed import Overflow, Rounding
from ..ops import clamp, select
from ..spec.schema import Choice, FormatRef, Number
from ._base import Block, auto_gain_format


class Integrator(Block):
    TYPE = "integrator"
    INPUTS = ("in", "reset")
    OPTIONAL_INPUTS = ("reset",)
    PARAMS = {
        "format": FormatRef(),
        "gain": Number(rate=True, default=1.0),
        "gain_format": FormatRef(required=False, default=None),
        "integration": Choice("backward", "forward", default="backward"),
        "lower": Number(required=False, default=None),
        "upper": Number(required=False, default=None),
        "init": Number(default=0.0),
        "rounding": Choice(*(r.value for r in Rounding), default="truncate"),
    }
    GAIN_FORMATS = ("gain_format",)

    def infer(self, in_formats):
        self.in_formats = dict(in_formats)
        fmt, k = self.p["format"], self.p["gain"]
        self.unit_gain = k == 1.0 and self.p["gain_format"] is None
        if not self.unit_gain:
            self.kfmt = self.p["gain_format"] or auto_gain_format(k, self.gain_width)
            self.constant("gain", k, self.kfmt, zero_means="the integrator never moves")
        lo, hi = self.p["lower"], self.p["upper"]
        if lo is not None and hi is not None and lo >= hi:
            raise self.error(f"its lower limit {lo:g} must be below its upper limit {hi:g}.", "lower")
        for name in ("lower", "upper"):
            if self.p[name] is not None:
                self.constant(name, self.p[name], fmt)
        self.init_raw = self.constant("init", self.p["init"], fmt)
        for name, bad in (("lower", lambda v, lim: v < lim), ("upper", lambda v, lim: v > lim)):
            if self.p[name] is not None and bad(self.p["init"], self.p[name]):
                raise self.error(f"its init {self.p['init']:g} lies outside its {name} limit {self.p[name]:g}.", "init")
        self.out_formats = {"out": fmt}
        return self.out_formats

    def error_bound(self, samples: int, in_max: float) -> float:
        """Worst-case |fixed − float| of the output ``samples`` samples after the start (see the module)."""
        fmt = self.p["format"]
        q = fmt.resolution if self.p["rounding"] == "truncate" else fmt.resolution / 2
        dk = 0.0 if self.unit_gain else abs(self.constants["gain"][1] - self.p["gain"])
        init = abs(self.init_raw * fmt.resolution - self.p["init"])
        limits = fmt.resolution / 2 if self.p["lower"] is not None or self.p["upper"] is not None else 0.0
        return init + limits + samples * (q + dk * in_max)

    def build(self, dp, ins):
        fmt, rnd = self.p["format"], Rounding(self.p["rounding"])
        y = dp.state("y", fmt, self.init_raw)
        step = ins["in"] if self.unit_gain else (ins["in"] * self.const(dp, "gain")).named("step")
        total = (y + step).named("sum")
        dp.count(f"{self.name}.y", total.overflows(fmt, rnd))
        nxt = total.resize(fmt, rnd, Overflow.SATURATE).named("summed")
        lo, hi = self.p["lower"], self.p["upper"]
        if lo is not None or hi is not None:
            lo_v = self.const(dp, "lower") if lo is not None else dp.const(fmt.min_raw, fmt)
            hi_v = self.const(dp, "upper") if hi is not None else dp.const(fmt.max_raw, fmt)
            nxt, hit = clamp(nxt, lo_v, hi_v)
            dp.count(f"{self.name}.out", hit)
            nxt = nxt.named("limited")
        init = dp.const(self.init_raw, fmt, real=self.p["init"], name="init")
        out = nxt if self.p["integration"] == "backward" else y
        if "reset" in ins:
            r = ins["reset"]
            reset = (r != dp.const(0, r.format)).named("reset")
            nxt = select(reset, init, nxt).named("y_next")
            out = select(reset, init, out)
        dp.update("y", nxt)
        dp.output("out", out)
