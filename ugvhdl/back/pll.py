"""PLL parameters of the open Lattice families, computed as their open tools compute them.

A board whose oscillator is slower than the clock the core is asked to run at gets a PLL in its top
(:class:`ugvhdl.rtl.board.BoardTop`). The search is that of the tool each family's users know, written again
in Python so that a build needs nothing but pip packages:

* iCE40 (``SB_PLL40_PAD``, simple feedback): ``icepll`` of Project IceStorm (``icepll/icepll.cc``,
  ``analyze()`` and the filter-range table of ``main()``, github.com/YosysHQ/icestorm commit 3cdcf4b0):
  ``f_out = f_in * (DIVF + 1) / ((DIVR + 1) * 2**DIVQ)``, PFD 10-133 MHz, VCO 533-1066 MHz, output
  16-275 MHz; the first setting with the smallest error wins, in the tool's loop order. icepll checks only the
  frequency asked for, and near an end its best may lie outside (15.9375 MHz for 16 from 12 MHz); here only
  settings inside the output range compete.
* ECP5 (``EHXPLLL``, feedback from CLKOP): ``ecppll`` of Project Trellis (``libtrellis/tools/ecppll.cpp``,
  ``calc_pll_params()``, github.com/YosysHQ/prjtrellis commit 73bd4117): ``f_out = f_in / CLKI_DIV *
  CLKFB_DIV``, VCO = ``f_out * CLKOP_DIV`` in 400-800 MHz, PFD 3.125-400 MHz, output 10-400 MHz; the
  smallest error wins, on a tie the VCO nearer 600 MHz; CLKOP is shifted by half a period as the tool does.
  As for the iCE40, only settings inside the output range compete (ecppll made 402 MHz for 400 from 12 MHz).
  ecppll computes in 32-bit floats, and so does this copy (ties and roundings come out the same).

The achieved frequency is exact (a ratio of integers times the oscillator), and it is what the core's
schedule, the UART divisor, the sample timer and nextpnr's clock constraint use.
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction
from typing import Any

import numpy as np

__all__ = ["Pll", "ecp5_pll", "ice40_pll", "pll_for"]


@dataclass(frozen=True)
class Pll:
    """One PLL setting: the primitive, its parameters (as the primitive names them), the frequencies."""

    primitive: str
    params: dict[str, Any]
    f_in_hz: float
    f_requested_hz: float
    #: The output frequency as an exact ratio of the oscillator's (``f_in_hz * ratio``).
    ratio: Fraction
    f_vco_hz: float
    f_pfd_hz: float
    tool: str

    @property
    def f_out_hz(self) -> float:
        """The achieved output frequency."""
        return float(Fraction(self.f_in_hz) * self.ratio)

    def to_json(self) -> dict[str, Any]:
        return {
            "primitive": self.primitive,
            "params": dict(self.params),
            "input_hz": self.f_in_hz,
            "requested_hz": self.f_requested_hz,
            "achieved_hz": self.f_out_hz,
            "vco_hz": self.f_vco_hz,
            "pfd_hz": self.f_pfd_hz,
            "computed_as": self.tool,
        }


_MHZ = 1e6
#: The output ranges the tools enforce on the frequency asked for; here also on the frequency made (MHz).
_ICE40_OUT = (16, 275)
_ECP5_OUT = (10, 400)


def ice40_pll(f_in_hz: float, f_out_hz: float) -> Pll:
    """The ``SB_PLL40_PAD`` setting (simple feedback) nearest ``f_out_hz`` from ``f_in_hz``, as ``icepll``."""
    f_in, f_out = f_in_hz / _MHZ, f_out_hz / _MHZ
    if not 10 <= f_in <= 133:
        raise ValueError(f"The iCE40 PLL takes 10 to 133 MHz at its input, not {f_in:g} MHz.")
    lo, hi = _ICE40_OUT
    if not lo <= f_out <= hi:
        raise ValueError(f"The iCE40 PLL makes {lo} to {hi} MHz, not the {f_out:g} MHz asked for.")
    best: tuple[float, int, int, int] | None = None
    for divr in range(16):
        f_pfd = f_in / (divr + 1)
        if f_pfd < 10 or f_pfd > 133:
            continue
        for divf in range(128):
            f_vco = f_pfd * (divf + 1)
            if f_vco < 533 or f_vco > 1066:
                continue
            for divq in range(1, 7):
                fout = f_vco * 2.0**-divq
                # the frequency made, rounded once as Pll.f_out_hz rounds it, must be in the range too
                if not lo * _MHZ <= f_in_hz * (divf + 1) / ((divr + 1) * 2**divq) <= hi * _MHZ:
                    continue
                if best is None or abs(fout - f_out) < abs(best[0] - f_out):
                    best = (fout, divr, divf, divq)
    if best is None:
        raise ValueError(f"The iCE40 PLL cannot make {f_out:g} MHz from {f_in:g} MHz.")
    _fout, divr, divf, divq = best
    f_pfd = f_in / (divr + 1)
    filter_range = (
        1 if f_pfd < 17 else 2 if f_pfd < 26 else 3 if f_pfd < 44 else 4 if f_pfd < 66 else 5 if f_pfd < 101 else 6
    )
    params = {
        "FEEDBACK_PATH": "SIMPLE",
        "DIVR": divr,
        "DIVF": divf,
        "DIVQ": divq,
        "FILTER_RANGE": filter_range,
    }
    return Pll(
        "SB_PLL40_PAD",
        params,
        f_in_hz,
        f_out_hz,
        Fraction(divf + 1, (divr + 1) * 2**divq),
        f_pfd * (divf + 1) * _MHZ,
        f_pfd * _MHZ,
        "icepll (Project IceStorm), simple feedback",
    )


def ecp5_pll(f_in_hz: float, f_out_hz: float) -> Pll:
    """The ``EHXPLLL`` setting (feedback from CLKOP) nearest ``f_out_hz`` from ``f_in_hz``, as ``ecppll``."""
    f32 = np.float32
    f_in, f_out = f32(f_in_hz / _MHZ), f32(f_out_hz / _MHZ)
    if not 8 <= f_in <= 400:
        raise ValueError(f"The ECP5 PLL takes 8 to 400 MHz at its input, not {float(f_in):g} MHz.")
    lo, hi = _ECP5_OUT
    if not lo <= f_out <= hi:
        raise ValueError(f"The ECP5 PLL makes {lo} to {hi} MHz, not the {float(f_out):g} MHz asked for.")
    # The whole search space at once, in the tool's arithmetic and loop order (input, feedback, output divider).
    ins = np.arange(1, 129, dtype=np.float32)
    fbs = np.arange(1, 81, dtype=np.float32)
    outs = np.arange(1, 129, dtype=np.float32)
    fpfd = f_in / ins
    fvco = fpfd[:, None, None] * fbs[None, :, None] * outs[None, None, :]
    pfd_ok = ((fpfd >= f32(3.125)) & (fpfd <= f32(400)))[:, None, None]
    # the frequency made, in double and rounded once as Pll.f_out_hz rounds it, must be in the range too
    made = f_in_hz * fbs.astype(np.float64)[None, :, None] / ins.astype(np.float64)[:, None, None]
    in_range = (made >= lo * _MHZ) & (made <= hi * _MHZ)
    ok = pfd_ok & in_range & (fvco >= f32(400)) & (fvco <= f32(800))
    if not ok.any():
        raise ValueError(f"The ECP5 PLL cannot make {float(f_out):g} MHz from {float(f_in):g} MHz.")
    err = np.where(ok, np.abs(fvco / outs[None, None, :] - f_out), np.float32(np.inf))
    # ecppll keeps the first setting of the smallest error, then one of the same error whose VCO is nearer
    # 600 MHz: the nearest VCO among the best, the first of those in loop order.
    vco_off = np.where(ok & (err == err.min()), np.abs(fvco - f32(600)), np.float32(np.inf))
    i, j, k = np.unravel_index(int(np.argmin(vco_off)), vco_off.shape)
    best = (int(i) + 1, int(j) + 1, int(k) + 1, fvco[i, j, k] / outs[k], fvco[i, j, k])
    input_div, feedback_div, output_div, fout, fvco = best
    # "shift the primary by 180 degrees. Lattice seems to do this" (ecppll): half a period in VCO cycles.
    # (``float ns_phase = 1/(fout * 1e6) * 0.5``: computed in double, kept as a float; the product in double.)
    ns_phase = float(np.float32(1 / (float(fout) * 1e6) * 0.5))
    cphase = int(ns_phase * (float(fvco) * 1e6))
    params = {
        "CLKI_DIV": input_div,
        "CLKFB_DIV": feedback_div,
        "CLKOP_DIV": output_div,
        "CLKOP_CPHASE": cphase,
        "CLKOP_FPHASE": 0,
        "FEEDBK_PATH": "CLKOP",
    }
    return Pll(
        "EHXPLLL",
        params,
        f_in_hz,
        f_out_hz,
        Fraction(feedback_div, input_div),
        f_in_hz / input_div * feedback_div * output_div,
        f_in_hz / input_div,
        "ecppll (Project Trellis), feedback from CLKOP",
    )


_PLLS = {"ice40": ice40_pll, "ecp5": ecp5_pll}


def pll_for(family: str, f_in_hz: float, f_out_hz: float) -> Pll:
    """The PLL setting of ``family`` (``ice40``, ``ecp5``); ``ValueError`` for a family without one here."""
    if family not in _PLLS:
        raise ValueError(
            f"ugvhdl puts no PLL into a {family} board top; the core runs at the board's oscillator there."
        )
    return _PLLS[family](f_in_hz, f_out_hz)
