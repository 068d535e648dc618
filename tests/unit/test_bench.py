"""The bench's scoring and outputs on hand-made rows (no ngspice: the runs themselves are
real in `drive-sim bench`; here only the arithmetic on their figures is checked)."""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path

import pytest

from drive.errors import DriveError, InputError
from drive.levels import ladder, tables
from drive.report import bench as bench_report
from drive.studies import bench_plan, bench_score, startup


def row(
    scene: str,
    fidelity: str,
    preset: str,
    wall: float,
    peak: float,
    deficit_pp: float,
    stroke: float,
    stress: tuple[float, float, float, float] | None = (1e-4, 0.43, 271.0, 40.0),
) -> dict[str, object]:
    """A grid row; ``stress``: energy per cycle [J], Q1 peak current [A], D1 peak reverse
    voltage [V], Q1 peak drain voltage [V] (None: a level without those nodes)."""
    figures = dict.fromkeys(
        ("energy_per_cycle_J", "primary_peak_A", "d1_reverse_peak_V", "q1_vds_peak_V")
    )
    if stress is not None:
        figures = dict(zip(figures, stress, strict=True))
    return {
        **figures,
        "group": "grid",
        "scene": scene,
        "fidelity": fidelity,
        "preset": preset,
        "variant": "",
        "wall_s": wall,
        "v_c_peak_V": peak,
        "charge_deficit_pp": deficit_pp,
        "stroke_um": stroke,
        "reference_stroke_um": 400.0,  # full scale: the floor is 1 % of it, 4 µm
        "error": "",
    }


def grid() -> list[dict[str, object]]:
    rows = []
    for scene, shift in (("a", 0.0), ("b", 1.0)):
        rows += [
            row(scene, "device", "reference", 100.0, 220.0, 0.0, 100.0),
            # the nudged runs straddle it: the ensemble's mean is the plain reference's
            row(scene, "device", "reference+1mV", 100.0, 220.2, -0.09, 100.3),
            row(scene, "device", "reference-1mV", 100.0, 219.8, 0.09, 99.7),
            row(scene, "device", "reference/2", 200.0, 220.01, -0.0045, 100.01),
            row(scene, "device", "naive", 60.0, 219.0, 0.45, 99.0),
            row(
                scene,
                "device",
                "accurate",
                10.0,
                219.8 - shift * 0.1,
                0.09 + shift * 0.045,
                100.2,
                # energy 1.5 % high, peak current 2.3 % low (scene b: 4.7 %, past 3 %)
                (1.015e-4, 0.42 - shift * 0.01, 272.0, 40.4),
            ),
            row(scene, "switch", "fast", 0.4, 218.0, 0.9, 98.5, (1.1e-4, 0.40, 265.0, 39.0)),
            row(scene, "reduced", "-", 0.01 + shift * 0.01, 217.0, 1.36, 101.0, None),
        ]
    return rows


def test_errors_are_taken_against_the_scenes_reference() -> None:
    rows = grid()
    bench_score.fill_errors(rows)
    acc_b = next(r for r in rows if r["scene"] == "b" and r["preset"] == "accurate")
    assert acc_b["err_charge_deficit_pp"] == pytest.approx(0.135)
    assert acc_b["err_v_c_peak_rel"] == pytest.approx(0.3 / 220)
    assert acc_b["err_stroke_rel"] == pytest.approx(0.002)
    assert acc_b["speedup_vs_naive"] == pytest.approx(6.0)
    red_a = next(r for r in rows if r["scene"] == "a" and r["fidelity"] == "reduced")
    assert red_a["speedup_vs_accurate"] == pytest.approx(1000.0)
    ref = next(r for r in rows if r["preset"] == "reference")
    assert ref["err_v_c_peak_rel"] == 0.0


def test_rungs_keep_the_worst_error_and_the_median_speed() -> None:
    rows = grid()
    bench_score.fill_errors(rows)
    rungs = {(r["fidelity"], r["preset"]): r for r in bench_score.rungs(rows)}
    assert set(rungs) == {("device", "accurate"), ("switch", "fast"), ("reduced", "-")}
    acc = rungs[("device", "accurate")]
    assert acc["errors"]["err_charge_deficit_pp"] == pytest.approx(0.135)  # scene b, the worse
    reduced = rungs[("reduced", "-")]
    assert reduced["min_speedup_vs_accurate"] == pytest.approx(500.0)  # 10 s / 0.02 s
    assert reduced["scenes"] == 2 and reduced["failed"] == 0


