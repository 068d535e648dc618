"""Named, cited parameter sets of the TS-DEA (paper Table 2 and section 4.2).

Every field carries, in its dataclass metadata, the unit, the source, the
uncertainty (for estimates) and the range the model accepts. ``PAPER`` is the
parameter set of the UTS-Robot paper; :func:`with_overrides` derives a new set
from it and validates the result.

Units are SI throughout: the paper's Table 2 gives millimetres, grams, degrees
and GPa, converted here once.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any, Literal

from drive.errors import InputError, unknown_name_error

Mode = Literal["as_printed", "calibrated"]
MODES: tuple[Mode, ...] = ("as_printed", "calibrated")

VACUUM_PERMITTIVITY_F_PER_M = 8.85e-12
"""ε0 as the paper rounds it in Table 2 [F/m]."""

TABLE2 = "UTS-Robot paper, Table 2"


AS_PUBLISHED = "as published (no tolerance given)"
"""The uncertainty of a value the paper gives without a tolerance."""


def cited_field(
    default: Any,
    unit: str,
    source: str,
    *,
    low: float,
    high: float,
    uncertainty: str = AS_PUBLISHED,
    **extra: Any,
) -> Any:
    """A dataclass field whose metadata holds its unit, source, uncertainty and range.

    ``extra`` adds keys after those (how the lower bound counts, a symbol, ...); shared by
    :class:`TSDEAParameters` and :class:`drive.dea.geometry.Geometry`.
    """
    return field(
        default=default,
        metadata={
            "unit": unit,
            "source": source,
            "uncertainty": uncertainty,
            "low": low,
            "high": high,
            **extra,
        },
    )


def _p(
    default: float,
    unit: str,
    source: str,
    *,
    low: float,
    high: float,
    low_inclusive: bool = False,
    uncertainty: str = AS_PUBLISHED,
    symbol: str = "",
) -> Any:
    return cited_field(
        default,
        unit,
        source,
        low=low,
        high=high,
        uncertainty=uncertainty,
        low_inclusive=low_inclusive,
        symbol=symbol,
    )


@dataclass(frozen=True)
class TSDEAParameters:
    """Geometry, materials and electrical values of the TS-DEA.

    Attributes are in SI units; the unit of each is in its name or in
    ``parameter_info(name)``. Construction validates every value against its
    allowed range and raises :class:`~drive.errors.InputError` naming the field.
    """

    layer_length_x_m: float = _p(16e-3, "m", TABLE2, low=0, high=1, symbol="L_a_x")
    layer_length_y_m: float = _p(14e-3, "m", TABLE2, low=0, high=1, symbol="L_a_y")
    layer_thickness_m: float = _p(0.05e-3, "m", TABLE2, low=0, high=1e-2, symbol="L_a_z")
    prestretch_x: float = _p(
        2.5, "1", TABLE2, low=1, high=10, low_inclusive=True, symbol="lambda_a_x"
    )
    prestretch_y: float = _p(
        2.5, "1", TABLE2, low=1, high=10, low_inclusive=True, symbol="lambda_a_y (pre)"
    )
    layer_count: float = _p(
        4, "1", "paper section 2 and eq. 2 (factor 4)", low=1, high=100, low_inclusive=True
    )
    tensioner_length_m: float = _p(35e-3, "m", TABLE2, low=0, high=1, symbol="L_t_y")
    shear_modulus_Pa: float = _p(
        23000,
        "Pa",
        TABLE2 + " (printed without a unit; Pa assumed: Ecoflex 00-30 is tens of kPa)",
        low=0,
        high=1e9,
        symbol="mu_1",
    )
    gent_limit: float = _p(97, "1", TABLE2, low=0, high=1e6, symbol="J_1")
    tensioner_modulus_Pa: float = _p(2.4e9, "Pa", TABLE2 + " (PETG)", low=0, high=1e12, symbol="E")
    tensioner_thickness_m: float = _p(1e-3, "m", TABLE2, low=0, high=1, symbol="t_t")
    linkage_width_m: float = _p(0.3e-3, "m", TABLE2, low=0, high=1, symbol="w")
    linkage_angle_rad: float = _p(
        math.radians(77.8), "rad", TABLE2 + " (77.8 deg)", low=0, high=math.pi / 2, symbol="theta"
    )
    linkage_length_m: float = _p(16.3e-3, "m", TABLE2, low=0, high=1, symbol="l")
    tensioner_width_m: float = _p(40e-3, "m", TABLE2, low=0, high=1, symbol="h")
    mass_kg: float = _p(1.2e-3, "kg", TABLE2 + " (mass of the TS-DEA)", low=0, high=10, symbol="m")
    relative_permittivity: float = _p(
        3.0, "1", TABLE2 + " (epsilon = 3 * 8.85e-12 F/m)", low=1, high=1000, low_inclusive=True
    )
    electrode_resistance_ohm: float = _p(
        0.41e6,
        "ohm",
        "paper section 4.2 (ModuLab XM, mean over 50-100 Hz)",
        low=0,
        high=1e12,
        symbol="R",
    )
    capacitance_F: float = _p(
        1.69e-9,
        "F",
        "paper section 4.2 (ModuLab XM, mean over 50-100 Hz)",
        low=0,
        high=1e-3,
        symbol="C",
    )

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            meta = f.metadata
            check_in_range(
                f.name,
                getattr(self, f.name),
                meta["unit"],
                meta["low"],
                meta["high"],
                low_open=not meta["low_inclusive"],
            )

    # Derived geometry -----------------------------------------------------
    @property
    def permittivity_F_per_m(self) -> float:
        """Absolute permittivity ε of the elastomer [F/m]."""
        return self.relative_permittivity * VACUUM_PERMITTIVITY_F_PER_M

    @property
    def prestretched_width_m(self) -> float:
        """l_a_x = λ_x·L_a_x, the layer width held by the frame [m]."""
        return self.prestretch_x * self.layer_length_x_m

    @property
    def prestretched_length_m(self) -> float:
        """l_a_y,pre = λ_y·L_a_y, the layer length when bonded to the tensioner [m]."""
        return self.prestretch_y * self.layer_length_y_m

    @property
    def prestretched_thickness_m(self) -> float:
        """L_a_z/(λ_x·λ_y), 8 µm in the paper [m]."""
        return self.layer_thickness_m / (self.prestretch_x * self.prestretch_y)


def check_in_range(
    name: str, value: object, unit: str, low: float, high: float, *, low_open: bool
) -> None:
    """Raise :class:`InputError` naming ``name`` unless ``value`` is a finite number in
    ``(low, high]`` (``[low, high]`` unless ``low_open``), in ``unit``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputError(name, value, f"a number in [{unit}]")
    low_ok = value > low if low_open else value >= low
    if not (math.isfinite(value) and low_ok and value <= high):
        left = "(" if low_open else "["
        shown = "(dimensionless)" if unit == "1" else unit
        raise InputError(name, value, f"must lie in {left}{low:g}, {high:g}] {shown}")


