"""Fit of the ``calibrated`` reading's three factors to the paper's measurements.

The paper reports three mechanical measurements of the TS-DEA: a static
displacement of 82 µm and a blocking force of 15 mN at 220 V (Fig. 4a-b), and a
first resonance at 86 Hz (Fig. 4c). The ``calibrated`` reading has exactly three
named factors, each set by one of them:

* ``force_factor`` η_v (Maxwell-stress force, eq. 4 reading) by the blocking force;
* ``tensioner_stiffness_factor`` κ_t (eq. 5) by the displacement, given that force;
* ``mass_factor`` m_eff/m (eq. 7) by the resonance, given that stiffness.

So the fit reproduces the three numbers by construction; what it tells is the
size of each factor. :func:`lumped_consistency` checks whether the three
measurements agree with one spring and the 1.2 g mass: they do not (see there).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from drive.dea import statics
from drive.dea.params import (
    PAPER_MEASURED,
    PAPER_VOLTAGE_V,
    Calibration,
    TSDEAParameters,
)
from drive.numeric import brentq


def fit_calibration(
    params: TSDEAParameters,
    voltage_V: float = PAPER_VOLTAGE_V,
    displacement_m: float = PAPER_MEASURED["displacement_m"].value,
    blocking_force_N: float = PAPER_MEASURED["blocking_force_N"].value,
    natural_frequency_Hz: float = PAPER_MEASURED["natural_frequency_Hz"].value,
) -> Calibration:
    """Fit η_v, κ_t and m_eff/m so that ``calibrated`` reproduces the three measurements.

    Parameters
    ----------
    voltage_V : float
        Voltage of the static measurements [V].
    displacement_m : float
        Static displacement at ``voltage_V`` [m].
    blocking_force_N : float
        Blocking force at ``voltage_V`` [N].
    natural_frequency_Hz : float
        First resonance [Hz].
    """

    def with_kappa(kappa: float) -> Calibration:
        trial = Calibration(1.0, kappa, 1.0)
        length = statics.free_length(params, "calibrated", trial)
        unit_force = statics.voltage_force_y(params, voltage_V, length, "calibrated", trial)
        return Calibration(blocking_force_N / unit_force, kappa, 1.0)

    def residual(log_kappa: float) -> float:
        cal = with_kappa(math.exp(log_kappa))
        return statics.static_displacement(params, voltage_V, "calibrated", cal) - displacement_m

    log_kappa = brentq(residual, math.log(1e-3), math.log(1e3), xtol=1e-13)
    cal = with_kappa(math.exp(log_kappa))
    k_total = statics.actuator_stiffness(params, "calibrated", cal) + statics.tensioner_stiffness(
        params, "calibrated", cal
    )
    mass = k_total / (2.0 * math.pi * natural_frequency_Hz) ** 2
    return Calibration(cal.force_factor, cal.tensioner_stiffness_factor, mass / params.mass_kg)


@dataclass(frozen=True)
class LumpedConsistency:
    """Whether 82 µm, 15 mN and 86 Hz agree with one linear spring and the 1.2 g mass."""

    stiffness_from_statics_N_per_m: float
    """F_B/Δ: the lumped spring the static pair implies [N/m]."""
    frequency_with_full_mass_Hz: float
    """√(k/m)/2π with that spring and m = 1.2 g [Hz]."""
    measured_frequency_Hz: float
    effective_mass_kg: float
    """The mass that puts that spring at the measured resonance [kg]."""
    mass_kg: float

    @property
    def consistent(self) -> bool:
        """True when the full mass predicts the resonance within 5 %."""
        return abs(self.frequency_with_full_mass_Hz / self.measured_frequency_Hz - 1.0) <= 0.05


def lumped_consistency(params: TSDEAParameters) -> LumpedConsistency:
    """Compare the static and dynamic measurements under one lumped spring.

    Notes
    -----
    k = 15 mN / 82 µm = 183 N/m; with 1.2 g, √(k/m)/2π = 62 Hz against 86 Hz
    measured. The pair is consistent only with an effective moving mass of
    0.63 g, 52 % of the TS-DEA mass. We let the mass absorb the difference: one
    end of the actuator is held by the robot's frame and the elastomer and
    linkages move less than the free end (a uniform spring contributes one third
    of its mass), so only part of the 1.2 g moves with the full stroke. The
    alternative, a dynamic stiffness 1.9 times the static one, would need a
    viscoelastic stiffening of the whole tensioner (PETG, not the elastomer),
    which is not plausible at 86 Hz.
    """
    force = PAPER_MEASURED["blocking_force_N"].value
    disp = PAPER_MEASURED["displacement_m"].value
    f_meas = PAPER_MEASURED["natural_frequency_Hz"].value
    k = force / disp
    return LumpedConsistency(
        stiffness_from_statics_N_per_m=k,
        frequency_with_full_mass_Hz=math.sqrt(k / params.mass_kg) / (2.0 * math.pi),
        measured_frequency_Hz=f_meas,
        effective_mass_kg=k / (2.0 * math.pi * f_meas) ** 2,
        mass_kg=params.mass_kg,
    )
