"""Static model of the TS-DEA: the paper's eq. 1-8, in two readings.

Dimensional check of each equation as printed (what we found):

* eq. 1 (Gent stress): stretches are dimensionless and ``J_1`` too, so σ has the
  unit of μ_1 [Pa]. Consistent.
* eq. 2 (``F = 4 σ A``, ``A = l_a_x·l_a_z``): [Pa·m²] = [N]. Consistent.
* eq. 3 (``k = 4 A σ / (l_a_y − L_a_y)``): [N/m]. Consistent, but it is a
  *secant* stiffness (force over total elongation), not the slope that sets a
  small-signal resonance.
* eq. 4 (``F_v = 4 ε U² λ_x² l_a_x l_a_z / L_a_z²``): [F/m·V²] = [N]. Consistent,
  but it is not the Maxwell-stress force. The electrostatic stress is ε(U/l_a_z)²
  and acts on the current cross-section l_a_x·l_a_z, giving ``4 ε U² l_a_x / l_a_z``;
  with ``l_a_z = L_a_z/(λ_x λ_y)`` the printed form is smaller by λ_y² (about 6).
* eq. 5 (``k_t = 3 E I cosθ / (2 A_t_y l²)``): [Pa·m⁴ / (m²·m²)] = [Pa], *not*
  [N/m]. Inconsistent. Its SI number (161 for Table 2) is of the order the
  measurements imply for a stiffness in N/m (183 N/m from 15 mN / 82 µm), so both
  readings take that number as N/m; ``EQ5_IMPLICIT_LENGTH_M`` makes that explicit.
* eq. 6 (``F_t = k_t (L_t_y − l_a_y)``): [N] given k_t in [N/m]. Consistent.
* eq. 7 (``f = √((k_a + k_t)/m) / 2π``): [Hz]. Consistent.
* eq. 8 (``f_c = 1/(2πRC)``): [Hz]. Consistent; 229.7 Hz for 0.41 MΩ, 1.69 nF.

The two readings (``mode``):

``as_printed``
    eq. 1-7 as written, eq. 5's number taken in N/m, eq. 3's secant stiffness in
    eq. 7 and the full 1.2 g mass.
``calibrated``
    eq. 4 replaced by the Maxwell-stress force times a fitted ``force_factor``;
    eq. 5 times a fitted ``tensioner_stiffness_factor``; eq. 7 with the tangent
    stiffness dF_a/dl of the layers at the free length and an effective mass
    ``mass_factor·m``. The three factors are fitted to the paper's 15 mN, 82 µm
    (220 V) and 86 Hz; see :mod:`drive.dea.calibration`.

In both, the layer width is held at λ_x·L_a_x by the frame (plane-strain in X,
consistent with h = 40 mm = 2.5 × 16 mm), and the layer stretch in Y follows the
tensioner: ``λ_y = l_a_y / L_a_y``.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

from drive.dea.params import MODES, PAPER_CALIBRATION, Calibration, Mode, TSDEAParameters
from drive.errors import DriveError, InputError
from drive.numeric import brentq

EQ5_IMPLICIT_LENGTH_M = 1.0
"""The length [m] that turns eq. 5's [Pa] into [N/m]: its SI number is read as N/m."""


def _check_mode(mode: str) -> None:
    if mode not in MODES:
        raise InputError("mode", mode, f"one of {', '.join(MODES)}")


def check_voltage(voltage_V: float) -> None:
    """Raise InputError naming ``voltage`` unless 0 <= U <= 10 kV [V]."""
    if not (math.isfinite(voltage_V) and 0.0 <= voltage_V <= 10_000.0):
        raise InputError("voltage", voltage_V, "must lie in [0, 10000] V (a magnitude)")


# eq. 1 ---------------------------------------------------------------------
def gent_stress_y(
    stretch_x: float, stretch_y: float, shear_modulus_Pa: float, gent_limit: float
) -> float:
    """True stress of one elastomer layer along Y (Gent model).

    Parameters
    ----------
    stretch_x : float
        λ_a_x [1].
    stretch_y : float
        λ_a_y [1].
    shear_modulus_Pa : float
        μ_1 [Pa].
    gent_limit : float
        J_1 [1].

    Returns
    -------
    float
        σ_a_y [Pa].

    Notes
    -----
    Paper eq. 1, incompressible: λ_z = 1/(λ_x λ_y). Raises DriveError at or
    beyond the Gent locking stretch (I_1 − 3 ≥ J_1).
    """
    lz2 = 1.0 / (stretch_x * stretch_y) ** 2
    i1_minus_3 = stretch_x**2 + stretch_y**2 + lz2 - 3.0
    denominator = 1.0 - i1_minus_3 / gent_limit
    if denominator <= 0.0:
        raise DriveError(
            f"stretch ({stretch_x:.3g}, {stretch_y:.3g}) is at or beyond the Gent limit "
            f"J_1 = {gent_limit:g}"
        )
    return shear_modulus_Pa * (stretch_y**2 - lz2) / denominator