def test_targets_table_flags_what_is_missed() -> None:
    rows = grid()
    bench_score.fill_errors(rows)
    table = {t["target"]: t for t in bench_score.targets(rows, bench_score.rungs(rows))}
    assert table["accurate"]["speed_worst"] == pytest.approx(6.0) and table["accurate"]["speed_ok"]
    ok = table["accurate"]["errors_ok"]
    assert all(ok[c] for c in bench_score.ERROR_COLUMNS)
    # stress: scene b's peak current 0.41 A against 0.43 A is 4.7 % off, past the 3 %
    assert not ok["err_primary_peak_rel"]
    assert ok["err_energy_per_cycle_rel"] and ok["err_d1_reverse_peak_rel"]
    assert table["accurate"]["stress_errors"]["err_primary_peak_rel"] == pytest.approx(0.02 / 0.43)
    assert "err_primary_peak_rel" not in table["reduced"]["errors_ok"]  # no budget there
    assert table["fastest ngspice"]["rung"] == "switch/fast"
    assert table["fastest ngspice"]["speed_worst"] == pytest.approx(25.0)
    # reduced: 1.36 pp deficit error > 1 pp budget, V_C peak 1.36 % <= 2 %
    assert not table["reduced"]["errors_ok"]["err_charge_deficit_pp"]
    assert table["reduced"]["errors_ok"]["err_v_c_peak_rel"]


def test_a_failed_run_makes_its_rung_infinitely_wrong() -> None:
    rows = grid()
    failed = next(r for r in rows if r["scene"] == "b" and r["fidelity"] == "switch")
    failed["error"] = "ConvergenceError: timestep too small"
    bench_score.fill_errors(rows)
    switch = next(r for r in bench_score.rungs(rows) if r["fidelity"] == "switch")
    assert math.isinf(switch["errors"]["err_v_c_peak_rel"]) and switch["failed"] == 1


def test_convergence_compares_the_halved_reference_with_a_tenth_of_the_budgets() -> None:
    rows = grid()
    bench_score.fill_errors(rows)
    conv = bench_score.convergence(rows)
    assert [c["scene"] for c in conv] == ["a", "b"]
    # 0.0045 pp <= 0.02, 0.01/220 = 0.0045 % <= 0.03 %, 0.01 % <= 0.05 %
    assert all(c["ok"] for c in conv)
    assert conv[0]["limits"]["err_charge_deficit_pp"] == pytest.approx(0.02)
    assert all(c["verdict"] == "yes" for c in conv)


def test_the_reference_is_the_mean_of_its_nudged_runs_and_their_spread_is_the_dither() -> None:
    rows = grid()
    plain = next(r for r in rows if r["scene"] == "a" and r["preset"] == "reference")
    plain["v_c_peak_V"] = 220.3  # the plain run off centre: mean (220.3 + 220.2 + 219.8)/3
    bench_score.fill_errors(rows)
    ref = bench_score.reference_values(rows, "a")
    assert ref is not None and ref["members"] == 3
    assert ref["v_c_peak_V"] == pytest.approx(660.3 / 3)
    acc = next(r for r in rows if r["scene"] == "a" and r["preset"] == "accurate")
    assert acc["err_v_c_peak_rel"] == pytest.approx(abs(219.8 / (660.3 / 3) - 1))
    spread = bench_score.dither(rows, "a")
    assert spread is not None
    assert spread["err_v_c_peak_rel"] == pytest.approx(0.25 / (660.3 / 3))  # half of 0.5 V
    assert spread["err_charge_deficit_pp"] == pytest.approx(0.09)
    # a scene with one reference run has no dither, and the run is its own reference
    lone = [r for r in grid() if r["scene"] == "b" and "1mV" not in str(r["preset"])]
    assert bench_score.dither(lone, "b") is None
    assert bench_score.reference_values(lone, "b")["members"] == 1  # type: ignore[index]


def test_halving_within_the_dither_is_converged_within_dither_not_converged() -> None:
    rows = grid()
    half = next(r for r in rows if r["scene"] == "a" and r["preset"] == "reference/2")
    half["v_c_peak_V"] = 220.3  # 0.14 %: over a tenth of 0.3 %, within the 0.18 % range
    half["charge_deficit_pp"] = -0.14
    bench_score.fill_errors(rows)
    conv = {c["scene"]: c for c in bench_score.convergence(rows)}
    assert conv["a"]["verdict"] == "within dither" and not conv["a"]["ok"]
    half["v_c_peak_V"] = 220.5  # 0.23 %: more than the dither
    half["charge_deficit_pp"] = -0.23
    bench_score.fill_errors(rows)
    conv = {c["scene"]: c for c in bench_score.convergence(rows)}
    assert conv["a"]["verdict"] == "NO"


