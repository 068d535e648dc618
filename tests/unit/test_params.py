"""The parameter set: cited values, SI conversion, validation of bad input."""

from __future__ import annotations

import dataclasses
import math

import pytest

from drive.dea.params import PAPER, TSDEAParameters, parameter_info, parameter_names, with_overrides
from drive.errors import InputError


def test_table2_values_in_si() -> None:
    assert PAPER.layer_length_x_m == pytest.approx(16e-3)
    assert PAPER.layer_length_y_m == pytest.approx(14e-3)
    assert PAPER.layer_thickness_m == pytest.approx(50e-6)
    assert PAPER.linkage_angle_rad == pytest.approx(math.radians(77.8))
    assert PAPER.mass_kg == pytest.approx(1.2e-3)
    assert PAPER.permittivity_F_per_m == pytest.approx(3 * 8.85e-12)


def test_prestretched_geometry_matches_paper_text() -> None:
    # section 2: 50 um stretched 2.5 x 2.5 to 8 um; section 5: each layer 40 mm x 35 mm
    assert PAPER.prestretched_thickness_m == pytest.approx(8e-6)
    assert PAPER.prestretched_width_m == pytest.approx(40e-3)
    assert PAPER.prestretched_length_m == pytest.approx(35e-3)
    # 27.5 V/um at 220 V, section 4.1
    assert 220.0 / PAPER.prestretched_thickness_m == pytest.approx(27.5e6)


def test_every_parameter_is_cited_with_unit_and_range() -> None:
    for name in parameter_names():
        info = parameter_info(name)
        assert info["unit"] and info["source"] and info["uncertainty"]
        assert info["low"] < info["high"]


@pytest.mark.parametrize(
    ("name", "value", "fragment"),
    [
        ("prestretch_x", 0.9, "[1, 10]"),
        ("prestretch_y", 0.5, "[1, 10]"),
        ("mass_kg", 0.0, "(0, 10] kg"),
        ("capacitance_F", -1e-9, "(0, 0.001] F"),
        ("shear_modulus_Pa", float("nan"), "Pa"),
    ],
)
def test_out_of_range_value_is_refused_naming_the_field(
    name: str, value: float, fragment: str
) -> None:
    with pytest.raises(InputError) as info:
        with_overrides(PAPER, {name: value})
    assert info.value.field == name
    assert name in str(info.value) and fragment in str(info.value)


def test_unknown_parameter_suggests_closest() -> None:
    with pytest.raises(InputError) as info:
        with_overrides(PAPER, {"mas_kg": 1e-3})
    assert "did you mean 'mass_kg'" in str(info.value)


def test_non_number_is_refused() -> None:
    with pytest.raises(InputError, match="layer_count"):
        TSDEAParameters(layer_count="four")  # type: ignore[arg-type]


def test_overrides_return_a_new_frozen_set() -> None:
    lighter = with_overrides(PAPER, {"mass_kg": 1.0e-3})
    assert lighter.mass_kg == 1.0e-3 and PAPER.mass_kg == 1.2e-3
    with pytest.raises(dataclasses.FrozenInstanceError):
        lighter.mass_kg = 2.0  # type: ignore[misc]
