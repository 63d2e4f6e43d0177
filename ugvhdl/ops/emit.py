"""The hardware interpreter: a scheduled datapath as Amaranth logic with its pipeline registers.

Every op becomes the :class:`~ugvhdl.fixed.FixedValue` expression of its kind, in the cycle the schedule gives
it. A value read in a later cycle goes through one register named after the op (``p_term``), loaded in the
op's cycle and held for the rest of the sample: the controller has one sample in flight at a time (the next
``start`` comes after ``done``), so a value never needs a chain of registers to travel with its sample, and a
block's inputs (the upstream blocks' held output registers, the latched gateways) hold for the whole sample
too. The enable is the flip-flop's own clock-enable pin. A state register is read directly as long as it
holds the old value (up to its update cycle); the register of a state's next value is the state register.
Outputs end in registers named after their ports. An output that is a state register (a delay line's end) is,
given the controller's ``begin`` strobe, loaded from that state before the sample starts and held through it:
a block in a feedback loop reads it before the state's own update, one after it still reads the old value.

In multicycle mode (``Schedule.multicycle``, the Xilinx builds) a value read in a later cycle is read
combinationally unless the schedule holds it (``Schedule.held``): its sources hold, so it does, and the timing
sign-off gives the path the cycles between its registers' loads. Every held register (pipeline, output, state)
then names the sample cycle at whose end it loads, ``ugvhdl_cycle`` (the block's cycle plus ``origin``, the
controller's sample cycle of the block's cycle 0), for the multicycle timing estimate and the UCF.

Every register made here carries its owner as netlist attributes (``(* ugvhdl_block = "bearing" *)``, with
``ugvhdl_role`` and ``ugvhdl_op``), so the build maps a timing path back to its design block from the
synthesised netlist instead of guessing it from the register's name.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from amaranth.hdl import Array, Cat, Const, Module, Mux, Signal, Value, signed, unsigned
from amaranth.lib.memory import Memory

from ..fixed import Fixed, FixedValue, Format, select
from ..fixed.hdl import add_or_sub, negate_if
from .graph import BIT, Datapath, Op
from .join import CONTROLLER
from .schedule import Schedule, is_addsub, is_bits, is_ram, negated_arm

__all__ = ["CYCLE_ATTR", "RamPort", "combinational", "emit", "ram_columns"]

#: The wire attribute of a held register: the controller's sample cycle at whose end it loads (cycle 0 is the
#: ``start`` cycle, see ``rtl.controller``); ``back.synth`` carries it to the timing estimate.
CYCLE_ATTR = "ugvhdl_cycle"

#: Ops that are a name for an existing value (no logic of their own).
_WIRES = frozenset({"input", "const", "state", "shift", "ideal", "rom"})


def ram_columns(dp: Datapath) -> dict[str, list[Op]]:
    """The tables of each block RAM of ``dp`` (``Datapath.rom(ram=...)``), by RAM name, in op order: the
    columns of one word, the first in its low bits."""
    out: dict[str, list[Op]] = {}
    for o in dp.live():
        if is_ram(o):
            out.setdefault(o.attrs["ram"], []).append(o)
    return out


class RamPort:
    """The outside of a datapath's block RAM (the planner's waypoints): a write port, a second read port and
    the bank the datapath reads.

    The RAM holds two banks of ``2**index_bits`` words; a word is its columns' raw values side by side (the
    first column in the low bits, :func:`ram_columns`). Bank 0 holds the tables at power-on, bank 1 zeros. The
    datapath reads word ``index`` of bank ``bank``; ``we`` writes ``data`` at ``addr`` (bank in the top bit);
    ``rdata`` is the word at ``raddr`` of the cycle before. Undriven, it is the ROM it was built from.
    """

    def __init__(self, columns: Sequence[Format], index_bits: int, name: str = "ram") -> None:
        self.columns = tuple(columns)
        self.index_bits = index_bits
        self.width = sum(f.width for f in self.columns)
        self.we = Signal(name=f"{name}_we")
        self.addr = Signal(index_bits + 1, name=f"{name}_addr")
        self.data = Signal(self.width, name=f"{name}_data")
        self.raddr = Signal(index_bits + 1, name=f"{name}_raddr")
        self.rdata = Signal(self.width, name=f"{name}_rdata")
        self.bank = Signal(name=f"{name}_bank")

    def pack(self, raws: Sequence[int]) -> int:
        """One word from its columns' raw values (two's complement in each column's width)."""
        word, pos = 0, 0
        for f, r in zip(self.columns, raws, strict=True):
            word |= (int(r) & ((1 << f.width) - 1)) << pos
            pos += f.width
        return word


