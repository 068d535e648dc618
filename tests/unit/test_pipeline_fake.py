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


def test_steady_state_from_one_cycle_reruns_instead_of_failing(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    fake = FakeEngine()
    monkeypatch.setattr(engine, "run_deck", fake)
    messages: list[str] = []
    s = scene.from_dict(
        {**BASE, "duration": {"mode": "steady_state", "cycles": 1, "max_cycles": 4}}
    )
    result = Simulation(s, progress=messages.append).run()
    assert len(fake.cycles_run) == 2  # one cycle cannot show periodicity: 1, then 2 cycles
    assert result.steady_state and result.cycles_simulated == 2
    assert any("n/a (one cycle)" in m for m in messages)