# eq. 2 ---------------------------------------------------------------------
def actuator_force_y(params: TSDEAParameters, length_y_m: float) -> float:
    """Elastic force of all layers along Y at layer length ``length_y_m``.

    Returns
    -------
    float
        F_a_y = n·σ_a_y·l_a_x·l_a_z [N], n = ``layer_count`` (4).

    Notes
    -----
    Paper eq. 2, with l_a_x = λ_x L_a_x, l_a_z = L_a_z/(λ_x λ_y), λ_y = l/L_a_y.
    """
    lx = params.prestretch_x
    ly = length_y_m / params.layer_length_y_m
    sigma = gent_stress_y(lx, ly, params.shear_modulus_Pa, params.gent_limit)
    area = params.prestretched_width_m * params.layer_thickness_m / (lx * ly)
    return params.layer_count * sigma * area


# eq. 3 ---------------------------------------------------------------------
def actuator_stiffness_secant(params: TSDEAParameters, length_y_m: float) -> float:
    """Secant stiffness of the layers, F_a_y/(l_a_y − L_a_y) [N/m] (paper eq. 3)."""
    return actuator_force_y(params, length_y_m) / (length_y_m - params.layer_length_y_m)


def actuator_stiffness_tangent(params: TSDEAParameters, length_y_m: float) -> float:
    """Tangent stiffness dF_a_y/dl of the layers [N/m] (central difference).

    Notes
    -----
    Not in the paper: the slope that sets small oscillations about a length, used
    by the ``calibrated`` reading of eq. 7 in place of eq. 3's secant.
    """
    h = 1e-7 * length_y_m
    return (actuator_force_y(params, length_y_m + h) - actuator_force_y(params, length_y_m - h)) / (
        2.0 * h
    )


# eq. 4 ---------------------------------------------------------------------
def voltage_force_y(
    params: TSDEAParameters,
    voltage_V: float,
    length_y_m: float,
    mode: Mode = "calibrated",
    calibration: Calibration = PAPER_CALIBRATION,
) -> float:
    """Voltage-induced force of all layers along Y [N].

    Parameters
    ----------
    voltage_V : float
        U, the voltage across each layer [V].
    length_y_m : float
        The layer length l_a_y at which the force acts [m].

    Notes
    -----
    ``as_printed``: paper eq. 4, n ε U² λ_x² l_a_x l_a_z / L_a_z².
    ``calibrated``: η_v · n ε (U/l_a_z)² · l_a_x l_a_z (Maxwell stress on the
    current Y cross-section), η_v = ``calibration.force_factor``.
    """
    _check_mode(mode)
    lx = params.prestretch_x
    ly = length_y_m / params.layer_length_y_m
    width = params.prestretched_width_m
    thickness = params.layer_thickness_m / (lx * ly)
    eps_u2 = params.permittivity_F_per_m * voltage_V**2
    n = params.layer_count
    if mode == "as_printed":
        return n * eps_u2 * lx**2 * width * thickness / params.layer_thickness_m**2
    return calibration.force_factor * n * eps_u2 * width / thickness


# eq. 5-6 -------------------------------------------------------------------
def tensioner_stiffness(
    params: TSDEAParameters,
    mode: Mode = "calibrated",
    calibration: Calibration = PAPER_CALIBRATION,
) -> float:
    """Stiffness of the tensioning mechanism along Y [N/m].

    Notes
    -----
    Paper eq. 5: 3 E I cosθ / (2 A_t_y l²), I = t_t w³/12, A_t_y = t_t h. As printed
    this is [Pa]; it is multiplied here by ``EQ5_IMPLICIT_LENGTH_M`` (1 m), i.e. its
    SI number is read as N/m. ``calibrated`` multiplies by κ_t =
    ``calibration.tensioner_stiffness_factor``.
    """
    _check_mode(mode)
    second_moment = params.tensioner_thickness_m * params.linkage_width_m**3 / 12.0
    area = params.tensioner_thickness_m * params.tensioner_width_m
    k = (
        3.0
        * params.tensioner_modulus_Pa
        * second_moment
        * math.cos(params.linkage_angle_rad)
        / (2.0 * area * params.linkage_length_m**2)
        * EQ5_IMPLICIT_LENGTH_M
    )
    if mode == "calibrated":
        k *= calibration.tensioner_stiffness_factor
    return k


