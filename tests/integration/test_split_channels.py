"""The split solution of a multi-channel scene against the monolithic deck, with real
ngspice (:mod:`drive.engine.relaxation`): two channels a quarter period apart sharing the cell
and its bus capacitor, at device models, preset ``accurate``.

The scene is the paper's DEA at 400 Hz, whose 1.25 ms charge window ends before V_C reaches
the target: every PWM pulse fires (both channels draw all they can from the rail while their
windows overlap, the coupling's worst case) and no regulation decides a pulse, so the two
runs are compared without the dither of one pulse more or less (a pulse's step of V_C is
some 0.3 % here, as large as the budget). It is the split solution's hardest case, and
outside what ``accurate``'s budgets were validated on (regulated channels): there its
answer follows the density of its steps, whose damping flattens each pulse a little more
where they are sparse. Measured (V_C peak, channel 1 / 2): monolithic 179.65 / 178.70 V,
split 179.10 / 178.72 V at ``accurate``; 180.30 / 179.15 V and 180.38 / 179.54 V at
``stress``, where the two agree within 0.21 % (energy 0.25 %, Q1 peak current 0.4 %, drain
peak 0.3 %), while the monolithic deck's own ``accurate`` answer sits 0.36 % below its
``stress`` one. So here V_C peak and deficit are held to 0.4 % and 0.3 pp and the stroke
(about twice V_C's relative error, 0.70 % measured) to 1 %; energy (2 %) and Q1's peak
current (3 %) to the budgets. Q1's drain-voltage peak is the exception the module
documents: at ``accurate`` the damped turn-off spike reads 5-7 % below the monolithic deck's
in each split deck, which sees its own channel's edges only"""

from __future__ import annotations

from typing import Any

import pytest

from drive.scene import model as scene
from drive.simulation import Simulation

pytestmark = pytest.mark.ngspice

V_C_PEAK_REL = 4e-3
"""V_C peak of the split run against the monolithic deck's, relative [1] (see above)."""

STROKE_REL = 1e-2
"""Stroke of the split run against the monolithic deck's, relative [1] (see above)."""

DEFICIT_PP = 0.3
"""Charge deficit of the split run against the monolithic deck's [pp] (see above)."""

TWO = {
    "name": "two-channels",
    "description": "two channels at 0 and 90 degrees, 400 Hz, the paper's DEA, shared cell",
    "actuation_frequency_Hz": 400.0,
    "fidelity": "device",
    "preset": "accurate",
    "channels": [
        {"id": 1, "phase_deg": 0.0, "charge": {"on_time_s": 0.8e-6, "sense_delay_s": 2.5e-6}},
        {"id": 2, "phase_deg": 90.0, "charge": {"on_time_s": 0.8e-6, "sense_delay_s": 2.5e-6}},
    ],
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


def test_the_split_figures_agree_with_the_monolithic_decks(
    both: dict[str, Any],
) -> None:
    mono, split = both["monolithic"], both["split"]
    assert split.flags == [] and mono.flags == []
    for m, s in zip(mono.channels, split.channels, strict=True):
        assert m.final.v_c_peak_V < 0.95 * m.target_V  # unregulated: every pulse fires
        deficit = s.final.charge_deficit(s.target_V) - m.final.charge_deficit(m.target_V)
        assert abs(deficit) * 100 <= DEFICIT_PP
        assert s.final.v_c_peak_V == pytest.approx(m.final.v_c_peak_V, rel=V_C_PEAK_REL)
        floor = 0.01 * m.reference_stroke_pp_m
        stroke_error = abs(s.stroke_pp_m - m.stroke_pp_m) / max(m.stroke_pp_m, floor)
        assert stroke_error <= STROKE_REL
        assert s.energy_per_cycle_J == pytest.approx(m.energy_per_cycle_J, rel=0.02)
        ps, pm = _peaks(split, m.channel_id), _peaks(mono, m.channel_id)
        assert ps["q1_id"] == pytest.approx(pm["q1_id"], rel=0.03)
        assert ps["d1_reverse"] == pytest.approx(pm["d1_reverse"], rel=0.03)
        # the documented exception: lower, by the step control's damping of the spike
        assert 0.9 * pm["q1_vds"] <= ps["q1_vds"] <= 1.01 * pm["q1_vds"]
    assert split.cell_energy_per_cycle_J == pytest.approx(mono.cell_energy_per_cycle_J, rel=0.02)
    # the rail the result carries is solved from both channels' draws: its sag as deep
    assert split.vbus_min_V == pytest.approx(mono.vbus_min_V, abs=0.02)


def test_the_split_run_writes_a_smaller_raw_file(both: dict[str, Any]) -> None:
    mono, split = both["monolithic"], both["split"]
    mono_run = [a for a in mono.attempts if not a.warm_up][-1].stats
    split_run = [a for a in split.attempts if not a.warm_up][-1].stats
    # one deck on disk at a time, each with half the monolithic deck's columns and fewer
    # points (measured 20 MB against 75 MB); all the decks together took 757 k points
    # against the monolithic deck's 585 k here (three decks: channel 1 ran a second pass)
    assert split_run.raw_bytes < 0.5 * mono_run.raw_bytes
