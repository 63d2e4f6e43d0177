"""Target devices: capacities and per-speed-grade delay tables, every number with its source.

The resource report divides by the capacities here and the timing estimate (``timing.py``) sums the delays
here, so each value carries where it comes from and whether it is an assumption. The rule of this module:
nothing is a silent guess. A value marked ``assumption=True`` could not be checked against the named data
sheet table from this project's build environment (the stored copies of DS083/DS529/DS557 hold only their
landing pages); its ``source`` says which table it belongs to and why the number was chosen, so that it can
be replaced by the table value without touching any other code (see docs/timing-model.md).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field

__all__ = [
    "DEVICES",
    "FAMILIES",
    "Capacity",
    "DelayParam",
    "DelayTable",
    "Device",
    "delay_table",
    "device",
    "speed_grades",
]


@dataclass(frozen=True)
class Capacity:
    """How many of one resource a device has."""

    value: int
    source: str
    assumption: bool


@dataclass(frozen=True)
class DelayParam:
    """One delay of the timing model in nanoseconds (worst case, ``Max`` column of the data sheet)."""

    value_ns: float
    source: str
    assumption: bool
    meaning: str

    def to_json(self) -> dict:
        return {
            "value_ns": self.value_ns,
            "meaning": self.meaning,
            "source": self.source,
            "assumption": self.assumption,
        }


@dataclass(frozen=True)
class Device:
    """A part as the resource report sees it: its family and what it has of each resource.

    ``capacity`` is keyed like the family's resource report (``slices``, ``luts``, ``ffs``, ``mults``,
    ``brams`` for the Xilinx parts; ``lcs``, ``dsps``, ``ebrs`` … for the open families); each key also
    reads as an attribute (``device.luts``).
    """

    name: str
    family: str
    family_name: str
    speeds: tuple[str, ...]
    capacity: Mapping[str, Capacity]
    note: str = ""

    def __getattr__(self, key: str) -> Capacity:
        caps = self.__dict__.get("capacity", {})
        if key in caps:
            return caps[key]
        raise AttributeError(f"Device {self.__dict__.get('name')!r} has no attribute or capacity {key!r}.")

    def to_json(self) -> dict:
        caps = {
            key: {"value": cap.value, "source": cap.source, "assumption": cap.assumption}
            for key, cap in self.capacity.items()
        }
        return {
            "name": self.name,
            "family": self.family,
            "family_name": self.family_name,
            "speeds": list(self.speeds),
            "capacity": caps,
            "note": self.note,
        }


@dataclass(frozen=True)
class DelayTable(Mapping[str, DelayParam]):
    """The delays of one family and speed grade, addressed by data-sheet-like symbol (``Tcko``, ``Tilo``…)."""

    family: str
    speed: str
    params: dict[str, DelayParam] = field(default_factory=dict)

    def __getitem__(self, key: str) -> DelayParam:
        try:
            return self.params[key]
        except KeyError:
            raise KeyError(f"The {self.family} {self.speed} delay table has no parameter {key!r}.") from None

    def __iter__(self) -> Iterator[str]:
        return iter(sorted(self.params))

    def __len__(self) -> int:
        return len(self.params)

    def ns(self, key: str) -> float:
        """The value of one parameter in nanoseconds."""
        return self[key].value_ns

    def to_json(self) -> dict:
        return {
            "family": self.family,
            "speed": self.speed,
            "params": {key: self.params[key].to_json() for key in sorted(self.params)},
            "assumptions": sum(1 for p in self.params.values() if p.assumption),
        }


# ---------------------------------------------------------------------------------------------------------
# Device capacities
# ---------------------------------------------------------------------------------------------------------

_DS083_T1 = "DS083 (Virtex-II Pro and Virtex-II Pro X Platform FPGAs: Complete Data Sheet) Module 1, Table 1"
_DS083_UNVERIFIED = (
    "; not verified against the table here (only the data sheet's landing page is reachable from this "
    "environment): value as given in the ugvhdl issue, consistent with a 80 x 46 CLB array minus two PowerPC "
    "holes of 16 rows x 8 CLB columns (prjcombine docs/xilinx/virtex2/geometry.rst) = 3,424 CLBs x 4 slices"
)
_DS557_T2 = (
    "DS557 (Spartan-3AN FPGA Family Data Sheet) Module 1, Table 2, as transcribed in a public ISE device "
    "database (devices.js of the 'Silinx' project, citing DS557 Tables 2, 4, 5); DS557 itself not reachable "
    "here"
)
_SLICE = "2 LUT4 + 2 flip-flops per slice (Virtex-II / Spartan-3 generation slice)"

DEVICES: dict[str, Device] = {
    "xc2vp30": Device(
        name="xc2vp30",
        family="xc2vp",
        family_name="Virtex-II Pro",
        speeds=("-7",),
        capacity=dict(
            slices=Capacity(13_696, _DS083_T1 + " (slices)" + _DS083_UNVERIFIED, True),
            luts=Capacity(27_392, _DS083_T1 + " (13,696 slices x 2 LUT4, " + _SLICE + ")" + _DS083_UNVERIFIED, True),
            ffs=Capacity(27_392, _DS083_T1 + " (13,696 slices x 2 FF, " + _SLICE + ")" + _DS083_UNVERIFIED, True),
            mults=Capacity(136, _DS083_T1 + " (18 x 18 multiplier blocks)" + _DS083_UNVERIFIED, True),
            brams=Capacity(136, _DS083_T1 + " (18 Kb block SelectRAM, 2,448 Kb)" + _DS083_UNVERIFIED, True),
        ),
        note="XUP Virtex-II Pro board (thesis target): XC2VP30-7FF896.",
    ),
    "xc3s1400an": Device(
        name="xc3s1400an",
        family="xc3sa",
        family_name="Spartan-3A/3AN",
        speeds=("-4", "-5"),
        capacity=dict(
            slices=Capacity(11_264, _DS557_T2 + " (slices)", False),
            luts=Capacity(22_528, _DS557_T2 + " (11,264 slices x 2 LUT4, " + _SLICE + ")", False),
            ffs=Capacity(22_528, _DS557_T2 + " (11,264 slices x 2 FF, " + _SLICE + ")", False),
            mults=Capacity(32, _DS557_T2 + " (dedicated 18 x 18 multipliers)", False),
            brams=Capacity(32, _DS557_T2 + " (576 Kb block RAM = 32 x 18 Kb)", False),
        ),
        note="Spartan-3AN, e.g. XC3S1400AN-4FGG676C.",
    ),
    "xc3s700an": Device(
        name="xc3s700an",
        family="xc3sa",
        family_name="Spartan-3A/3AN",
        speeds=("-4", "-5"),
        capacity=dict(
            slices=Capacity(5_888, _DS557_T2 + " (slices)", False),
            luts=Capacity(11_776, _DS557_T2 + " (5,888 slices x 2 LUT4, " + _SLICE + ")", False),
            ffs=Capacity(11_776, _DS557_T2 + " (5,888 slices x 2 FF, " + _SLICE + ")", False),
            mults=Capacity(20, _DS557_T2 + " (dedicated 18 x 18 multipliers)", False),
            brams=Capacity(20, _DS557_T2 + " (360 Kb block RAM = 20 x 18 Kb)", False),
        ),
        note=(
            "Spartan-3AN Starter Kit part (XC3S700AN-4FGG484, UG334; the kit user guide was not reachable "
            "here, the part and package are those listed for the kit in the same device database)."
        ),
    ),
}

#: The default device of each family (the Xilinx ones are yosys ``synth_xilinx -family`` values).
FAMILIES: dict[str, str] = {"xc2vp": "xc2vp30", "xc3sa": "xc3s1400an", "ice40": "ice40up5k", "ecp5": "lfe5u-85f"}


def _all_devices() -> dict[str, Device]:
    """The Xilinx devices above and those of the open families (``ice40.py``, ``ecp5.py``)."""
    from .family import family, family_names

    found = dict(DEVICES)
    for fam in family_names():
        found.update(family(fam).devices)
    return found


def device(name: str) -> Device:
    """The device named ``name`` (``xc2vp30``, ``xc3s1400an``, ``ice40up5k`` …) or a family's default device."""
    known_devices = _all_devices()
    key = name.strip().lower()
    if key in FAMILIES:
        key = FAMILIES[key]
    # Accept full part names such as xc2vp30-7ff896, xc3s1400an-4fgg676c or lfe5u-85f-6bg381c.
    while key not in known_devices and "-" in key:
        key = key.rsplit("-", 1)[0]
    if key not in known_devices:
        known = ", ".join(sorted(known_devices) + sorted(FAMILIES))
        raise ValueError(f"Unknown device {name!r}; known devices and families are: {known}.")
    return known_devices[key]