def tensioner_force(
    params: TSDEAParameters,
    length_y_m: float,
    mode: Mode = "calibrated",
    calibration: Calibration = PAPER_CALIBRATION,
) -> float:
    """Reaction of the compressed tensioner, k_t (L_t_y − l_a_y) [N] (paper eq. 6)."""
    return tensioner_stiffness(params, mode, calibration) * (params.tensioner_length_m - length_y_m)


# Force balance ---------------------------------------------------------------
@functools.lru_cache(maxsize=64)
def _locking_length_m(params: TSDEAParameters) -> float:
    """The layer length at which the Gent denominator reaches zero [m] (memoised: each
    force balance needs it, 65 of them for an oscillator's static table; the parameters
    are frozen)."""
    lx = params.prestretch_x

    def denom(ly: float) -> float:
        return 1.0 - (lx**2 + ly**2 + 1.0 / (lx * ly) ** 2 - 3.0) / params.gent_limit

    hi = 1.0
    while denom(hi) > 0.0:
        hi *= 2.0
        if hi > 1e6:
            return math.inf
    return brentq(denom, max(hi / 2.0, 1.0 / lx), hi, xtol=1e-12) * params.layer_length_y_m


def _solve_length(
    params: TSDEAParameters, voltage_V: float, mode: Mode, calibration: Calibration
) -> float:
    """The layer length at which F_t + F_v = F_a [m]."""
    _check_mode(mode)
    check_voltage(voltage_V)
    ly_zero = params.layer_length_y_m / math.sqrt(params.prestretch_x)  # F_a = 0 here
    lo = ly_zero * (1.0 + 1e-9)
    hi = min(params.tensioner_length_m, _locking_length_m(params) * (1.0 - 1e-9))

    def residual(length: float) -> float:
        return (
            tensioner_force(params, length, mode, calibration)
            + voltage_force_y(params, voltage_V, length, mode, calibration)
            - actuator_force_y(params, length)
        )

    r_lo, r_hi = residual(lo), residual(hi)
    if r_lo <= 0.0 or r_hi >= 0.0:
        raise DriveError(
            f"no force balance between the layers and the tensioner at U = {voltage_V:g} V "
            f"({mode}): the residual is {r_lo:.3g} N at l = {lo * 1e3:.4g} mm and "
            f"{r_hi:.3g} N at l = {hi * 1e3:.4g} mm (the actuator is unstable or locked)"
        )
    return float(brentq(residual, lo, hi, xtol=1e-15, rtol=1e-14, maxiter=200))


def free_length(
    params: TSDEAParameters, mode: Mode = "calibrated", calibration: Calibration = PAPER_CALIBRATION
) -> float:
    """Length l_DEA of the un-actuated TS-DEA, from F_t_y = F_a_y [m].

    Raises DriveError when the balance leaves the layers slack (within 1 % of the
    length at which their tension vanishes): the tensioner cannot hold the prestretch.
    """
    length = _solve_length(params, 0.0, mode, calibration)
    slack = params.layer_length_y_m / math.sqrt(params.prestretch_x)
    if length < 1.01 * slack:
        raise DriveError(
            f"the tensioner cannot hold the prestretch ({mode}): the layers go slack at "
            f"l = {length * 1e3:.4g} mm, stretch {length / params.layer_length_y_m:.3g}; "
            f"the tensioner stiffness is {tensioner_stiffness(params, mode, calibration):.3g} N/m"
        )
    return length


def actuated_length(
    params: TSDEAParameters,
    voltage_V: float,
    mode: Mode = "calibrated",
    calibration: Calibration = PAPER_CALIBRATION,
) -> float:
    """Length of the TS-DEA at voltage U, from F_t_y + F_v_y = F_a_y [m]."""
    return _solve_length(params, voltage_V, mode, calibration)


def static_displacement(
    params: TSDEAParameters,
    voltage_V: float,
    mode: Mode = "calibrated",
    calibration: Calibration = PAPER_CALIBRATION,
) -> float:
    """Static voltage-induced displacement, actuated minus free length [m]."""
    return actuated_length(params, voltage_V, mode, calibration) - free_length(
        params, mode, calibration
    )


