"""The TS-DEA geometry (issue 6, point 1): scaling laws, the default geometry against the
paper, and the geometry inside a scene."""

from __future__ import annotations

import dataclasses
import math
import tomllib
from pathlib import Path

import pytest

from drive.analysis import stroke
from drive.dea import dynamics, statics
from drive.dea import geometry as geo
from drive.dea.params import PAPER, PAPER_CALIBRATION, VACUUM_PERMITTIVITY_F_PER_M
from drive.errors import DriveError, InputError
from drive.scene import model as scene_mod

G = geo.PAPER_GEOMETRY
EPS = 3.0 * VACUUM_PERMITTIVITY_F_PER_M
PAPER_DEMO = Path(scene_mod.__file__).parents[1] / "scenes" / "paper-demo.toml"


def _free(g: geo.Geometry) -> float:
    return geo.derive(g).free_length_m


# The default geometry against the paper ------------------------------------------------------
def test_default_geometry_reproduces_the_papers_numbers() -> None:
    d = geo.derive(G)
    assert d.capacitance_F == pytest.approx(1.69e-9, rel=1e-12)
    assert d.electrode_resistance_ohm == pytest.approx(0.41e6, rel=1e-12)
    # eq. 8 with 0.41 Mohm and 1.69 nF is 229.7 Hz; the paper rounds it to 230 Hz
    assert d.cutoff_frequency_Hz == pytest.approx(230.0, abs=0.5)
    # the calibration's factors are stored to 9 digits: 1e-8 covers their rounding
    assert d.blocking_force_N == pytest.approx(15e-3, rel=1e-8)
    assert d.displacement_m == pytest.approx(82e-6, rel=1e-8)
    assert d.natural_frequency_Hz == pytest.approx(86.0, rel=1e-8)
    assert d.mass_kg == pytest.approx(1.2e-3, rel=1e-12)
    assert d.bonded_area_m2 == pytest.approx(40e-3 * 35e-3, rel=1e-12)
    assert d.bonded_thickness_m == pytest.approx(8e-6, rel=1e-12)
    for name, (value, _source) in geo.PAPER_VALUES.items():
        tolerance = 3e-3 if name == "cutoff_frequency_Hz" else 1e-8
        assert getattr(d, name) == pytest.approx(value, rel=tolerance), name


def test_default_geometry_gives_the_papers_parameter_set() -> None:
    params = geo.parameters(G)
    for f in dataclasses.fields(PAPER):
        assert getattr(params, f.name) == pytest.approx(getattr(PAPER, f.name), rel=1e-12), f.name
    assert G.bonded_length_m == pytest.approx(PAPER.tensioner_length_m, rel=1e-12)  # 35 mm


def test_calibrated_electrode_constants_refit() -> None:
    kappa, sheet = geo.fit_electrodes(G)
    assert geo.CAPACITANCE_FACTOR == pytest.approx(kappa, rel=1e-12)
    assert geo.ELECTRODE_SHEET_RESISTANCE_OHM == pytest.approx(sheet, rel=1e-12)
    # what the fit says: the printed layers hold ten times the measured capacitance
    assert 0.09 < kappa < 0.1
    assert 2.5e6 < sheet < 3.5e6


def test_printed_geometry_gives_ten_times_the_measured_capacitance() -> None:
    # 4 x eps x 40 mm x 35 mm / 8 um as bonded, by hand
    bonded = 4 * EPS * 40e-3 * 35e-3 / 8e-6
    assert bonded == pytest.approx(18.585e-9, rel=1e-4)
    at_free = geo.nominal_capacitance_F(G, _free(G))
    assert at_free == pytest.approx(17.427e-9, rel=1e-3)
    assert at_free / 1.69e-9 > 10
    # permittivity instead of the factor would need eps_r < 1 (not physical)
    assert 3.0 * 1.69e-9 / at_free < 1.0


def test_reference_stroke_of_the_default_geometry_is_the_papers() -> None:
    params = geo.parameters(G)
    ours = dynamics.reference_stroke(params, dynamics.oscillator(params))
    paper = dynamics.reference_stroke(PAPER, dynamics.oscillator(PAPER))
    assert ours == pytest.approx(paper, rel=1e-9)
    assert paper == pytest.approx(490.2e-6, rel=1e-3)


