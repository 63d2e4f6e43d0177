"""The waypoint mission planner of figure 13, with the squared distance of equation 6.1.

The waypoint index is the block's state register. Each sample the planner outputs the current waypoint (and
the one before it, where the segment it is on starts: a path follower's input) and,
if the truck is closer than ``threshold`` (``dx² + dy² < threshold²``, no square root), moves to the next
one; at the last waypoint it holds it and sets ``arrived``. The index register starts at 0, the first
waypoint: the index is read at the start of the sample and updated at its end, so the thesis' "-1" start
value (chapter 6.4) is not needed. The waypoints are a ROM, in the float model the mission's own values. The
segment to the first waypoint starts where the plant's ``initial`` pose puts the truck (the planned start;
a Monte Carlo run that moves the start still follows the planned segment).

Built for the autopilot top (``reenter``), the planner can rejoin its mission where the truck is, as rover
autopilots do on entering AUTO: the re-entry (:attr:`REENTER_KEEPS`) keeps the index and ``arrived`` and puts
``fresh`` back to 1, so the first sample after it takes the truck's position (the inputs ``x``, ``y``) as the
start of the current segment (``x_start``, ``y_start``, used while ``rejoined``) until the next waypoint is
reached. ``fresh`` starts at 1, so the first AUTO after power-on starts where the truck is too.

In a design with ``vehicle:`` (:attr:`~ugvhdl.spec.Design.runtime_missions`) the tables are the columns of one
block RAM of ``max_waypoints`` words (:data:`RAM`), the compiled mission its power-on contents, which the link
replaces at run time (``rtl.mission``); the index is as wide as ``max_waypoints`` needs, and the mission's
end is the RAM's ``last`` column instead of a comparison with its length. The models read the same tables, so
the compiled mission gives the same integers; the hardware reads the RAM a cycle after the index.
"""

from __future__ import annotations

from ..errors import DesignError, DesignErrors
from ..fixed import FormatError, Rounding, quantize_constant
from ..ops import select
from ..spec.schema import FormatRef, Number
from ._base import Block

#: The planner's waypoint RAM (a design with ``vehicle:``): its columns, in this order, are ``x_sp``, ``y_sp``,
#: ``x_from``, ``y_from`` (each in the planner's format) and ``last`` (1 bit, set at the mission's last waypoint).
RAM = "waypoints"
RAM_COLUMNS = ("x_sp", "y_sp", "x_from", "y_from", "last")


