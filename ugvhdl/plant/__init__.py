"""The RC truck of the thesis (equations 4.1–4.8) in numpy, vectorised over a batch; no HDL in here."""

from .linalg import expm
from .params import PARAM_RANGE, REFERENCE_PARAMS, TruckParams, TruckParamsError
from .state import TruckState
from .truck import RCTruck, TruckModelError

__all__ = [
    "PARAM_RANGE",
    "REFERENCE_PARAMS",
    "RCTruck",
    "TruckModelError",
    "TruckParams",
    "TruckParamsError",
    "TruckState",
    "expm",
]
