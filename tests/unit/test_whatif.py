"""``drive-sim whatif capacitance`` without ngspice: the plan, the refusals, the optima, the
spot check and the report, with a fake runner in place of the simulator."""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner

from drive.cli import main
from drive.dea import geometry as geo
from drive.errors import InputError
from drive.report import whatif as whatif_report
from drive.report import whatif_plots
from drive.scene.model import Scene
from drive.studies import whatif, whatif_check, whatif_plan, whatif_rows

C0 = 1.69e-9


def _row(stroke_um: float, sc: Scene, **extra: Any) -> dict[str, Any]:
    """A run row as drive.studies.study_point.run_point gives it (pp and µm)."""
    row = {
        "v_c_peak_V": 219.0,
        "charge_deficit_pp": 0.4,
        "discharge_residual_pp": 50.0,
        "t95_s": 1e-3,
        "stroke_um": stroke_um,
        "reference_stroke_um": 490.0 * sc.load.capacitance_F / C0,
        "stroke_ratio": 0.2,
        "energy_per_cycle_J": 40e-6 * sc.load.capacitance_F / C0,
        "efficiency": 0.2,
        "cell_energy_per_cycle_J": 90e-6 + 50e-6 * sc.load.capacitance_F / C0,
        "fidelity": sc.fidelity,
        "preset": "-",
        "cycles": 3,
        "steady_state": True,
        "recovered": False,
        "flags": "",
        "error": "",
        "wall_s": 0.01,
        "cached": False,
    }
    row.update(extra)
    return row


class Fake:
    """A runner whose stroke is a chosen function of the capacitance, recording its calls."""

    def __init__(self, stroke_of_fraction: Any, device_factor: float = 1.0) -> None:
        self.stroke_of_fraction = stroke_of_fraction
        self.device_factor = device_factor
        self.calls: list[tuple[str, int]] = []

    def __call__(self, scenes: Sequence[Scene], label: str) -> list[dict[str, Any]]:
        self.calls.append((label, len(scenes)))
        rows = []
        for sc in scenes:
            stroke = self.stroke_of_fraction(sc.load.capacitance_F / C0)
            if sc.fidelity == "device":
                stroke *= self.device_factor
            rows.append(_row(stroke, sc))
        return rows


def _peaked(fraction: float) -> float:
    """Stroke peaking at C = 0.7 C0, i.e. near 0.69 of the paper's width."""
    return 100.0 - 300.0 * (fraction - 0.7) ** 2


def _boom(scenes: Sequence[Scene], label: str) -> list[dict[str, Any]]:
    raise AssertionError("the runner must not be called")


# Specification -------------------------------------------------------------------------------
def test_default_spec_is_ten_areas_down_to_a_tenth_both_policies_averaged() -> None:
    spec = whatif.make_spec()
    assert spec.fractions == pytest.approx([1.0 - 0.1 * k for k in range(10)])
    assert spec.policies == ("fixed", "resonance")
    assert (spec.fidelity, spec.preset) == ("averaged", "fast")
    assert spec.by == "width"
    assert spec.fixed_frequency_Hz == 86.0
    assert not spec.base.outputs.stress and spec.base.outputs.stroke


def test_areas_are_sorted_deduplicated_and_include_the_papers() -> None:
    spec = whatif.make_spec(areas=[0.25, 0.5, 0.25])
    assert spec.fractions == (1.0, 0.5, 0.25)


def test_layers_run_every_count_from_the_smallest_up() -> None:
    assert whatif.make_spec(by="layers").fractions == (1.0, 0.75, 0.5, 0.25)
    assert whatif.make_spec(by="layers", min_fraction=0.5).fractions == (1.0, 0.75, 0.5)


