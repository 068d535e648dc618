"""The two numerical tools every layer needs, written here so that importing a layer does
not load ``scipy.integrate`` or ``scipy.optimize`` (each most of a second of start-up, for
a few lines of arithmetic): trapezoidal integrals of sampled data, and a bracketing root
finder for the DEA's force balance."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray


def trapezoid(y: ArrayLike, x: ArrayLike) -> float:
    """∫ y dx over the samples by the trapezoidal rule (the unit of y times that of x)."""
    ys, xs = np.asarray(y, dtype=float), np.asarray(x, dtype=float)
    if ys.size < 2:
        return 0.0
    return float(np.sum(np.diff(xs) * (ys[1:] + ys[:-1])) / 2.0)


def cumulative_trapezoid(y: ArrayLike, x: ArrayLike) -> NDArray[np.float64]:
    """The running trapezoidal integral of y over x, starting at 0 at the first sample."""
    ys, xs = np.asarray(y, dtype=float), np.asarray(x, dtype=float)
    steps = np.diff(xs) * (ys[1:] + ys[:-1]) / 2.0
    return np.concatenate(([0.0], np.cumsum(steps)))


def brentq(
    f: Callable[[float], float],
    a: float,
    b: float,
    *,
    xtol: float = 2e-12,
    rtol: float = 4 * 2.220446049250313e-16,
    maxiter: int = 100,
) -> float:
    """A root of ``f`` in [a, b], where f(a) and f(b) differ in sign, by Brent's method
    (R. P. Brent, *Algorithms for Minimization without Derivatives*, 1973, ch. 4): inverse
    quadratic or secant steps where they make progress, bisection where they do not, so it
    never does worse than bisection.

    Stops when the bracket is narrower than ``xtol + rtol·|x|`` (the arguments scipy's
    ``brentq`` takes, with its defaults) or f is exactly 0. Raises ValueError when f(a) and
    f(b) have the same sign, RuntimeError after ``maxiter`` steps."""
    fa, fb = f(a), f(b)
    if fa == 0.0:
        return a
    if fb == 0.0:
        return b
    if (fa > 0) == (fb > 0):
        raise ValueError(f"f({a:g}) = {fa:g} and f({b:g}) = {fb:g} have the same sign")
    c, fc = a, fa  # b is the best estimate, c the other end of the bracket, a the last b
    d = e = b - a
    for _ in range(maxiter):
        if (fb > 0) == (fc > 0):
            c, fc = a, fa
            d = e = b - a
        if abs(fc) < abs(fb):  # keep b the end with the smaller |f|
            a, b, c = b, c, b
            fa, fb, fc = fb, fc, fb
        tol = 0.5 * (xtol + rtol * abs(b))
        half = 0.5 * (c - b)
        if abs(half) <= tol or fb == 0.0:
            return b
        if abs(e) >= tol and abs(fa) > abs(fb):
            s = fb / fa
            if a == c:  # secant
                p, q = 2.0 * half * s, 1.0 - s
            else:  # inverse quadratic through a, b, c
                qa, r = fa / fc, fb / fc
                p = s * (2.0 * half * qa * (qa - r) - (b - a) * (r - 1.0))
                q = (qa - 1.0) * (r - 1.0) * (s - 1.0)
            if p > 0:
                q = -q
            p = abs(p)
            if 2.0 * p < min(3.0 * half * q - abs(tol * q), abs(e * q)):
                e, d = d, p / q  # the interpolation step is accepted
            else:
                d = e = half  # it is not: bisect
        else:
            d = e = half
        a, fa = b, fb
        b += d if abs(d) > tol else (tol if half > 0 else -tol)
        fb = f(b)
    raise RuntimeError(f"no root found in {maxiter} steps")
