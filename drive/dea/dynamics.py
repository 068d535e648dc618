"""Dynamic model of the TS-DEA: eq. 7's mass-spring-damper driven by V_C(t).

The actuator is one degree of freedom x (extension of the TS-DEA from its free
length, [m]). The electrostatic force of the voltage V_C across the DEA
capacitance drives it:

    x'' + (ω_n/Q) x' + ω_n² x = ω_n² · x_s(V_C(t))

where ω_n = 2π f_n is eq. 7's natural frequency and x_s(U) the *static*
displacement at voltage U from the full force balance (:mod:`drive.dea.statics`).
Writing the drive as ω_n² x_s(U) (force over stiffness) makes a slow drive settle
exactly on the static curve, and keeps the nonlinearity of the statics (the
force grows as U²/l_a_z); the dynamics about the free length are linear, which
holds for strokes of a few hundred µm on a 34 mm actuator.

Damping is the quality factor Q, a named estimate: :data:`QUALITY_FACTOR`.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from drive.dea import statics
from drive.dea.params import (
    PAPER_CALIBRATION,
    PAPER_FREQUENCY_HZ,
    PAPER_VOLTAGE_V,
    Calibration,
    Mode,
    TSDEAParameters,
)
from drive.errors import InputError

QUALITY_FACTOR = 5.0
"""Default mechanical quality factor Q of the first mode [1].

