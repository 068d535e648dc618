"""Geometry of the TS-DEA, and everything that follows from it together.

A designer changes the elastomer: its active width and length (as cut, before the
prestretch), the layer count, the layer thickness (as spin-coated) and the prestretch.
:class:`Geometry` holds those, the materials, the electrodes and the tensioning
mechanism; :func:`parameters` turns it into the :class:`~drive.dea.params.TSDEAParameters`
every other part of drive-sim reads, with the capacitance and the electrode resistance
*derived* rather than given; :func:`derive` lists every figure that follows.

What is fixed, derived and calibrated, beside the paper
---------------------------------------------------------

Fixed unless the user changes them (Table 2): the **tensioning mechanism** (PETG,
E = 2.4 GPa, t_t = 1 mm, w = 0.3 mm, θ = 77.8°, l = 16.3 mm, h = 40 mm, so its stiffness
eq. 5 and its mass), the elastomer's Gent constants (μ_1 = 23 kPa, J_1 = 97) and its
permittivity (ε_r = 3), and the three fitted factors of the ``calibrated`` reading
(:data:`~drive.dea.params.PAPER_CALIBRATION`: force, tensioner stiffness and effective
mass), which are properties of how the actuator is built, not of its size.

Derived from the geometry (at the default geometry, beside the paper):

============================  ==================================  ===================
quantity                      how                                  default / paper
============================  ==================================  ===================
tensioner length L_t_y        λ_y · L_a_y (layers bonded to the    35 mm / 35 mm
                              uncompressed tensioner at their
                              prestretch)
free length l_DEA, λ_y        F_t_y = F_a_y (eq. 1, 2, 6)           33.89 mm, 2.421 / -
capacitance C                 κ_C · n ε l_x l_DEA / l_z             1.69 nF / 1.69 nF
electrode resistance R        (2/(3n)) · R_s · l_DEA / l_x          0.41 MΩ / 0.41 MΩ
RC cutoff (eq. 8)             1 / (2π R C)                          229.7 Hz / 230 Hz
layer stiffness k_a           dF_a/dl at l_DEA (tangent)            6.65 N/m / -
voltage force, blocking force Maxwell stress · η_v (eq. 4 reading)  15.0 mN / 15 mN
static displacement           F_t + F_v = F_a at 220 V              82.0 µm / 82 µm
mass m                        frame + n ρ L_a_x L_a_y L_a_z         1.2 g / 1.2 g
natural frequency             eq. 7, tangent k_a + κ_t k_t,         86.0 Hz / 86 Hz
                              m_eff = mass_factor · m
============================  ==================================  ===================

(l_x = λ_x L_a_x is the bonded width, l_z = L_a_z/(λ_x λ_y) the thickness at the free
length; the force balance, stiffness, voltage force and frequency are those of
:mod:`drive.dea.statics`, unchanged.)

Calibrated to the paper's measurements at its geometry (each a field with its source):

* ``capacitance_factor`` κ_C = 0.0970, to the measured 1.69 nF. **The printed geometry does
  not reproduce the measured capacitance**: four layers of 40 × 35 mm at 8 µm with
  ε_r = 3 are 18.6 nF as bonded, 17.4 nF at the free length, ten times 1.69 nF. The paper
  gives no electrode layout. Calibrating ε_r instead would need ε_r = 0.29, below vacuum's
  1: not physical. We read κ_C as the fraction of each layer's length that is electroded
  and active. What the unelectroded rest of the length is decides the voltage force
  (:func:`voltage_force_readings`, from the energy, F = ½ U² dC/dl):

  - ``rigid`` (the reading used): the passive part does not stretch (bonded to the frame
    or stiffened by the adhesive), the electroded part spans the free length's change, and
    F = C U² / (κ_C l_DEA), the Maxwell stress across the full width: 24.7 mN at 220 V,
    so the force factor 0.60 fitted to the measured 15 mN is below 1, as a factor of an
    ideal stress should be.
  - ``elastomer``: the passive part is elastomer in series and takes its share of the
    stretch, so the force scales with the electroded fraction: F = C U² / l_DEA = 2.4 mN at
    1.69 nF, 220 V, 33.9 mm, and the measured 15 mN would need a factor of 6.2, more force
    than the Maxwell stress can give. The measurement rules this reading out, unless the
    capacitance is low for another reason (thicker layers than printed).

  A coverage short in the width would cut the force as the elastomer reading does.
  Both readings give F ∝ C / l at a fixed κ_C, so once the factor is fitted to 15 mN the
  what-if studies (which hold κ_C fixed as a property of the build) give the same answer
  under either; only the factor differs (tests/unit/test_geometry.py checks it). C then
  scales as n · area / thickness.
* ``electrode_sheet_resistance_ohm`` R_s = 2.90 MΩ/sq, to the measured 0.41 MΩ, with the
  electrode shape read as follows (estimates, named below): each layer's two electrodes
  (charge enters one and leaves the other) are fed along the end edge bonded to the
  tensioner, so the current runs along Y through the layer's length over its full width;
  a sheet fed along one edge behaves, below its own distributed-RC cutoff, as one third of
  its end-to-end resistance (:data:`ELECTRODE_DISTRIBUTION_FACTOR`); the n layers are in
  parallel. Then R ∝ R_s · l_DEA / (l_x · n): narrowing the layers or dropping layers
  raises R as it lowers C, and RC stays 0.69 ms. Had the electrodes been fed along a long
  side, R would follow l_x / l_DEA instead (RC ∝ width²); the paper does not say. 2.9 MΩ/sq
  is high but plausible for a thin MWCNT film after a 2.5 × 2.5 prestretch (the stretch's
  own effect on R_s is not modelled: a new prestretch keeps R_s).

The moving mass: the paper's 1.2 g is the whole TS-DEA; the elastomer layers are
n ρ L_a_x L_a_y L_a_z = 0.048 g of it (Ecoflex 00-30, 1.07 g/cm³), the rest (tensioner,
adhesive, electrodes: ``frame_mass_kg`` = 1.152 g) is fixed. The effective mass of eq. 7
is ``mass_factor`` × that total, as in :mod:`drive.dea.statics`.

Scaling the area (:func:`scaled`): ``by="width"`` scales the active width only. The length
along the actuation axis is the tensioner's span, and the tensioner is fixed; so the
Gent pretension, the layer stiffness, the voltage force, C and 1/R scale with the width,
while the tensioner (177 of the 183 N/m at the paper's design) holds the resonance near
86 Hz. ``by="layers"`` drops whole layers: the same laws in n, in steps of one layer.
With ``tensioner="scaled"`` the frame is narrowed too (``linkage_sets``, fewer linkages in
parallel: k_t and the frame mass times the fraction), a smaller copy of the actuator across
its width: the static stroke and the resonance stay, the forces and C scale.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Literal

from drive.dea import statics
from drive.dea.params import (
    AS_PUBLISHED,
    PAPER,
    PAPER_CALIBRATION,
    PAPER_MEASURED,
    PAPER_VOLTAGE_V,
    TABLE2,
    VACUUM_PERMITTIVITY_F_PER_M,
    Calibration,
    TSDEAParameters,
    check_field_names,
    check_in_range,
    cited_field,
    field_info_of,
    field_names_of,
)
from drive.errors import DriveError, InputError

ScaleBy = Literal["width", "layers"]
SCALE_BY: tuple[ScaleBy, ...] = ("width", "layers")
TensionerScaling = Literal["fixed", "scaled"]
TENSIONER_SCALING: tuple[TensionerScaling, ...] = ("fixed", "scaled")

ELECTRODE_DISTRIBUTION_FACTOR = 1.0 / 3.0
"""Effective series resistance of one electrode over its end-to-end resistance [1].