def test_parse_fractions() -> None:
    assert whatif.parse_fractions(" 1, 0.5,0.25 ") == (1.0, 0.5, 0.25)
    for bad in ("", " ", "1,,0.5", "50%", "0.5nF"):
        with pytest.raises(InputError) as info:
            whatif.parse_fractions(bad)
        assert info.value.field == "--areas"


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"areas": []}, "--areas"),
        ({"areas": [0.0]}, "--areas"),
        ({"areas": [-0.5]}, "--areas"),
        ({"areas": [math.nan]}, "--areas"),
        ({"areas": [3.0]}, "--areas"),
        ({"areas": [0.5], "points": 4}, "--areas"),
        ({"areas": [0.3], "by": "layers"}, "--areas"),
        ({"min_fraction": 0.0}, "--min-fraction"),
        ({"min_fraction": 1.0}, "--min-fraction"),
        ({"min_fraction": math.inf}, "--min-fraction"),
        ({"points": 1}, "--points"),
        ({"points": 51}, "--points"),
        ({"by": "layers", "points": 3}, "--points"),
        ({"by": "height"}, "--by"),
        ({"policy": "sometimes"}, "--policy"),
        ({"fidelity": "exact"}, "--fidelity"),
        ({"preset": "best"}, "--preset"),
        ({"quality_factor": 0.1}, "--quality-factor"),
        ({"changes": {"active_widht_m": 1e-3}}, "--set"),
        ({"changes": {"layer_count": 0}}, "--set layer_count"),
        ({"changes": {"layer_thickness_m": -1.0}}, "--set layer_thickness_m"),
        ({"changes": {"tensioner_modulus_Pa": 1e5}}, "--set"),
    ],
)
def test_bad_specifications_are_refused_naming_the_option(
    kwargs: dict[str, Any], field: str
) -> None:
    with pytest.raises(InputError) as info:
        whatif.make_spec(**kwargs)
    assert info.value.field == field


def test_an_area_without_a_free_state_is_refused_by_its_fraction() -> None:
    # twice the width at a weak tensioner: the layers' pull collapses it; the paper's
    # own width still holds
    weak = {"tensioner_modulus_Pa": 1e6}
    whatif.make_spec(areas=[1.0], changes=weak)
    with pytest.raises(InputError) as info:
        whatif.make_spec(areas=[2.0], changes=weak)
    assert info.value.field == "--areas"
    assert info.value.value == 2.0


def test_unknown_set_name_lists_the_geometry_fields() -> None:
    with pytest.raises(InputError) as info:
        whatif.make_spec(changes={"widht": 1.0})
    assert "active_width_m" in info.value.allowed


# Plan -------------------------------------------------------------------------------------------
def test_plan_runs_fixed_points_first_with_the_geometry_in_each_scene() -> None:
    spec = whatif.make_spec(areas=[0.5, 0.25])
    points = whatif_plan.plan(spec)
    assert [p.label for p in points] == [
        "fixed 1",
        "fixed 0.5",
        "fixed 0.25",
        "resonance 1",
        "resonance 0.5",
        "resonance 0.25",
    ]
    for p in points:
        d = geo.derive(geo.scaled(geo.PAPER_GEOMETRY, p.fraction))
        assert p.scene.geometry is not None
        assert p.scene.load.capacitance_F == pytest.approx(d.capacitance_F, rel=1e-12)
        assert p.scene.load.resistance_ohm == pytest.approx(d.electrode_resistance_ohm, rel=1e-12)
        assert (p.scene.fidelity, p.scene.preset) == ("averaged", "fast")
        expected = 86.0 if p.policy == "fixed" else d.natural_frequency_Hz
        assert p.scene.actuation_frequency_Hz == pytest.approx(expected, rel=1e-12)
        assert not p.scene.outputs.stress and not p.scene.outputs.waveforms


def test_plan_by_layers_changes_the_layer_count() -> None:
    points = whatif_plan.plan(whatif.make_spec(by="layers", policy="fixed"))
    assert [p.geometry.layer_count for p in points] == [4, 3, 2, 1]
    assert points[-1].scene.load.capacitance_F == pytest.approx(
        geo.derive(geo.scaled(geo.PAPER_GEOMETRY, 0.25, "layers")).capacitance_F, rel=1e-12
    )


# Running, optima and the spot check -----------------------------------------------------------
def test_optimum_is_the_area_of_the_most_stroke_and_the_force_lost_there() -> None:
    spec = whatif.make_spec(min_fraction=0.4, points=7)  # 1.0, 0.9, ..., 0.4
    fake = Fake(_peaked)
    study = whatif.run(spec, runner=fake)
    caps = {r["area_fraction"]: r["capacitance_F"] / C0 for r in study.of("fixed")}
    expected = max(caps, key=lambda f: _peaked(caps[f]))
    for policy in ("fixed", "resonance"):
        best = study.optimum(policy, "stroke_pp_m")
        assert best is not None
        assert best["area_fraction"] == pytest.approx(expected)
        assert best["stroke_pp_m"] == pytest.approx(_peaked(caps[expected]) * 1e-6, rel=1e-12)
    lost = 1.0 - geo.derive(geo.scaled(geo.PAPER_GEOMETRY, expected)).blocking_force_N / 15e-3
    assert 0.2 < lost < 0.45
    text = whatif_report.summary_text(study)
    assert f"**{expected:g} of the paper's area**" in text
    assert f"**{lost * 100:.0f} % less**" in text
    assert "**Yes**" in text
    assert any(f"most stroke at {expected:g}" in line for line in whatif_report.headline(study))
    # the sweep, then the spot check: two calls of the runner
    assert [label for label, _ in fake.calls] == ["whatif", "check"]