Estimate. The paper gives no damping figure and Fig. 4c is not digitised. Q = 5
is typical of silicone (Ecoflex) DEAs near their first resonance; plausible range
2-20 (a factor of 2-4 either way). The stroke in µm at resonance scales about
linearly with Q; the *ratio* of a drive's stroke to the reference drive's stroke,
the figure drive-sim reports beside it, depends on Q far less.
"""

_GRID_POINTS = 65


@dataclass(frozen=True)
class Oscillator:
    """The TS-DEA as a damped oscillator with a tabulated static curve.

    Attributes
    ----------
    natural_frequency_Hz : float
        f_n [Hz].
    quality_factor : float
        Q [1].
    voltage_grid_V : tuple of float
        Voltages of the static table, 0 to its maximum [V].
    displacement_grid_m : tuple of float
        Static displacement at each of those voltages [m].
    """

    natural_frequency_Hz: float
    quality_factor: float
    voltage_grid_V: tuple[float, ...]
    displacement_grid_m: tuple[float, ...]

    @property
    def max_voltage_V(self) -> float:
        """Highest voltage the static table covers [V]."""
        return self.voltage_grid_V[-1]

    def static_displacement(self, voltage_V: ArrayLike) -> NDArray[np.float64]:
        """x_s(|U|), interpolated linearly in U² (exact for a U² law) [m]."""
        v = np.abs(np.asarray(voltage_V, dtype=float))
        if v.size and float(np.max(v)) > self.max_voltage_V * (1.0 + 1e-9):
            raise InputError(
                "voltage",
                float(np.max(v)),
                f"the oscillator's static table covers 0 to {self.max_voltage_V:g} V; "
                "build it with a higher max_voltage_V",
            )
        grid = np.asarray(self.voltage_grid_V) ** 2
        return np.interp(v**2, grid, np.asarray(self.displacement_grid_m))

    def transfer(self, frequency_Hz: ArrayLike) -> NDArray[np.complex128]:
        """x/x_s at each frequency: ω_n²/(ω_n² − ω² + jωω_n/Q) [1]."""
        w = 2.0 * math.pi * np.asarray(frequency_Hz, dtype=float)
        wn = 2.0 * math.pi * self.natural_frequency_Hz
        return np.asarray(wn**2 / (wn**2 - w**2 + 1j * w * wn / self.quality_factor), dtype=complex)

    def respond(
        self, time_s: ArrayLike, voltage_V: ArrayLike, max_step_s: float | None = None
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Displacement from rest (x = x' = 0 at the first sample) under V_C(t).

        Parameters
        ----------
        time_s : array
            Increasing sample times of V_C, not necessarily uniform [s].
        voltage_V : array
            V_C at those times [V].
        max_step_s : float, optional
            Step of the uniform grid the response is computed on; default the
            smaller of 1/(200 f_n) and the median input step [s].

        Returns
        -------
        (t, x) : arrays
            Uniform time grid [s] and displacement on it [m] (exact for an input
            linear between grid points).
        """
        t = np.asarray(time_s, dtype=float)
        v = np.asarray(voltage_V, dtype=float)
        if t.ndim != 1 or t.shape != v.shape or t.size < 2:
            raise InputError("time_s", t.shape, "1-D, same shape as voltage_V, at least 2 samples")
        if np.any(np.diff(t) <= 0):
            raise InputError("time_s", "not increasing", "strictly increasing sample times")
        step = 1.0 / (200.0 * self.natural_frequency_Hz)
        if max_step_s is not None:
            step = min(step, max_step_s)
        step = min(step, float(np.median(np.diff(t))))
        n = math.ceil((t[-1] - t[0]) / step) + 1
        grid = t[0] + np.arange(n) * step
        grid[-1] = min(grid[-1], t[-1])
        u = self.static_displacement(np.interp(grid, t, v))
        wn = 2.0 * math.pi * self.natural_frequency_Hz
        num, den = [wn**2], [1.0, wn / self.quality_factor, wn**2]
        from scipy.signal import cont2discrete, lfilter  # heavy: ~1 s to load, only needed here

        bd, ad, _ = cont2discrete((num, den), step, method="foh")
        x = lfilter(np.ravel(bd), ad, u)
        return grid, np.asarray(x, dtype=float)

    def periodic_response(self, voltage_V: ArrayLike, period_s: float) -> NDArray[np.float64]:
        """Displacement in periodic steady state under a periodic V_C.

        Parameters
        ----------
        voltage_V : array
            V_C at N uniform instants over one period, endpoint excluded [V].
        period_s : float
            The period [s].

        Returns
        -------
        array
            x at the same N instants [m] (harmonic balance: exact for the linear
            dynamics with the sampled drive read as a trigonometric polynomial).
        """
        u = self.static_displacement(voltage_V)
        n = u.size
        spectrum = np.fft.rfft(u)
        freqs = np.fft.rfftfreq(n, d=period_s / n)
        return np.fft.irfft(spectrum * self.transfer(freqs), n=n)

    def steady_stroke(
        self, time_s: ArrayLike, voltage_V: ArrayLike, frequency_Hz: float, samples: int = 4096
    ) -> float:
        """Peak-to-peak stroke in periodic steady state [m].

        The last full period 1/``frequency_Hz`` of the V_C waveform is taken as
        the periodic drive (the waveform must have reached its own periodic
        steady state there).
        """
        t = np.asarray(time_s, dtype=float)
        v = np.asarray(voltage_V, dtype=float)
        if not (frequency_Hz > 0 and math.isfinite(frequency_Hz)):
            raise InputError("frequency_Hz", frequency_Hz, "must be > 0 Hz")
        period = 1.0 / frequency_Hz
        step = float(np.max(np.diff(t))) if t.size > 1 else period
        if t[-1] - t[0] < period - step * (1.0 + 1e-9):
            raise InputError(
                "time_s",
                f"a span of {t[-1] - t[0]:.9g} s",
                f"at least one period ({period:.9g} s), less one sample step",
            )
        grid = t[-1] - period + np.arange(samples) * (period / samples)
        x = self.periodic_response(np.interp(grid, t, v), period)
        return float(np.max(x) - np.min(x))


def check_quality_factor(quality_factor: float, field: str = "quality_factor") -> None:
    """Raise InputError naming ``field`` unless 0.5 < Q <= 1000 [1]."""
    if not (math.isfinite(quality_factor) and 0.5 < quality_factor <= 1000.0):
        raise InputError(field, quality_factor, "must lie in (0.5, 1000]")


def oscillator(
    params: TSDEAParameters,
    mode: Mode = "calibrated",
    calibration: Calibration = PAPER_CALIBRATION,
    quality_factor: float = QUALITY_FACTOR,
    max_voltage_V: float = 1.5 * PAPER_VOLTAGE_V,
) -> Oscillator:
    """Build the :class:`Oscillator` of a parameter set and reading.

    Parameters
    ----------
    quality_factor : float
        Q of the first mode [1], in (0.5, 1000].
    max_voltage_V : float
        Highest V_C the static table must cover [V].
    """
    check_quality_factor(quality_factor)
    if not (math.isfinite(max_voltage_V) and 0.0 < max_voltage_V <= 10_000.0):
        raise InputError("max_voltage_V", max_voltage_V, "must lie in (0, 10000] V")
    return _oscillator(params, mode, calibration, quality_factor, max_voltage_V)