A resistive sheet charging a capacitance spread evenly under it, fed along one edge, is a
distributed RC line; far below its own cutoff it acts as one third of its end-to-end
resistance in series with the whole capacitance. Estimate: 1/3 for a feed along one edge,
1/12 for a feed along both ends, up to 1 for a lumped end-to-end path. R_s is calibrated
through it, so its value moves R_s and none of the predictions; only the scaling
R ∝ l_DEA/(l_x n) (the feed edge) matters."""

ELECTRODES_PER_LAYER = 2
"""Electrodes a layer's charging current passes in series [1]: in through one face, out
through the other. Like :data:`ELECTRODE_DISTRIBUTION_FACTOR` it only rescales R_s."""

ELASTOMER_DENSITY_KG_PER_M3 = 1070.0
"""Density of Ecoflex 00-30 [kg/m³]: specific gravity 1.07 (Smooth-On technical bulletin).
Uncertainty ±5 % (cure, the MWCNT electrodes and the adhesive are not counted)."""

CAPACITANCE_FACTOR = 0.09697602203643925
"""κ_C fitted by :func:`fit_electrodes` to the measured 1.69 nF at the default geometry
[1]; ``tests/unit/test_geometry.py`` refits it."""

ELECTRODE_SHEET_RESISTANCE_OHM = 2903335.117464143
"""R_s fitted by :func:`fit_electrodes` to the measured 0.41 MΩ at the default geometry
[Ω per square]; ``tests/unit/test_geometry.py`` refits it."""

FRAME_MASS_KG = PAPER.mass_kg - (
    PAPER.layer_count
    * ELASTOMER_DENSITY_KG_PER_M3
    * PAPER.layer_length_x_m
    * PAPER.layer_length_y_m
    * PAPER.layer_thickness_m
)
"""Mass of the TS-DEA other than its elastomer layers [kg]: the paper's 1.2 g less the four
16 × 14 × 0.05 mm Ecoflex layers (0.048 g), 1.152 g. Derived; fixed when the layers are
scaled (tensioner, adhesive and electrodes)."""


def _g(
    default: Any,
    unit: str,
    source: str,
    *,
    low: float,
    high: float,
    low_open: bool = True,
    uncertainty: str = AS_PUBLISHED,
    symbol: str = "",
    role: str = "input",
) -> Any:
    """A geometry field; its metadata is read by :func:`check_geometry` and by :mod:`drive.scene.model`."""
    return cited_field(
        default,
        unit,
        source,
        low=low,
        high=high,
        uncertainty=uncertainty,
        low_open=low_open,
        symbol=symbol,
        role=role,
        doc=f"{source} [{unit}]",
    )


@dataclass(frozen=True)
class Geometry:
    """The TS-DEA's elastomer geometry, its materials, electrodes and tensioning mechanism.

    Lengths are in metres, as cut before the prestretch (Table 2's frame); the bonded
    sizes are properties. ``role`` in each field's metadata says whether it is a design
    input, a fixed property of the build or a value calibrated to the paper.

    Attributes
    ----------
    active_width_m : float
        L_a_x, the layer's width across the actuation axis, as cut [m].
    active_length_m : float
        L_a_y, the layer's length along the actuation axis, as cut [m].
    layer_count : int
        n, the elastomer layers (both sides of the dual sandwich together) [1].
    layer_thickness_m : float
        L_a_z, as spin-coated [m].
    prestretch_x, prestretch_y : float
        λ_x, λ_y of the biaxial prestretch [1].
    """

    # the elastomer layers: what a designer changes
    active_width_m: float = _g(16e-3, "m", TABLE2 + " (L_a_x)", low=0.0, high=1.0)
    active_length_m: float = _g(14e-3, "m", TABLE2 + " (L_a_y)", low=0.0, high=1.0)
    layer_count: int = _g(4, "1", "paper section 2 (four layers)", low=1, high=100, low_open=False)
    layer_thickness_m: float = _g(50e-6, "m", TABLE2 + " (L_a_z)", low=0.0, high=1e-2)
    prestretch_x: float = _g(2.5, "1", TABLE2 + " (lambda_a_x)", low=1.0, high=10.0, low_open=False)
    prestretch_y: float = _g(2.5, "1", TABLE2 + " (lambda_a_y)", low=1.0, high=10.0, low_open=False)
    # the elastomer material: fixed unless changed
    relative_permittivity: float = _g(
        3.0, "1", TABLE2 + " (epsilon)", low=1.0, high=1000.0, low_open=False, role="fixed"
    )
    shear_modulus_Pa: float = _g(23000.0, "Pa", TABLE2 + " (mu_1)", low=0.0, high=1e9, role="fixed")
    gent_limit: float = _g(97.0, "1", TABLE2 + " (J_1)", low=0.0, high=1e6, role="fixed")
    elastomer_density_kg_per_m3: float = _g(
        ELASTOMER_DENSITY_KG_PER_M3,
        "kg/m3",
        "Ecoflex 00-30 specific gravity 1.07 (Smooth-On)",
        low=0.0,
        high=1e5,
        uncertainty="±5 % (estimate)",
        role="fixed",
    )
    # the electrodes: calibrated to the paper's 1.69 nF and 0.41 MOhm
    capacitance_factor: float = _g(
        CAPACITANCE_FACTOR,
        "1",
        "fitted to the measured 1.69 nF (section 4.2); read as the electroded fraction of "
        "each layer's length",
        low=0.0,
        high=1.0,
        uncertainty="fit to one measurement; its reading (coverage, permittivity, thickness) "
        "is unknown",
        role="calibrated",
    )
    electrode_sheet_resistance_ohm: float = _g(
        ELECTRODE_SHEET_RESISTANCE_OHM,
        "ohm",
        "fitted to the measured 0.41 MOhm (section 4.2) through the electrode shape of "
        "drive.dea.geometry",
        low=0.0,
        high=1e12,
        uncertainty="fit to one measurement; the feed edge is an estimate",
        role="calibrated",
    )
    # the tensioning mechanism: fixed unless changed
    tensioner_modulus_Pa: float = _g(
        2.4e9, "Pa", TABLE2 + " (E, PETG)", low=0.0, high=1e12, role="fixed"
    )
    tensioner_thickness_m: float = _g(1e-3, "m", TABLE2 + " (t_t)", low=0.0, high=1.0, role="fixed")
    linkage_width_m: float = _g(0.3e-3, "m", TABLE2 + " (w)", low=0.0, high=1.0, role="fixed")
    linkage_angle_deg: float = _g(
        77.8, "deg", TABLE2 + " (theta)", low=0.0, high=90.0, role="fixed"
    )
    linkage_length_m: float = _g(16.3e-3, "m", TABLE2 + " (l)", low=0.0, high=1.0, role="fixed")
    tensioner_width_m: float = _g(40e-3, "m", TABLE2 + " (h)", low=0.0, high=1.0, role="fixed")
    linkage_sets: float = _g(
        1.0,
        "1",
        "the paper's frame (1); a narrower frame of the same linkages has fewer in parallel",
        low=0.0,
        high=100.0,
        uncertainty="a design choice, not a measurement",
        role="fixed",
    )
    frame_mass_kg: float = _g(
        FRAME_MASS_KG,
        "kg",
        "Table 2's 1.2 g less the elastomer layers (derived at the paper's geometry)",
        low=0.0,
        high=10.0,
        low_open=False,
        uncertainty="±0.003 g from the elastomer density",
        role="fixed",
    )

    def __post_init__(self) -> None:
        check_geometry(self)

    # bonded sizes ------------------------------------------------------------------------
    @property
    def bonded_width_m(self) -> float:
        """l_a_x = λ_x L_a_x, the layer width held by the frame [m] (40 mm)."""
        return self.prestretch_x * self.active_width_m

    @property
    def bonded_length_m(self) -> float:
        """λ_y L_a_y, the layer length as bonded, also the tensioner's length L_t_y [m] (35 mm)."""
        return self.prestretch_y * self.active_length_m

    @property
    def bonded_thickness_m(self) -> float:
        """L_a_z / (λ_x λ_y), the layer thickness as bonded [m] (8 µm)."""
        return self.layer_thickness_m / (self.prestretch_x * self.prestretch_y)

    @property
    def bonded_area_m2(self) -> float:
        """Area of one layer as bonded, l_a_x · λ_y L_a_y [m²] (40 × 35 mm = 1400 mm²)."""
        return self.bonded_width_m * self.bonded_length_m

    @property
    def elastomer_mass_kg(self) -> float:
        """n ρ L_a_x L_a_y L_a_z, the layers' mass (volume is kept by the stretch) [kg]."""
        return (
            self.layer_count
            * self.elastomer_density_kg_per_m3
            * self.active_width_m
            * self.active_length_m
            * self.layer_thickness_m
        )

    @property
    def mass_kg(self) -> float:
        """Mass of the TS-DEA, frame (times ``linkage_sets``) plus layers [kg] (1.2 g)."""
        return self.frame_mass_kg * self.linkage_sets + self.elastomer_mass_kg


def field_names() -> list[str]:
    """Names of the fields of :class:`Geometry`."""
    return field_names_of(Geometry)


def field_info(name: str) -> dict[str, Any]:
    """Unit, source, uncertainty, role and allowed range of one geometry field."""
    return field_info_of(Geometry, "geometry field", name)


_INT_FIELDS = ("layer_count",)


def check_geometry(geometry: Geometry) -> None:
    """Raise :class:`InputError` naming the field unless every value is in its range.

    Only the ranges of the fields; whether the geometry has a force balance at all is
    for :func:`parameters` (a :class:`DriveError` from the statics).
    """
    for f in dataclasses.fields(geometry):
        value = getattr(geometry, f.name)
        meta = f.metadata
        if f.name in _INT_FIELDS and (isinstance(value, bool) or not isinstance(value, int)):
            raise InputError(f.name, value, "a whole number")
        check_in_range(
            f.name, value, meta["unit"], meta["low"], meta["high"], low_open=meta["low_open"]
        )


def with_changes(base: Geometry, changes: dict[str, float]) -> Geometry:
    """A copy of ``base`` with some fields replaced, checked.

    Raises
    ------
    InputError
        For an unknown name (with the closest valid one) or a value out of range.
    """
    check_field_names(Geometry, "geometry field", changes)
    values: dict[str, Any] = {}
    for key, value in changes.items():
        if key == "layer_count":
            if isinstance(value, bool) or not float(value).is_integer():
                raise InputError(key, value, "a whole number")
            values[key] = int(value)
        else:
            values[key] = value
    return dataclasses.replace(base, **values)


PAPER_GEOMETRY = Geometry()
"""The UTS-Robot paper's TS-DEA geometry (Table 2), with the calibrated electrodes."""


# Derived quantities --------------------------------------------------------------------------
def mechanical_parameters(geometry: Geometry) -> TSDEAParameters:
    """The TS-DEA parameters of a geometry with the paper's R and C (its mechanics only).

    The tensioner's length is the layers' bonded length λ_y L_a_y (35 mm at the default:
    Table 2's L_t_y); the mass is the frame's plus the layers'.
    """
    return TSDEAParameters(
        layer_length_x_m=geometry.active_width_m,
        layer_length_y_m=geometry.active_length_m,
        layer_thickness_m=geometry.layer_thickness_m,
        prestretch_x=geometry.prestretch_x,
        prestretch_y=geometry.prestretch_y,
        layer_count=float(geometry.layer_count),
        tensioner_length_m=geometry.bonded_length_m,
        shear_modulus_Pa=geometry.shear_modulus_Pa,
        gent_limit=geometry.gent_limit,
        # eq. 5 is linear in E: n linkage sets in parallel are n times its stiffness
        tensioner_modulus_Pa=geometry.tensioner_modulus_Pa * geometry.linkage_sets,
        tensioner_thickness_m=geometry.tensioner_thickness_m,
        linkage_width_m=geometry.linkage_width_m,
        linkage_angle_rad=math.radians(geometry.linkage_angle_deg),
        linkage_length_m=geometry.linkage_length_m,
        tensioner_width_m=geometry.tensioner_width_m,
        mass_kg=geometry.mass_kg,
        relative_permittivity=geometry.relative_permittivity,
        electrode_resistance_ohm=PAPER.electrode_resistance_ohm,
        capacitance_F=PAPER.capacitance_F,
    )


def _free_length_m(geometry: Geometry, calibration: Calibration) -> float:
    return statics.free_length(mechanical_parameters(geometry), "calibrated", calibration)


def nominal_capacitance_F(geometry: Geometry, free_length_m: float) -> float:
    """Parallel-plate capacitance of the n layers at a layer length, fully electroded [F].

    Parameters
    ----------
    geometry : Geometry
        The geometry.
    free_length_m : float
        The layer length l_a_y at which the layers sit (the free length l_DEA) [m].

    Notes
    -----
    n ε l_x l_a_y / l_z with l_x = λ_x L_a_x and l_z = L_a_z / (λ_x λ_y), λ_y = l_a_y/L_a_y:
    the layers at the free state, where the paper measured 1.69 nF (at 0 V).
    """
    eps = geometry.relative_permittivity * VACUUM_PERMITTIVITY_F_PER_M
    stretch_y = free_length_m / geometry.active_length_m
    thickness = geometry.layer_thickness_m / (geometry.prestretch_x * stretch_y)
    return geometry.layer_count * eps * geometry.bonded_width_m * free_length_m / thickness


ForceReading = Literal["rigid", "elastomer"]
FORCE_READINGS: tuple[str, ...] = ("rigid", "elastomer")
"""The readings of the unelectroded part of each layer's length (see the module)."""


def voltage_force_readings(
    geometry: Geometry, voltage_V: float = 220.0, calibration: Calibration = PAPER_CALIBRATION
) -> dict[str, float]:
    """The voltage force at the free length without a force factor, under each reading of
    the unelectroded length [N]: ``rigid``, C U² / (κ_C l_DEA) (the Maxwell stress across
    the full width, what :mod:`drive.dea.statics` scales by its force factor), and
    ``elastomer``, C U² / l_DEA (a passive elastomer segment in series). ``C`` is the
    geometry's capacitance (κ_C times :func:`nominal_capacitance_F`), ``voltage_V`` [V]."""
    free = _free_length_m(geometry, calibration)
    capacitance = geometry.capacitance_factor * nominal_capacitance_F(geometry, free)
    elastomer = capacitance * voltage_V**2 / free
    return {"rigid": elastomer / geometry.capacitance_factor, "elastomer": elastomer}


def electrode_squares(geometry: Geometry, free_length_m: float) -> float:
    """Squares of one electrode along its current path, l_DEA / l_x [1].

    Notes
    -----
    The electrode is fed along the end edge bonded to the tensioner: the current runs
    along Y (the layer's length at the free state) over the bonded width l_x.
    """
    return free_length_m / geometry.bonded_width_m


def electrode_resistance_ohm_of(geometry: Geometry, free_length_m: float) -> float:
    """Series resistance of the n layers' electrodes [Ω].

    Notes
    -----
    R = k_d · e · R_s · (l_DEA / l_x) / n with k_d = :data:`ELECTRODE_DISTRIBUTION_FACTOR`
    (1/3), e = :data:`ELECTRODES_PER_LAYER` (2) and the n layers in parallel.
    """
    return (
        ELECTRODE_DISTRIBUTION_FACTOR
        * ELECTRODES_PER_LAYER
        * geometry.electrode_sheet_resistance_ohm
        * electrode_squares(geometry, free_length_m)
        / geometry.layer_count
    )


def parameters(geometry: Geometry, calibration: Calibration = PAPER_CALIBRATION) -> TSDEAParameters:
    """The full TS-DEA parameter set of a geometry: mechanics, capacitance and resistance.

    Raises
    ------
    DriveError
        When the geometry has no free state (the tensioner cannot hold the layers' tension,
        or the layers lock at the Gent limit).
    """
    free = _free_length_m(geometry, calibration)
    capacitance = geometry.capacitance_factor * nominal_capacitance_F(geometry, free)
    resistance = electrode_resistance_ohm_of(geometry, free)
    return dataclasses.replace(
        mechanical_parameters(geometry),
        capacitance_F=capacitance,
        electrode_resistance_ohm=resistance,
    )


def fit_electrodes(
    geometry: Geometry = PAPER_GEOMETRY,
    capacitance_F: float = 1.69e-9,
    resistance_ohm: float = 0.41e6,
    calibration: Calibration = PAPER_CALIBRATION,
) -> tuple[float, float]:
    """κ_C and R_s that give ``capacitance_F`` and ``resistance_ohm`` at ``geometry``.

    Returns
    -------
    (capacitance_factor, electrode_sheet_resistance_ohm) : tuple of float
        [1] and [Ω per square].
    """
    free = _free_length_m(geometry, calibration)
    kappa = capacitance_F / nominal_capacitance_F(geometry, free)
    unit = dataclasses.replace(geometry, electrode_sheet_resistance_ohm=1.0)
    sheet = resistance_ohm / electrode_resistance_ohm_of(unit, free)
    return kappa, sheet


@dataclass(frozen=True)
class Derived:
    """Everything that follows from one geometry, SI units (``calibrated`` reading)."""

    bonded_area_m2: float
    """One layer as bonded [m²]."""
    bonded_thickness_m: float
    """One layer as bonded [m]."""
    free_length_m: float
    """l_DEA [m]."""
    stretch_y: float
    """λ_y at l_DEA [1]."""
    capacitance_F: float
    electrode_resistance_ohm: float
    cutoff_frequency_Hz: float
    """eq. 8 [Hz]."""
    pretension_N: float
    """F_a_y = F_t_y at l_DEA: the Gent force the tensioner holds [N]."""
    k_actuator_N_per_m: float
    """Tangent stiffness of the layers at l_DEA [N/m]."""
    k_tensioner_N_per_m: float
    """eq. 5 times κ_t [N/m]."""
    blocking_force_N: float
    """The voltage force at l_DEA and ``voltage_V`` [N]."""
    displacement_m: float
    """Static displacement at ``voltage_V`` [m]."""
    mass_kg: float
    """The TS-DEA's mass [kg]."""
    moving_mass_kg: float
    """The effective mass of eq. 7 [kg]."""
    natural_frequency_Hz: float
    """eq. 7 [Hz]."""
    voltage_V: float
    """The voltage of the force and displacement [V]."""

    def as_dict(self) -> dict[str, float]:
        """The figures by name (SI units)."""
        return dataclasses.asdict(self)


def derive(
    geometry: Geometry,
    voltage_V: float = PAPER_VOLTAGE_V,
    calibration: Calibration = PAPER_CALIBRATION,
) -> Derived:
    """Every figure that follows from ``geometry`` at ``voltage_V`` [V]."""
    params = parameters(geometry, calibration)
    free = statics.free_length(params, "calibrated", calibration)
    return Derived(
        bonded_area_m2=geometry.bonded_area_m2,
        bonded_thickness_m=geometry.bonded_thickness_m,
        free_length_m=free,
        stretch_y=free / geometry.active_length_m,
        capacitance_F=params.capacitance_F,
        electrode_resistance_ohm=params.electrode_resistance_ohm,
        cutoff_frequency_Hz=statics.electrical_cutoff(
            params.electrode_resistance_ohm, params.capacitance_F
        ),
        pretension_N=statics.actuator_force_y(params, free),
        k_actuator_N_per_m=statics.actuator_stiffness(params, "calibrated", calibration),
        k_tensioner_N_per_m=statics.tensioner_stiffness(params, "calibrated", calibration),
        blocking_force_N=statics.blocking_force(params, voltage_V, "calibrated", calibration),
        displacement_m=statics.static_displacement(params, voltage_V, "calibrated", calibration),
        mass_kg=params.mass_kg,
        moving_mass_kg=statics.moving_mass(params, "calibrated", calibration),
        natural_frequency_Hz=statics.natural_frequency(params, "calibrated", calibration),
        voltage_V=voltage_V,
    )


PAPER_VALUES: dict[str, tuple[float, str]] = {
    "capacitance_F": (1.69e-9, "section 4.2 (ModuLab XM, 50-100 Hz)"),
    "electrode_resistance_ohm": (0.41e6, "section 4.2 (ModuLab XM, 50-100 Hz)"),
    "cutoff_frequency_Hz": (PAPER_MEASURED["cutoff_frequency_Hz"].value, "section 4.2, eq. 8"),
    "blocking_force_N": (PAPER_MEASURED["blocking_force_N"].value, "section 4.1, at 220 V"),
    "displacement_m": (PAPER_MEASURED["displacement_m"].value, "section 4.1, at 220 V"),
    "natural_frequency_Hz": (PAPER_MEASURED["natural_frequency_Hz"].value, "section 4.1"),
    "mass_kg": (PAPER.mass_kg, "Table 2"),
}
"""The paper's numbers the default geometry must reproduce, with where it gives them."""


def scaled(
    geometry: Geometry,
    fraction: float,
    by: ScaleBy = "width",
    tensioner: TensionerScaling = "fixed",
) -> Geometry:
    """The geometry with its active area (``width``) or layer count (``layers``) times
    ``fraction``.

    Parameters
    ----------
    fraction : float
        In (0, 1] for ``layers`` (it must give a whole number of layers, at least one);
        in (0, 10] for ``width`` [1].
    by : {"width", "layers"}
        What is scaled: the active width (the length along the actuation axis is the
        fixed tensioner's span), or the layer count.
    tensioner : {"fixed", "scaled"}
        ``fixed`` (default): the tensioning mechanism stays the paper's. ``scaled``: it is
        narrowed with the layers, ``linkage_sets`` times ``fraction``: its stiffness and
        the frame's mass scale with the area, so the pretension, the stiffness and the
        mass all keep their proportions (a smaller copy of the actuator across its width).

    Raises
    ------
    InputError
        Naming ``fraction`` or ``by``.
    """
    if by not in SCALE_BY:
        raise InputError("by", by, f"one of {', '.join(SCALE_BY)}")
    if tensioner not in TENSIONER_SCALING:
        raise InputError("tensioner", tensioner, f"one of {', '.join(TENSIONER_SCALING)}")
    if isinstance(fraction, bool) or not isinstance(fraction, (int, float)):
        raise InputError("fraction", fraction, "a number")
    if by == "width":
        if not (math.isfinite(fraction) and 0.0 < fraction <= 10.0):
            raise InputError("fraction", fraction, "must lie in (0, 10] (of the active width)")
        out = dataclasses.replace(geometry, active_width_m=geometry.active_width_m * fraction)
        return _frame(out, fraction, tensioner)
    count = fraction * geometry.layer_count
    if not (math.isfinite(count) and abs(count - round(count)) < 1e-9 and round(count) >= 1):
        allowed = ", ".join(
            f"{k}/{geometry.layer_count}" for k in range(1, geometry.layer_count + 1)
        )
        raise InputError(
            "fraction",
            fraction,
            f"with by = 'layers' a whole number of the {geometry.layer_count} layers: {allowed}",
        )
    if round(count) > 100:
        raise InputError("fraction", fraction, "at most 100 layers")
    return _frame(dataclasses.replace(geometry, layer_count=round(count)), fraction, tensioner)


def _frame(geometry: Geometry, fraction: float, tensioner: TensionerScaling) -> Geometry:
    if tensioner == "fixed":
        return geometry
    return dataclasses.replace(geometry, linkage_sets=geometry.linkage_sets * fraction)


def check_physical(geometry: Geometry, what: str = "geometry") -> Derived:
    """:func:`derive`, with a geometry that has no free state refused as an
    :class:`InputError` naming ``what`` (for inputs checked before any run)."""
    try:
        return derive(geometry)
    except InputError:
        raise
    except DriveError as err:
        raise InputError(
            what, describe_changes(geometry), f"a TS-DEA with a free state: {err}"
        ) from None


def describe_changes(geometry: Geometry) -> str:
    """The fields of ``geometry`` that differ from the paper's, as ``name=value``."""
    diffs = [
        f"{f.name}={getattr(geometry, f.name):.6g}"
        for f in dataclasses.fields(geometry)
        if getattr(geometry, f.name) != getattr(PAPER_GEOMETRY, f.name)
    ]
    return ", ".join(diffs) or "the paper's"
