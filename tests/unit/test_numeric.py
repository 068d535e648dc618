"""drive.numeric against the closed forms and against scipy.integrate."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import cumulative_trapezoid as scipy_cumulative
from scipy.integrate import trapezoid as scipy_trapezoid

from drive.numeric import cumulative_trapezoid, trapezoid


def test_a_straight_line_is_integrated_exactly_on_an_uneven_grid() -> None:
    x = np.array([0.0, 0.1, 0.5, 0.55, 2.0])
    assert trapezoid(3.0 * x + 1.0, x) == pytest.approx(1.5 * 4.0 + 2.0, rel=1e-15)
    assert cumulative_trapezoid(3.0 * x + 1.0, x) == pytest.approx(1.5 * x**2 + x, rel=1e-14)


def test_rc_charging_energy_converges_at_second_order() -> None:
    """∫ exp(-2t/τ) dt over [0, 5τ] = τ/2 (1 - e^-10); the rule's error falls 4x per halving."""
    tau = 1e-3
    exact = tau / 2 * (1 - np.exp(-10))
    errors = []
    for n in (101, 201):
        t = np.linspace(0, 5 * tau, n)
        errors.append(abs(trapezoid(np.exp(-2 * t / tau), t) - exact))
    assert errors[0] / errors[1] == pytest.approx(4.0, rel=0.02)


def test_agrees_with_scipy_on_random_samples() -> None:
    rng = np.random.default_rng(7)
    x = np.sort(rng.uniform(0, 1, 500))
    y = rng.normal(size=500)
    assert trapezoid(y, x) == pytest.approx(scipy_trapezoid(y, x), rel=1e-12, abs=1e-15)
    ours, theirs = cumulative_trapezoid(y, x), scipy_cumulative(y, x, initial=0.0)
    assert ours == pytest.approx(theirs, rel=1e-12, abs=1e-14)


def test_fewer_than_two_samples_integrate_to_nothing() -> None:
    assert trapezoid([5.0], [1.0]) == 0.0
    assert cumulative_trapezoid([5.0], [1.0]).tolist() == [0.0]


@pytest.mark.parametrize(
    ("f", "a", "b"),
    [
        (lambda x: x**3 - 2 * x - 5, 2.0, 3.0),  # Wallis's cubic
        (lambda x: np.cos(x) - x, 0.0, 1.0),
        (lambda x: np.exp(x) - 1e3, 0.0, 20.0),
        (lambda x: (x - 1e-3) * 1e9, 0.0, 1.0),  # steep and linear
        (lambda x: np.tanh(50 * (x - 0.3)), -1.0, 2.0),  # flat far from the root
        (lambda x: x**3 - 1e-6, -1.0, 0.5),  # flat near its root
    ],
)
def test_brentq_finds_the_root_scipy_finds(f: object, a: float, b: float) -> None:
    from scipy.optimize import brentq as scipy_brentq

    from drive.numeric import brentq

    ours = brentq(f, a, b, xtol=1e-15, rtol=1e-14)  # type: ignore[arg-type]
    theirs = scipy_brentq(f, a, b, xtol=1e-15, rtol=1e-14)
    assert ours == pytest.approx(theirs, rel=1e-12, abs=1e-13)


def test_brentq_refuses_a_bracket_without_a_sign_change() -> None:
    from drive.numeric import brentq

    with pytest.raises(ValueError, match="same sign"):
        brentq(lambda x: x * x + 1, -1.0, 1.0)
    assert brentq(lambda x: x - 2.0, 2.0, 5.0) == 2.0
