"""drive-sim stress without ngspice: the grid, the verdicts on hand-made results and rows,
the CSV and the atomic write. (Real points run in tests/integration/test_stress.py, and the
quick grid in `make test`.)"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pytest
from click.testing import CliRunner

from drive import parts
from drive.analysis import guards, validity
from drive.analysis import metrics as analysis
from drive.analysis import result as result_mod
from drive.analysis.metrics import CycleMetrics, StressCheck, Waveforms
from drive.circuit import deck as circuit
from drive.cli import main
from drive.engine import ngspice as engine
from drive.errors import InputError
from drive.levels import ladder
from drive.levels import tables as char_tables
from drive.report import stress as stress_report
from drive.report import stress_figures, stress_rows
from drive.simulation import Simulation
from drive.studies import stress, stress_plan, stress_point, stress_verdict


# Hand-made results ----------------------------------------------------------------------------
def cycle(start_s: float = 0.0, peak_V: float = 219.0) -> CycleMetrics:
    return CycleMetrics(0, start_s, 0.0, peak_V, 0.0, 1e-3, 50e-6, 40e-6, 3.6)


def audit(
    energy_error: float = 0.0, charge_error: float = 0.0, q1_J: float = 1e-6
) -> analysis.Audit:
    """An audit whose books are off by the given fractions (cell 100 µJ, charge in 1 µC)."""
    terms = {"Q1": q1_J, "D1": 1e-6, "Q2": 1e-6}
    terms["rest"] = 100e-6 * (1 - energy_error) - sum(terms.values())
    return analysis.Audit(terms, 100e-6, 1e-6, 1e-6 * (1 - charge_error))


def result(
    point: stress_plan.StressPoint | None = None,
    *,
    audit_: analysis.Audit | None = None,
    checks: list[StressCheck] | None = None,
    wave: Waveforms | None = None,
    flags: list[guards.Flag] | None = None,
) -> result_mod.Result:
    sc = stress_plan.scene_for(point or stress_plan.StressPoint(()))
    ch = result_mod.ChannelResult(1, [cycle()], 220.0, stress=checks or [], audit=audit_)
    return result_mod.Result(
        scene=sc,
        channels=[ch],
        attempts=[],
        steady_state=False,
        cell_energy_per_cycle_J=100e-6,
        vbus_min_V=3.5,
        vbus_max_V=3.7,
        wall_s=1.0,
        deck="",
        waveforms=wave,
        flags=flags or [],
    )


def check(name: str, value: float, limit: float) -> StressCheck:
    return StressCheck(name, value, limit, "V", "test")


# Verdicts -------------------------------------------------------------------------------------
def test_each_verdict_is_reachable_and_says_why() -> None:
    assert stress_verdict.verdict() == ("ok", "")
    assert stress_verdict.verdict(rungs=["gear2"]) == ("recovered", "needed gear2")
    kind, why = stress_verdict.verdict(over=["D1 reverse voltage 301 V (limit 300 V)"])
    assert kind == "out-of-rating" and "D1 reverse voltage" in why
    assert stress_verdict.verdict(refused="channels[0].charge.on_time_s = 2e-06 ...") == (
        "refused",
        "channels[0].charge.on_time_s = 2e-06 ...",
    )
    assert stress_verdict.verdict(left_validity="primary current 1.5 A")[0] == "refused"
    kind, why = stress_verdict.verdict(error="ConvergenceError: timestep too small")
    assert (kind, why) == ("failed", "ConvergenceError: timestep too small")
    kind, why = stress_verdict.verdict(problems=["energy balance: +3.00 %"])
    assert kind == "failed" and "energy balance" in why


def test_verdict_precedence() -> None:
    # a refusal before the run beats everything; a run error beats what the run did not give
    assert stress_verdict.verdict(refused="x", error="y", over=["z"])[0] == "refused"
    assert stress_verdict.verdict(error="y", problems=["p"], over=["z"])[0] == "failed"
    # leaving the models' validity beats the physics checks and the ratings
    assert stress_verdict.verdict(left_validity="x", problems=["p"], over=["z"])[0] == "refused"
    # a trustworthy answer out of rating that needed a retry says both
    kind, why = stress_verdict.verdict(
        over=["Q1 Vds 70 V (limit 60 V)"], rungs=["preset reference"]
    )
    assert kind == "out-of-rating" and "needed preset reference" in why


def test_physics_checks_name_the_audit_error_and_the_guards() -> None:
    clean = result(audit_=audit(0.015, -0.019))
    assert stress_verdict.physics_problems(clean) == []  # 1.5 % and 1.9 % are within 2 %
    open_books = result(audit_=audit(0.031, -0.027))
    off = stress_verdict.physics_problems(open_books)
    assert any("energy balance: +3.10 %" in p for p in off)
    assert any("charge conservation: -2.70 %" in p for p in off)
    # every run with the audit carries the same as flags; the verdict does not count them twice
    flags = guards.flags_of(open_books)
    assert [f.check for f in flags] == ["books", "books"]
    assert stress_verdict.physics_problems(dataclasses.replace(open_books, flags=flags)) == off
    assert guards.flags_of(clean) == []
    flagged = result(flags=[guards.Flag("negative-charge", "V_C falls to -3 V")])
    assert stress_verdict.physics_problems(flagged) == ["negative-charge: V_C falls to -3 V"]
    # no steady state is sought: not-periodic is not a physics failure
    periodic = result(flags=[guards.Flag("not-periodic", "no periodic steady state")])
    assert stress_verdict.physics_problems(periodic) == []


def test_an_audit_with_no_charge_through_d1_fails_instead_of_dividing_by_zero() -> None:
    empty = analysis.Audit({"Q1": 0.0}, 1e-6, 0.0, 0.0)
    problems = stress_verdict.physics_problems(result(audit_=empty))
    assert any("charge conservation" in p for p in problems)


def test_out_of_rating_names_each_part_over_its_rating() -> None:
    checks = [check("Q1 Vds", 27.9, 60.0), check("D1 reverse voltage", 300.4, 300.0)]
    # a test condition (D1's VBR at 100 uA) is shown, never a limit
    checks.append(StressCheck.of(parts.D1_AVALANCHE, 0.015))
    # the MCU's operating range is not a stress rating (the cell-powered board is past it)
    checks.append(StressCheck.of(parts.MCU_VDD_OPERATING, 3.7))
    over = stress_verdict.over_rating(result(checks=checks))
    assert over == ["D1 reverse voltage 300.4 V (absolute maximum 300 V)"]
    # a level without device models reports no ratings
    switch = result(stress_plan.StressPoint((), fidelity="switch"), checks=checks)
    assert stress_verdict.over_rating(switch) == []


def test_mean_dissipation_counts_against_the_package_rating() -> None:
    # 5 mJ a cycle in Q1 at 86 Hz is 0.43 W, over the 2N7002K's 0.35 W
    over = stress_verdict.over_rating(result(audit_=audit(q1_J=5e-3)))
    assert len(over) == 1 and over[0].startswith("Q1 mean dissipation 0.43 W")


def test_transformer_rms_current_over_the_last_cycle() -> None:
    # 1 A for a quarter of the cycle: 0.5 A rms (within 1 %: the square wave's edges are
    # one sample wide), under the 0.6 A rms rating
    t = np.linspace(0.0, 1 / 86.0, 40001)
    ip = np.where(t < 0.25 / 86.0, 1.0, 0.0)
    wave = Waveforms(t, {"i(v.x1.vip)": ip, "v(out1)": np.zeros_like(t)})
    rms = next(c for c in validity.power_checks(result(wave=wave)) if c.name.endswith("rms"))
    assert rms.value == pytest.approx(0.5, rel=0.01) and rms.ok


# Skipped pulses ---------------------------------------------------------------------------------
def hold_wave(pulse_every_s: float | None, sag_V: float = 5.0) -> Waveforms:
    """The charge window of one 1 Hz cycle: pulses of 0.3 A charge the output to 220 V in
    5 ms, then it sags by ``sag_V`` over the 0.5 s window, with primary pulses of 0.3 A every
    ``pulse_every_s`` (None: none)."""
    t = np.concatenate([np.linspace(0.0, 5e-3, 2001), np.linspace(5.001e-3, 1.0, 4000)])
    vout = np.where(t < 5e-3, 220.0 * t / 5e-3, 220.0 - sag_V * (t - 5e-3) / 0.495)
    ip = np.where((t < 5e-3) & (np.mod(t, 20e-6) < 5e-6), 0.3, 0.0)  # the charge-up fires
    if pulse_every_s is not None:
        ip[(np.mod(t, pulse_every_s) < pulse_every_s / 4)] = 0.3
    return Waveforms(t, {"v(out1)": vout, "i(v.x1.vip)": ip})


def test_a_hold_with_no_pulse_below_the_threshold_is_skipped_pulses() -> None:
    at_1_hz = stress_plan.StressPoint((("actuation_frequency_Hz", 1.0),))
    skipped = result(at_1_hz, wave=hold_wave(None))
    (why,) = guards.skipped_pulses(skipped)
    assert why.startswith("regulation: V(out) stayed below the comparator's lower threshold")
    # every run carries it as a flag, and the stress verdict names it once
    assert [f.check for f in guards.flags_of(skipped)] == ["skipped-pulses"]
    assert stress_verdict.physics_problems(skipped) == [why]
    assert stress_verdict.physics_problems(
        dataclasses.replace(skipped, flags=guards.flags_of(skipped))
    ) == [why]
    # pulses keep firing while the output is low: the regulation works, however coarse
    assert guards.skipped_pulses(result(at_1_hz, wave=hold_wave(1e-3))) == []
    # an output held within the hysteresis band needs no pulse at all
    assert guards.skipped_pulses(result(at_1_hz, wave=hold_wave(None, sag_V=0.8))) == []


# Validity limits --------------------------------------------------------------------------------
def test_a_pulse_shorter_than_two_edges_is_refused_before_the_run() -> None:
    short = stress_plan.scene_for(
        stress_plan.StressPoint((("channels.0.charge.on_time_s", 15e-9),))
    )
    assert "two edge times" in validity.before_run(short)
    exact = stress_plan.scene_for(
        stress_plan.StressPoint((("channels.0.charge.on_time_s", 20e-9),))
    )
    assert validity.before_run(exact) == ""


def test_the_stroke_needs_a_force_balance_up_to_its_table() -> None:
    # the paper's TS-DEA has a static balance up to about 797 V (Gent layers against the
    # tensioner); the stroke tabulates 1.5 x the target, so targets above ~531 V are refused
    assert validity.force_balance_limit_V() == pytest.approx(797.0, abs=2.0)
    high = stress_plan.scene_for(stress_plan.StressPoint((("target_voltage_V", 560.0),)))
    assert "force balance" in validity.before_run(high)
    assert (
        validity.before_run(
            stress_plan.scene_for(stress_plan.StressPoint((("target_voltage_V", 500.0),)))
        )
        == ""
    )


def test_a_primary_current_past_the_digitised_curve_is_refused_after_the_run() -> None:
    t = np.linspace(0.0, 1e-3, 101)
    for peak, refused in ((1.53, True), (0.92, False)):
        ip = peak * np.sin(np.pi * t / 1e-3)
        wave = Waveforms(t, {"i(v.x1.vip)": ip})
        why = validity.after_run(result(wave=wave))
        assert bool(why) is refused
        if refused:
            assert f"{peak:.2f} A" in why and "1 A" in why


def test_the_limits_table_has_a_source_and_an_uncertainty_for_each() -> None:
    for lim in validity.limits_table():
        assert lim.source and lim.uncertainty and math.isfinite(lim.value)


# The grid ------------------------------------------------------------------------------------------
ISSUE_RANGES = {
    "capacitance_F": (0.1e-9, 20e-9),
    "resistance_ohm": (1e3, 10e6),
    "cell_voltage_V": (2.8, 4.3),
    "cell_resistance_ohm": (0.1, 20.0),
    "pwm_frequency_Hz": (20e3, 1e6),
    "actuation_frequency_Hz": (0.1, 1e3),
}
"""The issue's envelope: every axis must reach both ends."""


