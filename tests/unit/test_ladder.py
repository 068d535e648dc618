"""``--fidelity auto``: the choice of level and preset from benchmarked errors."""

from __future__ import annotations

import dataclasses
import math

import pytest

from drive.levels import ladder
from drive.levels.ladder import Rung
from drive.scene import model as scene
from drive.simulation import Simulation

RUNGS = [
    Rung(
        "reduced",
        "-",
        {"err_charge_deficit_pp": 0.5, "err_v_c_peak_rel": 0.01, "err_stroke_floored": 0.03},
        800.0,
        5,
    ),
    Rung(
        "switch",
        "fast",
        {"err_charge_deficit_pp": 0.6, "err_v_c_peak_rel": 0.008, "err_stroke_floored": 0.015},
        25.0,
        5,
    ),
    Rung(
        "device",
        "accurate",
        {"err_charge_deficit_pp": 0.05, "err_v_c_peak_rel": 0.001, "err_stroke_floored": 0.004},
        1.0,
        5,
    ),
]


def quiet(**tolerance: float) -> scene.Scene:
    base = scene.resolve("paper-demo")
    outputs = dataclasses.replace(base.outputs, stress=False)
    tol = dataclasses.replace(base.tolerance, **tolerance)
    return dataclasses.replace(base, outputs=outputs, tolerance=tol)


def test_stress_always_gets_device_models() -> None:
    # data with no stress scores: the preset made for them
    choice = ladder.choose(scene.resolve("paper-demo"), RUNGS)
    assert (choice.fidelity, choice.preset) == ("device", "stress")
    assert "part stress" in choice.reason and "no stress scores" in choice.reason
    # a preset named by the user is kept
    kept = ladder.choose(scene.resolve("paper-demo"), RUNGS, keep_preset=True)
    assert (kept.fidelity, kept.preset) == ("device", "accurate")


def scored(preset: str, speedup: float, energy: float, peak: float) -> Rung:
    errors = {"err_charge_deficit_pp": 0.05, "err_v_c_peak_rel": 0.001, "err_stroke_floored": 0.004}
    stress = {
        "err_energy_per_cycle_rel": energy,
        "err_primary_peak_rel": peak,
        "err_d1_reverse_peak_rel": 0.0,
        "err_q1_vds_peak_rel": peak,
    }
    return Rung("device", preset, errors, speedup, 7, stress)


def test_stress_runs_at_the_fastest_preset_within_the_stress_budgets() -> None:
    # quick-bench-like figures: accurate 2.39 % energy and 14.5 % drain peak, stress 1.12 % / 2.07 %
    rungs = [
        scored("fast", 1.5, 0.05, 0.2),
        scored("accurate", 1.0, 0.0239, 0.1447),
        scored("stress", 0.2, 0.0112, 0.0207),
    ]
    choice = ladder.choose(scene.resolve("paper-demo"), rungs)
    assert (choice.fidelity, choice.preset) == ("device", "stress")
    assert "energy_per_cycle 1.1 %" in choice.reason and "7 scenes" in choice.reason
    # accurate within them: accurate, the faster
    rungs[1] = scored("accurate", 1.0, 0.019, 0.029)
    assert ladder.choose(scene.resolve("paper-demo"), rungs).preset == "accurate"
    # just over a budget, or a scene that missed the figure (inf), does not qualify
    assert ladder.stress_preset([scored("accurate", 1.0, 0.0201, 0.0)])[0] == "reference"
    assert ladder.stress_preset([scored("accurate", 1.0, 0.01, math.inf)])[0] == "reference"


def test_the_cheapest_rung_within_tolerance_wins() -> None:
    loose = quiet(charge_deficit_pp=1.0, v_c_peak_rel=0.02, stroke_rel=0.05)
    assert ladder.choose(loose, RUNGS).fidelity == "reduced"
    # the reduced model's 3 % stroke error is over a 2 % tolerance: the switch level is next
    middle = quiet(charge_deficit_pp=1.0, v_c_peak_rel=0.01, stroke_rel=0.02)
    choice = ladder.choose(middle, RUNGS)
    assert (choice.fidelity, choice.preset) == ("switch", "fast")
    assert "25x" in choice.reason


def test_stroke_error_counts_only_when_the_stroke_is_asked_for() -> None:
    middle = quiet(charge_deficit_pp=1.0, v_c_peak_rel=0.01, stroke_rel=0.02)
    no_stroke = dataclasses.replace(
        middle, outputs=dataclasses.replace(middle.outputs, stroke=False)
    )
    assert ladder.choose(no_stroke, RUNGS).fidelity == "reduced"