# Scaling laws ----------------------------------------------------------------------------------
VARIANTS = [
    geo.scaled(G, 0.3),
    geo.scaled(G, 0.5, "layers"),
    dataclasses.replace(G, layer_thickness_m=80e-6),
    dataclasses.replace(G, prestretch_x=3.0, prestretch_y=3.0, active_length_m=35e-3 / 3.0),
    dataclasses.replace(G, active_length_m=12e-3),
]


@pytest.mark.parametrize("g", VARIANTS)
def test_capacitance_is_n_eps_area_over_thickness_at_the_free_state(g: geo.Geometry) -> None:
    d = geo.derive(g)
    stretch_y = d.free_length_m / g.active_length_m
    thickness = g.layer_thickness_m / (g.prestretch_x * stretch_y)
    area = g.prestretch_x * g.active_width_m * d.free_length_m
    hand = geo.CAPACITANCE_FACTOR * g.layer_count * EPS * area / thickness
    assert d.capacitance_F == pytest.approx(hand, rel=1e-12)


def test_nominal_capacitance_scales_with_layers_width_and_one_over_thickness() -> None:
    length = 34e-3  # a fixed layer length: the law itself, without the free state moving
    base = geo.nominal_capacitance_F(G, length)
    assert geo.nominal_capacitance_F(
        dataclasses.replace(G, layer_count=2), length
    ) == pytest.approx(base / 2, rel=1e-12)
    assert geo.nominal_capacitance_F(geo.scaled(G, 0.25), length) == pytest.approx(
        base / 4, rel=1e-12
    )
    assert geo.nominal_capacitance_F(
        dataclasses.replace(G, layer_thickness_m=100e-6), length
    ) == pytest.approx(base / 2, rel=1e-12)


@pytest.mark.parametrize("g", VARIANTS)
def test_electrode_resistance_follows_sheet_resistance_and_shape(g: geo.Geometry) -> None:
    d = geo.derive(g)
    squares = d.free_length_m / (g.prestretch_x * g.active_width_m)
    hand = (1 / 3) * 2 * geo.ELECTRODE_SHEET_RESISTANCE_OHM * squares / g.layer_count
    assert d.electrode_resistance_ohm == pytest.approx(hand, rel=1e-12)
    doubled = geo.derive(
        dataclasses.replace(g, electrode_sheet_resistance_ohm=2 * g.electrode_sheet_resistance_ohm)
    )
    assert doubled.electrode_resistance_ohm == pytest.approx(2 * hand, rel=1e-12)


def test_rc_does_not_depend_on_width_or_layers_beyond_the_free_length() -> None:
    # R C = kappa eps (2/3) R_s l^2 / l_z: width and n cancel; only l_DEA moves
    for g in (G, geo.scaled(G, 0.2), geo.scaled(G, 0.25, "layers")):
        d = geo.derive(g)
        l_z = g.layer_thickness_m / (g.prestretch_x * d.free_length_m / g.active_length_m)
        hand = (
            (geo.CAPACITANCE_FACTOR * EPS * (2 / 3) * geo.ELECTRODE_SHEET_RESISTANCE_OHM)
            * d.free_length_m**2
            / l_z
        )
        assert d.electrode_resistance_ohm * d.capacitance_F == pytest.approx(hand, rel=1e-12)
    # and the free length moves little: RC stays within 10 % of 0.69 ms down to 20 % width
    tau = [geo.derive(geo.scaled(G, a)).cutoff_frequency_Hz for a in (1.0, 0.2)]
    assert tau[1] == pytest.approx(tau[0], rel=0.1)


@pytest.mark.parametrize("g", VARIANTS)
def test_blocking_force_is_the_maxwell_force_at_the_free_length(g: geo.Geometry) -> None:
    d = geo.derive(g)
    stretch_y = d.free_length_m / g.active_length_m
    thickness = g.layer_thickness_m / (g.prestretch_x * stretch_y)
    width = g.prestretch_x * g.active_width_m
    hand = PAPER_CALIBRATION.force_factor * g.layer_count * EPS * 220.0**2 * width / thickness
    assert d.blocking_force_N == pytest.approx(hand, rel=1e-12)


def test_gent_force_and_stiffness_scale_with_layers_and_width_at_a_length() -> None:
    length = 34e-3
    base = geo.parameters(G)
    for g, factor in ((geo.scaled(G, 0.5, "layers"), 0.5), (geo.scaled(G, 0.3), 0.3)):
        p = geo.parameters(g)
        assert statics.actuator_force_y(p, length) == pytest.approx(
            factor * statics.actuator_force_y(base, length), rel=1e-12
        )
        assert statics.actuator_stiffness_tangent(p, length) == pytest.approx(
            factor * statics.actuator_stiffness_tangent(base, length), rel=1e-6
        )


