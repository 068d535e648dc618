"""drive-sim check without ngspice: the comparisons, the derived tolerances, the gold files,
JUnit XML and the command's exit codes, on synthetic signals (a fake run stands in for
ngspice)."""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from click.testing import CliRunner

from drive.cli import main
from drive.errors import InputError
from drive.golden import case as golden
from drive.golden import compare as check
from drive.golden import gold as gold_files
from drive.golden import sample as golden_sample

PERIOD_S = 1 / 86
GRID = 2000
EDGE_S = 3e-3
RISE_S = 0.3e-3


# Comparisons --------------------------------------------------------------------------------
def test_normalised_rms_of_an_offset_is_the_offset_over_each_samples_tolerance() -> None:
    gold = np.full(100, 200.0)
    new = gold + 0.5
    # each sample: 0.5 V over (1e-3 * 200 + 0.3) V
    assert check.normalised_rms(new, gold, 1e-3, 0.3) == pytest.approx(1.0)
    assert check.normalised_rms(new, gold, 0.0, 0.25) == pytest.approx(2.0)
    assert check.rms(new - gold) == pytest.approx(0.5)


def test_normalised_rms_passes_noise_and_fails_a_scaled_signal() -> None:
    rng = np.random.default_rng(1)
    t = np.linspace(0, PERIOD_S, GRID)
    gold = 200 + 10 * np.tanh((t - EDGE_S) / RISE_S)
    sigma = 0.05
    noisy = gold + rng.normal(0, sigma, t.size)
    e_noise = check.normalised_rms(noisy, gold, 0.0, 3 * sigma)
    assert 0.3 < e_noise < 0.37  # a third of the tolerance
    e_scaled = check.normalised_rms(gold * 1.01, gold, 0.0, 3 * sigma)
    assert e_scaled > 10  # 2 V against 0.15 V


def test_normalised_rms_refuses_a_zero_tolerance() -> None:
    with pytest.raises(ValueError, match="positive"):
        check.normalised_rms(np.ones(3), np.zeros(3), 0.0, 0.0)


def _step(t: np.ndarray, at_s: float) -> np.ndarray:
    return np.where(t >= at_s, 10.0, 0.0)


def test_envelope_lets_an_edge_move_within_the_time_tolerance() -> None:
    t = np.linspace(0, 1e-3, 201)  # 5 us steps
    step = float(t[1] - t[0])
    gold = _step(t, 0.5e-3)
    moved = _step(t, 0.5e-3 + 15e-6)
    env = check.envelope(moved, gold, step, 20e-6, 0.0, 0.1)
    assert env.ratio == 0.0 and env.outside == 0
    # the same edge 40 us late leaves the band by the whole step of 10 V
    late = _step(t, 0.5e-3 + 40e-6)
    env = check.envelope(late, gold, step, 20e-6, 0.0, 0.1)
    assert env.excursion == pytest.approx(10.0)
    assert env.ratio == pytest.approx(100.0)
    assert env.outside == 4  # 20 us of 5 us samples past the tolerance
    assert t[env.worst_index] == pytest.approx(0.52e-3)
    # with no time tolerance even the 15 us shift fails
    assert check.envelope(moved, gold, step, 0.0, 0.0, 0.1).ratio == pytest.approx(100.0)


def test_envelope_band_has_a_relative_part() -> None:
    gold = np.full(50, 200.0)
    new = gold + 0.45
    assert check.envelope(new, gold, 1e-6, 0.0, 2e-3, 0.0).ratio == pytest.approx(0.45 / 0.4)
    assert check.envelope(new, gold, 1e-6, 0.0, 2e-3, 0.05).ratio == pytest.approx(1.0)


def test_gold_range_spans_the_time_window() -> None:
    gold = np.array([0.0, 0.0, 5.0, 0.0, 0.0, 0.0])
    low, high = check.gold_range(gold, 1.0, 1.0)
    assert high.tolist() == [0.0, 5.0, 5.0, 5.0, 0.0, 0.0]
    assert low.tolist() == [0.0] * 6
    same_low, same_high = check.gold_range(gold, 1.0, 0.5)
    assert same_high.tolist() == gold.tolist() and same_low.tolist() == gold.tolist()