def test_default_tolerance_gets_device_accurate_and_nothing_meets_a_tighter_one() -> None:
    assert ladder.choose(quiet(), RUNGS).fidelity == "device"
    tight = quiet(charge_deficit_pp=0.01)
    choice = ladder.choose(tight, RUNGS)
    assert choice.fidelity == "device" and "no cheaper level" in choice.reason


def test_an_explicit_level_is_kept_and_a_named_preset_limits_the_choice() -> None:
    explicit = dataclasses.replace(quiet(), fidelity="switch", preset="accurate")
    assert (ladder.choose(explicit, RUNGS).fidelity, ladder.choose(explicit, RUNGS).preset) == (
        "switch",
        "accurate",
    )
    loose = dataclasses.replace(
        quiet(charge_deficit_pp=1.0, v_c_peak_rel=0.02, stroke_rel=0.05), preset="fast"
    )
    choice = ladder.choose(loose, RUNGS, keep_preset=True)
    assert (choice.fidelity, choice.preset) == ("switch", "fast")


def test_no_benchmark_data_falls_back_to_device_models() -> None:
    choice = ladder.choose(quiet(), [])
    assert choice.fidelity == "device" and "no benchmark data" in choice.reason


def test_shipped_ladder_is_the_committed_full_bench_result() -> None:
    import json
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    shipped = json.loads((root / "drive" / "data" / "ladder.json").read_text())
    bench = json.loads((root / "reports" / "bench" / "ladder.json").read_text())
    assert shipped == bench
    assert shipped["source"] == "drive-sim bench"  # a full run, not --quick
    assert {(r["fidelity"], r["preset"]) for r in shipped["rungs"]} >= {
        ("device", "accurate"),
        ("switch", "fast"),
        ("reduced", "-"),
    }


def test_scenes_unlike_the_benchs_get_device_models() -> None:
    loose = quiet(charge_deficit_pp=1.0, v_c_peak_rel=0.02, stroke_rel=0.05)
    ch = loose.channels[0]
    burst = dataclasses.replace(
        loose,
        channels=(
            dataclasses.replace(
                ch, charge=dataclasses.replace(ch.charge, mode="burst", burst_pulses=20)
            ),
            *loose.channels[1:],
        ),
    )
    choice = ladder.choose(burst, RUNGS)
    assert choice.fidelity == "device" and "open-loop bursts" in choice.reason
    cold = dataclasses.replace(
        loose, duration=dataclasses.replace(loose.duration, mode="fixed", warm_start=False)
    )
    assert "from rest" in ladder.choose(cold, RUNGS).reason
    reference = dataclasses.replace(loose, preset="reference")
    choice = ladder.choose(reference, RUNGS)
    assert (choice.fidelity, choice.preset) == ("device", "reference")


def test_ladder_orders_levels_and_ignores_unknown_ones() -> None:
    assert ladder.LEVELS == ("reduced", "averaged", "switch", "device")
    errors = {"err_charge_deficit_pp": 0.1, "err_v_c_peak_rel": 0.001, "err_stroke_floored": 0.01}
    data = {
        "rungs": [
            {"fidelity": f, "preset": p, "errors": errors, "speedup_vs_accurate": s, "scenes": 7}
            for f, p, s in (
                ("device", "accurate", 1.0),
                ("averaged", "accurate", 60.0),
                ("hologram", "fast", 900.0),  # a level this version does not know
                ("switch", "fast", 60.0),
            )
        ]
    }
    rungs = ladder.load_rungs(data)
    assert [(r.fidelity, r.preset) for r in rungs] == [
        ("averaged", "accurate"),  # as fast as switch/fast, and cheaper in LEVELS
        ("switch", "fast"),
        ("device", "accurate"),
    ]
    base = scene.resolve("paper-demo")
    loose = dataclasses.replace(
        base,
        outputs=dataclasses.replace(base.outputs, stress=False),
        tolerance=scene.Tolerance(charge_deficit_pp=1.0, v_c_peak_rel=0.01, stroke_rel=0.02),
    )
    choice = ladder.choose(loose, rungs)
    assert (choice.fidelity, choice.preset) == ("averaged", "accurate")
    assert "averaged/accurate" in choice.reason
    # without an averaged rung (not benchmarked) it is never chosen
    fewer = [r for r in rungs if r.fidelity != "averaged"]
    assert ladder.choose(loose, fewer).fidelity == "switch"
    unknown = Rung("hologram", "fast", errors, 900.0, 7)
    assert ladder.choose(loose, [unknown, *fewer]).fidelity == "switch"


