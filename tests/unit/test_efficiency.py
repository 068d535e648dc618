"""Eq. 9-11 against the energy a square wave puts into an R-C load."""

from __future__ import annotations

import numpy as np
import pytest

from drive.dea import dynamics
from drive.dea.efficiency import actuator_efficiency
from drive.dea.params import PAPER
from drive.errors import InputError


def test_square_wave_into_rc_draws_c_u2_f() -> None:
    # charging to ~U draws Q = C U at U; discharging at 0 V costs the source nothing
    f = 86.0
    t = np.linspace(0.0, 3 / f, 600001)
    v, _, i = dynamics.reference_drive(PAPER, t)
    e = actuator_efficiency(t, v, i, f, 15e-3, 82e-6)
    assert e.input_power_W == pytest.approx(PAPER.capacitance_F * 220.0**2 * f, rel=5e-3)
    assert e.mechanical_power_W == pytest.approx(0.5 * 15e-3 * 82e-6 * 86.0, rel=1e-12)
    assert e.efficiency == pytest.approx(e.mechanical_power_W / e.input_power_W)


def test_partial_period_is_refused() -> None:
    t = np.linspace(0.0, 0.5 / 86.0, 100)
    with pytest.raises(InputError, match="whole number of periods"):
        actuator_efficiency(t, np.ones_like(t), np.ones_like(t), 86.0, 1e-3, 1e-6)


def test_mismatched_shapes_are_refused() -> None:
    with pytest.raises(InputError, match="time_s"):
        actuator_efficiency(np.arange(3.0), np.arange(4.0), np.arange(3.0), 1.0, 1e-3, 1e-6)
