"""The study runner with fake runners: cache keys, hits, resume after an interruption,
errors, order, Monte Carlo draws, percentiles and yields, and the files (no ngspice)."""

from __future__ import annotations

import dataclasses
import json
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from click.testing import CliRunner

from drive import provenance
from drive.analysis import result as result_mod
from drive.cli import main
from drive.errors import DriveError, InputError
from drive.report import study as study_report
from drive.scene import model as scene_mod
from drive.scene import paths as scenepath
from drive.studies import cache as study_cache
from drive.studies import row as row_mod
from drive.studies import study, study_backends, study_point, study_run
from drive.studies import sweep as sweepspec
from drive.studies import tolerances as tol_mod

BASE = dataclasses.replace(scene_mod.resolve("paper-demo"), fidelity="reduced")
CALLS: list[float] = []
STOP_AFTER: list[int] = []


def fake_row(scene: Any, wall_s: float = 0.01) -> dict[str, Any]:
    """A row whose figures are functions of the scene, so mix-ups show."""
    row = study_point.empty_row(scene)
    f = scene.actuation_frequency_Hz
    row.update(
        v_c_peak_V=200.0 + f / 7.0,
        charge_deficit_pp=f / 30.0,
        discharge_residual_pp=100.0 - f / 3.0,
        stroke_um=1000.0 / f,
        cell_energy_per_cycle_J=scene.load.capacitance_F * 1e5,
        cycles=3,
        steady_state=True,
        recovered=False,
        wall_s=wall_s,
    )
    return row


def counting(scene: Any, q: float, timeout_s: float) -> dict[str, Any]:
    """In-process fake: counts calls, raises KeyboardInterrupt once STOP_AFTER is reached."""
    if STOP_AFTER and len(CALLS) >= STOP_AFTER[0]:
        raise KeyboardInterrupt
    CALLS.append(scene.actuation_frequency_Hz)
    if scene.actuation_frequency_Hz == 66.0:
        row = study_point.empty_row(scene, "NgspiceError: timestep too small")
        row["wall_s"] = 0.01
        return row
    return fake_row(scene)


def marking(scene: Any, q: float, timeout_s: float) -> dict[str, Any]:
    """Worker-process fake: leaves a file per call in $STUDY_TEST_CALLS; sleeps so that the
    order of finishing differs from the order of the input; the 75 Hz point interrupts."""
    folder = Path(os.environ["STUDY_TEST_CALLS"])
    f = scene.actuation_frequency_Hz
    if f == 75.0 and os.environ.get("STUDY_TEST_INTERRUPT"):
        raise KeyboardInterrupt
    (folder / f"{f:g}-{os.getpid()}-{time.perf_counter_ns()}").write_text("")
    time.sleep(0.05 if int(f) % 2 else 0.01)
    return fake_row(scene)


def scenes(*freqs: float) -> list[Any]:
    return [scenepath.with_changes(BASE, {"actuation_frequency_Hz": f}) for f in freqs]


def metrics(row: dict[str, Any]) -> dict[str, Any]:
    return {k: row[k] for k in row_mod.METRICS}


@pytest.fixture(autouse=True)
def _fresh() -> None:
    CALLS.clear()
    STOP_AFTER.clear()


# cache keys ---------------------------------------------------------------------------
def test_the_key_changes_with_every_field_and_not_with_the_label() -> None:
    q = 5.0
    key = study_cache.point_key(study_point.resolve(BASE), q)
    assert study_cache.point_key(study_point.resolve(BASE), q) == key
    renamed = dataclasses.replace(BASE, name="other", description="words")
    assert study_cache.point_key(study_point.resolve(renamed), q) == key
    for path, value in [
        ("load.capacitance_F", 1.7e-9),
        ("channels.1.active", True),
        ("parts.q2_vto_V", 3.52),  # the model's value, but set: a different deck
        ("duration.tolerance", 1e-3),
        ("preset", "fast"),
        ("fidelity", "averaged"),
    ]:
        changed = scenepath.with_changes(BASE, {path: value})
        assert study_cache.point_key(study_point.resolve(changed), q) != key, path
    assert study_cache.point_key(study_point.resolve(BASE), 5.5) != key