@functools.lru_cache(maxsize=64)
def _oscillator(
    params: TSDEAParameters,
    mode: Mode,
    calibration: Calibration,
    quality_factor: float,
    max_voltage_V: float,
) -> Oscillator:
    """:func:`oscillator` after its checks, memoised (its static table takes ~65 root
    solves, 6 ms, while a reduced-model run takes about as long; inputs are frozen)."""
    # uniform in U², so linear interpolation in U² is exact for a pure U² law
    volts = np.sqrt(np.linspace(0.0, max_voltage_V**2, _GRID_POINTS))
    free = statics.free_length(params, mode, calibration)
    disp = [statics.actuated_length(params, float(u), mode, calibration) - free for u in volts]
    disp[0] = 0.0
    return Oscillator(
        natural_frequency_Hz=statics.natural_frequency(params, mode, calibration),
        quality_factor=quality_factor,
        voltage_grid_V=tuple(float(u) for u in volts),
        displacement_grid_m=tuple(float(d) for d in disp),
    )


# Reference drive ---------------------------------------------------------------
def reference_drive(
    params: TSDEAParameters,
    time_s: ArrayLike,
    amplitude_V: float = PAPER_VOLTAGE_V,
    frequency_Hz: float = PAPER_FREQUENCY_HZ,
    duty: float = 0.5,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """The bench drive in periodic steady state: an ideal 0/U square wave at the
    DEA terminals, through the electrode resistance into the capacitance.

    Parameters
    ----------
    time_s : array
        Instants [s]; t = 0 is a rising edge.
    amplitude_V : float
        U, the high level (the low level is 0 V: the Trek amplifier's unipolar
        square wave as we read section 5) [V].
    frequency_Hz : float
        Square-wave frequency [Hz].
    duty : float
        Fraction of the period at U [1].

    Returns
    -------
    (v_terminal, v_c, current) : arrays
        Terminal voltage [V], V_C [V] and the current into the DEA [A].

    Notes
    -----
    With τ = RC, a = exp(−T_high/τ), b = exp(−T_low/τ), the periodic solution
    peaks at V_hi = U(1 − a)/(1 − ab) and bottoms at V_lo = b·V_hi.
    """
    if not (math.isfinite(amplitude_V) and 0.0 <= amplitude_V <= 10_000.0):
        raise InputError("amplitude_V", amplitude_V, "must lie in [0, 10000] V")
    if not (math.isfinite(frequency_Hz) and 0.0 < frequency_Hz <= 1e6):
        raise InputError("frequency_Hz", frequency_Hz, "must lie in (0, 1e6] Hz")
    if not (0.0 < duty < 1.0):
        raise InputError("duty", duty, "must lie in (0, 1)")
    t = np.asarray(time_s, dtype=float)
    tau = params.electrode_resistance_ohm * params.capacitance_F
    period = 1.0 / frequency_Hz
    t_high = duty * period
    a = math.exp(-t_high / tau)
    b = math.exp(-(period - t_high) / tau)
    v_hi = amplitude_V * (1.0 - a) / (1.0 - a * b)
    v_lo = b * v_hi
    phase = np.mod(t, period)
    high = phase < t_high
    v_c = np.where(
        high,
        amplitude_V + (v_lo - amplitude_V) * np.exp(-phase / tau),
        # clipped: np.where evaluates both branches, and with τ of nanoseconds the
        # unclipped exponent of the charging half overflows
        v_hi * np.exp(-np.maximum(phase - t_high, 0.0) / tau),
    )
    v_term = np.where(high, amplitude_V, 0.0)
    current = (v_term - v_c) / params.electrode_resistance_ohm
    return v_term, v_c, current


def reference_stroke(
    params: TSDEAParameters,
    osc: Oscillator,
    amplitude_V: float = PAPER_VOLTAGE_V,
    frequency_Hz: float = PAPER_FREQUENCY_HZ,
    samples: int = 4096,
) -> float:
    """Peak-to-peak stroke of the reference drive in periodic steady state [m]."""
    period = 1.0 / frequency_Hz
    t = np.arange(samples) * (period / samples)
    _, v_c, _ = reference_drive(params, t, amplitude_V, frequency_Hz)
    x = osc.periodic_response(v_c, period)
    return float(np.max(x) - np.min(x))