def blocking_force(
    params: TSDEAParameters,
    voltage_V: float,
    mode: Mode = "calibrated",
    calibration: Calibration = PAPER_CALIBRATION,
) -> float:
    """Blocking force: the voltage force with the length held at l_DEA [N]."""
    check_voltage(voltage_V)
    return voltage_force_y(
        params, voltage_V, free_length(params, mode, calibration), mode, calibration
    )


def actuator_stiffness(
    params: TSDEAParameters,
    mode: Mode = "calibrated",
    calibration: Calibration = PAPER_CALIBRATION,
) -> float:
    """Stiffness of the layers that enters eq. 7 [N/m]: secant (as printed) or tangent."""
    length = free_length(params, mode, calibration)
    if mode == "as_printed":
        return actuator_stiffness_secant(params, length)
    return actuator_stiffness_tangent(params, length)


def moving_mass(
    params: TSDEAParameters,
    mode: Mode = "calibrated",
    calibration: Calibration = PAPER_CALIBRATION,
) -> float:
    """Mass in eq. 7 [kg]: the TS-DEA mass, or the effective moving mass (calibrated)."""
    _check_mode(mode)
    if mode == "as_printed":
        return params.mass_kg
    return calibration.mass_factor * params.mass_kg


# eq. 7-8 -------------------------------------------------------------------
def natural_frequency(
    params: TSDEAParameters,
    mode: Mode = "calibrated",
    calibration: Calibration = PAPER_CALIBRATION,
) -> float:
    """First natural frequency √((k_a + k_t)/m)/2π [Hz] (paper eq. 7)."""
    k = actuator_stiffness(params, mode, calibration) + tensioner_stiffness(
        params, mode, calibration
    )
    if not k > 0.0:
        length = free_length(params, mode, calibration)
        raise DriveError(
            f"the TS-DEA has no positive stiffness ({k:.3g} N/m, {mode}): its free length "
            f"{length * 1e3:.4g} mm leaves the layers at stretch "
            f"{length / params.layer_length_y_m:.3g} (slack below 1); the tensioner is too "
            "weak to hold the prestretch"
        )
    return math.sqrt(k / moving_mass(params, mode, calibration)) / (2.0 * math.pi)


def electrical_cutoff(resistance_ohm: float, capacitance_F: float) -> float:
    """RC cutoff 1/(2πRC) [Hz] (paper eq. 8).

    Parameters
    ----------
    resistance_ohm : float
        Electrode resistance R [Ω].
    capacitance_F : float
        DEA capacitance C [F].
    """
    if not (resistance_ohm > 0 and math.isfinite(resistance_ohm)):
        raise InputError("electrode_resistance_ohm", resistance_ohm, "must be > 0 ohm")
    if not (capacitance_F > 0 and math.isfinite(capacitance_F)):
        raise InputError("capacitance_F", capacitance_F, "must be > 0 F")
    return 1.0 / (2.0 * math.pi * resistance_ohm * capacitance_F)


# Summary -------------------------------------------------------------------
@dataclass(frozen=True)
class StaticSummary:
    """The static figures of one reading at one voltage (SI units)."""

    mode: str
    voltage_V: float
    free_length_m: float
    stretch_y: float
    k_actuator_N_per_m: float
    k_tensioner_N_per_m: float
    natural_frequency_Hz: float
    displacement_m: float
    blocking_force_N: float
    cutoff_frequency_Hz: float


def summarize(
    params: TSDEAParameters,
    voltage_V: float,
    mode: Mode = "calibrated",
    calibration: Calibration = PAPER_CALIBRATION,
) -> StaticSummary:
    """Every static figure of ``mode`` at ``voltage_V``."""
    check_voltage(voltage_V)
    length = free_length(params, mode, calibration)
    return StaticSummary(
        mode=mode,
        voltage_V=voltage_V,
        free_length_m=length,
        stretch_y=length / params.layer_length_y_m,
        k_actuator_N_per_m=actuator_stiffness(params, mode, calibration),
        k_tensioner_N_per_m=tensioner_stiffness(params, mode, calibration),
        natural_frequency_Hz=natural_frequency(params, mode, calibration),
        displacement_m=static_displacement(params, voltage_V, mode, calibration),
        blocking_force_N=blocking_force(params, voltage_V, mode, calibration),
        cutoff_frequency_Hz=electrical_cutoff(
            params.electrode_resistance_ohm, params.capacitance_F
        ),
    )
