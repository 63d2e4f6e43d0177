"""Fixed Kalman gains from the steady-state Riccati solution, computed when the design is checked.

The model is the one a position estimator by dead reckoning with periodic position fixes has, per axis: the
position is a random walk whose dead-reckoning error grows by a variance ``q = process²`` every sample, and a
fix with variance ``r = measurement²`` arrives every ``every`` samples. Between fixes the predicted variance grows
by ``q`` per sample; at a fix the gain is ``K = a / (a + r)`` with ``a`` the variance predicted for that sample,
and the variance after the fix is ``a·r / (a + r)``. In steady state the variance predicted for a fix repeats,
``a = a·r / (a + r) + every·q``, whose positive root is

    a = (N·q + sqrt((N·q)² + 4·N·q·r)) / 2,   N = every,

the steady-state solution of the Riccati recursion of this periodic system. A filter with this fixed gain is
the optimal (time-varying) Kalman filter once the transient has died out, without a division in the hardware.
"""

from __future__ import annotations

import math

__all__ = ["steady_state_gain"]


def steady_state_gain(process: float, measurement: float, every: int = 1) -> float:
    """The steady-state Kalman gain of a fix with noise σ ``measurement`` every ``every`` samples for a random
    walk of σ ``process`` per sample (both standard deviations, in the same unit)."""
    if process < 0 or measurement <= 0 or every < 1:
        raise ValueError("The noise levels must be positive (the process noise may be 0) and every at least 1.")
    nq, r = every * process * process, measurement * measurement
    a = (nq + math.sqrt(nq * nq + 4.0 * nq * r)) / 2.0
    return a / (a + r)
