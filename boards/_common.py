"""What every ugvhdl board shares: the ISE flow with a timing report, and the Spartan-3AN family."""

from __future__ import annotations

from typing import ClassVar

from amaranth.vendor import XilinxPlatform

from ugvhdl.errors import DesignError

__all__ = ["BoardError", "UgvhdlXilinxPlatform"]


class BoardError(DesignError, ValueError):
    """A board that cannot be used as asked: unknown name, missing or bad pin file."""


# trce after par: a post-route static timing report (Amaranth's ISE template stops at bitgen).
_TRCE_COMMAND = r"""
    {{invoke_tool("trce")}}
        {{get_override("trce_opts")|default(["-v 10", "-u 10"])|options}}
        -o {{name}}.twr
        -xml {{name}}.twx
        {{name}}_par.ncd
        {{name}}.pcf
"""


class UgvhdlXilinxPlatform(XilinxPlatform):
    """Base of the ugvhdl boards (ISE toolchain by default).

    * The ISE script runs ``trce`` after ``par`` and writes ``{name}.twr`` / ``{name}.twx``
      (options through the ``trce_opts`` override, default ``-v 10 -u 10``).
    * Amaranth 0.5 derives family ``spartan3`` for ``xc3s…an`` parts (the name ends in ``n``, not
      ``a``); a Spartan-3AN is a Spartan-3A die with flash in the package, so the family is
      corrected to ``spartan3a`` (this only changes which DDR I/O primitives Amaranth picks).
    """

    #: ``synth_xilinx -family`` value for Yosys.
    yosys_family: ClassVar[str]
    #: Primitive totals of the device, for utilisation shares (data-sheet values, see each board).
    #: True if the board is constructed from a user-supplied pin file.
    needs_pin_file: ClassVar[bool] = False

    def __init__(self, *, toolchain: str = "ISE") -> None:
        super().__init__(toolchain=toolchain)
        if self.family == "spartan3" and self.device.lower().endswith("an"):
            self.family = "spartan3a"

    @property
    def required_tools(self) -> list[str]:
        tools = list(super().required_tools)
        if self.toolchain == "ISE":
            tools.append("trce")
        return tools

    @property
    def command_templates(self) -> list[str]:
        templates = list(super().command_templates)
        if self.toolchain == "ISE":
            par = next(i for i, t in enumerate(templates) if 'invoke_tool("par")' in t)
            templates.insert(par + 1, _TRCE_COMMAND)
        return templates