def _const(fmt: Format, raw: int) -> FixedValue:
    return FixedValue(fmt, Const(raw, signed(fmt.width) if fmt.signed else unsigned(fmt.width)))


def _signed_width(fmt: Format) -> int:
    """Bits of a signed operand that holds every raw value of ``fmt``."""
    return fmt.width if fmt.signed else fmt.width + 1


def _sign_test(x: FixedValue, op: str) -> FixedValue:
    """``x < 0`` or ``x >= 0`` as the sign bit (a wire), not as a comparator: yosys builds a carry chain for
    the comparison and does not reduce it to the bit the scheduler counts on."""
    if not x.format.signed:
        return FixedValue(BIT, Const(int(op == ">="), 1))
    sign = x.raw[-1]
    return FixedValue(BIT, sign if op == "<" else ~sign)


class _Emitter:
    def __init__(
        self,
        m: Module,
        dp: Datapath,
        sched: Schedule,
        ins: Mapping[str, FixedValue],
        valid: Value,
        enable: Value | None = None,
        begin: Value | None = None,
        origin: int | None = None,
        clear: Value | None = None,
        keep: frozenset[str] = frozenset(),
        rams: Mapping[str, RamPort] | None = None,
    ):
        self.m, self.dp, self.sched = m, dp, sched
        self.rams = dict(rams or {})
        self._ram_words: dict[str, Signal] = {}
        self.clear, self.keep = clear, keep
        self.enable = enable
        self.begin = begin
        self.origin = origin
        self.ins = ins
        self.now: dict[int, FixedValue] = {}  # op -> its value in its own cycle
        self.held: dict[int, FixedValue] = {}  # op -> its register, loaded in its cycle
        self.states = {
            s.name: Signal(
                Fixed(s.fmt),
                name=s.name.replace(".", "__"),  # a joined controller's "block.register"
                init=s.init,
                attrs=self.owner("state", s.name, sched.update.get(s.name), s.read.attrs.get("block")),
            )
            for s in dp.states.values()
        }
        #: Cycle -> the strobe that is high in it: ``valid`` in cycle 0, a chain of registers from there on,
        #: restarted by a serial loop's own "finished" strobe in the cycle its results are ready (so a loop of
        #: a hundred cycles costs no hundred flip-flops of strobe).
        self.valid: dict[int, Value] = {0: valid}
        self.loop_finished: dict[object, Signal] = {}
        for lp, t in sched.loops.items():
            done = Signal(name=f"{lp.names[0]}_finished", attrs=self.owner("valid", f"{lp.names[0]}_finished"))
            self.loop_finished[lp] = done
            self.valid.setdefault(t.done, done)
        self.rewired: dict[tuple[int, int], FixedValue] = {}
        #: A shared unit (``Schedule.shared``) -> its product, whose operand registers are connected last.
        self.units: dict[tuple[str, int], Signal] = {}
        self._operands: dict[tuple[str, int], tuple[Signal, Signal, list[Op]]] = {}
        self._bound: dict[int, Signal] = {}  # a register of several unit results, by its owner
        self._state_of_next = {s.next.index: s.name for s in dp.states.values() if s.next is not None}

    def owner(self, role: str, op: str, cycle: int | None = None, block: str | None = None) -> dict[str, str]:
        """The attributes that name a register's owner in the netlist: block, role and op (or port); and for a
        held register (loaded once per sample at the end of its block's cycle ``cycle``) the sample cycle of
        that load, ``ugvhdl_cycle``, counted from the controller's ``start`` cycle (where ``origin`` is known).
        ``block``: the op's own block in a joined controller (``ops.join``), else the datapath's owner."""
        block = block or self.dp.owner
        # The joined controller's own registers (its units, strobes, sample counters) belong to no block.
        attrs = {"ugvhdl_block": block} if block and block != CONTROLLER else {}
        attrs |= {"ugvhdl_role": role, "ugvhdl_op": op}
        if cycle is not None and self.origin is not None:
            attrs[CYCLE_ATTR] = str(self.origin + cycle)
        return attrs

    def valid_at(self, c: int) -> Value:
        """The strobe that is high in cycle ``c`` of the block's sample."""
        if c not in self.valid:
            base = max(k for k in self.valid if k < c)
            v = self.valid[base]
            for n in range(base + 1, c + 1):
                reg = Signal(name=f"valid{n}", attrs=self.owner("valid", f"valid{n}"))
                self.m.d.sync += reg.eq(v)
                self.valid[n] = v = reg
        return self.valid[c]

    def load_at(self, c: int) -> Value:
        """The load enable of the state and output registers written in cycle ``c``: the strobe, and the
        block's ``enable`` if it has one (a block at a lower rate: they hold on the samples it skips)."""
        v = self.valid_at(c)
        return v if self.enable is None else v & self.enable

    def at(self, o: Op, c: int) -> FixedValue:
        """The value of ``o`` as seen in cycle ``c`` (from its held register after its own cycle)."""
        if o.kind in ("const", "input"):
            return self.now[o.index]  # constants are wires; inputs hold for the whole sample
        k = c - self.sched.cycle[o.index]
        if k < 0:
            raise AssertionError(f"op {o} is read in cycle {c}, before it is computed")
        if k == 0:
            return self.now[o.index]
        if o.kind == "state" and c <= self.sched.update.get(o.attrs["state"], c):
            return self.now[o.index]  # the register still holds the old value
        if not self.sched.registered(o):
            return self.now[o.index]  # multicycle mode: its sources hold, so it does (see ops.schedule)
        if o.is_wiring:
            # Bits of another value (a shift, a slice, a sign extension): take them from that value's
            # register instead of registering a copy.
            key = (o.index, c)
            if key not in self.rewired:
                self.rewired[key] = self.apply(o, [self.at(a, c) for a in o.args[: 2 if o.kind == "compare" else 1]])
            return self.rewired[key]
        name = self._state_of_next.get(o.index)
        if name is not None and c > self.sched.update[name]:
            return self.states[name]  # the state register holds the next value
        if o.index not in self.held and o.index in self.sched.registers:
            reg = self.bound_register(self.sched.registers[o.index])
            self.held[o.index] = FixedValue(o.fmt, reg[: o.fmt.width])
        if o.index not in self.held:
            load = self.sched.cycle[o.index]
            reg = Signal(Fixed(o.fmt), name=o.name, attrs=self.owner("pipeline", o.name, load, o.attrs.get("block")))
            with self.m.If(self.valid_at(self.sched.cycle[o.index])):
                self.m.d.sync += reg.eq(self.now[o.index])
            self.held[o.index] = reg
        return self.held[o.index]

    def run(self) -> tuple[dict[str, FixedValue], dict[str, Signal]]:
        live = self.dp.live()
        cyc = self.sched.cycle
        # How often each value's expression is referenced in its own cycle: by each reader there, and once by
        # its first register if anything reads it later (in multicycle mode, a later reader without a register
        # references the expression itself).
        same: dict[int, int] = {}
        later: set[int] = set()

        crossing: set[int] = set()  # multicycle mode: read in a later cycle without a register

        def read(a: Op, c: int) -> None:
            if c > cyc[a.index] and self.sched.registered(a):
                later.add(a.index)
            else:
                same[a.index] = same.get(a.index, 0) + 1
                if c > cyc[a.index]:
                    crossing.add(a.index)

        for o in live:
            for a in o.args[:1] if o.kind == "ideal" else o.args:
                read(a, cyc[o.index])
                if self.sched.multicycle and o.kind == "resize" and not is_bits(o):
                    # A rounding or saturating resize refers to its argument more than once: a wire (in multicycle
                    # mode, where the argument may be a long chain; the pipelined Verilog stays as it was).
                    read(a, cyc[o.index])
        for o in self.dp.outputs.values():
            if o.kind != "const":
                read(o, self.sched.latency - 1)
        for st in self.dp.states.values():
            if st.next is not None:
                read(st.next, self.sched.update[st.name])
        uses = {i: same.get(i, 0) + (i in later) for i in cyc}
        for o in live:
            v = self.value(o)
            if (o.kind not in _WIRES and uses.get(o.index, 0) > 1) or (
                o.index in crossing and o.kind not in ("input", "const", "state", "rom")
            ):
                # A value referenced twice in its cycle gets a wire, so that it is built once (Amaranth
                # expressions are trees: chained, they would grow exponentially); one used once stays inside
                # its reader's expression (every wire costs Amaranth's simulator). A value that crosses a cycle
                # boundary without a register gets one too: where the pipelined schedule has a register, so that
                # a long multicycle chain is not one expression (a sign extension or a saturation would copy it
                # into each of its references).
                w = Signal(Fixed(o.fmt), name=o.name)
                self.m.d.comb += w.eq(v)
                v = w
            self.now[o.index] = v
        self.connect_units()
        m, sched = self.m, self.sched
        for s in self.dp.states.values():
            if s.next is None:
                continue
            c = sched.update[s.name]
            # The value first (outside the If: a register that ``at`` makes loads in its own cycle).
            v, enable = self.at(s.next, c), self.load_at(c)
            with m.If(enable):
                m.d.sync += self.states[s.name].eq(v)
        if self.clear is not None:  # last, so that it wins over an update in the same cycle
            with m.If(self.clear):
                for s in self.dp.states.values():
                    if s.name not in self.keep:
                        m.d.sync += self.states[s.name].eq(_const(s.fmt, s.init))
        outs: dict[str, FixedValue] = {}
        for port, o in self.dp.outputs.items():
            if o.kind == "const":
                outs[port] = self.now[o.index]
                continue
            if o.kind == "state" and self.begin is not None:
                outs[port] = self.latched(port, o)
                continue
            reg = Signal(Fixed(o.fmt), name=port, attrs=self.owner("output", port, sched.latency - 1))
            v, enable = self.at(o, sched.latency - 1), self.load_at(sched.latency - 1)
            with m.If(enable):
                m.d.sync += reg.eq(v)
            outs[port] = reg
        return outs, {k: v.as_value() for k, v in self.states.items()}

    def latched(self, port: str, o: Op) -> FixedValue:
        """An output that is a state register, loaded from it at ``begin`` (before the sample's first cycle,
        when every update of the previous sample is done): it holds the sample's value from its first cycle to
        its last, so a reader that starts before the block (in a feedback loop) sees it, and one that reads it
        after the state's update still sees the old value. Its reset value is the state's; at a lower rate
        (``enable``) 0, like every held output before the block's first sample (``begin`` is then high only
        before the block's own samples)."""
        st = self.dp.states[o.attrs["state"]]
        attrs = self.owner("output", port)
        if self.origin is not None:
            attrs[CYCLE_ATTR] = "0"  # loaded in the controller's start cycle, held for the sample
        reg = Signal(Fixed(o.fmt), name=port, init=st.init if self.enable is None else 0, attrs=attrs)
        with self.m.If(self.begin):
            self.m.d.sync += reg.eq(self.states[st.name])
        return reg

    def value(self, o: Op) -> FixedValue:
        c = self.sched.cycle[o.index]
        k = o.kind
        if k == "input":
            return self.ins[o.attrs["port"]]
        if k == "const":
            return _const(o.fmt, o.attrs["raw"])
        if k == "state":
            return self.states[o.attrs["state"]]
        if k == "loop":  # a serial loop's result: its carried register (ops.loop builds the loop)
            from .loop import loop_value

            return loop_value(self, o)
        if o.index in self.sched.shared:
            p = self.unit(self.sched.shared[o.index])
            return FixedValue(o.fmt, p[: o.fmt.width])
        if is_ram(o):
            return self._ram_read(o, c)
        return self.apply(o, [self.at(a, c) for a in (o.args[:1] if k == "ideal" else o.args)])

    def bound_register(self, owner: int) -> Signal:
        """The held register that the unit results bound to ``owner``'s share (``Schedule.registers``): loaded
        from the unit's product in each of their cycles, as wide as the widest. Its ``ugvhdl_cycle`` lists them
        all ("3,9"): a path from it counts from its last load before the path's end (``back.timing``)."""
        if owner not in self._bound:
            ops = sorted(
                (self.dp.ops[i] for i, k in self.sched.registers.items() if k == owner),
                key=lambda o: self.sched.cycle[o.index],
            )
            key = self.sched.shared[owner]
            p = self.unit(key)
            name = f"{key[0]}{key[1]}_{self.dp.ops[owner].name}"
            attrs = self.owner("pipeline", name)
            if self.origin is not None:
                attrs[CYCLE_ATTR] = ",".join(str(self.origin + self.sched.cycle[o.index]) for o in ops)
            reg = Signal(max(o.fmt.width for o in ops), name=name, attrs=attrs)
            load = self.valid_at(self.sched.cycle[ops[0].index])
            for o in ops[1:]:
                load = load | self.valid_at(self.sched.cycle[o.index])
            with self.m.If(load):
                self.m.d.sync += reg.eq(p[: len(reg)])
            self._bound[owner] = reg
        return self._bound[owner]

    def unit(self, key: tuple[str, int]) -> Signal:
        """The product of shared multiplier ``key``: its operand registers times each other, as wide as the
        widest product bound to it (its operands connected by :meth:`connect_units`)."""
        if key not in self.units:
            ops = [self.dp.ops[i] for i, k in self.sched.shared.items() if k == key]
            wa, wb = (max(_signed_width(o.args[j].fmt) for o in ops) for j in (0, 1))
            name = f"{key[0]}{key[1]}"
            a = Signal(signed(wa), name=f"{name}_a", attrs=self.owner("unit", f"{name}_a"))
            b = Signal(signed(wb), name=f"{name}_b", attrs=self.owner("unit", f"{name}_b"))
            p = Signal(signed(wa + wb), name=f"{name}_p")
            self.m.d.comb += p.eq(a * b)
            self.units[key] = p
            self._operands[key] = (a, b, ops)
        return self.units[key]

    def connect_units(self) -> None:
        """Each shared unit's operand registers: in the cycle before each of its ops, that op's arguments (from
        their registers), an AND-OR multiplexer of the strobes, which are one-hot within a sample."""
        for a, b, ops in self._operands.values():
            for reg, j in ((a, 0), (b, 1)):
                terms = []
                for o in ops:
                    c = self.sched.cycle[o.index] - 1
                    x = self.at(o.args[j], c)
                    raw = x.raw if x.format.signed else Cat(x.raw, Const(0, 1)).as_signed()
                    terms.append(Mux(self.valid_at(c), raw, 0))
                v = terms[0]
                for t in terms[1:]:
                    v = v | t
                self.m.d.sync += reg.eq(v)

    def apply(self, o: Op, args: list[FixedValue]) -> FixedValue:
        """The expression of ``o`` on the values of its arguments."""
        k = o.kind
        if k == "select":
            fused = self._one_chain(o, args)
            return select(args[0].raw, args[1], args[2]) if fused is None else fused
        if k == "rom":
            index = args[0]
            table = list(o.attrs["table"])
            # Padded to a power of two with the last entry: a full case statement.
            table += table[-1:] * (2**index.format.width - len(table))
            shape = signed(o.fmt.width) if o.fmt.signed else unsigned(o.fmt.width)
            word = Signal(Fixed(o.fmt), name=o.name)
            self.m.d.comb += word.as_value().eq(Array(Const(v, shape) for v in table)[index.raw])
            return word
        return _apply(o, args)

    def _ram_read(self, o: Op, c: int) -> FixedValue:
        """Column ``o`` of the word its RAM read with the index of the cycle before (``ops.schedule``)."""
        name = o.attrs["ram"]
        cols = ram_columns(self.dp)[name]
        if name not in self._ram_words:
            index = o.args[0]
            if any(x.args[0] is not index or self.sched.cycle[x.index] != c for x in cols):
                raise AssertionError(f"the columns of RAM '{name}' are read with different indices or cycles")
            bits = index.fmt.width
            port = self.rams.get(name) or RamPort([x.fmt for x in cols], bits, name)
            if port.index_bits != bits or port.columns != tuple(x.fmt for x in cols):
                raise ValueError(f"The port of RAM '{name}' does not fit its columns.")
            n = max(len(x.attrs["table"]) for x in cols)
            rows = [[x.attrs["table"][min(i, len(x.attrs["table"]) - 1)] for x in cols] for i in range(n)]
            init = [port.pack(r) for r in rows] + [0] * (2 * 2**bits - n)
            self.m.submodules[f"{self.dp.owner}_{name}"] = mem = Memory(
                shape=unsigned(port.width), depth=2 * 2**bits, init=init
            )
            wp, rp, dl = mem.write_port(), mem.read_port(), mem.read_port()
            self.m.d.comb += [wp.addr.eq(port.addr), wp.data.eq(port.data), wp.en.eq(port.we)]
            self.m.d.comb += [rp.addr.eq(Cat(self.at(index, c - 1).raw, port.bank)), dl.addr.eq(port.raddr)]
            self.m.d.comb += port.rdata.eq(dl.data)
            self._ram_words[name] = rp.data
        pos = sum(x.fmt.width for x in cols[: cols.index(o)])
        word = Signal(Fixed(o.fmt), name=o.name)
        self.m.d.comb += word.as_value().eq(self._ram_words[name][pos : pos + o.fmt.width])
        return word

    def _one_chain(self, o: Op, args: list[FixedValue]) -> FixedValue | None:
        """A select of a sum and a difference of the same operands as one adder-subtractor, a select of a
        value and its negation as one conditional negation (one carry chain with a LUT per bit, not two
        chains and a multiplexer), where the arms are computed in the select's own cycle (an arm from a
        register is only multiplexed); None for any other select."""
        c = self.sched.cycle[o.index]

        def mode(arm: int) -> Signal:
            # One wire for the mode bit: replicated over the word as an expression, Amaranth would copy the
            # expression for every bit.
            w = Signal(name=f"{o.name}_mode")
            self.m.d.comb += w.eq(args[0].raw if arm == 1 else ~args[0].raw)
            return w

        if is_addsub(o) and all(self.sched.cycle[x.index] == c for x in o.args[1:]):
            arm = 1 if o.args[1].kind == "sub" else 2
            minuend, subtrahend = o.args[arm].args
            a, b = self.at(minuend, c), self.at(subtrahend, c)
            if a.format.sub_result(b.format) != o.fmt:
                return None
            return add_or_sub(a, b, mode(arm))
        arm = negated_arm(o)
        if arm is not None and all(self.sched.cycle[x.index] == c for x in (o.args[arm], o.args[arm].args[0])):
            return negate_if(args[3 - arm], mode(arm))
        return None


