"""PID controller with a filtered derivative and anti-windup (Simulink's discrete PID, parallel form).

Per sample, with ``e`` the input and ``T`` the design's sample period::

    D[n] = a·D[n−1] + b·(e[n] − e[n−1])        a = tf/(tf + T), b = (1 − a)·kd  (d_pole, d_gain)
    v[n] = kp·e[n] + I[n] + D[n]
    u[n] = clamp(v[n], lower, upper)            (resized into ``format``, saturating)
    I[n+1] = I[n] + ki·e[n]                    (+ kb·(u[n] − v[n]) with back-calculation)

The derivative is the backward-Euler discretisation of ``kd·s/(tf·s + 1)`` with ``kd`` per sample (the
continuous gain divided by ``T``; written in seconds, ``kd: 0.5 s``, it is divided by ``T`` at check time) and
``tf`` the filter's time constant in seconds (``tf: 0``: no filter).
The integral is forward Euler (Simulink's default), so ``ki·e`` counts from the next sample; ``ki`` is per
sample or per second (``0.02 /s``). Anti-windup, which needs the output limits: ``clamping`` holds the
integral in a sample where the output is limited and the error drives it further (``v > upper`` and ``e > 0``,
or ``v < lower`` and ``e < 0``); ``back_calculation`` feeds ``kb·(u − v)`` back into the integral.

The integral ``I`` (``acc_format``) and the filtered derivative ``D`` (``d_format``) are state registers,
rounded with ``rounding`` and saturated in their formats (overflow events); the previous input is a third.

Error bound vs the float model, for the same inputs while no limit is active (:meth:`PID.error_bound`):
``|u_fixed − u_float| <= q_out + |Δkp|·E + n·(q_I + |Δki|·E) + (q_D + 2E·|Δb| + |Δa|·Dmax)/(1 − |a_q|)``
after ``n`` samples with ``|e| <= E``, where ``q`` is one LSB of the format (``truncate``) or half of one
(``round``, ``convergent``), ``Δ`` is a quantised constant's error and ``Dmax = 2E·|b|/(1 − |a|)``; with
back-calculation add ``n·|kb_q|·q_out`` (the output's rounding is fed back even while no limit is active). Once a
limit is active the two models may decide "limited" on different samples, as every comparison may.
"""

from __future__ import annotations

from ..errors import DesignNote
from ..fixed import Format, Overflow, Rounding
from ..ops import Val, select
from ..spec.schema import Choice, FormatRef, Number, gain_unit
from ._base import Block, auto_gain_format