def test_values_with_absolute_and_relative_tolerances() -> None:
    assert check.value_tolerance(200.0, 1e-3, 0.1) == pytest.approx(0.3)
    assert check.value_tolerance(None, 1e-3, 0.1) == pytest.approx(0.1)
    assert check.value_error(219.4, 219.1) == pytest.approx(0.3)
    assert check.value_error(None, None) == 0.0
    assert math.isinf(check.value_error(None, 1e-3))
    assert math.isinf(check.value_error(1e-3, None))


# Tolerances from noise -------------------------------------------------------------------------
def test_derived_rms_abstol_puts_the_worst_run_at_a_third_of_its_tolerance() -> None:
    rng = np.random.default_rng(2)
    gold = 200 + 10 * np.sin(np.linspace(0, 6, 500))
    diffs = [rng.normal(0, s, gold.size) for s in (0.02, 0.1, 0.05)]
    a = check.abstol_for_rms(diffs, gold, 0.0, 3.0, 1e-6)
    assert a == pytest.approx(3 * check.rms(diffs[1]), rel=1e-9)
    a_rel = check.abstol_for_rms(diffs, gold, 1e-4, 3.0, 1e-6)
    worst = max(check.normalised_rms(gold + d, gold, 1e-4, a_rel) for d in diffs)
    assert worst == pytest.approx(1 / 3, rel=1e-6)
    assert a_rel < a  # the relative part (0.02 V) carries some of it
    assert check.abstol_for_rms(diffs, gold, 0.0, 3.0, 5.0) == 5.0  # the floor
    assert check.abstol_for_rms([np.zeros(5)], np.ones(5), 0.0, 3.0, 0.01) == 0.01


def test_derived_envelope_and_value_abstols() -> None:
    gold = np.full(10, 100.0)
    exc = [np.array([0.0, 0.2, 0.0] + [0.0] * 7), np.array([0.1] * 10)]
    assert check.abstol_for_envelope(exc, gold, 0.0, 3.0, 1e-3) == pytest.approx(0.6)
    assert check.abstol_for_envelope(exc, gold, 1e-3, 3.0, 1e-3) == pytest.approx(0.5)
    assert check.abstol_for_value([0.01, 0.04, math.inf], 2.0, 0.0, 3.0, 1e-4) == pytest.approx(
        0.12
    )
    assert check.abstol_for_value([0.01], 100.0, 1e-3, 3.0, 1e-4) == pytest.approx(1e-4)


# Lines and JUnit ---------------------------------------------------------------------------------
def test_a_failed_line_names_the_item_its_error_and_its_tolerance() -> None:
    o = check.Outcome(
        "paper-demo", "metric", "ch1.t95_s", False, 75e-6, 41e-6, "s", "gold 691.5 us"
    )
    assert o.line() == (
        "FAIL paper-demo: metric ch1.t95_s: error 75 us (tolerance 41 us); gold 691.5 us"
    )
    r = check.Outcome("c", "rms", "v(vc1)", True, 0.25, 1.0, "V")
    assert r.line() == "pass c: rms v(vc1): normalised rms error 0.25 (tolerance 1)"


def test_format_value_uses_si_prefixes() -> None:
    assert check.format_value(0.6915e-3, "s") == "691.5 us"
    assert check.format_value(44.8e-6, "J") == "44.8 uJ"
    assert check.format_value(219.15, "V") == "219.2 V"
    assert check.format_value(0.003884, "1") == "0.003884"
    assert check.format_value(None, "V") == "none"
    assert check.format_value(0.0, "V") == "0 V"


def test_junit_xml_has_a_suite_per_case_and_a_failure_per_failed_check() -> None:
    outcomes = [
        check.Outcome("a", "rms", "v(vc1)", True, 0.2, 1.0, "V"),
        check.Outcome("a", "metric", "ch1.v_c_peak_V", False, 1.2, 0.4, "V"),
        check.Outcome("b", "run", "run", False, math.inf, 0.0, "", "no gold data"),
    ]
    root = ET.fromstring(check.junit_xml(outcomes, {"a": 4.25}))
    assert root.tag == "testsuites"
    assert (root.get("tests"), root.get("failures")) == ("3", "2")
    suites = {s.get("name"): s for s in root.findall("testsuite")}
    assert set(suites) == {"a", "b"}
    assert suites["a"].get("time") == "4.250"
    assert suites["a"].get("failures") == "1"
    cases = suites["a"].findall("testcase")
    assert [c.get("name") for c in cases] == ["rms v(vc1)", "metric ch1.v_c_peak_V"]
    assert cases[0].find("failure") is None
    failure = cases[1].find("failure")
    assert failure is not None
    assert "ch1.v_c_peak_V: error 1.2 V (tolerance 400 mV)" in (failure.get("message") or "")
    assert suites["b"].find("testcase/failure") is not None