def test_a_stalled_stroke_is_scored_against_one_percent_of_full_scale() -> None:
    rows = grid()
    for r in rows:
        if r["scene"] == "a":
            r["stroke_um"] = 0.10 if str(r["preset"]).startswith("reference") else 0.12
    bench_score.fill_errors(rows)
    acc = next(r for r in rows if r["scene"] == "a" and r["preset"] == "accurate")
    assert acc["err_stroke_rel"] == pytest.approx(0.2)  # 20 % of a 0.1 µm ripple
    assert acc["err_stroke_um"] == pytest.approx(0.02)
    assert acc["err_stroke_floored"] == pytest.approx(0.02 / 4.0)  # of 1 % of 400 µm
    big = next(r for r in rows if r["scene"] == "b" and r["preset"] == "accurate")
    assert big["err_stroke_floored"] == pytest.approx(big["err_stroke_rel"])  # 100 µm stroke


def test_results_csv_has_the_required_columns_and_one_row_per_run() -> None:
    rows = grid()
    bench_score.fill_errors(rows)
    parsed = list(csv.DictReader(io.StringIO(bench_report.results_csv(rows))))
    assert len(parsed) == len(rows)
    for column in (
        "scene",
        "fidelity",
        "preset",
        "wall_s",
        "err_charge_deficit_pp",
        "err_v_c_peak_rel",
        "err_stroke_rel",
        "err_stroke_floored",
        "err_stroke_um",
        "speedup_vs_accurate",
    ):
        assert column in parsed[0]
    assert float(parsed[5]["speedup_vs_accurate"]) == pytest.approx(1.0)


def test_ladder_json_round_trips_into_rungs_for_auto() -> None:
    from drive.levels import ladder

    rows = grid()
    bench_score.fill_errors(rows)
    text = bench_report.ladder_json(bench_score.rungs(rows), {"commit": "x"}, quick=False)
    rungs = ladder.load_rungs(json.loads(text))
    assert [r.fidelity for r in rungs] == ["reduced", "switch", "device"]  # fastest first
    assert rungs[0].errors["err_charge_deficit_pp"] == pytest.approx(1.36)


def test_bench_scenes_are_valid_variants_of_the_default_scene() -> None:
    scenes = ladder.bench_scenes(quick=False)
    assert len(scenes) >= 5 and "paper-demo" in scenes
    assert scenes["dea-0.4nF"].load.capacitance_F == pytest.approx(0.4e-9)
    assert scenes["cell-3.0V"].cell.open_circuit_voltage_V == pytest.approx(3.0)
    assert scenes["pwm-150kHz"].channels[0].charge.pwm_frequency_Hz == pytest.approx(150e3)
    assert scenes["paper-demo"].mcu.supply == "cell"  # the paper's text
    assert scenes["mcu-on-regulator"].mcu.supply == "regulator"
    for sc in scenes.values():
        assert not sc.outputs.stress and sc.outputs.stroke
    _, cases = bench_plan.plan(quick=True)
    presets = {(c.fidelity, c.preset) for c in cases if c.group == "grid"}
    assert {
        ("device", "naive"),
        ("device", "reference"),
        ("device", "reference/2"),
        ("reduced", "-"),
        ("switch", "fast"),
    } <= presets


def test_the_open_loop_twin_delivers_the_regulated_charge_in_one_burst() -> None:
    # the reduced model on the shipped tables of the paper's scene: no ngspice run

    sc = ladder.bench_scenes(False)["paper-demo"]
    n = bench_plan.twin_pulses(sc)
    twin = bench_plan.burst_twin(sc, n)
    ch = twin.active_channels[0]
    assert ch.charge.mode == "burst" and ch.charge.burst_pulses == n
    # same parts and drive: the twin reads the regulated scene's tables
    assert tables.cache_name(twin, ch) == tables.cache_name(sc, sc.active_channels[0])
    goal = bench_plan._reduced_peak(sc)
    # the fewest pulses that reach the regulated peak: one fewer falls short
    assert (
        bench_plan._reduced_peak(twin)
        >= goal
        > bench_plan._reduced_peak(bench_plan.burst_twin(sc, n - 1))
    )
    # the cycle starts from 0 V (Q2 empties the DEA at the cell's 3.7 V gate); the pulses
    # bring ~9 nC each at 0 V, falling to under 1 nC near 220 V (the flyback's energy per
    # pulse is about fixed): some 500 pulses, a third of the window's 1453
    assert 400 < n < 700 < bench_plan._most_pulses(sc) == 1453


