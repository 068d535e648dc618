"""Actuator efficiency, paper eq. 9-11.

Units check (as printed, all consistent): eq. 10, ½ F_B Δ f, is [N·m/s] = [W];
eq. 11, f ∫₀ᵀ U I dt, is [1/s · V·A·s] = [W]; eq. 9 is their ratio [1].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from drive.errors import InputError
from drive.numeric import trapezoid


@dataclass(frozen=True)
class Efficiency:
    """Result of eq. 9-11."""

    mechanical_power_W: float
    """P_DEA = ½ F_B Δ f (eq. 10) [W]."""
    input_power_W: float
    """P_in = f ∫₀ᵀ U I dt (eq. 11) [W]."""

    @property
    def efficiency(self) -> float:
        """η = P_DEA / P_in (eq. 9) [1]."""
        return self.mechanical_power_W / self.input_power_W


def actuator_efficiency(
    time_s: ArrayLike,
    voltage_V: ArrayLike,
    current_A: ArrayLike,
    frequency_Hz: float,
    blocking_force_N: float,
    displacement_m: float,
) -> Efficiency:
    """Efficiency of the actuator from its terminal voltage and current.

    Parameters
    ----------
    time_s, voltage_V, current_A : arrays
        Terminal waveforms over a whole number of actuation periods [s], [V], [A].
    frequency_Hz : float
        Actuation frequency f [Hz].
    blocking_force_N : float
        F_B at that frequency [N].
    displacement_m : float
        Voltage-induced displacement Δ at that frequency [m].

    Notes
    -----
    Eq. 11 integrates over one period T = 1/f; over n whole periods the mean
    power (1/nT)∫UI dt is the same number and averages out cycle noise, so that
    is what is computed. The span must be a whole number of periods within 1 %.
    """
    t = np.asarray(time_s, dtype=float)
    u = np.asarray(voltage_V, dtype=float)
    i = np.asarray(current_A, dtype=float)
    if not (t.shape == u.shape == i.shape and t.ndim == 1 and t.size >= 2):
        raise InputError("time_s", t.shape, "1-D arrays of one shape, at least 2 samples")
    if not (math.isfinite(frequency_Hz) and frequency_Hz > 0):
        raise InputError("frequency_Hz", frequency_Hz, "must be > 0 Hz")
    span = float(t[-1] - t[0])
    periods = span * frequency_Hz
    if periods < 0.99 or abs(periods - round(periods)) > 0.01:
        raise InputError(
            "time_s", f"span of {periods:.4g} periods", "a whole number of periods (±1 %)"
        )
    p_in = float(trapezoid(u * i, t)) / span
    if p_in <= 0:
        raise InputError("current_A", p_in, "the mean input power must be > 0 W")
    p_mech = 0.5 * blocking_force_N * displacement_m * frequency_Hz
    return Efficiency(mechanical_power_W=p_mech, input_power_W=p_in)