# The running mean of the grid ------------------------------------------------------------------
def test_running_mean_is_exact_for_piecewise_linear_signals() -> None:
    t = np.linspace(0, 1, 101)
    ramp = 3 * t
    at = np.array([0.2, 0.5, 0.8])
    assert golden_sample.running_mean(t, ramp, at, 0.1) == pytest.approx(3 * at)
    assert golden_sample.running_mean(t, ramp, at, 0.0) == pytest.approx(3 * at)
    # a square wave of period 0.1 (with 1e-6 edges) averages to its mean over one period
    fine = np.sort(np.concatenate([np.arange(0, 1.0001, 0.05), np.arange(0, 1, 0.05) + 1e-6]))
    square = np.where(np.floor(fine / 0.05 + 1e-9) % 2 == 0, 1.0, 0.0)
    mean = golden_sample.running_mean(fine, square, np.array([0.3, 0.52]), 0.1)
    assert mean == pytest.approx([0.5, 0.5], abs=1e-4)
    # at the data's end the span is clipped: the mean of 3t over [0.95, 1]
    assert golden_sample.running_mean(t, ramp, np.array([1.0]), 0.1) == pytest.approx([2.925])


# Cases, gold files and the command, with a fake run --------------------------------------------
CASE_TOML = """
description = "synthetic"
scene = "paper-demo"
fidelity = "device"
preset = "accurate"
signals = ["v(vc1)", { name = "i(v.x1.vip)", average_s = 20e-6, checks = ["rms"] }]
metrics = ["ch1.v_c_peak_V", { name = "ch1.t95_s", reltol = 0.01 }]
[[points]]
name = "V_C mid-ramp"
signal = "v(vc1)"
at = "ch1.charge_start"
offset_s = 3e-3
[derive]
factor = 3.0
perturbations = [
  { name = "noise a", reltol_scale = 0.8 },
  { name = "noise b", nudge_V = 1e-3 },
  { name = "way off", preset = "fast" },
]
"""


class FakeRuns:
    """Stands in for :func:`drive.golden.sample.run_case`: V_C an edge at 3 ms, plus what
    ``mode`` says (``nominal``, ``shifted``, ``scaled``), each perturbation a little noise."""

    def __init__(self) -> None:
        self.mode = "nominal"
        self.calls: list[str | None] = []

    def __call__(
        self,
        case: golden.GoldenCase,
        perturbation: golden.Perturbation | None = None,
        *,
        scene: Any = None,
        progress: Any = None,
    ) -> golden_sample.Sample:
        name = None if perturbation is None else perturbation.name
        self.calls.append(name)
        t = np.linspace(0, PERIOD_S, case.grid_points)
        edge = EDGE_S + (60e-6 if self.mode == "shifted" else 0.0)
        vc = 200 + 10 * np.tanh((t - edge) / RISE_S)
        if self.mode == "scaled":
            vc = vc * 1.01
        ip = np.full(t.size, 0.02)
        peak, t95 = 210.0, 0.7e-3
        seed = {None: 0, "noise a": 1, "noise b": 2, "way off": 3}[name]
        if name is not None:
            rng = np.random.default_rng(seed)
            vc = vc + rng.normal(0, 0.05, t.size)
            ip = ip + rng.normal(0, 1e-4, t.size)
            peak += 0.05 * seed
            t95 += 5e-6 * seed
        if name == "way off":  # 2 % on the peak: past the scene's 0.3 % budget
            peak *= 1.02
        metrics: dict[str, float | None] = {
            "ch1.v_c_peak_V": peak,
            "ch1.t95_s": t95,
            "ch1.charge_deficit": 1 - peak / 220,
            "ch1.stroke_pp_m": 84e-6,
            "ch1.reference_stroke_pp_m": 490e-6,
        }
        point = float(np.interp(3e-3, t, vc))
        info = {
            "fidelity": "device",
            "preset": "accurate",
            "tool_version": "test",
            "ngspice_version": "39",
            "wall_s": 0.1,
            "scene": {"channels": [{"active": True, "charge": {"pwm_frequency_Hz": 250e3}}]},
        }
        return golden_sample.Sample(
            t, {"v(vc1)": vc, "i(v.x1.vip)": ip}, {"V_C mid-ramp": point}, metrics, info
        )