def test_the_full_grid_spans_the_issues_envelope() -> None:
    rows = [stress_point.inputs_of(p) for p in stress_plan.plan(quick=False)]
    for key, (low, high) in ISSUE_RANGES.items():
        values = [r[key] for r in rows]
        assert min(values) == pytest.approx(low) and max(values) == pytest.approx(high), key
    leak = {r["leakage_ohm"] for r in rows}
    assert None in leak and min(v for v in leak if v is not None) == pytest.approx(10e6)
    on = [r["on_time_s"] for r in rows]
    assert min(on) == pytest.approx(0.1e-6)
    # well past saturation: at a 3.7 V cell, 1 A (hard saturation) takes 5.5 V·us, 1.5 us
    assert max(on) >= 2 * 5.5 / 3.7 * 1e-6


def test_the_full_grid_runs_every_level_and_preset_and_the_maps_are_complete() -> None:
    points = stress_plan.plan(quick=False)
    pairs = {(p.fidelity, p.preset) for p in points}
    for level in ("device", "switch", "averaged"):
        for preset in ("reference", "accurate", "fast"):
            assert (level, preset) in pairs
    assert ("reduced", "-") in pairs
    for x, y in stress_plan.MAPS:
        group = f"map:{x}×{y}"
        cells = {
            (r[x], r[y]) for r in (stress_point.inputs_of(p) for p in points if group in p.groups)
        }
        assert len(cells) == len(stress_plan.AXES[x].coarse) * len(stress_plan.AXES[y].coarse)
    # duplicates run once, in every group they belong to
    keys = [p.key for p in points]
    assert len(keys) == len(set(keys))
    base = next(
        p for p in points if not p.changes and p.fidelity == "device" and p.preset == "accurate"
    )
    assert {g for g in base.groups if g.startswith("sweep:")} == {
        f"sweep:{k}" for k in stress_plan.AXES
    }


