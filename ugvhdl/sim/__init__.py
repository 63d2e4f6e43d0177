"""Closed-loop co-simulation of a controller design with the truck, on interchangeable backends."""

from .backends import BACKENDS, Backend, FixedBackend, FloatBackend, SampleResult, get_backend
from .loop import MissionRun, run_mission, wrap_pi
from .output import Run, RunError, RunErrors, design_fingerprint, load_run, write_run

__all__ = [
    "BACKENDS",
    "Backend",
    "FixedBackend",
    "FloatBackend",
    "MissionRun",
    "Run",
    "RunError",
    "RunErrors",
    "SampleResult",
    "design_fingerprint",
    "get_backend",
    "load_run",
    "run_mission",
    "wrap_pi",
    "write_run",
]
