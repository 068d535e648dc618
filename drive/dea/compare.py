"""Model beside measurement: the figures ``drive-sim dea`` prints.

Everything here is pure: it returns plain dictionaries in SI units, which the
CLI formats as a table or as JSON.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from drive.dea import calibration as cal_mod
from drive.dea import dynamics, statics
from drive.dea.efficiency import actuator_efficiency
from drive.dea.params import (
    MODES,
    PAPER_CALIBRATION,
    PAPER_FREQUENCY_HZ,
    PAPER_MEASURED,
    PAPER_VOLTAGE_V,
    Calibration,
    TSDEAParameters,
)

STATIC_KEYS = (
    "free_length_m",
    "stretch_y",
    "k_actuator_N_per_m",
    "k_tensioner_N_per_m",
    "natural_frequency_Hz",
    "displacement_m",
    "blocking_force_N",
    "cutoff_frequency_Hz",
)


def _paper_figures(voltage_V: float) -> dict[str, float | None]:
    at_paper_voltage = abs(voltage_V - PAPER_VOLTAGE_V) < 1e-9
    return {
        "free_length_m": None,
        "stretch_y": None,
        "k_actuator_N_per_m": None,
        "k_tensioner_N_per_m": None,
        "natural_frequency_Hz": PAPER_MEASURED["natural_frequency_Hz"].value,
        "displacement_m": PAPER_MEASURED["displacement_m"].value if at_paper_voltage else None,
        "blocking_force_N": PAPER_MEASURED["blocking_force_N"].value if at_paper_voltage else None,
        "cutoff_frequency_Hz": PAPER_MEASURED["cutoff_frequency_Hz"].value,
        "reference_stroke_pp_m": None,
        "mechanical_power_W": PAPER_MEASURED["mechanical_power_W"].value
        if at_paper_voltage
        else None,
        "efficiency": PAPER_MEASURED["efficiency"].value if at_paper_voltage else None,
    }


def compare_with_paper(
    params: TSDEAParameters,
    voltage_V: float = PAPER_VOLTAGE_V,
    calibration: Calibration = PAPER_CALIBRATION,
    quality_factor: float = dynamics.QUALITY_FACTOR,
) -> dict[str, Any]:
    """Both readings and the paper's measured values, at ``voltage_V``.

    Besides the static figures, each reading gets the peak-to-peak stroke of the
    reference drive (``voltage_V``, 86 Hz square wave through R into C) and the
    efficiency of eq. 9-11 for that drive, with F_B and Δ the static figures at
    ``voltage_V`` as the paper's eq. 10 reads.
    """
    statics.check_voltage(voltage_V)
    out: dict[str, Any] = {"voltage_V": voltage_V}
    period = 1.0 / PAPER_FREQUENCY_HZ
    t = np.linspace(0.0, period, 4001)
    v_term, _, current = dynamics.reference_drive(params, t, voltage_V, PAPER_FREQUENCY_HZ)
    for mode in MODES:
        summary = statics.summarize(params, voltage_V, mode, calibration)
        figures: dict[str, Any] = {k: getattr(summary, k) for k in STATIC_KEYS}
        osc = dynamics.oscillator(
            params, mode, calibration, quality_factor, max_voltage_V=max(voltage_V, 1.0)
        )
        figures["reference_stroke_pp_m"] = dynamics.reference_stroke(
            params, osc, voltage_V, PAPER_FREQUENCY_HZ
        )
        if voltage_V > 0:
            eff = actuator_efficiency(
                t,
                v_term,
                current,
                PAPER_FREQUENCY_HZ,
                summary.blocking_force_N,
                summary.displacement_m,
            )
            figures["mechanical_power_W"] = eff.mechanical_power_W
            figures["efficiency"] = eff.efficiency
        else:
            figures["mechanical_power_W"] = 0.0
            figures["efficiency"] = None
        out[mode] = figures
    out["paper"] = _paper_figures(voltage_V)
    out["calibration"] = dataclasses.asdict(calibration)
    lumped = cal_mod.lumped_consistency(params)
    out["lumped_check"] = {
        "stiffness_from_statics_N_per_m": lumped.stiffness_from_statics_N_per_m,
        "frequency_with_full_mass_Hz": lumped.frequency_with_full_mass_Hz,
        "measured_frequency_Hz": lumped.measured_frequency_Hz,
        "effective_mass_kg": lumped.effective_mass_kg,
        "mass_kg": lumped.mass_kg,
        "consistent": lumped.consistent,
    }
    out["quality_factor"] = quality_factor
    return out


def voltage_sweep(
    params: TSDEAParameters,
    voltages_V: np.ndarray,
    calibration: Calibration = PAPER_CALIBRATION,
) -> dict[str, dict[str, np.ndarray]]:
    """Static displacement [m] and blocking force [N] of each reading at each voltage."""
    result: dict[str, dict[str, np.ndarray]] = {}
    for mode in MODES:
        result[mode] = {
            "displacement_m": np.array(
                [
                    statics.static_displacement(params, float(u), mode, calibration)
                    for u in voltages_V
                ]
            ),
            "blocking_force_N": np.array(
                [statics.blocking_force(params, float(u), mode, calibration) for u in voltages_V]
            ),
        }
    return result