def test_scenes_outside_the_benchs_envelope_get_device_models_and_say_why() -> None:
    loose = quiet(charge_deficit_pp=1.0, v_c_peak_rel=0.02, stroke_rel=0.05)
    assert ladder.choose(loose, RUNGS).fidelity != "device"  # the paper's scene is inside
    low, high = ladder.bench_envelope()["DEA capacitance [F]"]
    # the bench's own span (0.4-3 nF), widened by the margin either way
    assert low == pytest.approx(0.4e-9 / ladder.ENVELOPE_MARGIN)
    assert high == pytest.approx(3e-9 * ladder.ENVELOPE_MARGIN)
    inside = dataclasses.replace(
        loose, load=dataclasses.replace(loose.load, capacitance_F=0.9 * high)
    )
    assert ladder.choose(inside, RUNGS).fidelity != "device"
    for load in (
        dataclasses.replace(loose.load, capacitance_F=1.1 * high),
        dataclasses.replace(loose.load, capacitance_F=0.9 * low),
        dataclasses.replace(loose.load, leakage_ohm=1e8),
    ):
        choice = ladder.choose(dataclasses.replace(loose, load=load), RUNGS)
        assert choice.fidelity == "device", load
        assert "DEA" in choice.reason, choice.reason
    ch = loose.channels[0]
    fast_pwm = dataclasses.replace(
        loose,
        channels=(
            dataclasses.replace(
                ch,
                charge=dataclasses.replace(ch.charge, pwm_frequency_Hz=1e6, on_time_s=0.3e-6),
            ),
            *loose.channels[1:],
        ),
    )
    choice = ladder.choose(fast_pwm, RUNGS)
    assert choice.fidelity == "device" and "PWM frequency [Hz] of 1e+06" in choice.reason
    flat = dataclasses.replace(
        loose, cell=dataclasses.replace(loose.cell, open_circuit_voltage_V=2.9)
    )
    assert "cell open-circuit voltage" in ladder.choose(flat, RUNGS).reason


def test_an_explicit_lower_level_outside_the_envelope_is_warned_with_the_measured_errors() -> None:
    base = scene.resolve("paper-demo")
    weak_cell = dataclasses.replace(
        base.cell, open_circuit_voltage_V=2.8, internal_resistance_ohm=20.0
    )
    for fidelity in ("reduced", "averaged", "switch"):
        sc = dataclasses.replace(base, fidelity=fidelity, cell=weak_cell)
        text = ladder.outside_envelope(sc, RUNGS)
        assert "cell internal resistance [ohm] of 20" in text, fidelity
        assert "run --fidelity device" in text
    reduced = ladder.outside_envelope(
        dataclasses.replace(base, fidelity="reduced", cell=weak_cell), RUNGS
    )
    # the level's own measured error and device/accurate's, from the rungs given
    assert "reduced's worst error was charge_deficit 0.5 pp" in reduced
    assert (
        "device/accurate's worst error on the bench's scenes was charge_deficit 0.05 pp" in reduced
    )
    # inside the envelope, device models, auto and a run from rest alone: no warning
    assert ladder.outside_envelope(dataclasses.replace(base, fidelity="reduced"), RUNGS) == ""
    for fidelity in ("device", "auto"):
        sc = dataclasses.replace(base, fidelity=fidelity, cell=weak_cell)
        assert ladder.outside_envelope(sc, RUNGS) == ""
    cold = dataclasses.replace(
        base, fidelity="reduced", duration=dataclasses.replace(base.duration, mode="fixed")
    )
    assert ladder.outside_envelope(cold, RUNGS) == ""


def test_the_warning_reaches_the_result_and_its_output() -> None:
    """The three-channel scene at the reduced level (its tables ship with the package: no
    ngspice): several channels at once are outside what the bench measured."""
    lines: list[str] = []
    sc = dataclasses.replace(scene.resolve("three-channel"), fidelity="reduced")
    result = Simulation(sc, progress=lines.append).run()
    (flag,) = [f for f in result.flags if f.check == "outside-envelope"]
    assert "several channels at once" in flag.message
    assert any(ln.startswith("WARNING (outside-envelope)") for ln in lines)
    assert {"check": "outside-envelope", "message": flag.message} in result.as_dict()["flags"]
    # steady state is judged on the change the result reports
    assert result.steady_state and result.last_cycle_change is not None
    assert result.last_cycle_change <= sc.duration.tolerance
    inside = Simulation(dataclasses.replace(scene.resolve("paper-demo"), fidelity="reduced"))
    assert not [f for f in inside.run().flags if f.check == "outside-envelope"]
