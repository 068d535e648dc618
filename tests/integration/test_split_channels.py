"""The split solution of a multi-channel scene against the monolithic deck, with real
ngspice (:mod:`drive.engine.relaxation`): two channels half a period apart sharing the cell
and its bus capacitor, at device models, preset ``accurate``.

The split run gives each channel its own deck, the other channel's draw as a current sink
on the rail; its figures must sit within the ``accurate`` budgets of the monolithic deck's
(drive.studies.bench_score: 0.2 pp deficit, 0.3 % V_C peak, 0.5 % stroke; 2 % energy and
3 % Q1 peak current), at fewer time points. Q1's drain-voltage peak is the exception the
module documents: each split deck's steps see its own channel's edges only, and at
``accurate`` the damped turn-off spike reads some 4-6 % below the monolithic deck's, which
resolves it more finely where the other channel's edges fall beside it."""

from __future__ import annotations

from typing import Any

import pytest

from drive.scene import model as scene
from drive.simulation import Simulation
from drive.studies.bench_score import BUDGETS

pytestmark = pytest.mark.ngspice

TWO = {
    "name": "two-channels",
    "description": "two channels at 0 and 180 degrees, 400 Hz, 0.5 nF, shared cell",
    "actuation_frequency_Hz": 400.0,
    "fidelity": "device",
    "preset": "accurate",
    "channels": [
        {"id": 1, "phase_deg": 0.0, "charge": {"on_time_s": 0.8e-6, "sense_delay_s": 2.5e-6}},
        {"id": 2, "phase_deg": 180.0, "charge": {"on_time_s": 0.8e-6, "sense_delay_s": 2.5e-6}},
    ],
    "load": {"capacitance_F": 0.5e-9},
    "duration": {"mode": "fixed", "cycles": 2, "warm_start": False},
    "outputs": {"stroke": True, "stress": True, "plots": False, "waveforms": False},
}


@pytest.fixture(scope="module")
def both() -> dict[str, Any]:
    sc = scene.from_dict(TWO)
    return {m: Simulation(sc, multichannel=m).run() for m in ("monolithic", "split")}


def _peaks(result: Any, k: int) -> dict[str, float]:
    """Q1's peak current [A] and drain voltage [V], D1's peak reverse voltage [V]."""
    w = result.waveforms
    return {
        "q1_id": float(w[f"i(v.x{k}.vip)"].max()),
        "q1_vds": float(w[f"v(x{k}.drain)"].max()),
        "d1_reverse": float((w[f"v(out{k})"] - w[f"v(x{k}.s2)"]).max()),
    }


def test_the_split_figures_are_within_the_accurate_budgets_of_the_monolithic_deck(
    both: dict[str, Any],
) -> None:
    budget = BUDGETS["accurate"]
    mono, split = both["monolithic"], both["split"]
    assert split.flags == [] and mono.flags == []
    for m, s in zip(mono.channels, split.channels, strict=True):
        assert abs(s.charge_deficit - m.charge_deficit) * 100 <= budget["err_charge_deficit_pp"]
        assert s.final.v_c_peak_V == pytest.approx(
            m.final.v_c_peak_V, rel=budget["err_v_c_peak_rel"]
        )
        floor = 0.01 * m.reference_stroke_pp_m
        stroke_error = abs(s.stroke_pp_m - m.stroke_pp_m) / max(m.stroke_pp_m, floor)
        assert stroke_error <= budget["err_stroke_floored"]
        assert s.energy_per_cycle_J == pytest.approx(m.energy_per_cycle_J, rel=0.02)
        ps, pm = _peaks(split, m.channel_id), _peaks(mono, m.channel_id)
        assert ps["q1_id"] == pytest.approx(pm["q1_id"], rel=0.03)
        assert ps["d1_reverse"] == pytest.approx(pm["d1_reverse"], rel=0.03)
        # the documented exception: lower, by the step control's damping of the spike
        assert 0.9 * pm["q1_vds"] <= ps["q1_vds"] <= 1.01 * pm["q1_vds"]
    assert split.cell_energy_per_cycle_J == pytest.approx(mono.cell_energy_per_cycle_J, rel=0.02)
    # the rail the result carries is solved from both channels' draws: its sag as deep
    assert split.vbus_min_V == pytest.approx(mono.vbus_min_V, abs=0.02)


def test_the_split_run_takes_fewer_points_and_a_smaller_raw_file(both: dict[str, Any]) -> None:
    mono, split = both["monolithic"], both["split"]
    mono_run = [a for a in mono.attempts if not a.warm_up][-1].stats
    split_run = [a for a in split.attempts if not a.warm_up][-1].stats
    assert split_run.accepted_points < mono_run.accepted_points
    # one deck on disk at a time, each about half the monolithic deck's columns
    assert split_run.raw_bytes < mono_run.raw_bytes
