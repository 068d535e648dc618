"""The verdict in words (drive/analysis/verdict.py): each answer and each limit is reachable, true to
the figures it is made from, and names its conditions."""

from __future__ import annotations

import dataclasses
import math

import pytest

from drive import parts
from drive.analysis import result as result_mod
from drive.analysis import verdict
from drive.analysis.metrics import CycleMetrics, StressCheck
from drive.scene import model as scene_mod


def outcome(
    scene: str = "paper-demo",
    *,
    peak_V: float = 219.3,
    min_V: float = 0.0,
    rail_V: float = 3.6,
    stroke_ratio: float | None = 0.99,
    stress: list[StressCheck] | None = None,
    cell_V: float | None = None,
    q2_vto_V: float | None = None,
) -> tuple[result_mod.Result, result_mod.ChannelResult]:
    sc = scene_mod.resolve(scene)
    if cell_V is not None:
        sc = dataclasses.replace(
            sc, cell=dataclasses.replace(sc.cell, open_circuit_voltage_V=cell_V)
        )
    if q2_vto_V is not None:
        sc = dataclasses.replace(sc, parts=dataclasses.replace(sc.parts, q2_vto_V=q2_vto_V))
    cyc = CycleMetrics(0, 0.0, min_V, peak_V, min_V, 1e-3, 50e-6, 40e-6, rail_V)
    ref = 490e-6
    ch = result_mod.ChannelResult(
        1,
        [cyc],
        sc.target_voltage_V,
        stroke_pp_m=None if stroke_ratio is None else stroke_ratio * ref,
        reference_stroke_pp_m=None if stroke_ratio is None else ref,
        stress=stress or [],
    )
    result = result_mod.Result(sc, [ch], [], True, 1e-4, rail_V, 3.7, 1.0, "")
    return result, ch


def test_a_full_swing_within_every_rating_is_yes_with_nothing_limiting() -> None:
    ok = [StressCheck.of(parts.Q1_VDS_MAX, 30.0), StressCheck.of(parts.D1_AVALANCHE, 0.02)]
    v = verdict.judge(*outcome(stress=ok))
    assert v.answer == "yes" and v.limited_by == []
    assert v.sentence.startswith("Yes: 99 % of the bench drive's stroke at 86 Hz")
    # a test condition past its number is not a limit
    assert "ratings" not in v.limited_by


def test_a_rating_past_its_limit_is_named_with_its_kind() -> None:
    over = [StressCheck.of(parts.D1_VRWM, 257.0), StressCheck.of(parts.Q1_VDS_MAX, 30.0)]
    v = verdict.judge(*outcome(stress=over))
    assert v.answer == "yes, out of rating" and v.limited_by == ["ratings"]
    assert "D1 reverse voltage, 0.3 us mean 257 V (working peak 240 V)" in v.sentence
    assert "a rectifier for D1 rated above the reverse voltage it blocks" in v.sentence


def test_the_mcus_operating_range_is_a_condition_not_a_limit() -> None:
    """The paper's board runs the LPC1102 at the cell's 3.7 V, past its 3.6 V operating
    maximum: said as a condition; the stroke is not limited by it (drive-sim stress agrees)."""
    lines = [
        StressCheck.of(parts.MCU_VDD_OPERATING, 3.695),
        StressCheck.of(parts.MCU_VDD_ABSOLUTE, 3.695),
    ]
    v = verdict.judge(*outcome(stress=lines))
    assert v.answer == "yes" and v.limited_by == []
    assert any(
        "MCU VDD (operating) is 3.695 V, past the 3.6 V operating range" in c for c in v.conditions
    )


def test_an_unmeasured_rating_is_said_not_judged() -> None:
    v = verdict.judge(*outcome(stress=[StressCheck.of(parts.Q1_VDS_MAX, math.nan)]))
    assert v.limited_by == [] and any("not measured: Q1 Vds peak" in c for c in v.conditions)
    assert StressCheck.of(parts.Q1_VDS_MAX, math.nan).status == "n/a"


def test_missing_ratings_are_said() -> None:
    v = verdict.judge(*outcome())
    assert any(c.startswith("part ratings not asked for") for c in v.conditions)


def test_a_weak_discharge_names_q2_its_gate_and_the_threshold_spread() -> None:
    """The regulated board: Q2's gate at 3.3 V (the regulator) against the model's 3.48 V."""
    v = verdict.judge(*outcome("paper-demo-regulated", min_V=191.0, stroke_ratio=0.17))
    assert v.answer == "no" and v.limited_by == ["discharge"]
    assert "Q2 leaves 191 V (87 % of the target)" in v.sentence
    # 3.3 V through the pin's 75 ohm into the 10 kohm pull-down: 3.28 V at the gate
    assert "its gate sees 3.28 V against the model's 3.48 V threshold" in v.sentence
    assert any("within the spread of Q2's threshold" in c for c in v.conditions)
    assert "the MCU on the cell as the paper has it" in v.sentence
    # the regulator holds the gate only above its dropout
    assert any("while the cell stays above about 3.4 V" in c for c in v.conditions)


def test_a_gate_below_every_threshold_says_so() -> None:
    v = verdict.judge(*outcome("paper-demo-regulated", cell_V=3.0, min_V=210.0, stroke_ratio=0.02))
    assert any("below every BSS127S-7 threshold" in c for c in v.conditions)
    assert not any("inside the BSS127S-7" in c for c in v.conditions)


def test_the_cell_powered_board_depends_on_the_state_of_charge() -> None:
    v = verdict.judge(*outcome())
    assert any("state of charge" in c and "3-4.2 V" in c for c in v.conditions)
    # the gate follows the cell: at 3.7 V it lies inside Q2's 3.0-4.5 V threshold range
    assert any("a Q2 threshold below about" in c for c in v.conditions)


def test_a_short_charge_on_a_sagging_rail_names_the_charge_and_the_cell() -> None:
    v = verdict.judge(*outcome(peak_V=125.0, rail_V=3.0, stroke_ratio=0.3, cell_V=3.7))
    assert v.answer == "no" and v.limited_by == ["charge", "cell"]
    assert "lifts V_C to 125 V of the 220 V target" in v.sentence
    assert "sags to 3.00 V" in v.sentence


@pytest.mark.parametrize(("ratio", "answer"), [(0.95, "yes"), (0.7, "partly"), (0.3, "no")])
def test_the_answer_follows_the_stroke_ratio(ratio: float, answer: str) -> None:
    assert verdict.judge(*outcome(stroke_ratio=ratio)).answer == answer


def test_limits_are_from_the_documented_set_and_json_carries_them() -> None:
    v = verdict.judge(*outcome(peak_V=150.0, min_V=50.0, rail_V=3.0, stroke_ratio=0.2))
    assert set(v.limited_by) <= set(verdict.LIMITS)
    d = v.as_dict()
    assert d["verdict"] == v.sentence and d["limited_by"] == v.limited_by
    # the terminal and summary.md lead each channel with it
    from drive.report import run as report

    result, ch = outcome()
    lines = report.channel_lines(result)
    assert lines[1] == "  " + verdict.judge(result, ch).sentence
    assert lines[2].startswith("    condition: ")


def test_the_model_threshold_follows_the_scenes_vto() -> None:
    result, _ = outcome(q2_vto_V=3.30)
    assert verdict.q2_threshold_V(result) == pytest.approx(3.26)
    assert verdict.q2_gate_V(outcome("paper-demo-regulated")[0]) == pytest.approx(
        3.3 * 10e3 / (10e3 + 75.0), rel=1e-6
    )