def test_stroke_times_frequency_optimum_uses_each_policys_frequency() -> None:
    spec = whatif.make_spec(areas=[0.5], policy="resonance")
    study = whatif.run(spec, runner=Fake(lambda f: 50.0))
    for r in study.rows:
        assert r["stroke_x_frequency_m_per_s"] == pytest.approx(
            50e-6 * r["natural_frequency_Hz"], rel=1e-12
        )
    best = study.optimum("resonance", "stroke_x_frequency_m_per_s")
    assert best is not None and best["area_fraction"] == 0.5  # the higher resonance


def test_monotonic_stroke_answers_no_with_the_papers_design_the_optimum() -> None:
    study = whatif.run(whatif.make_spec(areas=[0.5, 0.2]), runner=Fake(lambda f: 80.0 * f))
    assert study.optimum("fixed", "stroke_pp_m")["area_fraction"] == 1.0  # type: ignore[index]
    text = whatif_report.summary_text(study)
    assert "**No**" in text
    assert "(the largest area swept: the maximum may lie above it)" in text
    assert "nothing is lost" in text
    assert "**the paper's own area** (fraction 1)" in text
    # stroke 80 f at f = C/C0: at 0.5 of the width C/C0 = 0.516, the stroke -48 %
    half = next(r for r in study.of("fixed") if r["area_fraction"] == 0.5)
    change = (half["stroke_pp_m"] / study.paper("fixed")["stroke_pp_m"] - 1) * 100
    assert f"at 0.5 of the area ({change:+.0f} %)" in text


def test_spot_check_points_and_errors() -> None:
    spec = whatif.make_spec(min_fraction=0.4, points=7, policy="fixed")
    study = whatif.run(spec, runner=Fake(_peaked, device_factor=1.02))
    fractions = [c["area_fraction"] for c in study.checks]
    best = study.optimum("fixed", "stroke_pp_m")
    assert best is not None
    assert fractions[0] == 1.0
    assert best["area_fraction"] in fractions
    assert 0.4 in fractions
    assert len(fractions) == len(set(fractions))
    for c in study.checks:
        # sweep = device / 1.02: relative to the device stroke, 1 - 1/1.02
        assert c["err_stroke_floored"] == pytest.approx(1 - 1 / 1.02, rel=1e-9)
        assert c["err_charge_deficit"] == pytest.approx(0.0, abs=1e-15)
        assert c["err_cell_energy_rel"] == pytest.approx(0.0, abs=1e-15)
        assert c["device_fidelity"] == "device"


def test_no_check_runs_only_the_sweep() -> None:
    fake = Fake(_peaked)
    study = whatif.run(whatif.make_spec(areas=[0.5], check=False), runner=fake)
    assert study.checks == []
    assert [label for label, _ in fake.calls] == ["whatif"]
    assert "No spot check was run" in whatif_report.summary_text(study)


def test_a_failed_point_is_reported_and_left_out_of_the_optimum() -> None:
    def runner(scenes: Sequence[Scene], label: str) -> list[dict[str, Any]]:
        rows = Fake(_peaked)(scenes, label)
        for sc, row in zip(scenes, rows, strict=True):
            if sc.name.endswith("-0.7"):
                row.update(error="DriveError: ngspice failed", stroke_um=None)
        return rows

    study = whatif.run(whatif.make_spec(min_fraction=0.4, points=7, check=False), runner=runner)
    failed = [r for r in study.rows if r["error"]]
    assert {r["area_fraction"] for r in failed} == {0.7}
    best = study.optimum("fixed", "stroke_pp_m")
    assert best is not None and best["area_fraction"] != 0.7
    assert "ngspice failed" in whatif_report.summary_text(study)
    assert any("failed" in line for line in whatif_report.headline(study))


