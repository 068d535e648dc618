"""The runner chain with a fake engine (no ngspice): cycle windows and the steady-state loop.

A fake backend tests the layers above the engine only; the simulation itself is
tested with real ngspice under tests/integration.
"""

from __future__ import annotations

import numpy as np
import pytest

from drive import engine, scene
from drive.analysis import Waveforms, cycle_metrics
from drive.pipeline import Simulation

BASE = {
    "actuation_frequency_Hz": 100.0,
    "channels": [{"id": 1, "charge": {"on_time_s": 0.8e-6}}],
    "outputs": {"stroke": False, "stress": False, "plots": False, "waveforms": False},
}


def synthetic(stop_s: float, period_s: float) -> dict[str, np.ndarray]:
    """A DEA charged to 220 V in each first half and discharged in each second;
    the rail sags to 3.0 V only in the discharge halves (from 55 % of the period)."""
    t = np.linspace(0.0, stop_s, 20001)
    phase = np.mod(t, period_s) / period_s
    vc = np.where(
        phase < 0.5, 220.0 * (1 - np.exp(-phase * 40)), 220.0 * np.exp(-(phase - 0.5) * 40)
    )
    return {
        "time": t,
        "v(vc1)": vc,
        "v(out1)": vc,
        "v(vbus)": np.where(phase < 0.55, 3.6, 3.0),
        "i(vcs)": np.full_like(t, 1e-3),
        "i(v.x1.vip)": np.full_like(t, 1e-3),
    }


class FakeEngine:
    def __init__(self) -> None:
        self.cycles_run: list[float] = []

    def __call__(self, deck: str, timeout_s: float = 0.0) -> engine.RunOutput:
        tran = next(ln for ln in deck.splitlines() if ln.startswith(".tran"))
        stop = float(tran.split()[2])
        self.cycles_run.append(stop)
        data = synthetic(stop, 0.01)
        raw = engine.RawData("fake", "Transient Analysis", tuple(data), ("",) * len(data), data)
        return engine.RunOutput(raw, engine.RunStats(wall_s=0.0, ngspice_version="fake"), "")


def test_rail_minimum_is_taken_over_the_charge_window() -> None:
    data = synthetic(0.02, 0.01)
    wave = Waveforms(data["time"], {k: v for k, v in data.items() if k != "time"})
    whole = cycle_metrics(wave, 1, 0.0, 0.01, 0, 220.0, 1.69e-9)
    charge = cycle_metrics(wave, 1, 0.0, 0.01, 0, 220.0, 1.69e-9, charge_window_s=0.005)
    assert whole.rail_min_V == pytest.approx(3.0)
    assert charge.rail_min_V == pytest.approx(3.6)


def test_pipeline_reports_the_rail_during_the_charge_window(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    fake = FakeEngine()
    monkeypatch.setattr(engine, "run_deck", fake)
    s = scene.from_dict({**BASE, "duration": {"mode": "fixed", "cycles": 2}})
    result = Simulation(s).run()
    assert [c.rail_min_V for c in result.channels[0].cycles] == pytest.approx([3.6, 3.6])


def test_steady_state_needs_two_cycles() -> None:
    with pytest.raises(scene.InputError, match="one cycle cannot show periodicity"):
        scene.from_dict({**BASE, "duration": {"mode": "steady_state", "cycles": 1}})


def test_warm_start_runs_one_cheap_cycle_then_starts_from_its_end(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    fake = FakeEngine()
    decks: list[str] = []

    def recording(deck: str, timeout_s: float = 0.0) -> engine.RunOutput:
        decks.append(deck)
        return fake(deck, timeout_s)

    monkeypatch.setattr(engine, "run_deck", recording)
    s = scene.from_dict({**BASE, "duration": {"mode": "steady_state", "cycles": 2}})
    result = Simulation(s).run()
    assert len(decks) == 2
    assert "reltol=0.003" in decks[0] and ".ic" not in decks[0]  # fast, from rest
    ic = next(ln for ln in decks[1].splitlines() if ln.startswith(".ic"))
    # the synthetic V_C at the end of the warm-up cycle (t = 10 ms) is 220 e^-20
    assert "v(vc1)=" in ic and "v(out1)=" in ic and "v(x1.sn)=" in ic
    assert result.warm_up_cycles == 1 and result.cycles_simulated == 2
    assert result.steady_state


def test_cold_start_doubles_the_cycles_when_not_periodic(monkeypatch: pytest.MonkeyPatch) -> None:
    fake = FakeEngine()
    monkeypatch.setattr(engine, "run_deck", fake)
    s = scene.from_dict(
        {
            **BASE,
            "duration": {
                "mode": "steady_state",
                "cycles": 2,
                "warm_start": False,
                "tolerance": 1e-12,
                "max_cycles": 4,
            },
        }
    )
    result = Simulation(s).run()
    assert len(fake.cycles_run) == 2  # 2 cycles, then 4 (the limit)
    assert result.cycles_simulated == 6 and result.warm_up_cycles == 0
