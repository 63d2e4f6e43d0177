"""The RC truck of thesis chapter 4, advanced one controller sample at a time for a batch of trucks.

Model (eqs. 4.1–4.8, integrated as written: the motor runs free, nothing loads it, there is no drag)::

    di/dt = -(R/L)·i - ω/(Kv·L) + V_in/L          (4.3)
    dω/dt = (Kt/J)·i - (B/J)·ω                     (4.4, B is the viscous term the thesis calls Kv)
    dv/dt = Kt·i / (N·r·M)                         (4.5 → 4.1 → 4.2)
    dX/dt = v·cos α·cos ψ,  dY/dt = v·cos α·sin ψ,  dψ/dt = v·sin α / wheelbase   (4.6–4.8)

The controller's outputs V_in and α are held over each sample (zero-order hold), α clipped to
±steer_limit. :meth:`RCTruck.step` integrates a sample exactly: the linear part [i, ω, v, D] (D = ∫v dt)
with the held V_in through one precomputed matrix exponential, and — because with α held ψ is affine in
D — the pose in closed form on a circle of radius wheelbase/tan α. :meth:`RCTruck.step_rk4` integrates
the same ODEs with fine RK4 steps as an independent cross-check.

The matrix exponential is the plain scaling-and-squaring one while it needs at most eight squarings and passes
the guard (the reference design's transition, bit for bit). A stiff motor (L/R of microseconds) needs many
more, and plain squaring would lose 2**s rounding errors on the integrators; then exp − I is squared instead,
on a system rescaled by powers of two. The guard checks every result against exact properties of the model
(the integrators' structure, the motor's steady state); parameters and sample periods that float64 cannot
integrate to working accuracy (a motor resonance of ~1e14 rad/s) raise :class:`TruckModelError`, which
``check`` reports.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import lru_cache

import numpy as np

from .linalg import expm, expm_minus_identity, squarings
from .params import TruckParams
from .state import TruckState

__all__ = ["RCTruck", "TruckModelError"]

# Below this |half turn angle| the kinematics use the series of sin(x)/x (error < x**6/5040 ≈ 2e-16).
_SINC_SERIES_BELOW = 1e-2
# Up to this many squarings the plain algorithm is used: its error is about 2**s·u (≤ 3e-14 at s = 8), and it
# is the computation every recorded trace of the reference design (s = 5 at 0.1 s) was made with, bit for bit.
_PLAIN_SQUARINGS = 8
# Working accuracy of a transition, as measured by _steady_state_residual.
_TOLERANCE = 1e-9


class TruckModelError(ValueError):
    """Parameters and a sample period whose transition float64 cannot give to working accuracy."""


def _system_matrix(p: TruckParams) -> np.ndarray:
    """Continuous-time matrix of the augmented linear system [i, ω, v, D, V_in] (V_in constant)."""
    a = np.zeros((5, 5))
    a[0, 0] = -p.R / p.L
    a[0, 1] = -1.0 / (p.Kv * p.L)
    a[0, 4] = 1.0 / p.L
    a[1, 0] = p.Kt / p.J
    a[1, 1] = -p.B / p.J
    a[2, 0] = p.Kt / (p.N * p.r * p.M)
    a[3, 2] = 1.0
    return a


def _pow2(x: float) -> float:
    return 2.0 ** round(math.log2(x))


def _state_scales(p: TruckParams) -> np.ndarray:
    """Powers of two for [i, ω, v, D, V_in] that make the couplings of the rescaled system of similar size.

    ω is measured in units of σ with σ² ≈ (Kt/J)·(Kv·L), so that the motor's two cross terms (ω → i and
    i → ω) are of one size; v and D in units of γ ≈ Kt/(N·r·M), so that a large acceleration gain, which
    is no time constant, does not dominate the norm (and the number of squarings). Powers of two make the
    similarity transform exact.
    """
    sigma = _pow2(math.sqrt(p.Kt / p.J) * math.sqrt(p.Kv * p.L))
    gamma = _pow2(p.Kt / (p.N * p.r * p.M))
    return np.array([1.0, sigma, gamma, gamma, 1.0])


def _plain(p: TruckParams, dt: float) -> np.ndarray | None:
    """exp(A·dt) by the plain algorithm, or None where it is not accurate enough: more than
    _PLAIN_SQUARINGS squarings, or a result that fails :func:`_accuracy_problem`."""
    a = _system_matrix(p) * dt
    if squarings(a) > _PLAIN_SQUARINGS:
        return None
    phi = expm(a)
    return phi if _accuracy_problem(p, phi, dt) is None else None


def _stiff_safe(p: TruckParams, dt: float) -> np.ndarray:
    """exp(A·dt) for stiff or badly scaled parameters: :func:`expm_minus_identity` on the rescaled system."""
    d = _state_scales(p)
    f = expm_minus_identity(_system_matrix(p) * dt * d[None, :] / d[:, None])
    return f * d[:, None] / d[None, :] + np.eye(5)


def _steady_state_residual(p: TruckParams, phi: np.ndarray, dt: float) -> float:
    """How far Φ is from two exact properties, relative to the size of the terms.

    Held at its steady state i = V/(R + Kt/(B·Kv)), ω = Kt·i/B, the motor stays there, and the truck gains
    Kt·i/(N·r·M)·dt of speed and half that times dt of distance in a sample: a check of the motor block
    against the input column and the integrals that does not depend on how Φ was computed.
    """
    i_ss = 1.0 / (p.R + p.Kt / (p.B * p.Kv))
    x = np.array([i_ss, p.Kt * i_ss / p.B, 0.0, 0.0, 1.0])
    accel = p.Kt / (p.N * p.r * p.M) * i_ss
    want = np.array([x[0], x[1], accel * dt, accel * dt * dt / 2.0, 1.0])
    scale = np.abs(phi) @ np.abs(x)
    # The current passes near the stall current V/R before the back-EMF brings it down to i_ss (which can
    # be tiny next to it), so its rounding error is measured against V/R.
    scale[0] = max(scale[0], 1.0 / p.R)
    return float((np.abs(phi @ x - want) / scale).max())


def _accuracy_problem(p: TruckParams, phi: np.ndarray, dt: float) -> str | None:
    """What is wrong with Φ as the exact transition, or None: the guard on both algorithms."""
    if not np.isfinite(phi).all():
        return "it overflows"
    # Structure the exact solution has: v only feeds D, so column v of Φ is (0, 0, 1, dt, 0); the held
    # input stays constant. Squaring amplifies rounding here first (by 2**s), so this catches lost accuracy.
    expected = np.array([0.0, 0.0, 1.0, dt, 0.0])
    if not np.allclose(phi[:, 2], expected, rtol=1e-12, atol=1e-12) or not np.allclose(
        phi[4], [0, 0, 0, 0, 1], rtol=0, atol=1e-12
    ):
        return "the integrators of v and D drift"
    residual = _steady_state_residual(p, phi, dt)
    if not residual <= _TOLERANCE:
        return f"the steady state is off by {residual:.1e} of its size"
    return None


def _poles(p: TruckParams) -> str:
    tr = -p.R / p.L - p.B / p.J
    det = (p.R / p.L) * (p.B / p.J) + p.Kt / (p.J * p.Kv * p.L)
    disc = tr * tr / 4.0 - det
    if disc >= 0.0:
        return f"{tr / 2.0 - math.sqrt(disc):.3g} and {tr / 2.0 + math.sqrt(disc):.3g} /s"
    return f"{tr / 2.0:.3g} ± {math.sqrt(-disc):.3g}j /s"


@lru_cache(maxsize=64)
def _transition(p: TruckParams, dt: float) -> np.ndarray:
    """ZOH transition over one sample: rows i, ω, v, ΔD from columns i, ω, V_in (v enters exactly)."""
    phi = _plain(p, dt)
    if phi is None:
        phi = _stiff_safe(p, dt)
        problem = _accuracy_problem(p, phi, dt)
        if problem is not None:
            raise TruckModelError(
                f"The truck model cannot be integrated to working accuracy in float64 with these parameters at a "
                f"sample period of {dt:g} s ({problem}): its motor poles are {_poles(p)}; make the motor less "
                "stiff or the sample period shorter."
            )
    out = phi[:4][:, [0, 1, 4]].copy()
    out.setflags(write=False)
    return out


def _sinc(x: np.ndarray) -> np.ndarray:
    """sin(x)/x, with its series near 0 so that no division by a tiny number happens."""
    small = np.abs(x) < _SINC_SERIES_BELOW
    safe = np.where(small, 1.0, x)
    x2 = x * x
    return np.where(small, 1.0 - x2 / 6.0 * (1.0 - x2 / 20.0), np.sin(safe) / safe)


class RCTruck:
    """The truck model for one set of parameters and one sample period ``dt`` (s).

    ``params`` may also be a sequence of TruckParams, one per truck of the batch (uncertain trucks): every
    coefficient of :meth:`step` is then an array with one entry per truck, used in the same operations, so a
    truck of such a batch follows the path it would follow alone. One set (or a sequence of equal sets) keeps
    the scalar coefficients; :meth:`step_rk4` and the analysis methods need one set.
    """

    def __init__(self, params: TruckParams | Sequence[TruckParams], dt: float) -> None:
        batch: tuple[TruckParams, ...] | None = None
        if not isinstance(params, TruckParams) and isinstance(params, Sequence) and params:
            batch = tuple(params)
            if any(not isinstance(p, TruckParams) for p in batch):
                raise TypeError("RCTruck needs TruckParams, or a sequence of them (one per truck).")
            if all(p == batch[0] for p in batch):
                params, batch = batch[0], None
            else:
                params = batch[0]
        if not isinstance(params, TruckParams):
            raise TypeError(f"RCTruck needs TruckParams, got {type(params).__name__}.")
        dt_f = float(dt)
        if not np.isfinite(dt_f) or dt_f <= 0.0:
            raise ValueError(f"The sample period must be a positive number of seconds, got {dt!r}.")
        self.params = params
        self.batch = batch
        self.dt = dt_f
        self._phi = _transition(params, dt_f)
        self._rows = tuple(tuple(float(c) for c in row) for row in self._phi)
        self._inv_wb = 1.0 / params.wheelbase
        self._lim: float | np.ndarray = params.steer_limit
        if batch is not None:
            phis = np.stack([_transition(p, dt_f) for p in batch])  # (n, 4, 3)
            self._brows = tuple(tuple(phis[:, r, c].copy() for c in range(3)) for r in range(4))
            self._binv_wb = np.array([1.0 / p.wheelbase for p in batch])
            self._lim = np.array([p.steer_limit for p in batch])

    @property
    def transition(self) -> np.ndarray:
        """The read-only 4×3 ZOH matrix: rows i1, ω1, v1 − v0, ΔD − dt·v0; columns i0, ω0, V_in."""
        return self._phi

    def _held(self, value: np.ndarray | float, n: int, what: str) -> np.ndarray:
        arr = np.asarray(value, dtype=float)
        if arr.ndim == 0:
            arr = np.full(n, float(arr))
        elif arr.shape != (n,):
            raise ValueError(f"The held {what} must be a number or an array of {n} entries, not shape {arr.shape}.")
        if not np.isfinite(arr).all():
            raise ValueError(f"The held {what} must be finite, got {arr[~np.isfinite(arr)][0]!r}.")
        return arr

    def _inputs(self, state: TruckState, v_in: np.ndarray | float, steer: np.ndarray | float):
        if not isinstance(state, TruckState):
            raise TypeError(f"The truck state must be a TruckState, got {type(state).__name__}.")
        n = state.i.shape[0]
        if self.batch is not None and n != len(self.batch):
            raise ValueError(f"The truck model has parameters for {len(self.batch)} trucks, the state has {n}.")
        volts = self._held(v_in, n, "motor voltage")
        lim = self._lim
        alpha = np.clip(self._held(steer, n, "steering angle"), -lim, lim)
        return volts, alpha

    def step(self, state: TruckState, v_in: np.ndarray | float, steer: np.ndarray | float) -> TruckState:
        """Advance every truck by one sample with V_in and α held (α clipped to ±steer_limit), exactly."""
        if isinstance(state, TruckState) and state.i.shape[0] == 1 and self.batch is None:
            return self._step_one(state, v_in, steer)
        return self._step_many(state, v_in, steer)

    def _step_many(self, state: TruckState, v_in: np.ndarray | float, steer: np.ndarray | float) -> TruckState:
        volts, alpha = self._inputs(state, v_in, steer)
        rows, inv_wb = (self._rows, self._inv_wb) if self.batch is None else (self._brows, self._binv_wb)
        (a0, a1, a2), (b0, b1, b2), (c0, c1, c2), (d0, d1, d2) = rows
        i, w, v = state.i, state.omega, state.v
        i1 = a0 * i + a1 * w + a2 * volts
        w1 = b0 * i + b1 * w + b2 * volts
        v1 = v + (c0 * i + c1 * w + c2 * volts)
        dd = self.dt * v + (d0 * i + d1 * w + d2 * volts)
        # ψ(D) = ψ0 + D·k with k = sin α / wheelbase; X/Y advance along the chord of that arc:
        # ∫cos α·cos(ψ0 + k s) ds over [0, ΔD] = cos α · ΔD · sinc(kΔD/2) · cos(ψ0 + kΔD/2).
        half = (0.5 * inv_wb) * dd * np.sin(alpha)
        chord = np.cos(alpha) * dd * _sinc(half)
        mid = state.psi + half
        x1 = state.x + chord * np.cos(mid)
        y1 = state.y + chord * np.sin(mid)
        psi1 = state.psi + 2.0 * half
        return TruckState._trusted(i1, w1, v1, x1, y1, psi1, state.dist + dd)

    def _step_one(self, state: TruckState, v_in: np.ndarray | float, steer: np.ndarray | float) -> TruckState:
        """:meth:`step` for a single truck on Python floats: the same operations in the same order (so the
        same IEEE results, libm's sin/cos being numpy's), without numpy's per-call overhead, which dominates
        a closed loop with a fast controller backend."""
        volts = float(np.asarray(v_in, dtype=float).reshape(-1)[0])
        steer_f = float(np.asarray(steer, dtype=float).reshape(-1)[0])
        if not (math.isfinite(volts) and math.isfinite(steer_f)):
            return self._step_checked(state, v_in, steer)
        lim = self.params.steer_limit
        alpha = min(max(steer_f, -lim), lim)
        (a0, a1, a2), (b0, b1, b2), (c0, c1, c2), (d0, d1, d2) = self._rows
        i, w, v = float(state.i[0]), float(state.omega[0]), float(state.v[0])
        i1 = a0 * i + a1 * w + a2 * volts
        w1 = b0 * i + b1 * w + b2 * volts
        v1 = v + (c0 * i + c1 * w + c2 * volts)
        dd = self.dt * v + (d0 * i + d1 * w + d2 * volts)
        half = (0.5 * self._inv_wb) * dd * math.sin(alpha)
        if not math.isfinite(half):  # the state overflowed (an unstable loop): numpy gives inf/nan, math raises
            with np.errstate(all="ignore"):
                return self._step_many(state, v_in, steer)
        if abs(half) < _SINC_SERIES_BELOW:
            x2 = half * half
            sinc = 1.0 - x2 / 6.0 * (1.0 - x2 / 20.0)
        else:
            sinc = math.sin(half) / half
        chord = math.cos(alpha) * dd * sinc
        psi0 = float(state.psi[0])
        mid = psi0 + half
        x1 = float(state.x[0]) + chord * math.cos(mid)
        y1 = float(state.y[0]) + chord * math.sin(mid)
        psi1 = psi0 + 2.0 * half
        dist = float(state.dist[0]) + dd
        return TruckState._trusted(*(np.array([f]) for f in (i1, w1, v1, x1, y1, psi1, dist)))

    def _step_checked(self, state: TruckState, v_in, steer) -> TruckState:
        self._inputs(state, v_in, steer)  # raises the error for a non-finite input
        raise AssertionError("unreachable")  # pragma: no cover

    def step_rk4(
        self, state: TruckState, v_in: np.ndarray | float, steer: np.ndarray | float, substeps: int = 1000
    ) -> TruckState:
        """The same sample integrated with ``substeps`` classical RK4 steps of the ODEs (the cross-check)."""
        if self.batch is not None:
            raise TypeError("step_rk4() integrates one set of truck parameters, not a batch of them.")
        if isinstance(substeps, bool) or not isinstance(substeps, int | np.integer) or substeps < 1:
            raise ValueError(f"The number of RK4 substeps must be a positive integer, got {substeps!r}.")
        volts, alpha = self._inputs(state, v_in, steer)
        p = self.params
        a00, a01, a04 = -p.R / p.L, -1.0 / (p.Kv * p.L), 1.0 / p.L
        a10, a11 = p.Kt / p.J, -p.B / p.J
        a20 = p.Kt / (p.N * p.r * p.M)
        u = a04 * volts
        cos_a = np.cos(alpha)
        turn = np.sin(alpha) / p.wheelbase

        def f(s: np.ndarray) -> np.ndarray:
            i, w, v, psi = s[0], s[1], s[2], s[5]
            d = np.empty_like(s)
            d[0] = a00 * i + a01 * w + u  # 4.3
            d[1] = a10 * i + a11 * w  # 4.4
            d[2] = a20 * i  # 4.5, 4.1, 4.2
            d[3] = v * cos_a * np.cos(psi)  # 4.6
            d[4] = v * cos_a * np.sin(psi)  # 4.7
            d[5] = v * turn  # 4.8
            d[6] = v
            return d

        s = np.stack([state.i, state.omega, state.v, state.x, state.y, state.psi, state.dist])
        h = self.dt / int(substeps)
        for _ in range(int(substeps)):
            k1 = f(s)
            k2 = f(s + (0.5 * h) * k1)
            k3 = f(s + (0.5 * h) * k2)
            k4 = f(s + h * k3)
            s = s + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        return TruckState._trusted(*(s[k].copy() for k in range(7)))

    def settle_gain(self) -> float:
        """Steady forward acceleration per held volt (m/s² per V), once the motor has settled.

        At constant V the motor reaches i = V / (R + Kt/(B·Kv)) (eqs. 4.3/4.4 with d/dt = 0), and the
        free-running model then accelerates at Kt·i/(N·r·M) for ever (eqs. 4.1/4.2).
        """
        p = self.params
        return p.Kt / (p.N * p.r * p.M * (p.R + p.Kt / (p.B * p.Kv)))

    def time_constants(self) -> tuple[float, float]:
        """The motor's two time constants (s), fast first: −1/Re of the eigenvalues of eqs. 4.3/4.4."""
        p = self.params
        tr = -p.R / p.L - p.B / p.J
        det = (p.R / p.L) * (p.B / p.J) + p.Kt / (p.J * p.Kv * p.L)
        disc = tr * tr / 4.0 - det
        if disc >= 0.0:
            root = float(np.sqrt(disc))
            fast, slow = tr / 2.0 - root, tr / 2.0 + root
        else:
            fast = slow = tr / 2.0
        return -1.0 / fast, -1.0 / slow
