"""Back end: Verilog, synthesis, timing estimate and resource report."""

from .devices import DEVICES, FAMILIES, Capacity, DelayParam, DelayTable, Device, delay_table, device, speed_grades
from .synth import Cell, Net, Netlist, SynthesisError, resources, synthesize
from .timing import Advice, Step, StepKind, TimingPath, TimingReport, advise, analyze, histogram_png, histogram_text

__all__ = [
    "DEVICES",
    "FAMILIES",
    "Advice",
    "Capacity",
    "Cell",
    "DelayParam",
    "DelayTable",
    "Device",
    "Net",
    "Netlist",
    "Step",
    "StepKind",
    "SynthesisError",
    "TimingPath",
    "TimingReport",
    "advise",
    "analyze",
    "delay_table",
    "device",
    "histogram_png",
    "histogram_text",
    "resources",
    "speed_grades",
    "synthesize",
]
