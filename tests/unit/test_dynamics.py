"""The mass-spring-damper driven by V_C(t), and the reference drive."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from drive.dea import dynamics, statics
from drive.dea.params import PAPER
from drive.errors import InputError


def test_static_table_matches_force_balance(paper_oscillator: dynamics.Oscillator) -> None:
    for u in (37.0, 150.0, 220.0, 301.0):
        assert paper_oscillator.static_displacement(u) == pytest.approx(
            statics.static_displacement(PAPER, u), rel=2e-4
        )
    assert paper_oscillator.static_displacement(0.0) == 0.0


def test_quasi_static_step_settles_on_static_displacement(
    paper_oscillator: dynamics.Oscillator,
) -> None:
    # ring-down time Q/(pi f_n) = 18 ms; hold the step for 2 s (> 100 time constants)
    t = np.linspace(0.0, 2.0, 20001)
    v = np.where(t >= 0.01, 220.0, 0.0)
    _, x = paper_oscillator.respond(t, v)
    # the issue asks for 2 %; the model does far better
    assert x[-1] == pytest.approx(statics.static_displacement(PAPER, 220.0), rel=1e-4)


def test_step_overshoot_matches_damping_ratio(paper_oscillator: dynamics.Oscillator) -> None:
    t = np.linspace(0.0, 0.3, 300001)
    v = np.full_like(t, 220.0)
    _, x = paper_oscillator.respond(t, v)
    zeta = 1 / (2 * paper_oscillator.quality_factor)
    overshoot = math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2))
    x_s = paper_oscillator.static_displacement(220.0)
    assert x.max() / x_s - 1 == pytest.approx(overshoot, rel=0.01)


def test_resonant_stroke_matches_linear_oscillator(paper_oscillator: dynamics.Oscillator) -> None:
    # V^2 = U^2 (1 + sin wt)/2 gives x_s(t) = x_s(U)(1 + sin wt)/2: amplitude Q x_s(U)/2 at w_n
    fn = paper_oscillator.natural_frequency_Hz
    t = np.linspace(0.0, 10.0 / fn, 20001)
    v = 220.0 * np.sqrt((1.0 + np.sin(2 * math.pi * fn * t)) / 2.0)
    stroke = paper_oscillator.steady_stroke(t, v, fn)
    analytic = paper_oscillator.quality_factor * statics.static_displacement(PAPER, 220.0)
    assert stroke == pytest.approx(analytic, rel=0.02)


def test_time_domain_and_harmonic_balance_agree(paper_oscillator: dynamics.Oscillator) -> None:
    f = 86.0
    cycles = 60  # 60 periods >> ring-down of Q/(pi f_n) = 1.6 periods
    t = np.linspace(0.0, cycles / f, cycles * 2000 + 1)
    _, v_c, _ = dynamics.reference_drive(PAPER, t)
    grid, x = paper_oscillator.respond(t, v_c)
    last = grid >= grid[-1] - 1 / f
    pp_time = x[last].max() - x[last].min()
    pp_hb = dynamics.reference_stroke(PAPER, paper_oscillator)
    assert pp_time == pytest.approx(pp_hb, rel=0.005)


def test_respond_matches_solve_ivp(paper_oscillator: dynamics.Oscillator) -> None:
    wn = 2 * math.pi * paper_oscillator.natural_frequency_Hz
    q = paper_oscillator.quality_factor
    t = np.linspace(0.0, 0.05, 5001)
    v = 220.0 * np.abs(np.sin(2 * math.pi * 120.0 * t))

    def rhs(tt: float, y: np.ndarray) -> list[float]:
        u = float(paper_oscillator.static_displacement(np.interp(tt, t, v)))
        return [y[1], wn**2 * (u - y[0]) - wn / q * y[1]]

    ref = solve_ivp(rhs, (0.0, t[-1]), [0.0, 0.0], t_eval=t, rtol=1e-9, atol=1e-15, max_step=1e-5)
    grid, x = paper_oscillator.respond(t, v)
    scale = float(np.max(np.abs(ref.y[0])))
    assert float(np.max(np.abs(np.interp(t, grid, x) - ref.y[0]))) < 2e-3 * scale


def test_reference_drive_is_the_rc_periodic_solution() -> None:
    tau = PAPER.electrode_resistance_ohm * PAPER.capacitance_F
    period = 1 / 86.0
    t = np.linspace(0.0, period, 100001)
    _, v_c, i = dynamics.reference_drive(PAPER, t)
    # periodic: continuous across the period boundary
    assert v_c[0] == pytest.approx(
        dynamics.reference_drive(PAPER, np.array([period - 1e-12]))[1][0], rel=1e-6
    )
    # the RC equation C dV/dt = (V_term - V_C)/R holds inside each half
    dv = np.gradient(v_c, t)
    inside = (np.abs(t - period / 2) > 1e-5) & (t > 1e-5) & (t < period - 1e-5)
    assert np.allclose((PAPER.capacitance_F * dv)[inside], i[inside], rtol=1e-3, atol=1e-9)
    # peak: 5.8 ms half-period is 8.4 tau, so V_C reaches U within exp(-8.4)
    a = math.exp(-(period / 2) / tau)
    assert v_c.max() == pytest.approx(220.0 * (1 - a) / (1 - a * a), rel=1e-6)
    assert 1 - v_c.max() / 220.0 < 3e-4


def test_reference_stroke_grows_with_q() -> None:
    low = dynamics.reference_stroke(PAPER, dynamics.oscillator(PAPER, quality_factor=2.0))
    high = dynamics.reference_stroke(PAPER, dynamics.oscillator(PAPER, quality_factor=20.0))
    assert high > 3 * low


@pytest.mark.parametrize("bad", [0.0, 0.4, -3.0, float("nan")])
def test_bad_quality_factor_is_refused(bad: float) -> None:
    with pytest.raises(InputError, match="quality_factor"):
        dynamics.oscillator(PAPER, quality_factor=bad)


def test_voltage_beyond_table_is_refused(paper_oscillator: dynamics.Oscillator) -> None:
    with pytest.raises(InputError, match="static table"):
        paper_oscillator.static_displacement(1000.0)


def test_steady_stroke_takes_one_period_sampled_without_its_endpoint(
    paper_oscillator: dynamics.Oscillator,
) -> None:
    t = np.linspace(0, 1 / 86.0, 4096, endpoint=False)
    _, v_c, _ = dynamics.reference_drive(PAPER, t)
    stroke = paper_oscillator.steady_stroke(t, v_c, 86.0)
    assert stroke == pytest.approx(dynamics.reference_stroke(PAPER, paper_oscillator), rel=1e-3)
    with pytest.raises(InputError, match="at least one period"):
        paper_oscillator.steady_stroke(t[: len(t) // 2], v_c[: len(t) // 2], 86.0)


def test_reference_drive_of_a_nanosecond_rc_is_a_square_wave_without_overflow() -> None:
    # 1 kΩ x 0.1 nF: tau = 100 ns, 58,000 tau per half period (the stress grid's corner);
    # pytest turns numpy's overflow warning into an error
    import dataclasses

    fast = dataclasses.replace(PAPER, electrode_resistance_ohm=1e3, capacitance_F=0.1e-9)
    period = 1 / 86.0
    t = np.array([5e-6, period / 4, period / 2 + 5e-6, 3 * period / 4])  # 50 tau past edges
    _, v_c, _ = dynamics.reference_drive(fast, t)
    assert v_c == pytest.approx([220.0, 220.0, 0.0, 0.0], abs=1e-6)
