"""Discrete transfer function in direct form II transposed (Simulink's Discrete Transfer Fcn) or direct form I.

The design gives ``num``/``den`` as coefficients of descending powers: of ``z`` (``domain: z``, the default;
``den[0]`` is normalised to 1) or of ``s`` (``domain: s``), a continuous transfer function that is
discretised at check time with the sample period by the ``method`` named:

* ``tustin``: ``s = (2/T)·(z − 1)/(z + 1)``, by polynomial arithmetic (any order);
* ``zoh`` (zero-order hold): the controllable canonical state space ``(A, B, C, D)`` of the transfer function,
  ``[[Ad, Bd], [0, 1]] = exp([[A, B], [0, 0]]·T)`` (a matrix exponential by scaling and squaring of its Taylor
  series, numpy only), and back to a transfer function with ``num = det(zI − Ad + Bd·C) − det(zI − Ad) +
  D·det(zI − Ad)``.

Both are implemented for orders 1 to 4 (``den`` of 2 to 5 coefficients; ``num`` not longer than ``den``:
a proper transfer function). The coefficients are quantised into ``coef_format`` (by default the signed
18-bit format with the most fractional bits that holds the largest of them: one hard multiplier input).
Per sample, with the states ``s_1..s_N`` in ``state_format``::

    y      = b0·x + s_1                   (the output rounded into ``format``, saturating)
    s_i    = b_i·x − a_i·y + s_{i+1}       (rounded into ``state_format``, saturating; s_{N+1} = 0)

The ``y`` fed back is rounded into ``state_format``, not into ``format``: a low-frequency filter of high order
amplifies an error in its fed-back output by up to its DC gain of ``1/A(1)``, so the feedback keeps the states'
precision (with the default ``state_format``, the output's format, the two are one).

``form: df1`` (direct form I) keeps the last ``N`` inputs (in ``format``, exact) and the last ``N`` outputs
(rounded into ``state_format``, saturating) and sums every product at full precision::

    y_full = b0·x + b1·x[n−1] + … − a1·y[n−1] − …     (y: y_full rounded into ``format``, saturating)

so there is one rounding per sample, where ``y`` is fed back, instead of one per state; it costs ``N`` more
registers (the input's delay line). It is the filter a design builds from ``gain``, ``add`` and ``delay`` blocks
(with the add's output in ``format``): the two give the same bits.

Error bound vs the float model with the unquantised coefficients (:meth:`DiscreteTF.error_bound`), for
inputs ``|x| <= X`` and a stable filter: ``|y_fixed − y_float| <= ‖h − h_q‖₁·X + q_y + q_s·(‖g_y‖₁ + Σ‖g_i‖₁)``,
where ``h``/``h_q`` are the impulse responses with the exact and the quantised coefficients, ``g_y``/``g_i``
those from a rounding error injected into the fed-back ``y``/into state ``i`` to the output (the norms summed over 4096
samples, far beyond the decay of a filter whose poles lie inside |z| < 0.998), and ``q`` is one LSB of the
format (``truncate``) or half of one (``round``, ``convergent``). In direct form I, with no rounding inside the
states, the bound is ``‖h − h_q‖₁·X + q_y + q_s·‖g_y‖₁``. Overflow (saturation) is outside the bound.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import DesignNote
from ..fixed import Format, Overflow, Rounding
from ..spec.schema import Choice, FormatRef, ListOf, Number
from ._base import Block, auto_gain_format

MAX_ORDER = 4


def tustin(num: np.ndarray, den: np.ndarray, period: float) -> tuple[np.ndarray, np.ndarray]:
    """``num(s)/den(s)`` with ``s = (2/T)(z − 1)/(z + 1)``: coefficients of descending powers of ``z``,
    normalised so that ``den[0] = 1``."""
    n = len(den) - 1
    num = np.concatenate([np.zeros(len(den) - len(num)), num])
    zm, zp = np.array([1.0, -1.0]), np.array([1.0, 1.0])
    nz, dz = np.zeros(n + 1), np.zeros(n + 1)
    for k in range(n + 1):  # the coefficient of s^(n-k) times (2/T)^(n-k) (z-1)^(n-k) (z+1)^k
        basis = np.array([1.0])
        for _ in range(n - k):
            basis = np.polymul(basis, zm)
        for _ in range(k):
            basis = np.polymul(basis, zp)
        scale = (2.0 / period) ** (n - k)
        nz = nz + num[k] * scale * basis
        dz = dz + den[k] * scale * basis
    return _clean(nz / dz[0]), _clean(dz / dz[0])


def expm(m: np.ndarray) -> np.ndarray:
    """The matrix exponential by scaling and squaring: ``exp(M) = exp(M/2^k)^(2^k)`` with ``‖M/2^k‖ < 1/2``
    and the Taylor series to 20 terms (error below 1e-16 relative at that norm)."""
    norm = np.linalg.norm(m, 1)
    k = max(0, math.ceil(math.log2(norm)) + 1) if norm > 0.5 else 0
    a = m / 2.0**k
    term, total = np.eye(len(m)), np.eye(len(m))
    for i in range(1, 21):
        term = term @ a / i
        total = total + term
    for _ in range(k):
        total = total @ total
    return total


def zoh(num: np.ndarray, den: np.ndarray, period: float) -> tuple[np.ndarray, np.ndarray]:
    """``num(s)/den(s)`` behind a zero-order hold, sampled with ``T``: coefficients of descending powers of
    ``z``, ``den[0] = 1``."""
    num = np.concatenate([np.zeros(len(den) - len(num)), num]) / den[0]
    den = den / den[0]
    n = len(den) - 1
    d = num[0]  # the direct feed-through of a proper transfer function
    rest = num[1:] - d * den[1:]  # strictly proper part, coefficients of s^(n-1) .. s^0
    a = np.zeros((n, n))
    a[0, :] = -den[1:]
    a[1:, :-1] = np.eye(n - 1)
    b = np.zeros((n, 1))
    b[0, 0] = 1.0
    c = rest.reshape(1, n)
    big = np.zeros((n + 1, n + 1))
    big[:n, :n], big[:n, n:] = a * period, b * period
    e = expm(big)
    ad, bd = e[:n, :n], e[:n, n:]
    dz = np.poly(ad)
    nz = np.poly(ad - bd @ c) - dz + d * dz
    return _clean(np.real(nz)), _clean(np.real(dz))


def _clean(c: np.ndarray) -> np.ndarray:
    """Coefficients that are 0 up to the float rounding of the discretisation (1e-12 of the largest) as exact
    zeros, so that they need no multiplier and draw no "quantises to 0" warning."""
    c = np.asarray(c, dtype=float)
    return np.where(np.abs(c) < 1e-12 * np.max(np.abs(c)), 0.0, c)


def _coefs(values: np.ndarray) -> str:
    return ", ".join(f"{v:.6g}" for v in values)


class DiscreteTF(Block):
    TYPE = "discrete_tf"
    INPUTS = ("in",)
    PARAMS = {
        "num": ListOf(Number(), min_length=1),
        "den": ListOf(Number(), min_length=1),
        "domain": Choice("z", "s", default="z"),
        "method": Choice("tustin", "zoh", required=False, default=None),
        "format": FormatRef(),
        "state_format": FormatRef(required=False, default=None),
        "coef_format": FormatRef(required=False, default=None),
        "rounding": Choice(*(r.value for r in Rounding), default="truncate"),
        "form": Choice("df2t", "df1", default="df2t"),
    }
    INPUT_FORMAT_PARAM = "format"
    IMPLICIT_FORMATS = {"state_format": "format"}
    GAIN_FORMATS = ("coef_format",)

    def infer(self, in_formats):
        self.in_formats = dict(in_formats)
        p, fmt = self.p, self.p["format"]
        num, den = np.array(p["num"], dtype=float), np.array(p["den"], dtype=float)
        if den[0] == 0:
            raise self.error(
                "its den must not begin with 0: the leading coefficient is the one it is divided by.", "den"
            )
        if len(den) < 2 or len(den) > MAX_ORDER + 1:
            raise self.error(
                f"its den has {len(den)} coefficients; orders 1 to {MAX_ORDER} are supported (2 to "
                f"{MAX_ORDER + 1} coefficients).",
                "den",
            )
        if len(num) > len(den):
            raise self.error(
                f"its num has {len(num)} coefficients, more than den's {len(den)}: the transfer function must be "
                "proper.",
                "num",
            )
        if p["domain"] == "s":
            if p["method"] is None:
                raise self.error(
                    "its continuous transfer function (domain: s) needs a method: tustin or zoh.", "domain"
                )
            k = 2.0 / self.sample_period
            if p["method"] == "tustin" and abs(np.polyval(den, k)) <= 1e-12 * np.polyval(np.abs(den), k):
                raise self.error(
                    f"its continuous transfer function has a pole at s = 2/T = {k:g} (T the sample period of "
                    f"{self.sample_period:g} s), which tustin maps to z = infinity; use method: zoh, or another "
                    "sample period.",
                    "den",
                )
            fn = tustin if p["method"] == "tustin" else zoh
            try:
                with np.errstate(all="ignore"):
                    num, den = fn(num, den, self.sample_period)
                finite = bool(np.all(np.isfinite(num)) and np.all(np.isfinite(den)))
            except np.linalg.LinAlgError:  # the roots of an infinite matrix exponential (zoh)
                finite = False
            if not finite:
                raise self.error(
                    f"its continuous transfer function discretised by {p['method']} with the sample period of "
                    f"{self.sample_period:g} s gives coefficients that are not finite numbers: its poles are too far "
                    "from 0 for that sample period.",
                    "den",
                )
            self.remarks.append(
                DesignNote(
                    f"block '{self.name}' ({self.TYPE}): its continuous transfer function discretised by "
                    f"{p['method']} with the sample period of {self.sample_period:g} s is num "
                    f"[{_coefs(num)}], den [{_coefs(den)}] in powers of z.",
                    self.loc("domain"),
                )
            )
        elif p["method"] is not None:
            raise self.error("its method discretises a continuous transfer function; it needs domain: s.", "method")
        else:
            num = np.concatenate([num, np.zeros(len(den) - len(num))]) / den[0]
            den = den / den[0]
        self.num, self.den = num, den
        if np.max(np.abs(np.roots(den))) >= 1.0:
            self.warn("its poles lie on or outside the unit circle: the filter is not stable.", "den")
        self.state_fmt = p["state_format"] or fmt
        self.coef_fmt = p["coef_format"] or auto_gain_format(
            float(np.max(np.abs(np.concatenate([num, den[1:]])))), self.gain_width
        )
        for i, v in enumerate(num):
            if v != 0.0:
                self.constant(f"b{i}", float(v), self.coef_fmt, "num")
        for i, v in enumerate(den[1:], start=1):
            if v != 0.0:
                self.constant(f"a{i}", float(v), self.coef_fmt, "den")
        self.out_formats = {"out": fmt}
        return self.out_formats

    def _coef(self, name: str, quantised: bool) -> float:
        if name not in self.constants:
            return 0.0
        return self.constants[name][1 if quantised else 0]

    def _q(self, fmt: Format) -> float:
        return fmt.resolution if self.p["rounding"] == "truncate" else fmt.resolution / 2

    def _response(self, quantised: bool, inject: str, length: int = 4096) -> np.ndarray:
        """The output for a unit impulse at the input (``inject='x'``), into the fed-back output (``'y'``),
        or into state ``i`` (``'1'``..``'N'``), in float with the exact or quantised coefficients."""
        n = len(self.den) - 1
        b = [self._coef(f"b{i}", quantised) for i in range(n + 1)]
        a = [0.0] + [self._coef(f"a{i}", quantised) for i in range(1, n + 1)]
        s = np.zeros(n + 2)
        out = np.zeros(length)
        for k in range(length):
            x = 1.0 if (inject == "x" and k == 0) else 0.0
            y = b[0] * x + s[1]
            fed = y + (1.0 if (inject == "y" and k == 0) else 0.0)
            new = np.zeros(n + 2)
            for i in range(1, n + 1):
                new[i] = b[i] * x - a[i] * fed + s[i + 1]
            if inject not in ("x", "y") and k == 0:
                new[int(inject)] += 1.0
            s = new
            out[k] = y
        return out

    def error_bound(self, x_max: float) -> float:
        """Worst-case |fixed − float| of the output for inputs of at most ``x_max`` (see the module)."""
        n = len(self.den) - 1
        coef = np.sum(np.abs(self._response(False, "x") - self._response(True, "x"))) * x_max
        rnd = self._q(self.p["format"]) + self._q(self.state_fmt) * np.sum(np.abs(self._response(True, "y")))
        if self.p["form"] == "df2t":  # direct form I rounds nowhere else
            rnd += self._q(self.state_fmt) * sum(np.sum(np.abs(self._response(True, str(i)))) for i in range(1, n + 1))
        return float(coef + rnd)

    def build(self, dp, ins):
        if self.p["form"] == "df1":
            self._build_df1(dp, ins)
        else:
            self._build_df2t(dp, ins)

    def _build_df1(self, dp, ins):
        """Direct form I: delay lines of the input (``x1``…, exact) and of the fed-back output (``y1``…), one
        sum at full precision; a delay line is as long as the last nonzero coefficient that reads it."""
        fmt, sf, rnd, x = self.p["format"], self.state_fmt, Rounding(self.p["rounding"]), ins["in"]
        n = len(self.den) - 1
        nb = max((i for i in range(1, n + 1) if f"b{i}" in self.constants), default=0)
        na = max((i for i in range(1, n + 1) if f"a{i}" in self.constants), default=0)
        xs = [dp.state(f"x{i}", fmt) for i in range(1, nb + 1)]
        ys = [dp.state(f"y{i}", sf) for i in range(1, na + 1)]
        acc = None
        for i, v in enumerate([x, *xs]):
            if f"b{i}" in self.constants:
                t = (v * self.const(dp, f"b{i}")).named(f"b{i}_term")
                acc = t if acc is None else acc + t
        for i, v in enumerate(ys, start=1):
            if f"a{i}" in self.constants:
                t = (v * self.const(dp, f"a{i}")).named(f"a{i}_term")
                acc = -t if acc is None else acc - t
        y_full = (acc if acc is not None else dp.const(0, sf)).named("y_full")
        dp.count(f"{self.name}.out", y_full.overflows(fmt, rnd))
        y = y_full.resize(fmt, rnd, Overflow.SATURATE).named("y")
        dp.output("out", y)
        if ys:
            if y_full.format != sf:
                dp.count(f"{self.name}.y", y_full.overflows(sf, rnd))
            dp.update("y1", y_full.resize(sf, rnd, Overflow.SATURATE).named("y_fed"))
        for i in range(1, na):
            dp.update(f"y{i + 1}", ys[i - 1])
        if xs:
            dp.update("x1", x)
        for i in range(1, nb):
            dp.update(f"x{i + 1}", xs[i - 1])

    def _build_df2t(self, dp, ins):
        fmt, sf, rnd, x = self.p["format"], self.state_fmt, Rounding(self.p["rounding"]), ins["in"]
        n = len(self.den) - 1
        states = [dp.state(f"s{i}", sf) for i in range(1, n + 1)]

        def term(v, name):
            return (v * self.const(dp, name)).named(f"{name}_term") if name in self.constants else None

        y_full = states[0]
        t = term(x, "b0")
        if t is not None:
            y_full = t + y_full
        y_full = y_full.named("y_full")
        dp.count(f"{self.name}.out", y_full.overflows(fmt, rnd))
        y = y_full.resize(fmt, rnd, Overflow.SATURATE).named("y")
        if y_full.format != sf:
            dp.count(f"{self.name}.y", y_full.overflows(sf, rnd))
        fed = y_full.resize(sf, rnd, Overflow.SATURATE).named("y_fed")
        dp.output("out", y)
        for i in range(1, n + 1):
            acc = None
            bx, ay = term(x, f"b{i}"), term(fed, f"a{i}")
            if bx is not None:
                acc = bx
            if ay is not None:
                acc = -ay if acc is None else acc - ay
            if i < n:
                acc = states[i] if acc is None else acc + states[i]
            if acc is None:
                acc = dp.const(0, sf)
            acc = acc.named(f"s{i}_sum")
            dp.count(f"{self.name}.s{i}", acc.overflows(sf, rnd))
            dp.update(f"s{i}", acc.resize(sf, rnd, Overflow.SATURATE).named(f"s{i}_next"))
