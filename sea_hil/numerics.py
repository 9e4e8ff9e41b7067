"""The two numerical routines every run needs at start-up: a matrix exponential and Brent's root.

Every ``sea-hil run`` discretises the plant and the closed loop (``expm``) and checks which holds
can be released within P_max (Brent's method).  SciPy has both, but importing ``scipy.linalg``
and ``scipy.optimize`` takes ~0.25 s, about 7 % of a whole 60 s lockstep run; these ~80 lines
take nothing to import.  SciPy stays the oracle (a test dependency only):
``tests/test_numerics.py`` checks both against ``scipy.linalg.expm`` and
``scipy.optimize.brentq`` on the rig's own matrices and functions, and on random ones.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

#: Taylor terms after scaling to ||A||_1 <= 1/2: the remainder 0.5^19 / 19! is < 1e-22 (relative)
_TAYLOR_TERMS = 18


def expm(a: np.ndarray) -> np.ndarray:
    """``exp(a)`` of a real square matrix: scaling and squaring of a Taylor polynomial.

    ``a`` is scaled by ``2^-s`` to a 1-norm of at most 1/2, the series summed to machine precision
    (Horner form), and the result squared ``s`` times.  For the well-conditioned matrices of a
    discretised SEA (norms of order 1 after multiplying by the step) this agrees with
    ``scipy.linalg.expm`` to a few ulps.
    """
    a = np.asarray(a, dtype=float)
    if a.ndim != 2 or a.shape[0] != a.shape[1]:
        raise ValueError(f"expm needs a square matrix, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError("expm needs a finite matrix")
    norm = float(np.abs(a).sum(axis=0).max()) if a.size else 0.0
    s = max(0, math.ceil(math.log2(norm / 0.5))) if norm > 0.5 else 0
    x = a * 2.0 ** -s
    eye = np.eye(a.shape[0])
    result = eye + x / _TAYLOR_TERMS
    for k in range(_TAYLOR_TERMS - 1, 0, -1):  # Horner: I + x/1 (I + x/2 (I + ... (I + x/N)))
        result = eye + (x @ result) / k
    for _ in range(s):
        result = result @ result
    return result


def brentq(f: Callable[[float], float], a: float, b: float, *, xtol: float = 2e-12,
           rtol: float = 8.881784197001252e-16, maxiter: int = 100) -> float:
    """A root of ``f`` in ``[a, b]`` (``f(a)`` and ``f(b)`` of opposite signs), Brent's method.

    Brent (1973), "Algorithms for Minimization without Derivatives", ch. 4: inverse quadratic
    interpolation and secant steps, falling back to bisection, so it converges whenever bisection
    would.  Stops when the bracket is narrower than ``xtol + rtol * |x|`` (SciPy's ``brentq``
    convention and defaults).  ``ValueError`` if the signs do not bracket a root or ``maxiter`` is reached.
    """
    fa, fb = f(a), f(b)
    if fa == 0.0:
        return a
    if fb == 0.0:
        return b
    if (fa > 0.0) == (fb > 0.0):
        raise ValueError(f"f({a!r}) = {fa!r} and f({b!r}) = {fb!r} do not bracket a root")
    c, fc = a, fa
    d = e = b - a
    for _ in range(maxiter):
        if (fb > 0.0) == (fc > 0.0):  # keep the root between b and c
            c, fc = a, fa
            d = e = b - a
        if abs(fc) < abs(fb):  # b is the best estimate so far
            a, b, c = b, c, b
            fa, fb, fc = fb, fc, fb
        tol = 0.5 * (xtol + rtol * abs(b))
        m = 0.5 * (c - b)
        if abs(m) <= tol or fb == 0.0:
            return b
        if abs(e) >= tol and abs(fa) > abs(fb):  # interpolate
            s = fb / fa
            if a == c:  # secant
                p, q = 2.0 * m * s, 1.0 - s
            else:  # inverse quadratic
                qa, r = fa / fc, fb / fc
                p = s * (2.0 * m * qa * (qa - r) - (b - a) * (r - 1.0))
                q = (qa - 1.0) * (r - 1.0) * (s - 1.0)
            if p > 0.0:
                q = -q
            else:
                p = -p
            if 2.0 * p < min(3.0 * m * q - abs(tol * q), abs(e * q)):
                e, d = d, p / q
            else:  # the interpolation would leave the bracket or converge too slowly
                d = e = m
        else:
            d = e = m
        a, fa = b, fb
        b += d if abs(d) > tol else math.copysign(tol, m)
        fb = f(b)
    raise ValueError(f"no root within {maxiter} iterations in [{a!r}, {b!r}]")