def test_the_quick_grid_needs_no_reduced_model_tables_but_the_shipped_ones() -> None:
    points = stress_plan.plan(quick=True)
    for p in points:
        if p.fidelity in ("averaged", "reduced"):
            sc = stress_plan.scene_for(p)
            assert (
                char_tables.SHIPPED_DIR / char_tables.cache_name(sc, sc.active_channels[0])
            ).exists()
    kinds = {g.split(":", 1)[1] for p in points for g in p.groups if g.startswith("quick:")}
    for verdict in stress_verdict.VERDICTS:
        assert any(k.startswith(verdict) for k in kinds), verdict


def test_points_run_from_rest_for_at_least_the_baselines_period() -> None:
    assert [stress_plan.cycles_for(f) for f in (1.0, 86.0, 300.0, 1000.0)] == [1, 1, 4, 12]
    sc = stress_plan.scene_for(stress_plan.StressPoint((("actuation_frequency_Hz", 1000.0),)))
    assert (sc.duration.mode, sc.duration.warm_start, sc.duration.cycles) == ("fixed", False, 12)
    assert sc.outputs.energy_audit and sc.outputs.stress
    lower = stress_plan.scene_for(stress_plan.StressPoint((), fidelity="averaged"))
    assert not lower.outputs.energy_audit and not lower.outputs.stress