# ---------------------------------------------------------------------------------------------------------
# Delay tables
# ---------------------------------------------------------------------------------------------------------

_V2P_CLB = "DS083 Module 3, table 'CLB Switching Characteristics', -7 column"
_V2P_ARITH = "DS083 Module 3, table 'CLB Switching Characteristics' (arithmetic/carry rows), -7 column"
_V2P_MULT = "DS083 Module 3, table '18-Bit x 18-Bit Multiplier Switching Characteristics', -7 column"
_V2P_BRAM = "DS083 Module 3, table 'Block SelectRAM Switching Characteristics', -7 column"
_S3A_CLB = "DS529 Module 3 (= DS557 Module 3), table 'CLB (SLICEM) Timing', {sg} column"
_S3A_MULT = "DS529 Module 3 (= DS557 Module 3), table '18 x 18 Embedded Multiplier Timing', {sg} column"
_NOT_VERIFIED = (
    " - NOT VERIFIED: the data sheet table is not reachable from this environment (only the landing page "
    "is stored); value is an order-of-magnitude engineering estimate (typical of ISE trce reports for this "
    "family) and must be replaced by the table value"
)
_NET = (
    "ugvhdl net-delay model (docs/timing-model.md): pre-place-and-route there is no routing, so every "
    "general-interconnect connection costs base + k*log2(fanout). Assumption, not a data sheet value: chosen "
    "so that a fanout-1 local connection costs about one LUT delay (as typical routed nets do in this "
    "family) and a fanout-64 reset net a few LUT delays"
)