def test_the_key_follows_the_device_models_and_the_code(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    key = study_cache.point_key(BASE, 5.0)
    monkeypatch.setattr(provenance, "model_digest", lambda: "another model")
    assert study_cache.point_key(BASE, 5.0) != key
    monkeypatch.undo()
    monkeypatch.setattr(provenance, "code_digest", lambda: "another version")
    assert study_cache.point_key(BASE, 5.0) != key
    # the digest reads the files' content
    (tmp_path / "a.lib").write_text(".model x d is=1e-14\n")
    first = provenance.tree_digest(tmp_path, ["*"])
    (tmp_path / "a.lib").write_text(".model x d is=2e-14\n")
    assert provenance.tree_digest(tmp_path, ["*"]) != first


def test_auto_is_resolved_before_the_key() -> None:
    auto = dataclasses.replace(BASE, fidelity="auto")
    resolved = study_point.resolve(auto)
    assert resolved.fidelity != "auto"
    assert study_cache.point_key(resolved, 5.0) == study_cache.point_key(
        study_point.resolve(resolved), 5.0
    )


# hits, errors, resume -------------------------------------------------------------------
def test_a_repeated_study_costs_nothing(tmp_path: Path) -> None:
    points = scenes(60.0, 70.0, 80.0)
    first = study_run.run_scenes(points, jobs=1, cache_dir=tmp_path, runner=counting)
    assert CALLS == [60.0, 70.0, 80.0]
    assert [r["cached"] for r in first] == [False] * 3
    CALLS.clear()
    lines: list[str] = []
    again = study_run.run_scenes(
        points, jobs=1, cache_dir=tmp_path, runner=counting, progress=lines.append
    )
    assert CALLS == []
    assert [r["cached"] for r in again] == [True] * 3
    assert [metrics(r) for r in again] == [metrics(r) for r in first]
    assert [r["wall_s"] for r in again] == [r["wall_s"] for r in first]
    assert "3 from the cache, 0 to run" in lines[0]
    # no cache: every point runs again
    CALLS.clear()
    study_run.run_scenes(points, jobs=1, cache_dir=None, runner=counting)
    assert CALLS == [60.0, 70.0, 80.0]


def test_a_failed_point_keeps_its_error_and_is_not_cached(tmp_path: Path) -> None:
    points = scenes(60.0, 66.0, 70.0)
    rows = study_run.run_scenes(points, jobs=1, cache_dir=tmp_path, runner=counting)
    assert rows[1]["error"] == "NgspiceError: timestep too small"
    assert rows[1]["v_c_peak_V"] is None
    assert len(list(tmp_path.rglob("*.json"))) == 2
    CALLS.clear()
    again = study_run.run_scenes(points, jobs=1, cache_dir=tmp_path, runner=counting)
    assert CALLS == [66.0]  # only the failed point runs again
    assert again[1]["error"] and not again[1]["cached"]


def test_an_interrupted_study_resumes_with_only_the_rest(tmp_path: Path) -> None:
    freqs = [50.0, 60.0, 70.0, 80.0, 90.0, 100.0]
    STOP_AFTER.append(2)
    with pytest.raises(KeyboardInterrupt):
        study_run.run_scenes(scenes(*freqs), jobs=1, cache_dir=tmp_path, runner=counting)
    assert CALLS == [50.0, 60.0]
    assert len(list(tmp_path.rglob("*.json"))) == 2
    assert not [p for p in tmp_path.rglob("*") if p.name.endswith(".tmp")]
    STOP_AFTER.clear()
    CALLS.clear()
    rows = study_run.run_scenes(scenes(*freqs), jobs=1, cache_dir=tmp_path, runner=counting)
    assert CALLS == [70.0, 80.0, 90.0, 100.0]
    assert [r["cached"] for r in rows] == [True, True, False, False, False, False]
    fresh = study_run.run_scenes(scenes(*freqs), jobs=1, cache_dir=None, runner=counting)
    assert [metrics(r) for r in rows] == [metrics(r) for r in fresh]


def test_a_half_written_or_foreign_entry_is_a_miss(tmp_path: Path) -> None:
    (point,) = scenes(60.0)
    study_run.run_scenes([point], jobs=1, cache_dir=tmp_path, runner=counting)
    (entry,) = tmp_path.rglob("*.json")
    entry.write_text('{"format": 1, "key": "')  # what a non-atomic write could leave
    CALLS.clear()
    study_run.run_scenes([point], jobs=1, cache_dir=tmp_path, runner=counting)
    assert CALLS == [60.0]
    data = json.loads(entry.read_text())
    data["key"] = "0" * 64
    entry.write_text(json.dumps(data))
    CALLS.clear()
    study_run.run_scenes([point], jobs=1, cache_dir=tmp_path, runner=counting)
    assert CALLS == [60.0]


def test_identical_scenes_run_once() -> None:
    rows = study_run.run_scenes(
        scenes(60.0, 70.0, 60.0, 60.0), jobs=1, cache_dir=None, runner=counting
    )
    assert CALLS == [60.0, 70.0]
    assert [r["v_c_peak_V"] for r in rows] == [200.0 + f / 7.0 for f in (60.0, 70.0, 60.0, 60.0)]


def test_the_pool_keeps_the_input_order_and_resumes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    calls = tmp_path / "calls"
    calls.mkdir()
    monkeypatch.setenv("STUDY_TEST_CALLS", str(calls))
    freqs = [51.0, 60.0, 75.0, 83.0, 90.0, 97.0, 100.0, 111.0]
    cache = tmp_path / "cache"
    monkeypatch.setenv("STUDY_TEST_INTERRUPT", "1")
    with pytest.raises(KeyboardInterrupt):
        study_run.run_scenes(scenes(*freqs), jobs=2, cache_dir=cache, runner=marking)
    done = len(list(cache.rglob("*.json")))
    assert done < len(freqs)
    assert not [p for p in cache.rglob("*") if p.name.endswith(".tmp")]
    monkeypatch.delenv("STUDY_TEST_INTERRUPT")
    for p in calls.iterdir():
        p.unlink()
    rows = study_run.run_scenes(scenes(*freqs), jobs=2, cache_dir=cache, runner=marking)
    ran = len(list(calls.iterdir()))
    assert ran == len(freqs) - done
    assert sum(r["cached"] for r in rows) == done
    assert [r["stroke_um"] for r in rows] == [1000.0 / f for f in freqs]
    pids = {p.name.split("-")[1] for p in calls.iterdir()}
    assert str(os.getpid()) not in pids  # in worker processes


def test_bad_execution_options_are_refused() -> None:
    with pytest.raises(InputError, match="--jobs"):
        study_run.run_scenes(scenes(60.0), jobs=0, cache_dir=None, runner=counting)
    with pytest.raises(InputError, match="tcp://"):
        study_run.run_scenes(scenes(60.0), scheduler="localhost", cache_dir=None, runner=counting)
    with pytest.raises(InputError, match="quality_factor"):
        study_run.run_scenes(scenes(60.0), quality_factor=0.1, cache_dir=None, runner=counting)
    assert CALLS == []


def test_an_unreachable_scheduler_is_a_drive_error(monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("distributed")
    monkeypatch.setattr(study_backends, "DASK_CONNECT_TIMEOUT_S", 1.0)
    with pytest.raises(DriveError, match="cannot reach the Dask scheduler"):
        study_run.run_scenes(
            scenes(60.0), scheduler="tcp://127.0.0.1:9", cache_dir=None, runner=counting
        )


def test_progress_lines_count_done_cached_rate_and_time_left() -> None:
    lines: list[str] = []
    meter = study_run.Meter(10, 4, lines.append, "sweep")
    meter.start -= 10.0  # ten seconds in
    row = {"error": ""}
    meter.step(row)
    meter.step(row)  # within the interval: no line
    assert len(lines) == 1
    assert "5/10 points" in lines[0] and "4 from the cache" in lines[0]
    assert "0.1 points/s" in lines[0] and "about 50 s left" in lines[0]
    text = meter.line(meter.start + 20.0)  # 2 computed in 20 s, 4 to go
    assert "6/10 points" in text and "0.1 points/s" in text and "about 40 s left" in text
    for _ in range(4):
        meter.step({"error": "x"})
    assert "10/10 points" in lines[-1] and "4 failed" in lines[-1] and "done" in lines[-1]


# statistics -----------------------------------------------------------------------------
def test_percentiles_of_a_known_set() -> None:
    st = study.statistics(list(range(1, 101)))
    assert st["n"] == 100
    assert st["mean"] == 50.5
    assert st["std"] == pytest.approx(29.011491975882016, rel=1e-12)
    assert (st["min"], st["max"]) == (1.0, 100.0)
    # linear interpolation between order statistics: p at rank (n - 1) p / 100
    assert st["p5"] == pytest.approx(5.95)
    assert st["p25"] == pytest.approx(25.75)
    assert st["p50"] == pytest.approx(50.5)
    assert st["p95"] == pytest.approx(95.05)
    assert study.statistics([3.0])["std"] == 0.0
    assert study.statistics([])["p50"] is None


def test_wilson_interval() -> None:
    lo, hi = study.wilson_interval(9, 10)
    assert lo == pytest.approx(0.5958, abs=1e-4) and hi == pytest.approx(0.9821, abs=1e-4)
    lo, hi = study.wilson_interval(10, 10)
    assert hi == pytest.approx(1.0) and lo == pytest.approx(0.7225, abs=1e-4)
    assert study.wilson_interval(0, 0) == (0.0, 1.0)


def _study(rows: list[dict[str, Any]], require: list[str]) -> study.SweepStudy:
    metrics_ = study.numeric_metrics(BASE)
    reqs = [sweepspec.parse_requirement(r, metrics_) for r in require]
    inputs = [{"actuation_frequency_Hz": float(k)} for k in range(len(rows))]
    return study.SweepStudy("sweep", BASE, ["actuation_frequency_Hz"], inputs, rows, reqs, {}, 1.0)


def test_yield_counts_failed_points_as_not_meeting() -> None:
    rows = []
    for k in range(10):
        row = study_point.empty_row(BASE, "NgspiceError" if k == 9 else "")
        row.update(charge_deficit_pp=float(k), stroke_um=10.0 * k)
        rows.append(row)
    s = _study(rows, ["charge_deficit_pp<=5", "stroke_um>=30"])
    by = {y.requirement: y for y in s.yields()}
    assert (by["charge_deficit_pp <= 5"].met, by["charge_deficit_pp <= 5"].n) == (6, 10)
    assert by["stroke_um >= 30"].met == 6  # 3..8; 9 failed
    assert by["all of them"].met == 3  # 3, 4, 5
    assert by["all of them"].fraction == 0.3
    summary = s.summary()
    assert summary["charge_deficit_pp"]["n"] == 9  # the failed point left out
    assert summary["charge_deficit_pp"]["p50"] == 4.0


# Monte Carlo ----------------------------------------------------------------------------
def test_draws_are_reproducible_and_independent_per_tolerance() -> None:
    tols = tol_mod.named(["t1_lp", "q2_threshold", "state_of_charge"])
    a = tol_mod.sample(BASE, tols, 50, 7)
    assert tol_mod.sample(BASE, tols, 50, 7) == a
    b = tol_mod.sample(BASE, tols, 50, 8)
    assert [p["parts.t1_lp_H"] for p in a] != [p["parts.t1_lp_H"] for p in b]
    alone = tol_mod.sample(BASE, tol_mod.named(["q2_threshold"]), 50, 7)
    assert [p["parts.q2_vto_V"] for p in alone] == [p["parts.q2_vto_V"] for p in a]


@pytest.mark.parametrize("distribution", ["truncnormal", "uniform"])
def test_draws_stay_within_the_limits(distribution: str) -> None:
    draws = tol_mod.sample(BASE, tol_mod.named(None), 4000, 3, distribution)
    for tol in tol_mod.TOLERANCES.values():
        low, centre, high = tol.limits(BASE)
        values = np.array([d[tol.path] for d in draws])
        assert values.min() >= low and values.max() <= high, tol.name
        if distribution == "uniform" or tol.always_uniform:
            # uniform: a quarter of the draws in each quarter of the range (4000 draws)
            quarter = np.histogram(values, bins=4, range=(low, high))[0] / len(values)
            assert np.all(np.abs(quarter - 0.25) < 0.03), tol.name
        else:
            # split normal, each limit at 3 sigma of its own side: the share of draws below
            # the centre is sigma_low / (sigma_low + sigma_high), and the outer third of each
            # side (2-3 sigma) holds (Phi(3) - Phi(2)) / (Phi(3) - 1/2) = 4.3 % of that side
            s_low, s_high = (centre - low) / 3, (high - centre) / 3
            p_low = s_low / (s_low + s_high)
            below = values < centre
            assert abs(below.mean() - p_low) < 0.03, tol.name
            for side, sigma, inside in ((below, s_low, -1), (~below, s_high, 1)):
                if side.sum() < 500:
                    continue
                outer = inside * (values[side] - centre) > 2 * sigma
                assert abs(outer.mean() - 0.0428) < 0.02, (tol.name, outer.mean())


def test_relative_tolerances_scale_the_scene_or_the_model_default() -> None:
    lp = tol_mod.TOLERANCES["t1_lp"]
    assert lp.limits(BASE) == pytest.approx((0.8 * 7.03e-6, 7.03e-6, 1.2 * 7.03e-6))
    custom = scenepath.with_changes(BASE, {"parts.t1_lp_H": 5e-6, "load.capacitance_F": 1e-9})
    assert lp.limits(custom) == pytest.approx((4e-6, 5e-6, 6e-6))
    cap = tol_mod.TOLERANCES["dea_capacitance"]
    assert cap.limits(custom) == pytest.approx((0.8e-9, 1e-9, 1.2e-9))


def test_montecarlo_is_reproducible_and_writes_its_files(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(study_point, "run_point", counting)
    kwargs: dict[str, Any] = {
        "samples": 12,
        "seed": 5,
        "tolerances": ["dea_capacitance", "state_of_charge"],
        "require": ["charge_deficit_pp<=5"],
        "jobs": 1,
        "cache_dir": tmp_path / "cache",
    }
    first = study.montecarlo(BASE, **kwargs)
    assert len(CALLS) == 12
    second = study.montecarlo(BASE, **kwargs)
    assert len(CALLS) == 12  # all from the cache
    assert second.inputs == first.inputs
    assert [metrics(r) for r in second.rows] == [metrics(r) for r in first.rows]
    assert second.cache_hits == 12
    caps = [p["load.capacitance_F"] for p in first.inputs]
    assert [r["cell_energy_per_cycle_J"] for r in first.rows] == [c * 1e5 for c in caps]
    folder = study_report.write(first, tmp_path / "mc")
    csv_lines = (folder / "results.csv").read_text().splitlines()
    header = csv_lines[0].split(",")
    assert header[:3] == ["point", "load.capacitance_F", "cell.open_circuit_voltage_V"]
    assert len(csv_lines) == 13
    assert float(csv_lines[1].split(",")[1]) == caps[0]  # full precision
    md = (folder / "summary.md").read_text()
    assert "12 samples, seed 5" in md and "`charge_deficit_pp <= 5`" in md
    assert "dea_capacitance" in md and "estimate" in md


def test_cli_sweep_runs_caches_and_reports(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(study_point, "run_point", counting)
    out = tmp_path / "out"
    args = [
        "sweep",
        "--param",
        "actuation_frequency_Hz=60:100:5",
        "--fidelity",
        "reduced",
        "--require",
        "charge_deficit_pp<=2.5",
        "--jobs",
        "1",
        "--cache-dir",
        str(tmp_path / "cache"),
        "--out",
        str(out),
    ]
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 0, result.output
    assert CALLS == [60.0, 70.0, 80.0, 90.0, 100.0]
    assert "5 points in" in result.stdout and "0 from the cache" in result.stdout
    assert "yield charge_deficit_pp <= 2.5: 2/5 = 40.0 %" in result.stdout  # 60 and 70 Hz
    assert "5/5 points" in result.stderr
    rows = (out / "results.csv").read_text().splitlines()
    assert len(rows) == 6 and rows[0].startswith("point,actuation_frequency_Hz,channel,")
    CALLS.clear()
    again = CliRunner().invoke(main, args)
    assert again.exit_code == 0 and CALLS == []
    assert "5 from the cache" in again.stdout


def test_cli_ctrl_c_exits_130_and_writes_nothing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(study_point, "run_point", counting)
    STOP_AFTER.append(2)
    out = tmp_path / "out"
    result = CliRunner().invoke(
        main,
        [
            "sweep",
            "--param",
            "actuation_frequency_Hz=60:100:5",
            "--jobs",
            "1",
            "--cache-dir",
            str(tmp_path / "cache"),
            "--out",
            str(out),
        ],
    )
    assert result.exit_code == 130
    assert "rerun the same command to resume" in result.stderr
    assert not out.exists()
    assert len(list((tmp_path / "cache").rglob("*.json"))) == 2


# one point's row ------------------------------------------------------------------------
class _FakeSimulation:
    """Stands in for drive.simulation.Simulation: a two-channel result, or an error."""

    fail: Exception | None = None

    def __init__(self, scene: Any, **_: Any) -> None:
        self.scene = scene

    def run(self) -> Any:
        from drive.analysis import guards
        from drive.analysis import metrics as analysis

        if self.fail is not None:
            raise self.fail

        def channel(k: int, peak: float, low: float) -> result_mod.ChannelResult:
            cycle = analysis.CycleMetrics(0, 0.0, low, peak, low, 1e-3, 4e-5, 1e-5, 3.6)
            ch = result_mod.ChannelResult(k, [cycle, cycle], 220.0, 80e-6, 400e-6)
            ch.warm = True
            return ch

        result = result_mod.Result(
            scene=dataclasses.replace(self.scene, fidelity="reduced"),
            channels=[channel(1, 209.0, 22.0), channel(3, 198.0, 0.0)],
            attempts=[],
            steady_state=True,
            cell_energy_per_cycle_J=1.5e-4,
            vbus_min_V=3.5,
            vbus_max_V=3.7,
            wall_s=0.25,
            deck="",
            flags=[guards.Flag("ringing", "x"), guards.Flag("nan", "y")],
        )
        return result


def test_a_points_row_in_pp_and_um_with_every_channel(monkeypatch: pytest.MonkeyPatch) -> None:
    from drive.errors import DriveError

    monkeypatch.setattr(study_point, "Simulation", _FakeSimulation)
    row = study_point.run_point(BASE, 5.0)
    assert row["channel"] == 1
    assert row["v_c_peak_V"] == 209.0
    assert row["charge_deficit_pp"] == pytest.approx(100 * (1 - 209 / 220))
    assert row["discharge_residual_pp"] == pytest.approx(10.0)
    assert row["stroke_um"] == pytest.approx(80.0) and row["reference_stroke_um"] == 400.0
    assert row["stroke_ratio"] == pytest.approx(0.2)
    assert row["efficiency"] == pytest.approx(0.25)
    assert row["ch3_v_c_peak_V"] == 198.0
    assert row["ch3_charge_deficit_pp"] == pytest.approx(10.0)
    assert row["flags"] == "ringing;nan"
    assert (row["fidelity"], row["preset"], row["error"]) == ("reduced", "-", "")
    assert row["wall_s"] == 0.25
    monkeypatch.setattr(_FakeSimulation, "fail", DriveError("no convergence"))
    failed = study_point.run_point(BASE, 5.0)
    assert failed["error"] == "DriveError: no convergence" and failed["v_c_peak_V"] is None
    monkeypatch.setattr(_FakeSimulation, "fail", ZeroDivisionError("oops"))
    crashed = study_point.run_point(BASE, 5.0)
    assert crashed["error"].startswith("internal error ZeroDivisionError")


def test_tables_shared_by_several_points_are_built_first_once(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    other = scenepath.with_changes(BASE, {"parts.q2_vto_V": 3.3})
    same_parts = [
        scenepath.with_changes(other, {"actuation_frequency_Hz": f}) for f in (60.0, 70.0, 80.0)
    ]
    wanted = study_backends.shared_tables(same_parts)
    assert len(wanted) == 1 and wanted[0][1].id == 1
    # paper-demo's own tables ship with the package; a set used by one point is its own
    assert study_backends.shared_tables(scenes(60.0, 70.0)) == []
    own = [scenepath.with_changes(BASE, {"parts.q2_vto_V": v}) for v in (3.3, 3.4)]
    assert study_backends.shared_tables(own) == []
    # a fixed run from rest at device level reads no tables
    rest = [
        scenepath.with_changes(
            s,
            {"fidelity": "device", "duration.mode": "fixed", "duration.warm_start": False},
        )
        for s in same_parts
    ]
    assert study_backends.shared_tables(rest) == []
    warm = [scenepath.with_changes(s, {"fidelity": "device"}) for s in same_parts]
    assert len(study_backends.shared_tables(warm)) == 1


def test_without_dask_the_scheduler_option_says_how_to_install_it(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import sys

    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed fails
    with pytest.raises(DriveError, match=r"pip install 'drive-sim\[dask\]'"):
        study_run.run_scenes(
            scenes(60.0), scheduler="tcp://127.0.0.1:8786", cache_dir=None, runner=counting
        )
    assert CALLS == []
