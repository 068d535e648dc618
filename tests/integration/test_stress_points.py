"""drive-sim stress on real points, through ngspice: an answer that passes every physics
check, one whose parts are out of rating, one that leaves the transformer model's data, and
one that needs the retry at preset reference."""

from __future__ import annotations

import math
from typing import Any

import pytest

from drive.analysis import validity
from drive.studies import stress_plan, stress_point, stress_verdict

pytestmark = pytest.mark.ngspice


def run(*changes: tuple[str, Any], cycles: int | None = None) -> dict[str, Any]:
    return stress_point.run_point(stress_plan.StressPoint(tuple(changes), cycles=cycles))


@pytest.fixture(scope="module")
def huge_dea_at_1_kHz() -> dict[str, Any]:
    return run(("load.capacitance_F", 20e-9), ("actuation_frequency_Hz", 1000.0), cycles=1)


def test_an_ok_point_closes_its_books_within_2_percent(huge_dea_at_1_kHz: dict[str, Any]) -> None:
    row = huge_dea_at_1_kHz
    assert row["verdict"] == "ok", row["reason"]
    assert abs(row["energy_error"]) <= 0.02
    assert abs(row["charge_error"]) <= 0.02
    assert row["out_of_rating"] == "" and row["recovery_rungs"] == ""


def test_the_ok_point_charges_no_faster_than_its_electrode_resistance_allows(
    huge_dea_at_1_kHz: dict[str, Any],
) -> None:
    # 20 nF behind 0.41 Mohm (8.2 ms) from rest in one 0.5 ms charge window: V_C rises at
    # most as from a source held at the 220 V target from the start, 13.0 V, plus the
    # regulation's overshoot of V(out) (a few volts: 5 %); the flyback needs tens of
    # microseconds to lift C1 to the target first (76 % of the bound seen)
    row = huge_dea_at_1_kHz
    bound = 220.0 * (1.0 - math.exp(-0.5e-3 / (0.41e6 * 20e-9)))
    assert 0.5 * bound < row["v_c_peak_V"] <= 1.05 * bound
    stored = 0.5 * 20e-9 * row["v_c_peak_V"] ** 2
    assert stored < row["energy_per_cycle_J"]  # the rail gave more than the DEA kept


def test_a_tiny_dea_is_out_of_rating_because_d1_avalanches() -> None:
    row = run(("load.capacitance_F", 0.1e-9))
    assert row["verdict"] == "out-of-rating", row["reason"]
    # the regulation holds the target within one pulse's step on 0.2 nF (~10 V at 220 V)
    assert 215.0 <= row["v_c_peak_V"] <= 230.0
    # D1 blocks V(out) + n V(bus) = 220 + 10 x 3.7 V, plus the leakage ring: it reaches the
    # model's 300 V breakdown, its 300 V VRRM; the avalanche current is shown, but VBR's
    # 100 uA is a test condition, not a rating, so it is not a reason
    assert "D1 reverse voltage peak" in row["out_of_rating"]
    assert "(repetitive peak 300 V)" in row["out_of_rating"]
    assert "D1 reverse current" not in row["out_of_rating"]
    assert "MCU VDD" not in row["out_of_rating"]  # an operating range, not a stress rating
    assert abs(row["energy_error"]) <= 0.02 and abs(row["charge_error"]) <= 0.02


def test_hard_saturation_is_refused_after_the_run() -> None:
    # gate on a full 4.2 V cell, Q1 at its 1.0 V threshold corner, 3.2 us on: 13 V·us, past
    # the 5.5 V·us that takes the ATB322515 to 1 A; Q1 then limits the current, at most its
    # square-law saturation current kp/2 (Vgs - Vto)^2 = 0.25 x 3.14^2 = 2.5 A
    row = run(
        *stress_plan.SATURATION_GATE,
        ("parts.q1_vto_V", stress_plan.Q1_LOW_THRESHOLD_VTO_V),
        ("channels.0.charge.on_time_s", 3.2e-6),
    )
    assert row["verdict"] == "refused", row["reason"]
    assert validity.T1_DATA_MAX_A < row["primary_peak_A"] <= 2.5
    assert "L(I)" in row["reason"]


def test_a_point_that_needs_the_reference_retry_is_recovered_by_it() -> None:
    # 0.1 us pulses at 1 kHz: at accurate the D1 pulses (a few tens of ns) are too coarsely
    # sampled for the charge and energy books to close within 2 % (2.9 % and 2.6 % seen);
    # the retry at reference closes them (the trapezoidal rule under a 5 ns cap: within
    # 0.01 %), and the point is labelled recovered by that rung. The answer moves: V_C peak
    # 17.0 -> 20.1 V, the charge deficit 92.3 -> 90.9 %: the rejected first answer was off
    # by far more than its budget, which is what the books caught. (With the Gear reference
    # under a 20 ns cap, before 40de903, the retry had moved V_C peak by 0.57 % only: that
    # reference did not resolve these pulses either.)
    from drive.simulation import Simulation

    point = stress_plan.StressPoint(
        (("channels.0.charge.on_time_s", 0.1e-6), ("actuation_frequency_Hz", 1000.0)), cycles=2
    )
    row = stress_point.run_point(point)
    assert row["verdict"] == "recovered", row["reason"]
    assert row["recovery_rungs"] == stress_verdict.RETRY_RUNG
    assert "at accurate" in row["retry"]
    sc = stress_plan.scene_for(point)
    first = Simulation(sc).run()
    problems = stress_verdict.physics_problems(first)
    assert problems and all(("balance" in p or "conservation" in p) for p in problems), problems
    ch = first.channels[0]
    budget = sc.tolerance
    # the first answer is outside the accurate budget of the retried one, by more than
    # the books' 2 % (the pulses it under-resolved carry the charge), but the same regime:
    # V_C a few % of the target, the deficit near 90 %
    assert abs(ch.final.v_c_peak_V / row["v_c_peak_V"] - 1.0) > max(budget.v_c_peak_rel, 0.02)
    assert 0.05 * ch.target_V < ch.final.v_c_peak_V < row["v_c_peak_V"] < 0.15 * ch.target_V
    assert 85.0 < 100.0 * row["charge_deficit"] < 100.0 * ch.final.charge_deficit(ch.target_V)
    assert abs(row["energy_error"]) <= 1e-3
    assert abs(row["charge_error"]) <= 1e-3