_MEANING = {
    "Tcko": "flip-flop clock to XQ/YQ output",
    "Tilo": "4-input LUT, F/G input to X/Y output",
    "Tif5": "MUXF5 increment: LUT output through the F5 mux (beyond Tilo)",
    "Tifx": "MUXF6/7/8 increment: FXINA/FXINB through the FX mux",
    "Topcyf": "F/G input through LUT and MUXCY to COUT (LUT included)",
    "Tbyp": "CIN to COUT through one slice (2 carry bits)",
    "Txor_ci": "CIN through XORCY to the X/Y output",
    "Txor_li": "XORCY increment from its LUT input (beyond Tilo)",
    "Tdick": "setup of the flip-flop D input (DX/DY or BX/BY) before the clock",
    "Tceck": "setup of the flip-flop CE input before the clock",
    "Tsrck": "setup of the synchronous set/reset (SR) input before the clock",
    "Tmult": "combinational 18x18 multiplier, A/B inputs to P outputs (36-bit product)",
    "Tmult_su_in": "setup of A/B into the multiplier's input registers (AREG/BREG)",
    "Tmult_cko_in": "clock of the input registers through the multiplier to P",
    "Tmult_su_p": "setup of A/B through the multiplier into the product register (PREG, MULT18X18S)",
    "Tmult_cko_p": "clock of the product register to P",
    "Tbcko": "block RAM clock to DO output",
    "Tbdck": "setup of block RAM address/data/control inputs",
    "Tshcko": "shift register / LUT RAM clock to output",
    "net_base": "general-interconnect net, fanout 1",
    "net_log2fo": "additional net delay per doubling of the fanout",
}


def _param(key: str, value: float, source: str, assumption: bool = True) -> DelayParam:
    return DelayParam(value_ns=value, source=source, assumption=assumption, meaning=_MEANING[key])