def _apply(o: Op, args: list[FixedValue]) -> FixedValue:
    """The expression of ``o`` on the values of its arguments, but a select's and a ROM's (the emitter's)."""
    k = o.kind
    if k == "add":
        return args[0] + args[1]
    if k == "sub":
        return args[0] - args[1]
    if k == "mul":
        return args[0] * args[1]
    if k == "neg":
        return -args[0]
    if k == "shift":
        return args[0].shift(o.attrs["n"])
    if k in ("ideal",):
        return args[0]
    if k == "vshift":  # a barrel shifter; >> of a signed value shifts arithmetically (floor)
        return FixedValue(o.fmt, args[0].raw >> args[1].raw)
    if k == "resize":
        return args[0].resize(o.fmt, o.attrs["rounding"], o.attrs["overflow"])
    if k == "compare":
        b = o.args[1]
        if o.is_wiring:
            return _sign_test(args[0], o.attrs["op"])
        if b.kind == "const" and b.attrs["raw"] == 0 and o.attrs["op"] in ("==", "!="):
            # Not "x == 0": Verilator lints the "!x" it becomes.
            nonzero = args[0].raw.any()
            return FixedValue(BIT, ~nonzero if o.attrs["op"] == "==" else nonzero)
        return FixedValue(BIT, args[0]._compare(args[1], o.attrs["op"]))
    if k == "and":
        return FixedValue(BIT, args[0].raw & args[1].raw)
    if k == "or":
        return FixedValue(BIT, args[0].raw | args[1].raw)
    if k == "not":
        return FixedValue(BIT, ~args[0].raw)
    raise ValueError(f"The hardware has no rule for the op kind '{k}'.")