@pytest.fixture
def fake(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> tuple[FakeRuns, Path]:
    runs = FakeRuns()
    monkeypatch.setattr(golden_sample, "run_case", runs)
    monkeypatch.setattr(gold_files, "_machine", lambda: {"commit": "test"})
    case = tmp_path / "cases" / "synthetic.check.toml"
    case.parent.mkdir()
    case.write_text(CASE_TOML)
    return runs, case


def invoke(*args: str) -> tuple[int, str, str]:
    result = CliRunner().invoke(main, ["check", *args])
    return result.exit_code, result.stdout, result.stderr


def test_update_writes_self_describing_gold_and_leaves_out_a_run_past_the_budget(
    fake: tuple[FakeRuns, Path], tmp_path: Path
) -> None:
    runs, case = fake
    code, out, err = invoke(str(case), "--update", "--out", str(tmp_path / "out"))
    assert code == 0, out + err
    assert "synthetic: new gold (6 checks)" in out
    assert (
        "perturbation 'way off' left out" in out
        and "ch1.v_c_peak_V moved 2.07 % > budget 0.3 %" in out
    )
    assert runs.calls == [None, "noise a", "noise b", "way off"]
    record = json.loads((case.parent / "synthetic.gold.json").read_text())
    assert record["made_by"]["fidelity"] == "device"
    assert record["made_by"]["ngspice_version"] == "39"
    assert record["factor"] == 3.0
    tol = record["tolerances"]["metric ch1.v_c_peak_V"]
    assert tol["how"] == "derived" and tol["worst"] == "noise b"
    assert tol["abstol"] == pytest.approx(3 * 0.1, rel=1e-6)
    assert set(tol["per_perturbation"]) == {"noise a", "noise b"}
    # t95: reltol 1 % of 0.7 ms (7 us) already covers 3 x the 10 us spread less 7 us
    t95 = record["tolerances"]["metric ch1.t95_s"]
    assert t95["abstol"] == pytest.approx(3 * 10e-6 - 0.01 * 0.7e-3, rel=1e-6)
    assert record["signal_dtypes"] == {"v(vc1)": "float32", "i(v.x1.vip)": "float32"}
    gold = gold_files.read_gold(golden.load_case(case))
    assert gold is not None
    assert gold.sample.signals["v(vc1)"].size == 2000


def test_check_passes_its_own_run_and_a_noisy_one(
    fake: tuple[FakeRuns, Path], tmp_path: Path
) -> None:
    runs, case = fake
    assert invoke(str(case), "--update", "--out", str(tmp_path / "out"))[0] == 0
    code, out, _ = invoke(str(case), "--out", str(tmp_path / "out"))
    assert code == 0
    lines = [ln for ln in out.splitlines() if ln.startswith(("pass", "FAIL"))]
    assert len(lines) == 6 and all(ln.startswith("pass") for ln in lines)
    assert "6 checks in 1 case(s): 6 passed, 0 failed" in out
    # a perturbed run (noise) is inside the tolerances derived from it and its kind
    gold = gold_files.read_gold(golden.load_case(case))
    assert gold is not None
    noisy = runs(golden.load_case(case), golden.Perturbation("noise a", reltol_scale=0.8))
    outcomes = gold_files.compare(golden.load_case(case), gold, noisy)
    assert all(o.passed for o in outcomes)
    e = next(o for o in outcomes if o.kind == "rms" and o.item == "v(vc1)")
    assert 0.2 < e.error <= 1 / 3 * 1.0001  # the gold is float32


def test_a_shifted_edge_fails_naming_the_signal_its_error_and_tolerance(
    fake: tuple[FakeRuns, Path], tmp_path: Path
) -> None:
    runs, case = fake
    out_dir = tmp_path / "out"
    assert invoke(str(case), "--update", "--out", str(out_dir))[0] == 0
    runs.mode = "shifted"
    junit = tmp_path / "junit.xml"
    code, out, err = invoke(str(case), "--out", str(out_dir), "--junit", str(junit))
    assert code == 1
    rms_line = next(ln for ln in out.splitlines() if " rms v(vc1):" in ln)
    assert rms_line.startswith("FAIL synthetic: rms v(vc1): normalised rms error ")
    assert "(tolerance 1)" in rms_line and "rms difference" in rms_line
    env_line = next(ln for ln in out.splitlines() if " envelope v(vc1):" in ln)
    assert env_line.startswith("FAIL synthetic: envelope v(vc1): error ")
    assert "around the gold's range over ±20 us" in env_line
    # V_C 60 us late on a 0.3 ms edge: the point 0.2 V lower at most 3.3 V; the metrics
    # (not moved) pass
    assert next(ln for ln in out.splitlines() if "point V_C mid-ramp" in ln).startswith("FAIL")
    assert next(ln for ln in out.splitlines() if "metric ch1.t95_s" in ln).startswith("pass")
    for name in ("overlay.png", "difference.png", "new.npz", "checks.txt"):
        assert (out_dir / "synthetic" / name).stat().st_size > 0
    assert (out_dir / "summary.txt").read_text().count("FAIL") == 3
    root = ET.parse(junit).getroot()
    assert root.get("failures") == "3" and root.get("tests") == "6"
    assert "failed: plots and the new signals in" in err


def test_a_scaled_signal_fails_and_the_error_is_the_measured_one(
    fake: tuple[FakeRuns, Path], tmp_path: Path
) -> None:
    runs, case = fake
    assert invoke(str(case), "--update", "--out", str(tmp_path / "o"))[0] == 0
    c = golden.load_case(case)
    gold = gold_files.read_gold(c)
    assert gold is not None
    runs.mode = "scaled"
    new = runs(c)
    o = next(x for x in gold_files.compare(c, gold, new) if x.kind == "rms" and x.item == "v(vc1)")
    tol = gold.tolerances["rms v(vc1)"]
    diff = new.signals["v(vc1)"] - gold.sample.signals["v(vc1)"]
    assert not o.passed
    assert o.error == pytest.approx(
        check.normalised_rms(
            new.signals["v(vc1)"], gold.sample.signals["v(vc1)"], tol.reltol, tol.abstol
        )
    )
    assert o.error == pytest.approx(check.rms(diff) / tol.abstol, rel=1e-3)


def test_a_second_update_prints_old_against_new(
    fake: tuple[FakeRuns, Path], tmp_path: Path
) -> None:
    runs, case = fake
    assert invoke(str(case), "--update", "--out", str(tmp_path / "o"))[0] == 0
    runs.mode = "scaled"
    code, out, _ = invoke(str(case), "--update", "--out", str(tmp_path / "o"))
    assert code == 0
    line = next(ln for ln in out.splitlines() if "synthetic: metric ch1.v_c_peak_V" in ln)
    assert line == (
        "synthetic: metric ch1.v_c_peak_V: unchanged at 210 V; abstol unchanged at 300 mV"
    )
    signal = next(ln for ln in out.splitlines() if "synthetic: signal v(vc1)" in ln)
    # V_C scaled by 1.01 (2 V at 200 V); its noise, and so its tolerances, as before
    assert signal.startswith("synthetic: signal v(vc1): moved by rms 2.0")
    assert "at most 2.1" in signal and "rms abstol unchanged at" in signal
    point = next(ln for ln in out.splitlines() if "synthetic: point V_C mid-ramp" in ln)
    assert point.startswith("synthetic: point V_C mid-ramp: 200 V -> 202 V (+2 V); abstol ")


def test_no_gold_fails_and_a_bad_case_file_is_an_input_error(
    fake: tuple[FakeRuns, Path], tmp_path: Path
) -> None:
    _, case = fake
    code, out, _ = invoke(str(case), "--out", str(tmp_path / "o"))
    assert code == 1
    assert "FAIL synthetic: run: no gold data (synthetic.gold.json)" in out
    bad = tmp_path / "bad.check.toml"
    bad.write_text('scene = "paper-demo"\nsignal = ["v(vc1)"]\n')
    code, _, err = invoke(str(bad))
    assert code == 2
    assert "did you mean 'signals'?" in err


def test_case_files_are_validated() -> None:
    def load(text: str, tmp: Path) -> golden.GoldenCase:
        path = tmp / "x.check.toml"
        path.write_text(text)
        return golden.load_case(path)

    import tempfile

    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        with pytest.raises(InputError, match=r"points\[0\]\.at"):
            load(
                'signals = ["v(vc1)"]\n[[points]]\nname="p"\nsignal="v(vc1)"\nat="ch1.peak"\n', tmp
            )
        with pytest.raises(InputError, match="metrics"):
            load('metrics = ["ch1.vc_peak_V"]\n', tmp)
        with pytest.raises(InputError, match="at least one signal"):
            load('scene = "paper-demo"\n', tmp)
        with pytest.raises(InputError, match="greater than 0"):
            load('metrics = [{ name = "ch1.t95_s", abstol = -1.0 }]\n', tmp)
        case = load('scene = "paper-demo"\nwindow = "all"\nsignals = ["v(vc1)"]\n', tmp)
        with pytest.raises(InputError, match="duration.mode = 'fixed'"):
            golden_sample.case_scene(case)
        # [derive] budget: the noise budget of a sensitive case, checked key by key
        base = 'scene = "paper-demo"\nsignals = ["v(vc1)"]\n[derive]\n'
        with pytest.raises(InputError, match=r"derive\.budget"):
            load(base + "budget = { v_c_peak = 0.01 }\n", tmp)
        with pytest.raises(InputError, match="greater than 0"):
            load(base + "budget = { stroke_rel = -0.1 }\n", tmp)
        case = load(base + "budget = { v_c_peak_rel = 0.01, stroke_rel = 0.02 }\n", tmp)
        assert case.budget == (("stroke_rel", 0.02), ("v_c_peak_rel", 0.01))


def test_events_of_the_last_cycle_survive_a_rounded_window_start() -> None:
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "x.check.toml"
        path.write_text('scene = "paper-demo"\nsignals = ["v(vc1)"]\n')
        case = golden.load_case(path)
        scene = golden_sample.case_scene(case)
        start = 2.3e-11  # a stop time a hair over one period
        window = (start, start + scene.period_s)
        assert golden_sample.event_time_s(case, scene, "ch1.charge_start", -1, window) == 0.0
        assert golden_sample.event_time_s(
            case, scene, "ch1.charge_end", -1, window
        ) == pytest.approx(scene.period_s / 2)
        assert golden_sample.event_time_s(case, scene, "window_end", -1, window) == window[1]


def test_the_projects_cases_are_found_and_their_gold_is_small() -> None:
    cases = golden.find_cases([])
    names = {c.name for c in cases}
    assert {"paper-demo", "three-channel"} <= names
    assert any(c.stress_corner for c in cases)
    for c in cases:
        gold = gold_files.read_gold(c)
        assert gold is not None, c.name
        assert set(gold.tolerances) == set(c.items()), c.name
        assert gold.record["made_by"]["fidelity"] == (
            c.fidelity or gold.record["made_by"]["fidelity"]
        )
        assert gold.record["made_by"]["ngspice_version"]
    assert gold_files.total_size(cases) < 2_000_000
    import drive.scene.model

    assert not any(n.endswith(".check") for n in drive.scene.model.builtin_names())


def test_a_changed_case_file_is_noted(fake: tuple[FakeRuns, Path], tmp_path: Path) -> None:
    _, case = fake
    assert invoke(str(case), "--update", "--out", str(tmp_path / "o"))[0] == 0
    case.write_text(CASE_TOML.replace("average_s = 20e-6", "average_s = 40e-6"))
    code, out, _ = invoke(str(case), "--out", str(tmp_path / "o"))
    assert code == 0  # a flat current: the wider mean moves nothing
    note = next(ln for ln in out.splitlines() if ln.startswith("note synthetic: the case file"))
    assert "signals 'i(v.x1.vip)': {'average_s': 2e-05} -> {'average_s': 4e-05}" in note


def test_a_tolerance_the_case_fixes_takes_effect_without_an_update(
    fake: tuple[FakeRuns, Path], tmp_path: Path
) -> None:
    runs, case = fake
    assert invoke(str(case), "--update", "--out", str(tmp_path / "o"))[0] == 0
    runs.mode = "shifted"
    code, out, _ = invoke(str(case), "--out", str(tmp_path / "o"))
    assert code == 1
    # the user decides a 5 V point tolerance is fine: the point passes at once, the rest not
    case.write_text(CASE_TOML.replace("offset_s = 3e-3", "offset_s = 3e-3\nabstol = 5.0"))
    code, out, _ = invoke(str(case), "--out", str(tmp_path / "o"))
    assert code == 1
    line = next(ln for ln in out.splitlines() if "point V_C mid-ramp" in ln)
    assert line.startswith("pass synthetic: point V_C mid-ramp: error ")
    assert "(tolerance 5 V)" in line
    assert any(ln.startswith("FAIL synthetic: rms v(vc1)") for ln in out.splitlines())