def _unverified(table: str, symbol: str) -> str:
    return f"{table}, symbol {symbol}{_NOT_VERIFIED}"


def _virtex2p_7() -> DelayTable:
    u = _unverified
    p = {
        "Tcko": _param("Tcko", 0.370, u(_V2P_CLB, "TCKO")),
        "Tilo": _param("Tilo", 0.275, u(_V2P_CLB, "TILO")),
        "Tif5": _param("Tif5", 0.200, u(_V2P_CLB, "TIF5 - TILO")),
        "Tifx": _param("Tifx", 0.200, u(_V2P_CLB, "TINAFX/TINBFX")),
        "Topcyf": _param("Topcyf", 0.680, u(_V2P_ARITH, "TOPCYF")),
        "Tbyp": _param("Tbyp", 0.104, u(_V2P_ARITH, "TBYP")),
        "Txor_ci": _param("Txor_ci", 0.350, u(_V2P_ARITH, "TCINX (CIN to X via XORCY)")),
        "Txor_li": _param("Txor_li", 0.300, u(_V2P_ARITH, "TFANDX-TILO (F through XORCY to X)")),
        "Tdick": _param("Tdick", 0.200, u(_V2P_CLB, "TDICK")),
        "Tceck": _param("Tceck", 0.300, u(_V2P_CLB, "TCECK")),
        "Tsrck": _param("Tsrck", 0.350, u(_V2P_CLB, "TSRCK")),
        "Tmult": _param("Tmult", 3.900, u(_V2P_MULT, "TMULT (A/B to P[35])")),
        "Tmult_su_in": _param("Tmult_su_in", 0.400, u(_V2P_MULT, "input register setup (not a MULT18X18S arc)")),
        "Tmult_cko_in": _param("Tmult_cko_in", 4.200, u(_V2P_MULT, "input register clock to P")),
        "Tmult_su_p": _param("Tmult_su_p", 3.600, u(_V2P_MULT, "TMSDCK (MULT18X18S A/B setup)")),
        "Tmult_cko_p": _param("Tmult_cko_p", 0.900, u(_V2P_MULT, "TMSCKP (MULT18X18S clock to P)")),
        "Tbcko": _param("Tbcko", 1.650, u(_V2P_BRAM, "TBCKO")),
        "Tbdck": _param("Tbdck", 0.300, u(_V2P_BRAM, "TBDCK/TBACK")),
        "Tshcko": _param("Tshcko", 1.300, u(_V2P_CLB, "TSHCKO (SRL16 / distributed RAM clock to out)")),
        "net_base": _param("net_base", 0.400, _NET),
        "net_log2fo": _param("net_log2fo", 0.150, _NET),
    }
    return DelayTable("xc2vp", "-7", p)