@pytest.mark.ngspice  # cell-3.0V's reduced tables are not shipped: a fresh cache makes them
def test_twins_are_skipped_where_the_regulation_cuts_no_pulse_and_in_quick() -> None:
    scenes = ladder.bench_scenes(False)
    flat = {"cell-3.0V": scenes["cell-3.0V"]}  # V_C stalls near 125 V: every pulse fires
    said: list[str] = []
    assert bench_plan.twin_cases(flat, said.append) == []
    assert "cuts no pulse" in said[0]
    assert (
        bench_plan.twin_cases({"paper-demo": scenes["paper-demo"]}, said.append, quick=True) == []
    )
    cases = bench_plan.twin_cases({"paper-demo": scenes["paper-demo"]}, said.append)
    assert [c.preset for c in cases] == ["reference", "reference/2"]
    assert all(c.group == bench_plan.TWIN_GROUP and c.scene.duration.max_cycles == 1 for c in cases)


def twin_row(preset: str, peak: float, deficit_pp: float, stroke: float) -> dict[str, object]:
    r = row("a", "device", preset, 30.0, peak, deficit_pp, stroke)
    r["group"] = bench_plan.TWIN_GROUP
    r["variant"] = "open loop, bursts of 9 pulses"
    return r


def test_twin_convergence_holds_the_halving_to_a_tenth_of_the_budgets() -> None:
    rows = [
        twin_row("reference", 220.0, 0.0, 100.0),
        twin_row("reference/2", 220.05, -0.02, 100.04),
    ]
    (entry,) = bench_score.twin_convergence(rows)
    assert entry["values"]["err_v_c_peak_rel"] == pytest.approx(0.05 / 220)  # 0.023 % <= 0.03 %
    assert entry["values"]["err_stroke_floored"] == pytest.approx(0.0004)
    assert entry["ok"] is True
    rows[1]["charge_deficit_pp"] = -0.03  # 0.03 pp > 0.02 pp
    assert bench_score.twin_convergence(rows)[0]["ok"] is False
    rows[1]["error"] = "NgspiceTimeout: over 1800 s"
    assert bench_score.twin_convergence(rows)[0]["ok"] is None
    # the twins' rows are no grid runs: no errors are filled into them, no rung is made
    bench_score.fill_errors(rows)
    assert "err_v_c_peak_rel" not in rows[0] and bench_score.rungs(rows) == []


def test_the_reduced_models_first_runs_are_reported_against_accurate() -> None:
    rows = grid()
    for r in rows:
        if r["fidelity"] == "reduced":
            r["first_run_s"] = 0.04 if r["scene"] == "a" else 0.025
    text = bench_report._first_runs(rows)
    # a: 10 s / 40 ms = 250x (the worst), b: 10 s / 25 ms = 400x
    assert "250x faster than `accurate` at worst (a, 40.0 ms)" in text
    assert "median 400x" in text
    for r in rows:
        r.pop("first_run_s", None)
    assert "no first run recorded" in bench_report._first_runs(rows)


def test_startup_times_run_the_cli_as_whole_processes() -> None:
    """One run of each start-up command: real processes of the CLI, times positive and
    ordered, the target judged on the minimum (no timing is asserted: that is the bench's)."""
    rows = startup.startup_times(runs=1)
    assert [r["command"] for r in rows] == list(startup.STARTUP_COMMANDS)
    for r in rows:
        assert 0 < r["wall_min_s"] <= r["wall_median_s"] <= r["wall_max_s"]
        assert r["cpu_min_s"] > 0
        assert r["met"] == (r["wall_min_s"] <= r["target_s"])


