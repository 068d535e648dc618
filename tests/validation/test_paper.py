"""The TS-DEA model against the paper's published numbers.

Kept references that disagree (named, not deleted):
- as_printed: 25.4 um, 4.26 mN, 60.1 Hz against the measured 82 um, 15 mN, 86 Hz.
- the measured 15 mN / 82 um and 86 Hz do not agree with one spring and the 1.2 g mass.
- eq. 10 with the static 15 mN and 82 um gives 0.053 mW, the paper 0.03 mW; the
  reference drive into R-C draws C U^2 f = 7.0 mW, so eta = 0.75 %, the paper 0.1 %.
- the layer geometry (4 x 40 mm x 35 mm, 8 um, eps_r 3) gives 18.6 nF, the measured
  capacitance is 1.69 nF: the electrodes cover about 9 % of the layers, or the layers
  are not all in parallel. drive-sim uses the measured 1.69 nF.
"""

from __future__ import annotations

import dataclasses

import pytest

from drive.dea import calibration, statics
from drive.dea.params import PAPER, PAPER_CALIBRATION, PAPER_MEASURED


def test_calibrated_reproduces_86_hz_within_2_percent() -> None:
    assert statics.natural_frequency(PAPER, "calibrated") == pytest.approx(86.0, rel=0.02)


def test_calibrated_reproduces_82_um_and_15_mn_within_5_percent() -> None:
    assert statics.static_displacement(PAPER, 220.0, "calibrated") == pytest.approx(82e-6, rel=0.05)
    assert statics.blocking_force(PAPER, 220.0, "calibrated") == pytest.approx(15e-3, rel=0.05)


def test_stored_calibration_is_the_fit() -> None:
    fitted = calibration.fit_calibration(PAPER)
    for name, value in dataclasses.asdict(fitted).items():
        assert getattr(PAPER_CALIBRATION, name) == pytest.approx(value, rel=1e-7), name


def test_fitted_factors_are_of_physical_size() -> None:
    # force: 60 % of the ideal Maxwell force (edges, electrode coverage);
    # tensioner: eq. 5's number is within 10 % of what the statics need;
    # mass: about half the TS-DEA moves with the free end.
    assert 0.5 < PAPER_CALIBRATION.force_factor < 0.7
    assert 1.0 < PAPER_CALIBRATION.tensioner_stiffness_factor < 1.2
    assert 0.45 < PAPER_CALIBRATION.mass_factor < 0.6


def test_as_printed_figures_differ_from_the_measurements() -> None:
    s = statics.summarize(PAPER, 220.0, "as_printed")
    # recomputed by hand in the closing note of the foundation issue
    assert s.k_tensioner_N_per_m == pytest.approx(161.06, rel=1e-3)
    assert s.blocking_force_N == pytest.approx(4.26e-3, rel=0.01)
    assert s.displacement_m == pytest.approx(25.4e-6, rel=0.01)
    assert s.natural_frequency_Hz == pytest.approx(60.1, rel=0.01)
    assert s.displacement_m < 0.5 * PAPER_MEASURED["displacement_m"].value


def test_three_measurements_disagree_with_the_full_mass() -> None:
    check = calibration.lumped_consistency(PAPER)
    assert check.stiffness_from_statics_N_per_m == pytest.approx(182.93, rel=1e-4)
    assert check.frequency_with_full_mass_Hz == pytest.approx(62.14, rel=1e-3)
    assert not check.consistent
    assert check.effective_mass_kg == pytest.approx(0.6265e-3, rel=1e-3)
    # the calibrated model's effective mass agrees with the lumped one within 1 %:
    # both springs differ only by the (small) Gent nonlinearity
    assert PAPER_CALIBRATION.mass_factor * PAPER.mass_kg == pytest.approx(
        check.effective_mass_kg, rel=0.01
    )


def test_geometric_capacitance_is_eleven_times_the_measured() -> None:
    area = PAPER.prestretched_width_m * PAPER.prestretched_length_m
    c_geom = PAPER.layer_count * PAPER.permittivity_F_per_m * area / PAPER.prestretched_thickness_m
    assert c_geom == pytest.approx(18.6e-9, rel=0.01)
    assert c_geom / PAPER.capacitance_F == pytest.approx(11.0, rel=0.01)
