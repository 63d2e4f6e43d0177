"""The matrix exponential, written out because scipy is not a dependency.

The plant needs ``expm(A·dt)`` once per (parameters, sample period) to integrate its linear part exactly
under a zero-order hold. This is the scaling-and-squaring algorithm with the degree-13 Padé approximant
of Higham (2005), "The scaling and squaring method for the matrix exponential revisited", SIAM J. Matrix
Anal. Appl. 26(4): the matrix is scaled by 2**-s until its 1-norm is below θ13 ≈ 5.37, where the
[13/13] Padé approximant is accurate to double precision, and the result is squared s times.

Squaring multiplies the relative rounding error of every mode by about 2 per squaring: an exponent whose
eigenvalue is 0 (an integrator) or small next to a stiff one comes out of s squarings with an error near
2**s·u (u = 2**-53; 4e-12 at s = 15). :func:`expm_minus_identity` avoids that by carrying F = exp − I
through the squarings, F(2h) = F(h)·(F(h) + 2I), so that small and zero eigenvalues keep their relative
accuracy (the error grows about linearly in s instead); it is the variant for stiff matrices.
"""

from __future__ import annotations

import numpy as np

__all__ = ["expm", "expm_minus_identity", "squarings"]

# Coefficients b_0..b_13 of the [13/13] Padé approximant to exp (Higham 2005, Table 2.3 / eq. 2.3).
_B13 = (
    64764752532480000.0,
    32382376266240000.0,
    7771770303897600.0,
    1187353796428800.0,
    129060195264000.0,
    10559470521600.0,
    670442572800.0,
    33522128640.0,
    1323241920.0,
    40840800.0,
    960960.0,
    16380.0,
    182.0,
    1.0,
)
_THETA13 = 5.371920351148152


def _checked(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    if a.ndim != 2 or a.shape[0] != a.shape[1]:
        raise ValueError(f"The matrix exponential needs a square matrix, got shape {a.shape}.")
    if not np.isfinite(a).all():
        raise ValueError("The matrix exponential needs a matrix of finite numbers.")
    return a


def squarings(a: np.ndarray) -> int:
    """The number s of squarings Higham's algorithm takes for ``a``: the least s with ‖a / 2**s‖₁ ≤ θ13."""
    a = _checked(a)
    if a.shape[0] == 0:
        return 0
    norm1 = float(np.abs(a).sum(axis=0).max())
    return int(np.ceil(np.log2(norm1 / _THETA13))) if norm1 > _THETA13 else 0


def _pade13(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The odd and even parts U, V of the [13/13] Padé approximant: exp(a) ≈ (V − U)⁻¹(V + U)."""
    b = _B13
    ident = np.eye(a.shape[0])
    a2 = a @ a
    a4 = a2 @ a2
    a6 = a4 @ a2
    u = a @ (a6 @ (b[13] * a6 + b[11] * a4 + b[9] * a2) + b[7] * a6 + b[5] * a4 + b[3] * a2 + b[1] * ident)
    v = a6 @ (b[12] * a6 + b[10] * a4 + b[8] * a2) + b[6] * a6 + b[4] * a4 + b[2] * a2 + b[0] * ident
    return u, v


def _scaled_pade13(a: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """The [13/13] Padé terms U, V of ``a / 2**s`` and the squarings ``s`` that undo the scaling."""
    s = squarings(a)
    if s:
        a = a / 2.0**s
    u, v = _pade13(a)
    return u, v, s


def expm(a: np.ndarray) -> np.ndarray:
    """Return exp(a) for a real square matrix ``a`` (float64)."""
    a = _checked(a)
    if a.shape[0] == 0:
        return np.zeros((0, 0))
    u, v, s = _scaled_pade13(a)
    r = np.linalg.solve(v - u, v + u)
    for _ in range(s):
        r = r @ r
    return r


def expm_minus_identity(a: np.ndarray) -> np.ndarray:
    """Return exp(a) − I, squared in that form so that modes near 1 keep their accuracy (see the module doc).

    The Padé step gives F = (V − U)⁻¹(V + U) − I = 2·(V − U)⁻¹U without the cancellation of subtracting I,
    and exact zeros of the structure (a zero column or row of ``a``) stay exact zeros through the squarings.
    """
    a = _checked(a)
    if a.shape[0] == 0:
        return np.zeros((0, 0))
    u, v, s = _scaled_pade13(a)
    f = np.linalg.solve(v - u, 2.0 * u)
    for _ in range(s):
        f = f @ f + 2.0 * f
    return f