@pytest.mark.parametrize("g", VARIANTS)
def test_free_length_balances_the_layers_against_the_fixed_tensioner(g: geo.Geometry) -> None:
    d = geo.derive(g)
    p = geo.parameters(g)
    assert d.k_tensioner_N_per_m == pytest.approx(geo.derive(G).k_tensioner_N_per_m, rel=1e-12)
    tensioner = d.k_tensioner_N_per_m * (g.bonded_length_m - d.free_length_m)
    assert d.pretension_N == pytest.approx(tensioner, rel=1e-9)
    assert d.pretension_N == pytest.approx(statics.actuator_force_y(p, d.free_length_m), rel=1e-12)


def test_fewer_layers_compress_the_tensioner_less() -> None:
    lengths = [_free(geo.scaled(G, k / 4, "layers")) for k in (4, 3, 2, 1)]
    assert lengths == sorted(lengths)
    assert lengths[-1] < G.bonded_length_m


@pytest.mark.parametrize("g", VARIANTS)
def test_mass_and_natural_frequency(g: geo.Geometry) -> None:
    d = geo.derive(g)
    layers = g.layer_count * 1070.0 * g.active_width_m * g.active_length_m * g.layer_thickness_m
    assert d.mass_kg == pytest.approx(geo.FRAME_MASS_KG + layers, rel=1e-12)
    assert d.moving_mass_kg == pytest.approx(PAPER_CALIBRATION.mass_factor * d.mass_kg, rel=1e-12)
    k = d.k_actuator_N_per_m + d.k_tensioner_N_per_m
    assert d.natural_frequency_Hz == pytest.approx(
        math.sqrt(k / d.moving_mass_kg) / (2 * math.pi), rel=1e-12
    )


def test_elastomer_is_four_percent_of_the_mass_and_the_tensioner_sets_the_resonance() -> None:
    assert G.elastomer_mass_kg == pytest.approx(4 * 1070 * 16e-3 * 14e-3 * 50e-6, rel=1e-12)
    assert G.elastomer_mass_kg / G.mass_kg == pytest.approx(0.04, abs=0.001)
    # a tenth of the area moves the resonance by less than 0.5 %: 177 of the 183 N/m stay
    assert geo.derive(geo.scaled(G, 0.1)).natural_frequency_Hz == pytest.approx(86.0, rel=5e-3)


def test_width_and_layer_scaling_agree() -> None:
    by_width = geo.derive(geo.scaled(G, 0.5))
    by_layers = geo.derive(geo.scaled(G, 0.5, "layers"))
    for name, value in by_width.as_dict().items():
        if name == "bonded_area_m2":
            continue
        assert getattr(by_layers, name) == pytest.approx(value, rel=1e-9), name


def test_scaled_changes_only_what_it_scales() -> None:
    half = geo.scaled(G, 0.5)
    changed = [f.name for f in dataclasses.fields(G) if getattr(half, f.name) != getattr(G, f.name)]
    assert changed == ["active_width_m"]
    two = geo.scaled(G, 0.5, "layers")
    assert two.layer_count == 2
    assert geo.scaled(G, 1.0) == G


@pytest.mark.parametrize(
    ("fraction", "by"),
    [(0.0, "width"), (-0.5, "width"), (math.nan, "width"), (20.0, "width"), (0.3, "layers")],
)
def test_bad_scale_is_refused(fraction: float, by: geo.ScaleBy) -> None:
    with pytest.raises(InputError) as info:
        geo.scaled(G, fraction, by)
    assert info.value.field == "fraction"


def test_unknown_scale_axis_is_refused() -> None:
    with pytest.raises(InputError) as info:
        geo.scaled(G, 0.5, "height")  # type: ignore[arg-type]
    assert info.value.field == "by"


# Bad and non-physical geometries ---------------------------------------------------------------
@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("active_width_m", -1e-3),
        ("active_width_m", 0.0),
        ("layer_count", 0),
        ("prestretch_x", 0.5),
        ("linkage_angle_deg", 95.0),
        ("capacitance_factor", 1.5),
        ("layer_thickness_m", math.inf),
    ],
)
def test_out_of_range_fields_name_themselves(name: str, value: float) -> None:
    with pytest.raises(InputError) as info:
        dataclasses.replace(G, **{name: value})
    assert info.value.field == name