def test_a_scene_the_driver_cannot_produce_names_its_field() -> None:
    bad = stress_plan.StressPoint(
        (("channels.0.charge.pwm_frequency_Hz", 1e6), ("channels.0.charge.on_time_s", 1.6e-6))
    )
    with pytest.raises(InputError) as err:
        stress_plan.scene_for(bad)
    assert err.value.field == "channels[0].charge.on_time_s"
    no_leak = stress_plan.scene_for(stress_plan.StressPoint((("load.leakage_ohm", None),)))
    assert no_leak.load.leakage_ohm is None


def test_the_retry_estimate_follows_the_reference_step_cap() -> None:
    base = stress_plan.scene_for(stress_plan.StressPoint(()))
    cap = 4e-6 * circuit.PRESETS["reference"].max_step_per_pwm  # type: ignore[operator]
    # 6 x a 30 s first run beats the 2.3 M step caps of 5 ns in 11.6 ms (103 s at 45 k points/s)
    assert stress_point.retry_estimate_s(base, 30.0) == pytest.approx(180.0)
    # a 1 s first run: the caps' points
    steps = circuit.stop_time(base, base.duration.cycles) / cap
    assert stress_point.retry_estimate_s(base, 1.0) == pytest.approx(2 * steps / 45e3, rel=1e-3)
    slow = stress_plan.scene_for(stress_plan.StressPoint((("actuation_frequency_Hz", 1.0),)))
    # one 1 s cycle: 200 M step caps of 5 ns, 2 points each at 45 k/s
    assert stress_point.retry_estimate_s(slow, 13.0) == pytest.approx(
        2 * 1.0 / cap / 45e3, rel=1e-3
    )


# run_point with a stand-in for the pipeline -------------------------------------------------------
class FakeSimulation:
    """Plays ``script[preset]``: an exception to raise, or a callable giving a result."""

    script: ClassVar[dict[str, Any]] = {}
    runs: ClassVar[list[str]] = []

    def __init__(self, scene: Any, *, timeout_s: float = 0.0, **limits: Any) -> None:
        self.scene = scene
        self.limits = limits

    def check_size(self, scene: Any, cycles: int) -> None:
        """The real limits (nothing runs)."""
        Simulation(scene, **self.limits).check_size(scene, cycles)

    def run(self) -> result_mod.Result:
        FakeSimulation.runs.append(self.scene.preset)
        what = FakeSimulation.script[self.scene.preset]
        if isinstance(what, BaseException):
            raise what
        out: result_mod.Result = what(self.scene)
        return out


def play(
    monkeypatch: pytest.MonkeyPatch, script: dict[str, Any], point: stress_plan.StressPoint
) -> dict[str, Any]:
    monkeypatch.setattr(stress_point, "Simulation", FakeSimulation)
    FakeSimulation.script, FakeSimulation.runs = script, []
    return stress_point.run_point(point)


def made(audit_: analysis.Audit, checks: list[StressCheck] | None = None) -> Any:
    def build(sc: Any) -> result_mod.Result:
        r = result(audit_=audit_, checks=checks)
        return dataclasses.replace(r, scene=sc)

    return build


def test_a_failed_point_carries_ngspices_message(monkeypatch: pytest.MonkeyPatch) -> None:
    words = "doAnalyses: TRAN:  Timestep too small; time = 1.2e-05, timestep = 1.25e-19"
    row = play(
        monkeypatch, {"accurate": engine.ConvergenceError(words)}, stress_plan.StressPoint(())
    )
    assert row["verdict"] == "failed"
    assert words in row["message"] and row["reason"].startswith("ConvergenceError")


