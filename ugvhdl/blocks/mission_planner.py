"""The waypoint mission planner of figure 13, with the squared distance of equation 6.1.

The waypoint index is the block's state register. Each sample the planner outputs the current waypoint and,
if the truck is closer than ``threshold`` (``dx² + dy² < threshold²``, no square root), moves to the next
one; at the last waypoint it holds it and sets ``arrived``. The index register starts at 0, the first
waypoint: in hardware the index is read before it is updated within the same sample, so the thesis' "-1"
start value (chapter 6.4) is not needed.
"""

from __future__ import annotations

import numpy as np
from amaranth.hdl import Array, Const, Signal

from ..errors import DesignError, DesignErrors
from ..fixed import Fixed, FixedValue, FormatError, add, compare, mul, quantize_constant, sub
from ..spec.schema import FormatRef, Number
from ._base import Block, const_raw, register


class MissionPlanner(Block):
    TYPE = "mission_planner"
    INPUTS = ("x", "y")
    OUTPUTS = ("x_sp", "y_sp", "index", "arrived")
    STATE = ("index", "arrived")
    PARAMS = {"format": FormatRef(), "threshold": Number(positive=True, maximum=1e6)}
    INPUT_FORMAT_PARAM = "format"

    def infer(self, in_formats):
        from ..fixed import Format

        self.in_formats = dict(in_formats)
        fmt = self.p["format"]
        errors = []
        self.wx, self.wy = [], []
        for k, (x, y) in enumerate(self.mission.waypoints):
            for axis, v, dest in (("x", x, self.wx), ("y", y, self.wy)):
                try:
                    dest.append(quantize_constant(v, fmt)[0])
                except FormatError:
                    errors.append(
                        DesignError(
                            f"waypoint {k} of mission '{self.mission.name}' has {axis} = {v:g}, which does not fit "
                            f"the planner's format {self.design.format_name(fmt)} ({fmt}: "
                            f"{fmt.min_real:g} to {fmt.max_real:g}).",
                            self.mission.waypoint_loc(k, axis),
                        )
                    )
        if errors:
            raise DesignErrors(errors)
        self.n = len(self.wx)
        self.diff_fmt = fmt.sub_result(fmt)
        self.sq_fmt = self.diff_fmt.mul_result(self.diff_fmt)
        self.d2_fmt = self.sq_fmt.add_result(self.sq_fmt)
        self.thr2 = self.constant(
            "threshold²", self.p["threshold"] ** 2, self.d2_fmt, "threshold", zero_means="no waypoint is ever reached"
        )
        ibits = max(1, (self.n - 1).bit_length())
        self.index_fmt = Format(False, ibits, 0)
        self.out_formats = {"x_sp": fmt, "y_sp": fmt, "index": self.index_fmt, "arrived": Format(False, 1, 0)}
        self.state_formats = {"index": self.index_fmt, "arrived": Format(False, 1, 0)}
        return self.out_formats

    @property
    def latency(self) -> int:
        return 1

    # float ------------------------------------------------------------------------------------------------

    def float_state(self, n):
        return {"index": np.zeros(n, dtype=np.int64), "arrived": np.zeros(n, dtype=np.int64)}

    def _advance(self, near, index, arrived):
        last = index == self.n - 1
        new_index = np.where(near & ~last, index + 1, index)
        new_arrived = np.where(near & last, 1, arrived)
        return new_index, new_arrived

    def float_step(self, ins, state):
        wx = np.asarray(self.mission.x, dtype=float)[state["index"]]
        wy = np.asarray(self.mission.y, dtype=float)[state["index"]]
        d2 = (wx - ins["x"]) ** 2 + (wy - ins["y"]) ** 2
        near = d2 < self.p["threshold"] ** 2
        index, arrived = self._advance(near, state["index"], state["arrived"])
        outs = {"x_sp": wx, "y_sp": wy, "index": state["index"], "arrived": state["arrived"]}
        return outs, {"index": index, "arrived": arrived}

    # bit-true ---------------------------------------------------------------------------------------------

    def fixed_state(self, n):
        return self.float_state(n)

    def fixed_step(self, ins, state, events):
        fmt = self.p["format"]
        wx = np.asarray(self.wx, dtype=np.int64)[state["index"]]
        wy = np.asarray(self.wy, dtype=np.int64)[state["index"]]
        dx, df = sub(wx, fmt, ins["x"], fmt)
        dy, _ = sub(wy, fmt, ins["y"], fmt)
        sx, sf = mul(dx, df, dx, df)
        sy, _ = mul(dy, df, dy, df)
        d2, d2f = add(sx, sf, sy, sf)
        near = np.asarray(compare("<", d2, d2f, self.thr2, self.d2_fmt))
        index, arrived = self._advance(near, state["index"], state["arrived"])
        outs = {"x_sp": wx, "y_sp": wy, "index": state["index"], "arrived": state["arrived"]}
        return outs, {"index": index, "arrived": arrived}

    # hardware ---------------------------------------------------------------------------------------------

    def elaborate(self, m, ins, valid):
        fmt = self.p["format"]
        index = Signal(self.index_fmt.width, name="index")
        arrived = Signal(name="arrived")
        # The ROM fills the index range with the last waypoint (the index never gets there; a full case).
        pad = 2**self.index_fmt.width - self.n
        rom_x = Array(Const(v, fmt.width) for v in self.wx + self.wx[-1:] * pad)
        rom_y = Array(Const(v, fmt.width) for v in self.wy + self.wy[-1:] * pad)
        # Stage 1: read the waypoint of the current index (these are also the block's outputs).
        x_sp = Signal(Fixed(fmt), name="x_sp")
        y_sp = Signal(Fixed(fmt), name="y_sp")
        m.d.sync += [x_sp.as_value().eq(rom_x[index]), y_sp.as_value().eq(rom_y[index])]
        index_out = Signal.like(index, name="index_out")
        arrived_out = Signal(name="arrived_out")
        m.d.sync += [index_out.eq(index), arrived_out.eq(arrived)]
        x1, y1 = register(m, ins["x"], "x1"), register(m, ins["y"], "y1")
        v1 = Signal(name="valid1")
        m.d.sync += v1.eq(valid)
        # Stage 2: differences; stage 3: squares; then the sum, the comparison and the index update.
        dx = register(m, x_sp - x1, "dx")
        dy = register(m, y_sp - y1, "dy")
        sx = register(m, dx * dx, "dx2")
        sy = register(m, dy * dy, "dy2")
        v2, v3 = Signal(name="valid2"), Signal(name="valid3")
        m.d.sync += [v2.eq(v1), v3.eq(v2)]
        near = (sx + sy) < const_raw(self.d2_fmt, self.thr2)
        with m.If(v3 & near):
            with m.If(index == self.n - 1):
                m.d.sync += arrived.eq(1)
            with m.Else():
                m.d.sync += index.eq(index + 1)
        outs = {
            "x_sp": x_sp,
            "y_sp": y_sp,
            "index": FixedValue(self.index_fmt, index_out),
            "arrived": FixedValue(self.out_formats["arrived"], arrived_out),
        }
        return outs, {"index": index, "arrived": arrived}

    @property
    def update_delay(self) -> int:
        return 4  # waypoint read, differences, squares, then the comparison updates the index