def test_with_changes_refuses_unknown_names_and_fractional_layers() -> None:
    with pytest.raises(InputError, match="active_width_m"):
        geo.with_changes(G, {"active_widht_m": 1e-3})
    with pytest.raises(InputError) as info:
        geo.with_changes(G, {"layer_count": 2.5})
    assert info.value.field == "layer_count"
    assert geo.with_changes(G, {"layer_count": 2.0}).layer_count == 2


def test_a_geometry_without_a_free_state_is_refused() -> None:
    weak = dataclasses.replace(G, tensioner_modulus_Pa=1e5)  # the layers fold the tensioner
    with pytest.raises(DriveError):
        geo.parameters(weak)
    with pytest.raises(InputError) as info:
        geo.check_physical(weak)
    assert info.value.field == "geometry"
    assert "tensioner_modulus_Pa=100000" in str(info.value)


# The geometry in a scene -----------------------------------------------------------------------
def _base() -> dict[str, object]:
    return tomllib.loads(PAPER_DEMO.read_text())


def test_scene_geometry_sets_the_load_and_the_mechanics() -> None:
    data = _base()
    data["geometry"] = {"active_width_m": 8e-3, "layer_count": 4}
    sc = scene_mod.from_dict(data)
    d = geo.derive(geo.scaled(G, 0.5))
    assert sc.load.capacitance_F == pytest.approx(d.capacitance_F, rel=1e-12)
    assert sc.load.resistance_ohm == pytest.approx(d.electrode_resistance_ohm, rel=1e-12)
    params = stroke.dea_parameters(sc)
    assert params.layer_length_x_m == pytest.approx(8e-3)
    assert statics.natural_frequency(params) == pytest.approx(d.natural_frequency_Hz, rel=1e-12)


def test_scene_geometry_wins_over_load_and_round_trips() -> None:
    data = _base()
    data["geometry"] = {"layer_count": 2}
    data["load"] = {"resistance_ohm": 1e3, "capacitance_F": 5e-9, "leakage_ohm": 1e9}
    sc = scene_mod.from_dict(data)
    d = geo.derive(geo.scaled(G, 0.5, "layers"))
    assert sc.load.capacitance_F == pytest.approx(d.capacitance_F, rel=1e-12)
    assert sc.load.leakage_ohm == 1e9
    table = {k: v for k, v in dataclasses.asdict(sc).items() if v is not None}
    table["channels"] = [dict(c) for c in table["channels"]]
    table["load"] = {k: v for k, v in table["load"].items() if v is not None}
    for ch in table["channels"]:
        ch["charge"] = {k: v for k, v in ch["charge"].items() if v is not None}
        ch["discharge"] = {k: v for k, v in ch["discharge"].items() if v is not None}
    table["parts"] = {k: v for k, v in table["parts"].items() if v is not None}
    assert scene_mod.from_dict(table) == sc


def test_default_geometry_in_a_scene_leaves_paper_demo_as_it_is() -> None:
    data = _base()
    data["geometry"] = {}
    sc = scene_mod.from_dict(data)
    plain = scene_mod.from_dict(_base())
    assert sc.load.capacitance_F == pytest.approx(plain.load.capacitance_F, rel=1e-12)
    assert sc.load.resistance_ohm == pytest.approx(plain.load.resistance_ohm, rel=1e-12)
    # the deck prints 9 digits: the same deck, so the same reduced-model tables
    assert f"{sc.load.capacitance_F:.9g}" == f"{plain.load.capacitance_F:.9g}"
    assert f"{sc.load.resistance_ohm:.9g}" == f"{plain.load.resistance_ohm:.9g}"


@pytest.mark.parametrize(
    ("table", "field"),
    [
        ({"active_width_m": -1.0}, "geometry.active_width_m"),
        ({"layer_count": 2.5}, "geometry.layer_count"),
        ({"active_widht_m": 1e-3}, "geometry.key"),
        ({"tensioner_modulus_Pa": 1e5}, "geometry"),
        ({"active_width_m": "16 mm"}, "geometry.active_width_m"),
    ],
)
def test_bad_scene_geometry_names_its_field(table: dict[str, object], field: str) -> None:
    data = _base()
    data["geometry"] = table
    with pytest.raises(InputError) as info:
        scene_mod.from_dict(data)
    assert info.value.field == field