class MissionPlanner(Block):
    TYPE = "mission_planner"
    INPUTS = ("x", "y")
    OUTPUTS = ("x_sp", "y_sp", "index", "arrived", "x_from", "y_from")
    PARAMS = {"format": FormatRef(), "threshold": Number(positive=True, maximum=1e6)}
    INPUT_FORMAT_PARAM = "format"
    ROLE = "planner"
    BUDGET_ROUNDING = Rounding.ROUND  # waypoints are quantised to nearest
    REENTER_KEEPS = ("index", "arrived")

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
        runtime = self.design.runtime_missions
        if runtime and len(self.wx) > self.design.max_waypoints:
            errors.append(
                DesignError(
                    f"mission '{self.mission.name}' has {len(self.wx)} waypoints, more than the planner's RAM "
                    f"holds (max_waypoints: {self.design.max_waypoints}).",
                    self.mission.loc,
                )
            )
        if errors:
            raise DesignErrors(errors)
        self.n = len(self.wx)
        self.start = self._start(fmt)
        self.diff_fmt = fmt.sub_result(fmt)
        self.sq_fmt = self.diff_fmt.mul_result(self.diff_fmt)
        self.d2_fmt = self.sq_fmt.add_result(self.sq_fmt)
        self.thr2 = self.constant(
            "threshold²", self.p["threshold"] ** 2, self.d2_fmt, "threshold", zero_means="no waypoint is ever reached"
        )
        ibits = max(1, ((self.design.max_waypoints if runtime else self.n) - 1).bit_length())
        self.index_fmt = Format(False, ibits, 0)
        self.out_formats = {
            "x_sp": fmt,
            "y_sp": fmt,
            "index": self.index_fmt,
            "arrived": Format(False, 1, 0),
            "x_from": fmt,
            "y_from": fmt,
        }
        return self.out_formats

    def _start(self, fmt):
        """The planned start position (the plant's initial x, y) in ``fmt``, raw and real; saturated into the
        format when the truck starts outside it (``check`` warns about that start already)."""
        raw, real = [], []
        for axis in ("x", "y"):
            v = float(self.design.plant.initial.get(axis, 0.0))
            v = min(max(v, fmt.min_real), fmt.max_real)
            raw.append(quantize_constant(v, fmt)[0])
            real.append(v)
        return tuple(raw), tuple(real)

    def build(self, dp, ins):
        fmt, bit = self.p["format"], self.out_formats["arrived"]
        index = dp.state("index", self.index_fmt, discrete=True)
        arrived = dp.state("arrived", bit, discrete=True)
        ram = RAM if self.design.runtime_missions else ""
        x_sp = dp.rom(self.wx, self.mission.x, index, fmt, name="x_sp", ram=ram)
        y_sp = dp.rom(self.wy, self.mission.y, index, fmt, name="y_sp", ram=ram)
        (sx, sy), (rx, ry) = self.start
        x_from = dp.rom([sx, *self.wx[:-1]], [rx, *self.mission.x[:-1]], index, fmt, name="x_from", ram=ram)
        y_from = dp.rom([sy, *self.wy[:-1]], [ry, *self.mission.y[:-1]], index, fmt, name="y_from", ram=ram)
        dx, dy = (x_sp - ins["x"]).named("dx"), (y_sp - ins["y"]).named("dy")
        if self.reenter:
            x_from, y_from, rejoin = self._rejoin(dp, ins, x_from, y_from)
        d2 = ((dx * dx).named("dx2") + (dy * dy).named("dy2")).named("d2")
        thr2 = self.const(dp, "threshold²").named("threshold2")
        near = (d2 < thr2).named("near")
        if ram:  # the loaded mission's last waypoint is a column of the RAM: its length is the loaded one's
            flags = [0] * (self.n - 1) + [1]
            last = dp.rom(flags, [float(f) for f in flags], index, bit, name="last", ram=ram)
        else:
            last = (index == dp.const(self.n - 1, self.index_fmt)).named("last")
        one = dp.const(1, self.index_fmt)
        advance = near & ~last
        dp.update("index", select(advance, (index + one).resize(self.index_fmt), index).named("index_next"))
        if self.reenter:
            rejoin(advance)
        dp.update("arrived", select(near & last, dp.const(1, bit), arrived).named("arrived_next"))
        outs = {"x_sp": x_sp, "y_sp": y_sp, "index": index, "arrived": arrived, "x_from": x_from, "y_from": y_from}
        for port, v in outs.items():
            dp.output(port, v)

    def _rejoin(self, dp, ins, x_from, y_from):
        """The segment start of a planner that can re-enter: the truck's position in the sample after a
        re-entry, held while on that segment; the planned one (``x_from``, ``y_from``) once past it."""
        fmt, bit = self.p["format"], self.out_formats["arrived"]
        fresh = dp.state("fresh", bit, init=1, discrete=True)
        rejoined = dp.state("rejoined", bit, discrete=True)
        xs, ys = dp.state("x_start", fmt), dp.state("y_start", fmt)
        xs_next = select(fresh, ins["x"], xs).named("x_start_next")
        ys_next = select(fresh, ins["y"], ys).named("y_start_next")
        on = (fresh | rejoined).named("on_start")
        seg_x = select(on, xs_next, x_from).named("x_from_start")
        seg_y = select(on, ys_next, y_from).named("y_from_start")

        def update(advance):
            dp.update("fresh", dp.const(0, bit))
            dp.update("rejoined", select(advance, dp.const(0, bit), on).named("rejoined_next"))
            dp.update("x_start", xs_next)
            dp.update("y_start", ys_next)

        return seg_x, seg_y, update