def combinational(dp: Datapath, ins: Mapping[str, FixedValue]) -> dict[str, FixedValue]:
    """The outputs of ``dp`` (no state, no loop, no ROM) as logic of ``ins`` without a register: a monitor that
    a formal check reads in any cycle (a design's assertion, ``ugvhdl.ir.assertions``)."""
    vals: dict[int, FixedValue] = {}
    for o in dp.ops:
        if o.kind == "input":
            v = ins[o.attrs["port"]]
        elif o.kind == "const":
            v = _const(o.fmt, o.attrs["raw"])
        elif o.kind == "select":
            v = select(vals[o.args[0].index].raw, vals[o.args[1].index], vals[o.args[2].index])
        elif o.kind in ("state", "loop", "rom"):
            raise ValueError(f"a combinational datapath has no '{o.kind}' op ({o.name}).")
        else:
            v = _apply(o, [vals[x.index] for x in (o.args[:1] if o.kind == "ideal" else o.args)])
        vals[o.index] = v
    return {name: vals[o.index] for name, o in dp.outputs.items()}


def emit(
    m: Module,
    dp: Datapath,
    sched: Schedule,
    ins: Mapping[str, FixedValue],
    valid: Value,
    ready: Signal | None = None,
    enable: Value | None = None,
    begin: Value | None = None,
    origin: int | None = None,
    clear: Value | None = None,
    keep: frozenset[str] = frozenset(),
    rams: Mapping[str, RamPort] | None = None,
) -> tuple[dict[str, FixedValue], dict[str, Signal]]:
    """Build ``dp`` into ``m``: the registered outputs and the state registers. ``valid`` is high in the
    cycle in which the inputs belong to a new sample; state registers load only then (delayed to their cycle).
    ``ready``, if given, is driven high in the cycle the outputs are there (``latency`` cycles after ``valid``).
    ``enable``, if given, is high in the samples the block computes in: the state and output registers load
    only then (the pipeline runs every sample, so that ``ready`` keeps time for the blocks behind it).
    ``begin``, if given, is high in the cycle before a sample's first: an output that is a state register is
    then loaded from it at ``begin`` and holds for the whole sample (valid from its first cycle on, whatever
    ``valid`` does), instead of ``latency`` cycles after ``valid``.
    ``origin``, if given, is the controller's sample cycle of the block's cycle 0: the held registers then carry
    their load cycle (``ugvhdl_cycle``) for the multicycle timing.
    ``clear``, if given, puts every state register but those named in ``keep`` back to its init value in a
    cycle where it is high (the autopilot's re-entry into AUTO, :attr:`ugvhdl.blocks.Block.REENTER_KEEPS`).
    ``rams`` are the outside ports of the datapath's block RAMs by name (:class:`RamPort`; a RAM without one
    keeps its power-on contents)."""
    em = _Emitter(m, dp, sched, ins, valid, enable, begin, origin, clear, keep, rams)
    outs, states = em.run()
    if ready is not None:
        m.d.comb += ready.eq(em.valid_at(sched.latency))
    return outs, states
