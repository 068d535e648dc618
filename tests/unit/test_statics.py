"""Eq. 1-8 against hand calculations and physical properties."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drive.dea import statics
from drive.dea.params import PAPER, PAPER_CALIBRATION, with_overrides
from drive.errors import DriveError, InputError


def test_gent_stress_hand_value_at_prestretch() -> None:
    # lambda = 2.5 x 2.5: num = 6.25 - 1/39.0625 = 6.2244; I1-3 = 9.5256; denom = 1 - 9.5256/97
    expected = 23000 * 6.2244 / (1 - 9.5256 / 97)
    assert statics.gent_stress_y(2.5, 2.5, 23000, 97) == pytest.approx(expected, rel=1e-4)


def test_gent_stress_is_neo_hookean_for_large_limit_and_zero_at_rest() -> None:
    assert statics.gent_stress_y(1.0, 1.0, 23000, 97) == pytest.approx(0.0, abs=1e-9)
    nh = 23000 * (2.0**2 - 1 / (1.5 * 2.0) ** 2)
    assert statics.gent_stress_y(1.5, 2.0, 23000, 1e9) == pytest.approx(nh, rel=1e-6)


def test_gent_limit_is_refused() -> None:
    with pytest.raises(DriveError, match="Gent limit"):
        statics.gent_stress_y(2.5, 10.0, 23000, 97)


def test_eq2_force_uses_current_cross_section() -> None:
    length = 35e-3  # lambda_y = 2.5: area = 40 mm x 8 um
    sigma = statics.gent_stress_y(2.5, 2.5, 23000, 97)
    assert statics.actuator_force_y(PAPER, length) == pytest.approx(4 * sigma * 40e-3 * 8e-6)


def test_eq5_tensioner_number_by_hand() -> None:
    # I = t w^3/12 = 2.25e-15 m^4, A = 4e-5 m^2: 3*2.4e9*2.25e-15*cos(77.8)/(2*4e-5*0.0163^2)
    hand = 3 * 2.4e9 * 2.25e-15 * math.cos(math.radians(77.8)) / (2 * 4e-5 * 0.0163**2)
    assert hand == pytest.approx(161.06, rel=1e-4)
    assert statics.tensioner_stiffness(PAPER, "as_printed") == pytest.approx(hand, rel=1e-9)
    assert statics.tensioner_stiffness(PAPER, "calibrated") == pytest.approx(
        hand * PAPER_CALIBRATION.tensioner_stiffness_factor, rel=1e-9
    )


def test_eq4_as_printed_is_maxwell_over_lambda_y_squared() -> None:
    length = statics.free_length(PAPER, "as_printed")
    lam_y = length / PAPER.layer_length_y_m
    printed = statics.voltage_force_y(PAPER, 220.0, length, "as_printed")
    maxwell = (
        statics.voltage_force_y(PAPER, 220.0, length, "calibrated") / PAPER_CALIBRATION.force_factor
    )
    assert maxwell / printed == pytest.approx(lam_y**2, rel=1e-9)
    # Maxwell by hand: 4 eps U^2 l_ax / l_az
    l_az = PAPER.layer_thickness_m / (2.5 * lam_y)
    assert maxwell == pytest.approx(4 * 3 * 8.85e-12 * 220.0**2 * 40e-3 / l_az, rel=1e-9)


@pytest.mark.parametrize("mode", ["as_printed", "calibrated"])
def test_free_length_balances_forces(mode: str) -> None:
    length = statics.free_length(PAPER, mode)  # type: ignore[arg-type]
    f_a = statics.actuator_force_y(PAPER, length)
    f_t = statics.tensioner_force(PAPER, length, mode)  # type: ignore[arg-type]
    assert f_t == pytest.approx(f_a, rel=1e-9)
    # the layers compress the 35 mm tensioner by about a millimetre
    assert 32e-3 < length < 35e-3


@pytest.mark.parametrize("mode", ["as_printed", "calibrated"])
def test_actuated_length_balances_forces(mode: str) -> None:
    length = statics.actuated_length(PAPER, 220.0, mode)  # type: ignore[arg-type]
    f_a = statics.actuator_force_y(PAPER, length)
    f_t = statics.tensioner_force(PAPER, length, mode)  # type: ignore[arg-type]
    f_v = statics.voltage_force_y(PAPER, 220.0, length, mode)  # type: ignore[arg-type]
    assert f_t + f_v == pytest.approx(f_a, rel=1e-9)


@pytest.mark.parametrize("mode", ["as_printed", "calibrated"])
def test_displacement_zero_at_zero_and_monotonic(mode: str) -> None:
    volts = np.linspace(0.0, 300.0, 31)
    disp = [statics.static_displacement(PAPER, float(u), mode) for u in volts]  # type: ignore[arg-type]
    assert disp[0] == 0.0
    assert np.all(np.diff(disp) > 0)
    force = [statics.blocking_force(PAPER, float(u), mode) for u in volts]  # type: ignore[arg-type]
    assert force[0] == 0.0 and np.all(np.diff(force) > 0)


def test_displacement_grows_as_voltage_squared() -> None:
    # a U^2 force on a near-linear spring: doubling U gives 4x within 1 %
    d110 = statics.static_displacement(PAPER, 110.0)
    d220 = statics.static_displacement(PAPER, 220.0)
    assert d220 / d110 == pytest.approx(4.0, rel=0.01)


def test_tangent_stiffness_matches_force_slope() -> None:
    length = statics.free_length(PAPER)
    h = 1e-6
    slope = (
        statics.actuator_force_y(PAPER, length + h) - statics.actuator_force_y(PAPER, length - h)
    ) / (2 * h)
    assert statics.actuator_stiffness_tangent(PAPER, length) == pytest.approx(slope, rel=1e-5)


def test_rc_cutoff_is_230_hz_within_1_percent() -> None:
    fc = statics.electrical_cutoff(PAPER.electrode_resistance_ohm, PAPER.capacitance_F)
    assert fc == pytest.approx(230.0, rel=0.01)
    assert fc == pytest.approx(1 / (2 * math.pi * 0.41e6 * 1.69e-9), rel=1e-12)


def test_natural_frequency_scales_with_inverse_root_mass() -> None:
    f1 = statics.natural_frequency(PAPER)
    f2 = statics.natural_frequency(with_overrides(PAPER, {"mass_kg": 4 * PAPER.mass_kg}))
    assert f2 == pytest.approx(f1 / 2, rel=1e-9)


@pytest.mark.parametrize("bad", [-1.0, float("nan"), float("inf"), 2e4])
def test_bad_voltage_is_refused(bad: float) -> None:
    with pytest.raises(InputError) as info:
        statics.static_displacement(PAPER, bad)
    assert info.value.field == "voltage"


def test_bad_mode_is_refused() -> None:
    with pytest.raises(InputError, match="mode"):
        statics.natural_frequency(PAPER, "printed")  # type: ignore[arg-type]


def test_a_tensioner_too_weak_to_hold_the_layers_is_reported() -> None:
    # the layers pull a 1 Pa tensioner in until they are slack: no free state
    weak = with_overrides(PAPER, {"tensioner_modulus_Pa": 1.0})
    for mode in ("as_printed", "calibrated"):
        with pytest.raises(DriveError, match="cannot hold the prestretch"):
            statics.free_length(weak, mode)  # type: ignore[arg-type]
        with pytest.raises(DriveError, match="cannot hold the prestretch"):
            statics.natural_frequency(weak, mode)  # type: ignore[arg-type]