class PID(Block):
    TYPE = "pid"
    INPUTS = ("in",)
    PARAMS = {
        "format": FormatRef(),
        "kp": Number(default=0.0),
        "ki": Number(rate=True, default=0.0),
        "kd": Number(derivative=True, default=0.0),
        "tf": Number(minimum=0.0, default=0.0),
        "lower": Number(required=False, default=None),
        "upper": Number(required=False, default=None),
        "anti_windup": Choice("none", "clamping", "back_calculation", default="none"),
        "kb": Number(required=False, default=None),
        "acc_format": FormatRef(required=False, default=None),
        "d_format": FormatRef(required=False, default=None),
        "gain_format": FormatRef(required=False, default=None),
        "rounding": Choice(*(r.value for r in Rounding), default="truncate"),
    }
    INPUT_FORMAT_PARAM = "format"
    IMPLICIT_FORMATS = {"acc_format": "format", "d_format": "format"}
    GAIN_FORMATS = ("gain_format",)

    def infer(self, in_formats):
        self.in_formats = dict(in_formats)
        p, fmt = self.p, self.p["format"]
        self.acc_fmt = p["acc_format"] or fmt
        self.d_fmt = p["d_format"] or fmt
        aw, lo, hi = p["anti_windup"], p["lower"], p["upper"]
        if lo is not None and hi is not None and lo >= hi:
            raise self.error(f"its lower limit {lo:g} must be below its upper limit {hi:g}.", "lower")
        if aw != "none" and (lo is None or hi is None):
            raise self.error(f"its anti-windup '{aw}' needs the output limits 'lower' and 'upper'.", "anti_windup")
        if aw == "back_calculation" and p["kb"] is None:
            raise self.error("its anti-windup 'back_calculation' needs the tracking gain 'kb'.", "anti_windup")
        if aw != "back_calculation" and p["kb"] is not None:
            raise self.error("its tracking gain kb is used only with anti_windup: back_calculation.", "kb")
        if aw != "none" and p["ki"] == 0.0:
            self.warn(f"its anti-windup '{aw}' has no integral to act on: ki is 0.", "anti_windup")
        self.a = p["tf"] / (p["tf"] + self.sample_period)
        self.b = (1.0 - self.a) * p["kd"]
        gains = {"kp": p["kp"], "ki": p["ki"], "d_pole": self.a, "d_gain": self.b}
        if aw == "back_calculation":
            gains["kb"] = p["kb"]
        self.gain_formats: dict[str, Format] = {}
        for name, value in gains.items():
            if value == 0.0 and name in ("kp", "ki", "d_gain"):
                continue  # the term is absent
            if name == "d_pole" and (self.b == 0.0 or value == 0.0):
                continue
            f = p["gain_format"] or auto_gain_format(value, self.gain_width)
            self.gain_formats[name] = f
            param = {"d_pole": "tf", "d_gain": "kd"}.get(name, name)
            before = len(self.remarks)
            self.constant(name, value, f, param)
            if name == "d_gain":
                self._note_kd(before)
        if not {"kp", "ki", "d_gain"} & set(self.gain_formats):
            raise self.error("its gains kp, ki and kd are all 0, so its output is always 0.", "kp")
        for name in ("lower", "upper"):
            if p[name] is not None:
                self.constant(name, p[name], fmt)
        self.out_formats = {"out": fmt}
        return self.out_formats

    def _note_kd(self, before: int) -> None:
        """A kd in seconds: say what it became per sample and what the filter made of it (the note of
        :meth:`Block.constant` would call the filtered gain (1 − a)·kd "kd")."""
        written = self.spec.param_text.get("kd")
        if written is None or gain_unit(written) != "s":
            return
        self.remarks[before:] = [r for r in self.remarks[before:] if not isinstance(r, DesignNote)]
        _v, q, fmt = self.constants["d_gain"]
        self.remarks.append(
            DesignNote(
                f"block '{self.name}' ({self.TYPE}): its kd {written.strip()} is {self.p['kd']:.6g} per sample "
                f"(divided by the sample period of {self.sample_period:g} s); with the filter's "
                f"a = tf/(tf + T) = {self.a:.6g} its derivative gain (1 − a)·kd is {self.b:.6g}, quantised to "
                f"{q:.6g} in {fmt}.",
                self.loc("kd"),
            )
        )

    def _q(self, fmt: Format) -> float:
        return fmt.resolution if self.p["rounding"] == "truncate" else fmt.resolution / 2

    def error_bound(self, samples: int, e_max: float) -> float:
        """Worst-case |fixed − float| of the output while no limit is active (see the module's docstring)."""

        def d(name: str) -> float:
            return abs(self.constants[name][1] - self.constants[name][0]) if name in self.constants else 0.0

        bound = self._q(self.p["format"]) + d("kp") * e_max
        if "ki" in self.constants:
            bound += samples * (self._q(self.acc_fmt) + d("ki") * e_max)
            if "kb" in self.constants:
                bound += samples * abs(self.constants["kb"][1]) * self._q(self.p["format"])
        if "d_gain" in self.constants:
            aq = abs(self.constants["d_pole"][1]) if "d_pole" in self.constants else 0.0
            d_max = 2 * e_max * abs(self.b) / (1 - abs(self.a))
            bound += (self._q(self.d_fmt) + 2 * e_max * d("d_gain") + d("d_pole") * d_max) / (1 - aq)
        return bound

    def build(self, dp, ins):
        fmt, rnd, e = self.p["format"], Rounding(self.p["rounding"]), ins["in"]
        terms: list[Val] = []
        if "kp" in self.constants:
            terms.append((e * self.const(dp, "kp")).named("p_term"))
        if "ki" in self.constants:
            acc = dp.state("acc", self.acc_fmt)
            terms.append(acc)
        if "d_gain" in self.constants:
            prev, dst = dp.state("prev", fmt), dp.state("d", self.d_fmt)
            dp.update("prev", e)
            de = (e - prev).named("de")
            raw_d = (de * self.const(dp, "d_gain")).named("d_in")
            if "d_pole" in self.constants:
                raw_d = (raw_d + (dst * self.const(dp, "d_pole")).named("d_decay")).named("d_sum")
            dp.count(f"{self.name}.d", raw_d.overflows(self.d_fmt, rnd))
            d_new = raw_d.resize(self.d_fmt, rnd, Overflow.SATURATE).named("d_next")
            dp.update("d", d_new)
            terms.append(d_new)
        v = terms[0]
        for t in terms[1:]:
            v = v + t
        v = v.named("v")
        dp.count(f"{self.name}.out", v.overflows(fmt, rnd))
        u = v.resize(fmt, rnd, Overflow.SATURATE).named("u_fmt")
        lo = self.const(dp, "lower") if self.p["lower"] is not None else None
        hi = self.const(dp, "upper") if self.p["upper"] is not None else None
        if hi is not None:
            above = (u > hi).named("above")
            dp.count(f"{self.name}.out", above)
            u = select(above, hi, u)
        if lo is not None:
            below = (u < lo).named("below")
            dp.count(f"{self.name}.out", below)
            u = select(below, lo, u)
        u = u.named("u")
        dp.output("out", u)
        if "ki" in self.constants:
            total = (acc + (e * self.const(dp, "ki")).named("i_in")).named("i_sum")
            aw = self.p["anti_windup"]
            if aw == "back_calculation":
                total = (total + ((u - v).named("windup") * self.const(dp, "kb")).named("tracking")).named("i_sum2")
            dp.count(f"{self.name}.acc", total.overflows(self.acc_fmt, rnd))
            acc_next = total.resize(self.acc_fmt, rnd, Overflow.SATURATE).named("acc_next")
            if aw == "clamping":
                zero = dp.const(0, fmt)
                pushes = ((v > hi) & (e > zero)) | ((v < lo) & (e < zero))
                acc_next = select(pushes.named("hold"), acc, acc_next).named("acc_held")
            dp.update("acc", acc_next)
