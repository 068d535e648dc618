"""Sweep specifications, requirements and the CLI's refusals (no ngspice, no runs)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner

from drive.cli import main
from drive.errors import InputError
from drive.scene import model as scene_mod
from drive.scene import paths as scenepath
from drive.studies import study, study_point
from drive.studies import sweep as sweepspec

BASE = scene_mod.resolve("paper-demo")
CALLS: list[Any] = []


def never_run(scene: Any, q: float, timeout_s: float) -> dict[str, Any]:
    """A runner that records that it was called (a refusal must come before any run)."""
    CALLS.append(scene)
    raise AssertionError("a point ran although the input was refused")


def leaf(path: str) -> scenepath.Leaf:
    return scenepath.leaf(BASE, path)


# numbers and values ---------------------------------------------------------------------
@pytest.mark.parametrize(
    ("text", "value"),
    [
        ("2n", 2e-9),
        ("0.5n", 0.5e-9),
        ("4.7u", 4.7e-6),
        ("4.7µ", 4.7e-6),
        ("0.41meg", 0.41e6),
        ("3M", 3e6),
        ("3m", 3e-3),
        ("250k", 250e3),
        ("1e-9", 1e-9),
        ("-2.5", -2.5),
        (".5p", 0.5e-12),
    ],
)
def test_numbers_take_si_prefixes(text: str, value: float) -> None:
    assert sweepspec.parse_number(text, "x") == pytest.approx(value, rel=1e-15)


@pytest.mark.parametrize("text", ["2nF", "abc", "1e999", "n", "1 n", "", "inf", "nan"])
def test_numbers_without_a_number_or_with_units_are_refused(text: str) -> None:
    with pytest.raises(InputError) as err:
        sweepspec.parse_number(text, "load.capacitance_F")
    assert err.value.field == "load.capacitance_F"


def test_a_linear_range_includes_both_ends() -> None:
    values = sweepspec.parse_values("0.5n:2n:4", leaf("load.capacitance_F"), "f")
    assert values == pytest.approx([0.5e-9, 1.0e-9, 1.5e-9, 2.0e-9], rel=1e-12)


def test_a_log_range_is_geometric() -> None:
    values = sweepspec.parse_values("1n:100n:3:log", leaf("load.capacitance_F"), "f")
    assert values == pytest.approx([1e-9, 1e-8, 1e-7], rel=1e-12)


def test_lists_words_and_none() -> None:
    assert sweepspec.parse_values("regulator,cell", leaf("mcu.supply"), "f") == [
        "regulator",
        "cell",
    ]
    assert sweepspec.parse_values("true,false", leaf("outputs.stroke"), "f") == [True, False]
    assert sweepspec.parse_values("none,1G", leaf("load.leakage_ohm"), "f") == [None, 1e9]
    assert sweepspec.parse_values("1:3:3", leaf("duration.cycles"), "f") == [1, 2, 3]
    assert all(type(v) is int for v in sweepspec.parse_values("1,2", leaf("duration.cycles"), "f"))


@pytest.mark.parametrize(
    ("path", "text", "says"),
    [
        ("load.capacitance_F", "1n:2n:0", "empty range"),
        ("load.capacitance_F", "1n:2n:-3", "empty range"),
        ("load.capacitance_F", "1n:2n:1", "START != STOP"),
        ("load.capacitance_F", "", "at least one value"),
        ("load.capacitance_F", "1n,,2n", "without empty items"),
        ("load.capacitance_F", "1n:2n", "START:STOP:N"),
        ("load.capacitance_F", "1n:2n:2.5", "whole number"),
        ("load.capacitance_F", "0:2n:3:log", "START > 0"),
        ("load.capacitance_F", "1n:2n:3:cubic", "START:STOP:N"),
        ("load.capacitance_F", "none", "cannot be left absent"),
        ("duration.cycles", "1.5", "whole number"),
        ("mcu.supply", "battery", "'regulator'"),
        ("mcu.supply", "a:b:3", "not a number"),
        ("outputs.stroke", "yes", "true or false"),
    ],
)
def test_bad_values_are_refused_naming_the_field(path: str, text: str, says: str) -> None:
    with pytest.raises(InputError) as err:
        sweepspec.parse_values(text, leaf(path), path)
    assert err.value.field == path
    assert says in str(err.value)


def test_a_range_too_long_is_refused() -> None:
    with pytest.raises(InputError, match="at most 10000 points"):
        sweepspec.parse_values("1n:2n:10001", leaf("load.capacitance_F"), "f")


# parameters ---------------------------------------------------------------------------
def test_unknown_parameter_names_the_closest_valid_one() -> None:
    with pytest.raises(InputError) as err:
        sweepspec.build_spec(BASE, {"load.capacitance": [1e-9]})
    assert "did you mean 'load.capacitance_F'?" in str(err.value)
    with pytest.raises(InputError) as err:
        sweepspec.build_spec(BASE, {"channels.0.chrage.on_time_s": [1e-6]})
    assert "did you mean 'channels.0.charge.on_time_s'?" in str(err.value)
    with pytest.raises(InputError, match="did you mean 'parts.t1_lp_H'"):
        sweepspec.build_spec(BASE, {"parts.t1_lp": [7e-6]})


def test_channel_index_out_of_range_and_tables_are_refused() -> None:
    with pytest.raises(InputError, match="3 channel"):
        sweepspec.build_spec(BASE, {"channels.3.charge.on_time_s": [1e-6]})
    with pytest.raises(InputError, match="a table, not a value"):
        sweepspec.build_spec(BASE, {"load": [1e-9]})


def test_both_path_forms_name_the_same_field() -> None:
    spec = sweepspec.build_spec(BASE, {"channels[0].charge.on_time_s": [0.5e-6]})
    assert spec.paths == ["channels.0.charge.on_time_s"]
    with pytest.raises(InputError, match="each parameter once"):
        sweepspec.build_spec(
            BASE,
            [("channels[0].charge.on_time_s", [1e-6]), ("channels.0.charge.on_time_s", [2e-6])],
        )


def test_grid_is_the_cartesian_product_first_parameter_slowest() -> None:
    spec = sweepspec.build_spec(
        BASE, {"load.capacitance_F": [1e-9, 2e-9], "cell.open_circuit_voltage_V": "3:4:3"}
    )
    points = spec.points()
    assert len(points) == 6
    assert [p["load.capacitance_F"] for p in points] == [1e-9] * 3 + [2e-9] * 3
    assert [p["cell.open_circuit_voltage_V"] for p in points] == [3.0, 3.5, 4.0] * 2


def test_zip_pairs_values_and_refuses_unequal_lengths() -> None:
    spec = sweepspec.build_spec(
        BASE, {"load.capacitance_F": [1e-9, 2e-9], "load.resistance_ohm": [1e5, 2e5]}, "zip"
    )
    assert spec.points() == [
        {"load.capacitance_F": 1e-9, "load.resistance_ohm": 1e5},
        {"load.capacitance_F": 2e-9, "load.resistance_ohm": 2e5},
    ]
    with pytest.raises(InputError, match="same number of values"):
        sweepspec.build_spec(
            BASE, {"load.capacitance_F": [1e-9, 2e-9], "load.resistance_ohm": [1e5]}, "zip"
        )


def test_too_many_points_and_no_parameters_are_refused() -> None:
    with pytest.raises(InputError, match="at most 100000 points"):
        sweepspec.build_spec(
            BASE,
            {"load.capacitance_F": "1n:2n:1000", "load.resistance_ohm": "1k:1meg:101"},
        )
    with pytest.raises(InputError, match="at least one parameter"):
        sweepspec.build_spec(BASE, {})


def test_every_point_is_validated_as_a_scene_naming_field_value_range_and_point() -> None:
    spec = sweepspec.build_spec(BASE, {"load.capacitance_F": [1e-9, 2e-9, -1e-9]})
    with pytest.raises(InputError) as err:
        sweepspec.scenes_for(BASE, spec.points())
    assert err.value.field == "load.capacitance_F"
    assert err.value.value == -1e-9
    text = str(err.value)
    assert "(0, 1e-06] F" in text and "sweep point 3 of 3" in text
    # timing that the driver cannot produce: refused by the scene's own checks
    spec = sweepspec.build_spec(BASE, {"channels.0.charge.on_time_s": "1u:8u:3"})
    with pytest.raises(InputError, match=r"shorter than the PWM period.*sweep point 2 of 3"):
        sweepspec.scenes_for(BASE, spec.points())


def test_spec_file(tmp_path: Path) -> None:
    path = tmp_path / "spec.toml"
    path.write_text(
        'combine = "grid"\n'
        "[params]\n"
        '"load.capacitance_F" = [0.5e-9, 1e-9]\n'
        '"cell.open_circuit_voltage_V" = "3.0:4.2:3"\n'
        '"parts.t1_lp_H" = { start = 5.6e-6, stop = 8.4e-6, num = 2, scale = "log" }\n'
    )
    spec = sweepspec.load_spec_file(BASE, path)
    assert spec.paths == ["load.capacitance_F", "cell.open_circuit_voltage_V", "parts.t1_lp_H"]
    assert len(spec.points()) == 12
    assert spec.params[2][1] == pytest.approx((5.6e-6, 8.4e-6))
    path.write_text('combin = "zip"\n[params]\n"load.capacitance_F" = [1e-9]\n')
    with pytest.raises(InputError, match="did you mean 'combine'"):
        sweepspec.load_spec_file(BASE, path)
    path.write_text("[params]\n")
    with pytest.raises(InputError, match="at least one parameter"):
        sweepspec.load_spec_file(BASE, path)
    path.write_text('[params]\n"load.capacitance_F" = []\n')
    with pytest.raises(InputError, match="the list is empty"):
        sweepspec.load_spec_file(BASE, path)
    path.write_text('[params]\n"load.capacitance_F" = { start = 1e-9, stop = 2e-9 }\n')
    with pytest.raises(InputError, match="missing"):
        sweepspec.load_spec_file(BASE, path)


# requirements --------------------------------------------------------------------------
def test_requirements_parse_strictly() -> None:
    metrics = study.numeric_metrics(BASE)
    req = sweepspec.parse_requirement(" charge_deficit_pp <= 5 ", metrics)
    assert (req.metric, req.op, req.value) == ("charge_deficit_pp", "<=", 5.0)
    assert sweepspec.parse_requirement("stroke_um>50", metrics).value == 50.0
    assert sweepspec.parse_requirement("t95_s<2m", metrics).value == pytest.approx(2e-3)
    for bad in ("charge_deficit_pp=<5", "charge_deficit_pp", "<=5", "charge_deficit_pp<=5 pp"):
        with pytest.raises(InputError):
            sweepspec.parse_requirement(bad, metrics)
    with pytest.raises(InputError, match="did you mean 'charge_deficit_pp'"):
        sweepspec.parse_requirement("charge_deficit<=5", metrics)
    with pytest.raises(InputError, match="a number"):
        sweepspec.parse_requirement("stroke_um>=many", metrics)


def test_a_requirement_is_not_met_by_a_failed_point_or_a_missing_figure() -> None:
    req = sweepspec.parse_requirement("charge_deficit_pp<=5", study.numeric_metrics(BASE))
    assert req.met({"charge_deficit_pp": 5.0, "error": ""})
    assert not req.met({"charge_deficit_pp": 5.0000001, "error": ""})
    assert not req.met({"charge_deficit_pp": 1.0, "error": "NgspiceError: no convergence"})
    assert not req.met({"charge_deficit_pp": None, "error": ""})
    assert not math.isnan(req.value)


# the command line ------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("args", "says"),
    [
        (["sweep", "--param", "load.capacitance=1n"], "did you mean 'load.capacitance_F'"),
        (["sweep", "--param", "load.capacitance_F=1n:2n:0"], "empty range"),
        (["sweep", "--param", "load.capacitance_F=-1n,1n"], "must lie in (0, 1e-06] F"),
        (["sweep", "--param", "cell.open_circuit_voltage_V=3:5:3"], "must lie in [2.5, 4.35] V"),
        (["sweep", "--param", "load.capacitance_F"], "PATH=VALUES"),
        (["sweep"], "at least one parameter"),
        (["sweep", "--param", "load.capacitance_F=1n", "--require", "yield>=5"], "unknown name"),
        (["sweep", "--param", "load.capacitance_F=1n", "--scheduler", "host:8786"], "tcp://"),
        (
            ["sweep", "--param", "load.capacitance_F=1n", "--no-cache", "--cache-dir", "x"],
            "not both",
        ),
        (["sweep", "nope-scene", "--param", "load.capacitance_F=1n"], "unknown name"),
        (["montecarlo", "--samples", "0"], "[1, 100000]"),
        (["montecarlo", "--seed", "-1"], "[0, 2**63)"),
        (["montecarlo", "--tolerance", "t1_l"], "did you mean 't1_lp'"),
        (["montecarlo", "--require", "charge_deficit_pp=<5"], "METRIC OP VALUE"),
    ],
)
def test_bad_input_exits_2_before_any_run_and_writes_nothing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, args: list[str], says: str
) -> None:
    monkeypatch.setattr(study_point, "run_point", never_run)
    CALLS.clear()
    out = tmp_path / "out"
    cache = tmp_path / "cache"
    full = [*args, "--jobs", "1", "--out", str(out)]
    if "--cache-dir" not in args and "--no-cache" not in args:
        full += ["--cache-dir", str(cache)]
    result = CliRunner().invoke(main, full)
    assert result.exit_code == 2, result.output
    assert says in result.stderr
    assert not out.exists() and not cache.exists()
    assert CALLS == []


def test_the_list_of_tolerances_names_every_one_with_its_source() -> None:
    result = CliRunner().invoke(main, ["montecarlo", "--list-tolerances"])
    assert result.exit_code == 0
    for name in ("t1_lp", "t1_dcr_primary", "q1_threshold", "q2_threshold", "state_of_charge"):
        assert name in result.stdout
    assert "±20 %" in result.stdout and "3.0-4.5 V" in result.stdout


def test_a_users_own_tolerance() -> None:
    from drive.studies import tolerances

    tol = tolerances.parse_vary(BASE, "load.resistance_ohm=0.3meg:0.6meg")
    assert (tol.path, tol.low, tol.centre, tol.high) == ("load.resistance_ohm", 3e5, 4.5e5, 6e5)
    tol = tolerances.parse_vary(BASE, "mcu.regulator_voltage_V=3.2:3.3:3.35")
    assert tol.limits(BASE) == (3.2, 3.3, 3.35)
    for bad, says in [
        ("load.resistanc_ohm=1:2", "did you mean 'load.resistance_ohm'"),
        ("mcu.supply=1:2", "a field that is a number"),
        ("load.resistance_ohm=2:1", "LOW < HIGH"),
        ("load.resistance_ohm=1:3:2", "LOW <= CENTRE <= HIGH"),
        ("load.resistance_ohm=1", "PATH=LOW:HIGH"),
        ("load.resistance_ohm", "PATH=LOW:HIGH"),
    ]:
        with pytest.raises(InputError, match=says):
            tolerances.parse_vary(BASE, bad)


def test_cli_vary_draws_only_the_users_field(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    seen: list[Any] = []

    def record(scene: Any, q: float, timeout_s: float) -> dict[str, Any]:
        seen.append(scene)
        row = study_point.empty_row(scene)
        row.update(charge_deficit_pp=0.3, cycles=1)
        return row

    monkeypatch.setattr(study_point, "run_point", record)
    result = CliRunner().invoke(
        main,
        [
            "montecarlo",
            "--vary",
            "load.resistance_ohm=0.3meg:0.6meg",
            "--samples",
            "5",
            "--distribution",
            "uniform",
            "--jobs",
            "1",
            "--no-cache",
            "--out",
            str(tmp_path / "o"),
        ],
    )
    assert result.exit_code == 0, result.output
    values = [s.load.resistance_ohm for s in seen]
    assert len(values) == 5 and all(3e5 <= v <= 6e5 for v in values)
    assert all(s.parts == BASE.parts and s.cell == BASE.cell for s in seen)
    header = (tmp_path / "o" / "results.csv").read_text().splitlines()[0]
    assert header.startswith("point,load.resistance_ohm,channel,")


def test_a_change_that_would_not_happen_is_refused_naming_the_field() -> None:
    # on a scene with [geometry] the load's R and C follow from it: a sweep of C would run
    # every point at the geometry's C while results.csv listed the asked values
    from drive.scene import model as scene_mod
    from drive.scene import paths as scenepath

    table = scenepath.scene_table(scene_mod.resolve("paper-demo"))
    table["geometry"] = {"layer_count": 2}
    shaped = scene_mod.from_dict(table)
    with pytest.raises(InputError) as err:
        scenepath.with_changes(shaped, {"load.capacitance_F": 1e-9})
    assert err.value.field == "load.capacitance_F" and "[geometry]" in str(err.value)
    # other fields of the same scene still change
    assert (
        scenepath.with_changes(
            shaped, {"cell.open_circuit_voltage_V": 4.0}
        ).cell.open_circuit_voltage_V
        == 4.0
    )
    # a path past the channels' list is an input error, not a crash
    with pytest.raises(InputError) as err:
        scenepath.with_changes(
            scene_mod.resolve("paper-demo"), {"channels.3.charge.on_time_s": 1e-6}
        )
    assert err.value.field == "channels.3.charge.on_time_s"


@pytest.mark.parametrize("path", ["preset", "fidelity"])
def test_the_level_and_preset_are_options_not_sweep_parameters(path: str) -> None:
    # a swept `preset` would stand twice in results.csv (input and row), the row's over it
    base = scene_mod.resolve("paper-demo")
    with pytest.raises(InputError) as err:
        sweepspec.build_spec(base, {path: ["fast", "accurate"]}, "grid")
    assert err.value.field == "--param" and f"--{path}" in str(err.value)