def test_rows_are_si() -> None:
    study = whatif.run(whatif.make_spec(areas=[0.5], check=False), runner=Fake(lambda f: 50.0))
    r = study.paper("fixed")
    assert r["charge_deficit"] == pytest.approx(0.004)
    assert r["discharge_residual"] == pytest.approx(0.5)
    assert r["stroke_pp_m"] == pytest.approx(50e-6)
    assert r["reference_stroke_pp_m"] == pytest.approx(490e-6)
    assert r["total_area_m2"] == pytest.approx(4 * 40e-3 * 35e-3)
    assert r["blocking_force_N"] == pytest.approx(15e-3, rel=1e-8)


def test_a_runner_that_loses_rows_is_an_error() -> None:
    from drive.errors import DriveError

    def short(scenes: Sequence[Scene], label: str) -> list[dict[str, Any]]:
        return Fake(_peaked)(scenes, label)[:-1]

    with pytest.raises(DriveError, match="rows for"):
        whatif.run(whatif.make_spec(areas=[0.5]), runner=short)


def test_benchmarked_error_is_the_ladders() -> None:
    """The what-if quotes the shipped ladder's worst errors of its level (whatever the bench
    measured: the reduced level runs at any preset, so it is the "-" rung)."""
    import json
    from importlib import resources

    data = json.loads((resources.files("drive") / "data" / "ladder.json").read_text())
    rung = next(r for r in data["rungs"] if r["fidelity"] == "reduced")
    err = whatif_check.benchmarked_error("reduced", "accurate")
    assert err is not None
    assert err["charge_deficit_pp"] == rung["errors"]["err_charge_deficit_pp"] > 0
    assert err["stroke_rel"] == rung["errors"]["err_stroke_floored"] > 0
    assert err["commit"] == data["machine"]["commit"]
    assert whatif_check.benchmarked_error("switch", "reference") is None


# The report ------------------------------------------------------------------------------------
def _study() -> whatif_rows.WhatifStudy:
    return whatif.run(whatif.make_spec(min_fraction=0.4, points=4), runner=Fake(_peaked))


def test_report_is_written_whole(tmp_path: Path) -> None:
    out = tmp_path / "whatif"
    study = _study()
    whatif_report.write(out, study)
    names = {p.name for p in out.iterdir()}
    assert {"summary.md", "results.csv", "spot-check.csv", "overview.png", "stroke.png"} <= names
    assert {p[3] for p in whatif_plots.PLOTS} <= names
    rows = list(csv.DictReader(io.StringIO((out / "results.csv").read_text())))
    assert len(rows) == len(study.rows) == 8
    assert {"capacitance_F", "stroke_pp_m", "blocking_force_N", "cell_energy_per_cycle_J"} <= set(
        rows[0]
    )
    assert float(rows[0]["capacitance_F"]) == pytest.approx(C0, rel=1e-8)
    for name in names:
        if name.endswith(".png"):
            assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    text = (out / "summary.md").read_text()
    err = whatif_check.benchmarked_error("averaged", "fast")
    assert err is not None
    quoted = f"charge deficit **{err['charge_deficit_pp']:.3g} pp**"
    for needed in ("## The answer", "Fidelity of the sweep: **averaged/fast**", quoted):
        assert needed in text


