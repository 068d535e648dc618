"""The runner chain with a fake engine (no ngspice): cycle windows and the steady-state loop.

A fake backend tests the layers above the engine only; the simulation itself is
tested with real ngspice under tests/integration.
"""

from __future__ import annotations

import numpy as np
import pytest

from drive.analysis.metrics import Waveforms, cycle_metrics
from drive.engine import ngspice as engine
from drive.errors import DriveError
from drive.scene import model as scene
from drive.simulation import Simulation

BASE = {
    "actuation_frequency_Hz": 100.0,
    "channels": [{"id": 1, "charge": {"on_time_s": 0.8e-6}}],
    "outputs": {"stroke": False, "stress": False, "plots": False, "waveforms": False},
    # explicit: under "auto", the shipped bench figures would send this scene (no stress,
    # no stroke) to the reduced model
    "fidelity": "device",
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
        self.decks: list[str] = []

    def __call__(self, deck: str, timeout_s: float = 0.0) -> engine.RunOutput:
        self.decks.append(deck)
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


def test_cold_steady_state_needs_two_cycles() -> None:
    with pytest.raises(scene.InputError, match="first cycle\n? ?from rest is start-up|from rest"):
        scene.from_dict(
            {**BASE, "duration": {"mode": "steady_state", "cycles": 1, "warm_start": False}}
        )
    warm = scene.from_dict({**BASE, "duration": {"mode": "steady_state", "cycles": 1}})
    assert warm.duration.cycles == 1


def fake_reduced(monkeypatch: pytest.MonkeyPatch, periodic_state: object) -> None:
    """Stand in for the reduced model's periodic state (its characterisation would run
    ngspice)."""
    from drive.levels import reduced

    monkeypatch.setattr(reduced, "periodic_state", periodic_state)


def test_warm_start_begins_at_the_reduced_models_periodic_state(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    fake = FakeEngine()
    decks = fake.decks

    monkeypatch.setattr(engine, "run_deck", fake)
    # the synthetic waveform starts each cycle at V_C = 0: a periodic state of 0 V
    fake_reduced(monkeypatch, lambda sc, **kw: {"vc1": 0.0, "out1": 0.0, "x1.sn": 0.0})
    s = scene.from_dict({**BASE, "duration": {"mode": "steady_state", "cycles": 1}})
    result = Simulation(s).run()
    assert len(decks) == 1  # no warm-up cycle in ngspice
    ic = next(ln for ln in decks[0].splitlines() if ln.startswith(".ic"))
    assert "v(vc1)=0" in ic and "v(out1)=0" in ic and "v(x1.sn)=0" in ic
    assert result.cycles_simulated == 1 and result.steady_state
    assert result.attempts[0].warm_up and result.attempts[0].fidelity == "reduced"


def test_one_cycle_that_does_not_close_is_continued_from_its_end(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    decks: list[str] = []

    def drifting(deck: str, timeout_s: float = 0.0) -> engine.RunOutput:
        """V_C starts where .ic puts it and ends 10 V higher: never periodic."""
        decks.append(deck)
        tran = next(ln for ln in deck.splitlines() if ln.startswith(".tran"))
        stop = float(tran.split()[2])
        ic = next(ln for ln in deck.splitlines() if ln.startswith(".ic"))
        v0 = float(ic.split("v(vc1)=")[1].split()[0])
        data = synthetic(stop, 0.01)
        data["v(vc1)"] = v0 + 10.0 * data["time"] / stop
        raw = engine.RawData("fake", "Transient Analysis", tuple(data), ("",) * len(data), data)
        return engine.RunOutput(raw, engine.RunStats(wall_s=0.0, ngspice_version="fake"), "")

    monkeypatch.setattr(engine, "run_deck", drifting)
    fake_reduced(monkeypatch, lambda sc, **kw: {"vc1": 50.0, "out1": 50.0, "x1.sn": 50.0})
    s = scene.from_dict(
        {**BASE, "duration": {"mode": "steady_state", "cycles": 1, "max_cycles": 3}}
    )
    result = Simulation(s).run()
    starts = [float(d.split("v(vc1)=")[1].split()[0]) for d in decks]
    assert starts == pytest.approx([50.0, 60.0, 70.0])  # each run continues the last
    assert not result.steady_state and result.cycles_simulated == 3
    assert result.attempts[-1].max_change == pytest.approx(10.0 / 220.0)


def test_warm_start_falls_back_to_a_fast_cycle_when_the_reduced_model_cannot_run(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    fake = FakeEngine()
    decks = fake.decks

    def unsupported(sc: object, **kw: object) -> dict[str, float]:
        raise DriveError("not supported here")

    monkeypatch.setattr(engine, "run_deck", fake)
    fake_reduced(monkeypatch, unsupported)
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


def test_a_run_that_needs_the_recovery_ladder_is_labelled_recovered(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    fake = FakeEngine()

    def stubborn(deck: str, timeout_s: float = 0.0) -> engine.RunOutput:
        if "gminsteps=100" not in deck:  # cured by the second rung, op-stepping
            fake.decks.append(deck)
            raise engine.ConvergenceError("ngspice did not converge (exit 1): timestep too small")
        return fake(deck, timeout_s)

    monkeypatch.setattr(engine, "run_deck", stubborn)
    s = scene.from_dict({**BASE, "duration": {"mode": "fixed", "cycles": 1}})
    progress: list[str] = []
    result = Simulation(s, progress=progress.append).run()
    assert result.recovered and result.recovery_rungs == ["op-stepping"]
    assert len(fake.decks) == 3  # as built, +gear2, +gear2+op-stepping
    assert "drive-sim recovery: gear2+op-stepping" in result.deck
    record = result.as_dict()
    assert record["recovered"] is True
    assert "recovered by op-stepping after 2 failed tries" in record["runs"][0]["recovery"]
    assert any("retrying with gmin and source stepping" in p for p in progress)


def test_a_run_that_converges_as_built_is_not_recovered(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(engine, "run_deck", FakeEngine())
    s = scene.from_dict({**BASE, "duration": {"mode": "fixed", "cycles": 1}})
    result = Simulation(s).run()
    assert not result.recovered and result.as_dict()["recovery_rungs"] == []