def _spartan3a(speed: str) -> DelayTable:
    sg = speed
    clb = _S3A_CLB.format(sg=sg)
    mult = _S3A_MULT.format(sg=sg)
    u = _unverified
    s4 = speed == "-4"

    def v(slow: float, fast: float) -> float:
        return slow if s4 else fast

    bram_src = (
        "DS099 v3.1 (Spartan-3, not 3A) Module 3, Table 56 'Block RAM Timing': TBCKO 2.09 (-5) / 2.40 (-4), "
        "TBDCK 0.43 (-5) / 0.49 (-4) ns (read from a stored copy of DS099 page 92). Used as a stand-in: the "
        "Spartan-3A table (DS529 'Block RAM Timing') was not reachable here"
    )
    tmult_src = u(
        mult,
        "TMULT; the value chosen is the Spartan-3E DS312 TMULT as recalled (4.88 ns -4 / 4.36 ns -5), Spartan-3A "
        "assumed equal",
    )
    p = {
        "Tcko": _param("Tcko", v(0.630, 0.560), u(clb, "TCKO")),
        "Tilo": _param("Tilo", v(0.650, 0.560), u(clb, "TILO")),
        "Tif5": _param("Tif5", v(0.260, 0.230), u(clb, "TIF5 - TILO")),
        "Tifx": _param("Tifx", v(0.260, 0.230), u(clb, "TIFX (FXINA/FXINB to Y)")),
        "Topcyf": _param("Topcyf", v(1.100, 0.960), u(clb, "TOPCYF")),
        "Tbyp": _param("Tbyp", v(0.180, 0.160), u(clb, "TBYP")),
        "Txor_ci": _param("Txor_ci", v(0.700, 0.610), u(clb, "TCINX (CIN to X via XORCY)")),
        "Txor_li": _param("Txor_li", v(0.550, 0.480), u(clb, "TFANDX - TILO")),
        "Tdick": _param("Tdick", v(0.350, 0.310), u(clb, "TDICK")),
        "Tceck": _param("Tceck", v(0.600, 0.520), u(clb, "TCECK")),
        "Tsrck": _param("Tsrck", v(0.600, 0.520), u(clb, "TSRCK")),
        "Tmult": _param("Tmult", v(4.880, 4.360), tmult_src),
        "Tmult_su_in": _param("Tmult_su_in", v(0.450, 0.390), u(mult, "TMSDCK_A / TMSDCK_B (AREG/BREG setup)")),
        "Tmult_cko_in": _param("Tmult_cko_in", v(5.100, 4.560), u(mult, "TMSCKP_A / TMSCKP_B (clock to P via mult)")),
        "Tmult_su_p": _param("Tmult_su_p", v(4.500, 4.000), u(mult, "TMSDCK_P (A/B through mult to PREG setup)")),
        "Tmult_cko_p": _param("Tmult_cko_p", v(1.000, 0.880), u(mult, "TMSCKP_P (PREG clock to P)")),
        "Tbcko": _param("Tbcko", v(2.400, 2.090), bram_src),
        "Tbdck": _param("Tbdck", v(0.490, 0.430), bram_src),
        "Tshcko": _param("Tshcko", v(1.900, 1.700), u(clb, "TSHCKO / TREG (SLICEM clock to out)")),
        "net_base": _param("net_base", v(0.600, 0.520), _NET),
        "net_log2fo": _param("net_log2fo", v(0.200, 0.170), _NET),
    }
    return DelayTable("xc3sa", speed, p)


_TABLES: dict[tuple[str, str], DelayTable] = {
    ("xc2vp", "-7"): _virtex2p_7(),
    ("xc3sa", "-4"): _spartan3a("-4"),
    ("xc3sa", "-5"): _spartan3a("-5"),
}


def _norm_speed(speed: str | int) -> str:
    text = str(speed).strip()
    if not text.startswith("-"):
        text = "-" + text
    return text


def _family_of(name: str) -> str:
    fam = name.strip().lower()
    if fam in DEVICES:
        return DEVICES[fam].family
    return fam


def speed_grades(family: str) -> tuple[str, ...]:
    """The speed grades that have a delay table for ``family`` (``xc2vp``, ``xc3sa``, ``ice40``, ``ecp5``)."""
    fam = _family_of(family)
    if any(f == fam for f, _ in _TABLES):
        return tuple(sorted(speed for f, speed in _TABLES if f == fam))
    from .family import family as get_family

    return get_family(fam).speed_grades()


def delay_table(family: str, speed: str | int) -> DelayTable:
    """The delay table of ``family`` at speed grade ``speed`` (``-7``, ``"-4"``, ``5`` …)."""
    from .family import family as get_family
    from .family import family_names

    fam = _family_of(family)
    sg = _norm_speed(speed)
    if (fam, sg) in _TABLES:
        return _TABLES[(fam, sg)]
    families = sorted({f for f, _ in _TABLES} | set(family_names()))
    if fam not in families:
        raise ValueError(f"No delay table for family {family!r}; known families are: {', '.join(families)}.")
    if not any(f == fam for f, _ in _TABLES):
        sg = get_family(fam).norm_speed(speed)
    grades = speed_grades(fam)
    if sg not in grades:
        raise ValueError(
            f"No delay table for speed grade {sg} of family {fam}; known speed grades are: {', '.join(grades)}."
        )
    return get_family(fam).delay_table(sg)