def test_a_point_over_its_time_budget_fails_with_the_reason(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    late = engine.NgspiceTimeout("ngspice ran past its time budget of 1 s and was ended")
    row = play(monkeypatch, {"accurate": late}, stress_plan.StressPoint(()))
    assert row["verdict"] == "failed" and row["reason"].startswith("time budget")
    assert stress_rows.failure_kind(row["reason"]) == "time budget"


def test_physics_failing_at_accurate_is_retried_at_reference(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    script = {"accurate": made(audit(0.036)), "reference": made(audit(0.004))}
    row = play(monkeypatch, script, stress_plan.StressPoint(()))
    assert FakeSimulation.runs == ["accurate", "reference"]
    assert row["verdict"] == "recovered" and row["recovery_rungs"] == stress_verdict.RETRY_RUNG
    assert row["preset_used"] == "reference" and row["energy_error"] == pytest.approx(0.004)
    assert "energy balance: +3.60 %" in row["retry"]


def test_a_retry_that_fails_too_leaves_the_point_failed(monkeypatch: pytest.MonkeyPatch) -> None:
    script = {"accurate": made(audit(0.036)), "reference": made(audit(0.03))}
    row = play(monkeypatch, script, stress_plan.StressPoint(()))
    assert row["verdict"] == "failed" and "at reference too" in row["reason"]


def test_no_retry_when_it_would_not_fit_its_budget(monkeypatch: pytest.MonkeyPatch) -> None:
    script = {"fast": made(audit(0.0, -0.055))}
    no_retry = stress_plan.StressPoint(
        (), preset="fast", retry_budget_s=0.0, stress_retry_budget_s=0.0
    )
    row = play(monkeypatch, script, no_retry)
    assert FakeSimulation.runs == ["fast"]
    assert row["verdict"] == "failed" and "no retry at reference" in row["reason"]
    assert row["retry"].startswith("not run")


def test_where_the_reference_would_not_fit_the_retry_runs_at_stress(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # a 1 MHz PWM point: the reference's 1.25 ns cap is some 18.6 M points, about 410 s, over
    # the 300 s budget; stress, about 5x the first run, fits its 600 s
    fast_pwm = (
        ("channels.0.charge.pwm_frequency_Hz", 1e6),
        ("channels.0.charge.on_time_s", 0.1e-6),
    )
    sc = stress_plan.scene_for(stress_plan.StressPoint(fast_pwm))
    assert stress_point.retry_estimate_s(sc, 1.0) > stress_plan.RETRY_BUDGET_S
    script = {"accurate": made(audit(0.0, 0.1436)), "stress": made(audit(0.0004, 0.0005))}
    row = play(monkeypatch, script, stress_plan.StressPoint(fast_pwm))
    assert FakeSimulation.runs == ["accurate", "stress"]
    assert row["verdict"] == "recovered"
    assert row["recovery_rungs"] == stress_verdict.STRESS_RETRY_RUNG
    assert row["preset_used"] == "stress" and row["retry"].startswith("run at stress after")
    # the stress rung failing too leaves the point failed, naming both
    script["stress"] = made(audit(0.0, 0.03))
    row = play(monkeypatch, script, stress_plan.StressPoint(fast_pwm))
    assert row["verdict"] == "failed" and "at stress too" in row["reason"]


def test_a_run_over_the_raw_limit_is_refused_before_it_starts_unless_the_point_allows_it(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    slow = (("actuation_frequency_Hz", 0.1),)
    # every PWM slot of the 5 s window taken to fire: some 60 GB against 16 GB
    row = play(monkeypatch, {}, stress_plan.StressPoint(slow))
    assert row["verdict"] == "refused" and row["reason"].startswith("before the run:")
    assert "--max-raw-mb" in row["reason"] and FakeSimulation.runs == []
    # the grid's own 0.1 Hz point carries a limit that lets it run
    (point,) = [
        p
        for p in stress_plan.plan(quick=False)
        if p.changes == slow and "sweep:actuation_frequency_Hz" in p.groups
    ]
    assert point.max_raw_bytes == stress_plan.SLOW_RAW_BYTES
    assert point.budget_s == stress_plan.SLOW_BUDGET_S
    script = {"accurate": made(audit(0.0))}
    assert play(monkeypatch, script, point)["verdict"] == "ok"


def test_refused_points_never_start_ngspice(monkeypatch: pytest.MonkeyPatch) -> None:
    too_long = stress_plan.StressPoint(
        (("channels.0.charge.pwm_frequency_Hz", 1e6), ("channels.0.charge.on_time_s", 1.6e-6))
    )
    row = play(monkeypatch, {}, too_long)
    assert row["verdict"] == "refused" and "channels[0].charge.on_time_s" in row["reason"]
    row = play(monkeypatch, {}, stress_plan.StressPoint((("channels.0.charge.on_time_s", 15e-9),)))
    assert row["verdict"] == "refused" and "validity" in row["reason"]
    assert FakeSimulation.runs == []


def test_a_lower_level_outside_the_bench_envelope_is_refused_before_the_run(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    flat = (("cell.open_circuit_voltage_V", 2.8),)
    for level, preset in (("reduced", "-"), ("averaged", "accurate"), ("switch", "fast")):
        row = play(monkeypatch, {}, stress_plan.StressPoint(flat, level, preset))
        assert row["verdict"] == "refused", level
        # what is outside, the bench's span, and the level to run instead
        assert "cell open-circuit voltage [V] of 2.8" in row["reason"]
        assert "--fidelity device" in row["reason"]
    assert FakeSimulation.runs == []
    # device models are never refused for the envelope; a lower level inside it runs
    assert ladder.outside_inputs(stress_plan.scene_for(stress_plan.StressPoint(flat))) == ""
    inside = stress_plan.scene_for(stress_plan.StressPoint((), "reduced", "-"))
    assert ladder.outside_inputs(inside) == ""


def test_a_reference_run_its_step_cap_cannot_finish_in_budget_is_refused_before_the_run(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    slow = (("actuation_frequency_Hz", 1.0),)
    row = play(monkeypatch, {}, stress_plan.StressPoint(slow, preset="reference"))
    # one 1 s cycle under a 5 ns cap: 2 x 200 M points at 45 k/s, some 8900 s against 600 s
    assert row["verdict"] == "refused" and row["reason"].startswith("before the run: about 8889 s")
    assert "preset stress or accurate" in row["reason"]
    assert FakeSimulation.runs == []
    # the baseline's 11.6 ms fits: 103 s of the cap's points
    assert (
        stress_point.over_budget(
            stress_plan.scene_for(stress_plan.StressPoint((), preset="reference")), 600.0
        )
        == ""
    )
    # presets with no cap have no such floor
    accurate = stress_plan.scene_for(stress_plan.StressPoint(slow))
    assert stress_point.over_budget(accurate, 1.0) == ""


def test_out_of_rating_row_names_the_parts(monkeypatch: pytest.MonkeyPatch) -> None:
    checks = [check("D1 reverse voltage", 300.4, 300.0), check("Q1 Vds", 61.0, 60.0)]
    row = play(monkeypatch, {"accurate": made(audit(0.01), checks)}, stress_plan.StressPoint(()))
    assert row["verdict"] == "out-of-rating"
    assert (
        row["out_of_rating"]
        == "D1 reverse voltage 300.4 V (absolute maximum 300 V); Q1 Vds 61 V (absolute maximum 60 V)"
    )


# Comparison, envelope, outputs ------------------------------------------------------------------
def row(
    fidelity: str, preset: str, peak: float, verdict: str = "ok", corner: str = "c"
) -> dict[str, Any]:
    return {
        "point": corner,
        "groups": f"fidelity:{corner}",
        "fidelity": fidelity,
        "preset": preset,
        "v_c_peak_V": peak,
        "verdict": verdict,
        "reason": "",
    }


def test_lower_levels_are_compared_with_the_best_trusted_device_run() -> None:
    rows = [
        row("device", "reference", 200.0),
        row("device", "accurate", 203.0),
        row("reduced", "-", 180.0),  # 20 V = 9.1 % of 220 V off: over the 5 %
        row("averaged", "accurate", 208.0),  # 3.6 %
    ]
    stress_verdict.resolve_corners(rows)
    assert rows[2]["verdict"] == "failed" and "device/reference" in rows[2]["reason"]
    assert rows[3]["verdict"] == "ok"
    assert rows[3]["vs_device_v_c_peak"] == pytest.approx(8.0 / 220.0)
    # without a trusted reference the accurate run is the yardstick
    rows = [
        row("device", "reference", 150.0, "failed"),
        row("device", "accurate", 200.0),
        row("switch", "fast", 199.0),
    ]
    stress_verdict.resolve_corners(rows)
    assert rows[2]["compared_with"] == "device/accurate"


def test_the_envelope_is_the_unbroken_trusted_run_through_the_baseline() -> None:
    axis = stress_plan.AXES["on_time_s"]
    verdicts = ["failed", "ok", "ok", "out-of-rating", "ok", "ok", "refused", "ok", "ok"]
    rows = [
        {"groups": "sweep:on_time_s", "on_time_s": v, "verdict": k}
        for v, k in zip(axis.sweep, verdicts, strict=True)
    ]
    env = stress_rows.trusted_envelope(rows)["on_time_s"]
    assert env.trusted and (env.low, env.high) == (0.2e-6, 1.6e-6)
    assert env.outside == ["0.1 us: failed", "2.4 us: refused", "3.2 us: ok", "3.9 us: ok"]
    # no leakage is the baseline: its range starts at none
    leak = [
        {"groups": "sweep:leakage_ohm", "leakage_ohm": v, "verdict": "ok"}
        for v in stress_plan.AXES["leakage_ohm"].sweep
    ]
    env = stress_rows.trusted_envelope(leak)["leakage_ohm"]
    assert env.trusted and (env.low, env.high) == (None, 10e6)


def test_failure_kinds_follow_the_first_check_named() -> None:
    kind = stress_rows.failure_kind
    assert (
        kind("at preset accurate: regulation: V(out) stayed below ...; charge conservation")
        == "skipped pulses"
    )
    assert kind("at preset accurate: charge conservation: -2.7 %") == "charge conservation"
    assert (
        kind("disagrees with device/reference on this corner") == "disagrees with the device models"
    )
    assert kind("RecoveryFailed: ngspice did not converge in 6 tries") == "ngspice"
    assert (
        kind("at preset fast: x; the retry at reference failed: time budget: ...") == "time budget"
    )


def sample_rows() -> list[dict[str, Any]]:
    rows = []
    for verdict, extra in (
        ("ok", {}),
        (
            "failed",
            {
                "reason": "time budget: ngspice ran past its time budget",
                "message": "ngspice ran past",
            },
        ),
        ("refused", {"reason": "the scene is refused: channels[0].charge.on_time_s = ..."}),
        (
            "out-of-rating",
            {"out_of_rating": "D1 reverse voltage 301 V (limit 300 V)", "reason": "exceeds"},
        ),
        (
            "recovered",
            {"recovery_rungs": stress_verdict.RETRY_RUNG, "retry": "run after, at accurate: x"},
        ),
    ):
        p = stress_plan.StressPoint(
            (("load.capacitance_F", 1e-9),), groups=("map:capacitance_F×resistance_ohm",)
        )
        r = {
            **stress_point.inputs_of(p),
            "point": p.label,
            "groups": "; ".join(p.groups),
            "fidelity": "device",
            "preset": "accurate",
        }
        r.update({"verdict": verdict, "reason": "", "v_c_peak_V": 200.0, **extra})
        rows.append(r)
    return rows


def test_results_csv_has_the_inputs_the_figures_and_the_verdict() -> None:
    text = stress_rows.results_csv(sample_rows())
    header = text.splitlines()[0].split(",")
    assert header == stress_point.COLUMNS
    for needed in (
        "capacitance_F",
        "on_time_s",
        "fidelity",
        "preset",
        "v_c_peak_V",
        "energy_error",
        "verdict",
        "reason",
    ):
        assert needed in header
    back = stress_rows.read_results_csv(text)
    assert [r["verdict"] for r in back] == ["ok", "failed", "refused", "out-of-rating", "recovered"]
    assert back[0]["capacitance_F"] == pytest.approx(1e-9) and back[0]["leakage_ohm"] is None


def study(rows: list[dict[str, Any]]) -> stress.StressStudy:
    return stress.StressStudy(rows, quick=True, jobs=2, wall_s=60.0, info={"commit": "test"})


def test_the_readme_counts_every_verdict_and_explains_every_failed_point(tmp_path: Path) -> None:
    rows = sample_rows()
    stress_report.write(tmp_path / "out", study(rows))
    text = (tmp_path / "out" / "README.md").read_text()
    for v in stress_verdict.VERDICTS:
        assert f"| {v} | 1 |" in text
    assert "**time budget** (1)" in text and "ngspice ran past its time budget" in text
    assert "| D1 reverse voltage | 1 |" in text
    assert "convergence ladder (`drive/engine/recovery.py`) was needed by no point" in text
    names = sorted(p.name for p in (tmp_path / "out").iterdir())
    assert names == [
        ".drive-sim-report",
        "README.md",
        "map-capacitance_F-resistance_ohm.png",
        "results.csv",
    ]


def test_an_error_mid_write_leaves_the_previous_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "stress"
    out.mkdir()
    (out / "README.md").write_text("the previous study")
    (out / "results.csv").write_text("point\n")  # an older study's folder: replaceable

    def broken(*_: Any) -> bytes:
        raise RuntimeError("plotting failed")

    monkeypatch.setattr(stress_figures, "heat_map_png", broken)
    with pytest.raises(RuntimeError):
        stress_report.write(out, study(sample_rows()))
    assert sorted(p.name for p in out.iterdir()) == ["README.md", "results.csv"]
    assert (out / "README.md").read_text() == "the previous study"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["stress"]  # no temporary folder


@pytest.mark.parametrize(
    ("args", "words"),
    [(["--jobs", "0"], "--jobs"), (["--quick", "--bogus"], "--bogus")],
)
def test_bad_options_exit_2(args: list[str], words: str) -> None:
    res = CliRunner().invoke(main, ["stress", *args])
    assert res.exit_code == 2 and words in res.output


def test_an_output_path_that_is_a_file_exits_2(tmp_path: Path) -> None:
    afile = tmp_path / "a-file"
    afile.write_text("x")
    res = CliRunner().invoke(main, ["stress", "--quick", "--out", str(afile)])
    assert res.exit_code == 2 and afile.read_text() == "x"


def test_a_fidelity_point_leaves_its_retry_to_the_corners_reference_run(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    deferred = stress_plan.StressPoint((), groups=("fidelity:c",), defer_retry=True)
    row = play(monkeypatch, {"accurate": made(audit(0.036))}, deferred)
    assert FakeSimulation.runs == ["accurate"]  # no second run here
    assert row["retry"].startswith(stress_point.DEFERRED) and "energy balance" in row["_first"]
    ref = {
        **row,
        "preset": "reference",
        "verdict": "out-of-rating",
        "reason": "exceeds D1 reverse voltage 301 V (limit 300 V)",
        "out_of_rating": "D1 reverse voltage 301 V (limit 300 V)",
        "v_c_peak_V": 219.3,
        "energy_error": 0.004,
        "recovery_rungs": "",
        "retry": "",
    }
    ref.pop("_first")
    rows = [ref, dict(row)]
    stress_verdict.resolve_corners(rows)
    settled = rows[1]
    assert settled["verdict"] == "out-of-rating" and "needed preset reference" in settled["reason"]
    assert (
        settled["recovery_rungs"] == stress_verdict.RETRY_RUNG and settled["energy_error"] == 0.004
    )
    assert "_first" not in settled
    # a corner whose reference run is not trusted leaves the point failed, saying why
    rows = [{**ref, "verdict": "failed", "reason": "time budget: ..."}, dict(row)]
    stress_verdict.resolve_corners(rows)
    assert (
        rows[1]["verdict"] == "failed"
        and "the corner's device/reference run: failed" in rows[1]["reason"]
    )


def test_a_sweep_point_shared_with_a_corner_runs_its_own_retry() -> None:
    points = stress_plan.plan(quick=False)
    base = next(
        p for p in points if not p.changes and (p.fidelity, p.preset) == ("device", "accurate")
    )
    assert "fidelity:baseline" in base.groups and not base.defer_retry
    fast = next(p for p in points if not p.changes and (p.fidelity, p.preset) == ("device", "fast"))
    assert fast.defer_retry


# Ratings as ratings -----------------------------------------------------------------------------
def test_every_rating_has_a_kind_a_source_and_a_meaning() -> None:
    ratings = [v for v in vars(parts).values() if isinstance(v, parts.Rating)]
    ratings += [p.rating for p in validity.POWER_RATINGS] + [validity.T1_RMS]
    assert len(ratings) >= 14
    for r in ratings:
        assert r.kind in parts.RATING_KINDS and r.source and r.meaning, r.name
    # D1 is judged against its VRRM (a peak) and its VR (continuous); VBR's 100 uA is a test
    assert (parts.D1_VRRM.limit, parts.D1_VRRM.kind) == (300.0, "repetitive peak")
    assert (parts.D1_VR.limit, parts.D1_VR.kind) == (240.0, "continuous")
    assert (parts.D1_VRWM.limit, parts.D1_VRWM.kind) == (240.0, "working peak")
    assert parts.D1_AVALANCHE.kind == "test condition"


def test_a_stress_line_gives_value_rating_kind_and_margin() -> None:
    over = StressCheck.of(parts.D1_VRRM, 300.4)
    assert not over.ok and over.margin == pytest.approx(-0.4 / 300.0)
    line = over.describe()
    assert line.startswith("OVER") and "300.4 V" in line and "repetitive peak" in line
    assert "margin -0.1 %" in line
    fine = StressCheck.of(parts.Q1_VDS_MAX, 30.0)
    assert fine.ok and fine.margin == pytest.approx(0.5) and "margin +50.0 %" in fine.describe()
    info = StressCheck.of(parts.D1_AVALANCHE, 0.015)
    assert info.ok and info.margin is None and info.status == "info"
    assert "not a limit" in info.describe() and info.as_dict()["pass"] is None
    assert math.isnan(StressCheck.of(parts.Q1_VDS_MAX, math.nan).value)
    assert not StressCheck.of(parts.Q1_VDS_MAX, math.nan).ok  # not measured is not ok


def test_the_sustained_reading_averages_over_its_window() -> None:
    """A 300 V spike of 1 us on a 220 V hold: the 100 us mean is 220.8 V, not 300 V."""
    t = np.linspace(0.0, 1e-3, 100001)
    v = np.where((t > 0.5e-3) & (t < 0.501e-3), 300.0, 220.0)
    keep = np.ones_like(t, dtype=bool)
    sustained = analysis.sustained_peak(t, v, 100e-6, keep)
    assert sustained == pytest.approx(220.0 + 80.0 * 1e-6 / 100e-6, rel=1e-4)
    assert analysis.sustained_peak(t, v, 100e-6, t > 2e-3) != analysis.sustained_peak(
        t, v, 100e-6, keep
    )