def test_startup_section_shows_each_command_against_its_target() -> None:
    rows = [
        {
            "command": "drive-sim --help",
            "runs": 5,
            "wall_min_s": 0.21,
            "wall_median_s": 0.22,
            "wall_max_s": 0.3,
            "cpu_min_s": 0.1,
            "target_s": 0.3,
            "met": True,
        },
        {
            "command": "x",
            "runs": 5,
            "wall_min_s": 1.5,
            "wall_median_s": 1.6,
            "wall_max_s": 1.7,
            "cpu_min_s": 1.2,
            "target_s": 1.0,
            "met": False,
        },
    ]
    text = bench_report.startup_section(rows)
    assert "| `drive-sim --help` | 5 | 0.210 |" in text and "| met |" in text
    assert "| MISSED |" in text
    assert bench_report.startup_section([]) == ""


def _startup_rows(wall: float) -> list[dict[str, object]]:
    return [
        {
            "command": "drive-sim --help",
            "runs": 5,
            "error": "",
            "target_s": 0.3,
            "wall_min_s": wall,
            "wall_median_s": wall,
            "wall_max_s": wall,
            "cpu_min_s": wall,
            "met": wall <= 0.3,
        }
    ]


def test_startup_only_replaces_its_section_and_nothing_else(tmp_path: Path) -> None:
    head = "# Bench\n\n## Targets\n\n| a |\n"
    tail = "\n## Files\n\n- results.csv\n"
    info = {"commit": "abc1234", "date": "2026-12-18 18:00 UTC", "cpu": "x", "cores": "2"}
    first = bench_report.with_startup_section(
        head + tail, bench_report.startup_section(_startup_rows(0.2))
    )
    assert first.startswith(head.rstrip("\n")) and first.count("## Start-up") == 1
    again = bench_report.with_startup_section(
        first, bench_report.startup_section(_startup_rows(0.5), info)
    )
    assert again.count("## Start-up") == 1 and "| 0.500 |" in again and "| 0.200 |" not in again
    assert "MISSED" in again and "commit abc1234" in again
    assert again.startswith(head.rstrip("\n")) and "## Files" in again.split("## Start-up")[0]
    # a section in the middle is replaced in place, the sections after it kept
    middle = head + bench_report.startup_section(_startup_rows(0.2)) + tail
    replaced = bench_report.with_startup_section(
        middle, bench_report.startup_section(_startup_rows(0.25))
    )
    assert replaced.endswith(tail) and "| 0.250 |" in replaced and "| 0.200 |" not in replaced
    (tmp_path / "README.md").write_text(middle)
    (tmp_path / "results.csv").write_text("kept\n")
    bench_report.write_startup(tmp_path, _startup_rows(0.1), info)
    assert (tmp_path / "results.csv").read_text() == "kept\n"
    assert "| 0.100 |" in (tmp_path / "README.md").read_text()


def test_startup_only_needs_a_bench_report(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="a folder holding a bench report"):
        bench_report.startup_readme(tmp_path)
    with pytest.raises(InputError, match="--out"):
        bench_report.write_startup(tmp_path, _startup_rows(0.1), {})
    assert list(tmp_path.iterdir()) == []


def test_a_failed_startup_measurement_leaves_the_section_there(tmp_path: Path) -> None:
    before = "# Bench\n" + bench_report.startup_section(_startup_rows(0.2))
    (tmp_path / "README.md").write_text(before)
    failed = [{**_startup_rows(0.2)[0], "error": "exit 1: ngspice not found", "met": False}]
    with pytest.raises(DriveError, match="left as it was: drive-sim --help: exit 1"):
        bench_report.write_startup(tmp_path, failed, {})
    assert (tmp_path / "README.md").read_text() == before


def test_a_failed_command_is_named_by_its_last_line_without_table_bars() -> None:
    assert startup._last_line("progress 1\nprogress 2\ndrive-sim: error: a | b\n\n") == (
        "drive-sim: error: a / b"
    )
    assert startup._last_line("") == "no message"