def test_failed_write_leaves_the_previous_report(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "whatif"
    out.mkdir()
    (out / "summary.md").write_text("the previous report\n")
    study = _study()

    def broken(_study: Any) -> dict[str, bytes]:
        raise RuntimeError("disk full while plotting")

    monkeypatch.setattr(whatif_plots, "plots", broken)
    with pytest.raises(RuntimeError):
        whatif_report.write(out, study)
    assert [p.name for p in out.iterdir()] == ["summary.md"]
    assert (out / "summary.md").read_text() == "the previous report\n"
    assert [p.name for p in tmp_path.iterdir()] == ["whatif"]  # no temporary folder left


# The command line ------------------------------------------------------------------------------
def test_cli_refuses_bad_options_before_any_run(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(whatif, "study_runner", lambda **_kw: _boom)
    out = tmp_path / "out"
    for args, text in (
        (["--areas", ""], "--areas"),
        (["--areas", "1,0"], "--areas = 0.0"),
        (["--min-fraction", "1.5"], "--min-fraction"),
        (["--points", "0"], "--points"),
        (["--set", "nope=1"], "--set"),
        (["--set", "layer_thickness_m=abc"], "layer_thickness_m"),
        (["--by", "height"], "height"),
    ):
        result = CliRunner().invoke(main, ["whatif", "capacitance", *args, "--out", str(out)])
        assert result.exit_code == 2, (args, result.output)
        assert text in result.output
        assert not out.exists()


def test_cli_runs_the_study_and_writes_the_report(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(whatif, "study_runner", lambda **_kw: Fake(_peaked))
    # no ngspice in unit tests: the machine's details without asking ngspice its version
    monkeypatch.setattr("drive.provenance.machine", lambda *_a: {"commit": "test"})
    # the plots are tested once, above; here a stand-in keeps the test short
    monkeypatch.setattr(whatif_plots, "plots", lambda _s: {"overview.png": b"png"})
    out = tmp_path / "out"
    result = CliRunner().invoke(
        main, ["whatif", "capacitance", "--min-fraction", "0.4", "--points", "4", "--out", str(out)]
    )
    assert result.exit_code == 0, result.output
    assert "most stroke at" in result.output
    assert (out / "summary.md").exists()


def test_scaled_tensioner_spec_narrows_the_frame_at_each_area() -> None:
    spec = whatif.make_spec(areas=[0.5], policy="resonance", tensioner="scaled")
    points = whatif_plan.plan(spec)
    assert [p.geometry.linkage_sets for p in points] == [1.0, 0.5]
    # a smaller copy: the same resonance at every area
    assert points[1].scene.actuation_frequency_Hz == pytest.approx(
        points[0].scene.actuation_frequency_Hz, rel=1e-6
    )
    with pytest.raises(InputError) as info:
        whatif.make_spec(tensioner="bent")
    assert info.value.field == "--tensioner"
    study = whatif.run(spec, runner=Fake(lambda f: 80.0 * f))
    assert "Narrowed with the layers" in whatif_report.summary_text(study)


def test_answer_names_where_the_stroke_comes_within_ten_percent_of_its_maximum() -> None:
    # stroke saturating as the area shrinks: 100 (1 - f^2) with f = C/C0
    study = whatif.run(
        whatif.make_spec(min_fraction=0.1, points=10, check=False),
        runner=Fake(lambda f: 100.0 * (1.0 - f**2)),
    )
    best = study.optimum("fixed", "stroke_pp_m")
    assert best is not None and best["area_fraction"] == pytest.approx(0.1)
    near = [r for r in study.of("fixed") if r["stroke_pp_m"] >= 0.9 * best["stroke_pp_m"]]
    knee = max(near, key=lambda r: r["area_fraction"])
    # C/C0 = 0.314 at 0.3 of the width: 90.2 against 98.9 at 0.1; 0.4 gives 83.4
    assert knee["area_fraction"] == pytest.approx(0.3)
    text = whatif_report.summary_text(study)
    assert f"Within 10% of that stroke from {knee['area_fraction']:g} of the area" in text


def test_the_default_runner_runs_the_points_at_the_specs_quality_factor(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # the report states Q; the stroke must be computed at it, and the cache keyed by it
    from drive.studies import study_run

    seen: list[Any] = []

    def fake_run_scenes(scenes: Sequence[Scene], **kwargs: Any) -> list[dict[str, Any]]:
        seen.append(kwargs.get("quality_factor"))
        return []

    monkeypatch.setattr(study_run, "run_scenes", fake_run_scenes)
    spec = whatif.make_spec(quality_factor=12.0)
    assert spec.quality_factor == 12.0
    runner = whatif.study_runner(jobs=1, cache_dir=None, quality_factor=spec.quality_factor)
    runner([], "whatif")
    assert seen == [12.0]


def test_the_regulated_reading_of_the_board_is_a_scene_away() -> None:
    """The paper has the MCU on the cell (the default); the regulated board is the other
    reading of it, run by naming its scene (drive-sim whatif capacitance --scene ...)."""
    assert whatif.make_spec(areas=[0.5]).base.mcu.supply == "cell"
    regulated = whatif.make_spec(areas=[0.5], scene="paper-demo-regulated")
    assert (
        regulated.base.mcu.supply == "regulator" and regulated.base.name == "paper-demo-regulated"
    )