def test_with_geometry_none_gives_the_paper_load_back() -> None:
    sc = scene_mod.with_geometry(scene_mod.resolve("paper-demo"), geo.scaled(G, 0.2))
    assert sc.load.capacitance_F < 0.5e-9
    back = scene_mod.with_geometry(sc, None)
    assert back.geometry is None
    assert back.load.capacitance_F == 1.69e-9
    assert back.load.resistance_ohm == 0.41e6


# A narrower frame with the layers ------------------------------------------------------------
@pytest.mark.parametrize("fraction", [0.8, 0.5, 0.2])
def test_scaled_tensioner_makes_a_smaller_copy_across_the_width(fraction: float) -> None:
    full = geo.derive(G)
    d = geo.derive(geo.scaled(G, fraction, tensioner="scaled"))
    # stiffness and mass scale with the width: the free state, stroke and resonance stay
    assert d.k_tensioner_N_per_m == pytest.approx(fraction * full.k_tensioner_N_per_m, rel=1e-12)
    assert d.mass_kg == pytest.approx(fraction * full.mass_kg, rel=1e-12)
    assert d.free_length_m == pytest.approx(full.free_length_m, rel=1e-9)
    assert d.displacement_m == pytest.approx(full.displacement_m, rel=1e-6)
    assert d.natural_frequency_Hz == pytest.approx(full.natural_frequency_Hz, rel=1e-6)
    # what scales: C, 1/R and the force
    assert d.capacitance_F == pytest.approx(fraction * full.capacitance_F, rel=1e-9)
    assert d.electrode_resistance_ohm == pytest.approx(
        full.electrode_resistance_ohm / fraction, rel=1e-9
    )
    assert d.blocking_force_N == pytest.approx(fraction * full.blocking_force_N, rel=1e-9)


def test_linkage_sets_multiply_eq5_and_the_frame_mass() -> None:
    two = dataclasses.replace(G, linkage_sets=2.0)
    assert geo.derive(two).k_tensioner_N_per_m == pytest.approx(
        2 * geo.derive(G).k_tensioner_N_per_m, rel=1e-12
    )
    assert two.mass_kg == pytest.approx(2 * geo.FRAME_MASS_KG + G.elastomer_mass_kg, rel=1e-12)
    with pytest.raises(InputError) as info:
        geo.scaled(G, 0.5, tensioner="bent")  # type: ignore[arg-type]
    assert info.value.field == "tensioner"


# The two readings of the unelectroded length -------------------------------------------------
def test_the_force_readings_at_the_papers_geometry() -> None:
    """F = C U² / l from the energy: 1.69 nF, 220 V, 33.9 mm give 2.4 mN with a passive
    elastomer segment in series, 2.4 mN / κ_C = 24.7 mN when the passive part is rigid; the
    fitted force factor (0.60) takes the rigid one to the measured 15 mN (1 % for the
    free length's rounding)."""
    f = geo.voltage_force_readings(G, 220.0)
    assert f["elastomer"] == pytest.approx(1.69e-9 * 220.0**2 / 33.89e-3, rel=0.01)
    assert f["rigid"] == pytest.approx(f["elastomer"] / G.capacitance_factor, rel=1e-12)
    blocking = geo.derive(G, 220.0).blocking_force_N
    assert PAPER_CALIBRATION.force_factor * f["rigid"] == pytest.approx(blocking, rel=0.01)
    assert blocking / f["elastomer"] > 1.0  # the elastomer reading needs a factor above 1


@pytest.mark.parametrize(
    ("fraction", "by"), [(0.5, "width"), (0.25, "layers"), (0.75, "layers"), (2.0, "width")]
)
def test_both_readings_scale_the_force_alike_for_the_whatif_geometries(
    fraction: float, by: str
) -> None:
    """At a fixed κ_C both readings give F ∝ C / l, so the what-if's scaled geometries see the
    same force ratio against the paper's under either (the answer does not depend on it)."""
    g = geo.scaled(G, fraction, by)  # type: ignore[arg-type]
    base, new = geo.voltage_force_readings(G), geo.voltage_force_readings(g)
    ratio_rigid = new["rigid"] / base["rigid"]
    assert ratio_rigid == pytest.approx(new["elastomer"] / base["elastomer"], rel=1e-12)
    assert ratio_rigid == pytest.approx(
        geo.derive(g).blocking_force_N / geo.derive(G).blocking_force_N, rel=1e-9
    )