def test_stress_errors_are_relative_and_absent_where_a_level_has_no_nodes() -> None:
    rows = grid()
    bench_score.fill_errors(rows)
    acc_a = next(r for r in rows if r["scene"] == "a" and r["preset"] == "accurate")
    assert acc_a["err_energy_per_cycle_rel"] == pytest.approx(0.015)
    assert acc_a["err_primary_peak_rel"] == pytest.approx(0.01 / 0.43)
    assert acc_a["err_d1_reverse_peak_rel"] == pytest.approx(1.0 / 271.0)
    assert acc_a["err_q1_vds_peak_rel"] == pytest.approx(0.01)
    red = next(r for r in rows if r["fidelity"] == "reduced")
    assert not any(c in red for c in bench_score.STRESS_COLUMNS)
    by = {(r["fidelity"], r["preset"]): r for r in bench_score.rungs(rows)}
    assert by[("reduced", "-")]["stress_errors"] == dict.fromkeys(bench_score.STRESS_COLUMNS)
    switch = by[("switch", "fast")]["stress_errors"]
    assert switch["err_energy_per_cycle_rel"] == pytest.approx(0.1)
    # a device run without its stress figures (its scene asked for none) is unscored: inf
    missing = next(r for r in rows if r["scene"] == "b" and r["preset"] == "accurate")
    missing["primary_peak_A"] = None
    bench_score.fill_errors(rows)
    missing.pop("err_primary_peak_rel", None)
    again = {(r["fidelity"], r["preset"]): r for r in bench_score.rungs(rows)}
    assert math.isinf(again[("device", "accurate")]["stress_errors"]["err_primary_peak_rel"])


def _channel_row(variant: str, per_channel: list[dict[str, float]], **stats: float) -> dict:
    return {
        "group": bench_plan.CHANNELS_GROUP,
        "scene": "three-channel",
        "fidelity": "device",
        "preset": "accurate",
        "variant": variant,
        "per_channel": json.dumps(per_channel),
        "error": "",
        **stats,
    }


def _figures(k: int, v_c: float, vds: float) -> dict[str, float]:
    return {
        "channel": k,
        "v_c_peak_V": v_c,
        "charge_deficit_pp": 100.0 * (1 - v_c / 220.0),
        "stroke_um": 300.0,
        "reference_stroke_um": 490.0,
        "energy_per_cycle_J": 40e-6,
        "primary_peak_A": 0.36,
        "d1_reverse_peak_V": 299.0,
        "q1_vds_peak_V": vds,
    }


def test_the_split_run_is_scored_against_the_monolithic_deck_channel_by_channel() -> None:
    rows = [
        _channel_row(
            "channel 1 alone",
            [_figures(1, 219.0, 32.0)],
            accepted_points=2e5,
            ngspice_s=10.0,
            raw_bytes=20e6,
        ),
        _channel_row(
            "monolithic",
            [_figures(1, 219.0, 33.6), _figures(2, 219.2, 33.2)],
            accepted_points=1.3e6,
            ngspice_s=106.0,
            raw_bytes=300e6,
        ),
        _channel_row(
            "split",
            [_figures(1, 219.1, 31.8), _figures(2, 219.2, 33.0)],
            accepted_points=7e5,
            ngspice_s=30.0,
            raw_bytes=25e6,
        ),
    ]
    scored = bench_score.channel_split(rows)
    assert scored is not None
    one, two = scored["channels"]
    assert one["errors"]["err_v_c_peak_rel"] == pytest.approx(0.1 / 219.0)
    assert one["errors"]["err_charge_deficit_pp"] == pytest.approx(100 * 0.1 / 220.0)
    # 31.8 against 33.6 V: 5.4 %, over the 3 % budget; channel 2's 0.6 % within it
    assert one["errors"]["err_q1_vds_peak_rel"] == pytest.approx(1 - 31.8 / 33.6)
    assert not one["within"]["err_q1_vds_peak_rel"] and two["within"]["err_q1_vds_peak_rel"]
    assert all(one["within"][c] for c in bench_score.ERROR_COLUMNS)
    assert scored["cost_split"]["ngspice_s"] == pytest.approx(3.0)
    assert scored["cost_monolithic"]["accepted_points"] == pytest.approx(6.5)
    text = "\n".join(bench_report._channels_section(rows))
    assert "5.357 **over**" in text and "| split | 3.50x | 3.00x | 1.25x (25.0 MB) |" in text
    # a group that did not run whole is not scored
    assert bench_score.channel_split(rows[:2]) is None


def test_both_benches_solve_a_multichannel_scene_both_ways_beside_one_channel() -> None:
    for quick in (True, False):
        _, cases = bench_plan.plan(quick)
        group = [c for c in cases if c.group == bench_plan.CHANNELS_GROUP]
        assert [c.variant for c in group] == ["channel 1 alone", "monolithic", "split"]
        assert [c.multichannel for c in group] == ["split", "monolithic", "split"]
        alone, many = group[0].scene, group[1].scene
        assert len(alone.active_channels) == 1 and len(many.active_channels) >= 2
        assert alone.active_channels[0] == many.active_channels[0]