def field_names_of(cls: Any) -> list[str]:
    """Names of the fields of the dataclass ``cls``."""
    return [f.name for f in dataclasses.fields(cls)]


def field_info_of(cls: Any, kind: str, name: str) -> dict[str, Any]:
    """The metadata of the field ``name`` of the dataclass ``cls``.

    Raises
    ------
    InputError
        For an unknown name, as a ``kind`` (with the closest valid one).
    """
    for f in dataclasses.fields(cls):
        if f.name == name:
            return dict(f.metadata)
    raise unknown_name_error(kind, name, field_names_of(cls))


def check_field_names(cls: Any, kind: str, names: Iterable[str]) -> None:
    """Raise :class:`InputError` (as a ``kind``, with the closest valid name) for the
    first of ``names`` that is not a field of the dataclass ``cls``."""
    known = set(field_names_of(cls))
    for name in names:
        if name not in known:
            raise unknown_name_error(kind, name, known)


@dataclass(frozen=True)
class Calibration:
    """The fitted factors of the ``calibrated`` reading (see :mod:`drive.dea.calibration`).

    Attributes
    ----------
    force_factor
        η_v: multiplies the Maxwell-stress voltage force (our reading of eq. 4).
        Fitted to the 15 mN blocking force at 220 V [1].
    tensioner_stiffness_factor
        κ_t: multiplies eq. 5's stiffness taken in N/m. Fitted to the 82 µm static
        displacement at 220 V [1].
    mass_factor
        m_eff/m: the effective moving mass as a fraction of the 1.2 g TS-DEA mass.
        Fitted to the 86 Hz first resonance [1].
    """

    force_factor: float
    tensioner_stiffness_factor: float
    mass_factor: float


# Fitted by drive.dea.calibration.fit_calibration(PAPER) to 15 mN, 82 µm at
# 220 V and 86 Hz; tests/validation/test_paper.py refits and checks these.
PAPER_CALIBRATION = Calibration(
    force_factor=0.602728170,
    tensioner_stiffness_factor=1.097165786,
    mass_factor=0.523338423,
)

PAPER = TSDEAParameters()
"""The UTS-Robot paper's TS-DEA (Table 2, section 4.2)."""


@dataclass(frozen=True)
class PaperMeasurement:
    """A value the paper reports as measured, with where it says so."""

    value: float
    unit: str
    source: str


PAPER_MEASURED: dict[str, PaperMeasurement] = {
    "displacement_m": PaperMeasurement(82e-6, "m", "section 4.1, Fig. 4a, at 220 V"),
    "blocking_force_N": PaperMeasurement(15e-3, "N", "section 4.1, Fig. 4b, at 220 V"),
    "natural_frequency_Hz": PaperMeasurement(86.0, "Hz", "section 4.1, Fig. 4c (peak response)"),
    "cutoff_frequency_Hz": PaperMeasurement(230.0, "Hz", "section 4.2, eq. 8"),
    "mechanical_power_W": PaperMeasurement(0.03e-3, "W", "section 4.2, at resonance"),
    "efficiency": PaperMeasurement(0.001, "1", "section 4.2, at resonance"),
}
PAPER_VOLTAGE_V = 220.0
"""The voltage of the paper's static measurements and demonstrations [V]."""
PAPER_FREQUENCY_HZ = 86.0
"""The actuation frequency of the paper's demonstrations [Hz]."""


def parameter_names() -> list[str]:
    """Names of the fields of :class:`TSDEAParameters`."""
    return field_names_of(TSDEAParameters)


def parameter_info(name: str) -> dict[str, Any]:
    """Unit, source, uncertainty and allowed range of one parameter."""
    return field_info_of(TSDEAParameters, "parameter", name)


def with_overrides(base: TSDEAParameters, overrides: dict[str, float]) -> TSDEAParameters:
    """A copy of ``base`` with some fields replaced, validated.

    Raises
    ------
    InputError
        For an unknown name (with the closest valid one) or a value out of range.
    """
    check_field_names(TSDEAParameters, "parameter", overrides)
    return dataclasses.replace(base, **overrides)
