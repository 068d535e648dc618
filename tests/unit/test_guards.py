"""The sanity guards on results, on synthetic waveforms through the real pipeline with a
fake engine (each check made to fail by one planted fault; ngspice is not run)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from drive.analysis import guards
from drive.engine import ngspice as engine
from drive.scene import model as scene
from drive.simulation import Simulation

BASE = {
    "actuation_frequency_Hz": 100.0,
    "channels": [{"id": 1, "charge": {"on_time_s": 0.8e-6}}],
    "outputs": {"stroke": False, "stress": False, "plots": False, "waveforms": False},
    "fidelity": "device",
    "duration": {"mode": "fixed", "cycles": 1},
}
PERIOD = 0.01
C_DEA = 1.69e-9


def wave(stop: float, fault: str) -> dict[str, np.ndarray]:
    """A DEA charged to 220 V in the first half of each period and emptied in the second;
    the flyback draws 1 mA from 3.6 V through the charge half (18 µJ, against the 41 µJ
    the DEA gains at 220 V: so the energy check fails unless the draw is raised)."""
    t = np.linspace(0.0, stop, 20001)
    phase = np.mod(t, PERIOD) / PERIOD
    vc = np.where(phase < 0.5, 220 * (1 - np.exp(-phase * 40)), 220 * np.exp(-(phase - 0.5) * 40))
    draw = np.where(phase < 0.5, 1e-3 if fault == "energy" else 5e-3, 0.0)
    if fault == "ringing":
        k = np.arange(t.size)
        vc = vc + np.where((phase > 0.2) & (phase < 0.21), 0.5 * (-1.0) ** k, 0.0)
    if fault == "negative":
        vc = np.where(phase > 0.9, -5.0, vc)
    if fault == "nan":
        vc = vc.copy()
        vc[100] = np.nan
    return {
        "time": t,
        "v(vc1)": vc,
        "v(out1)": vc,
        "v(vbus)": np.full_like(t, 3.6),
        "i(vcs)": draw * 2,
        "i(v.x1.vip)": draw,
    }


def fake(fault: str) -> Callable[..., engine.RunOutput]:
    def run(deck: str, timeout_s: float = 0.0) -> engine.RunOutput:
        tran = next(ln for ln in deck.splitlines() if ln.startswith(".tran"))
        data = wave(float(tran.split()[2]), fault)
        raw = engine.RawData("fake", "Transient Analysis", tuple(data), ("",) * len(data), data)
        return engine.RunOutput(raw, engine.RunStats(wall_s=0.0, ngspice_version="fake"), "")

    return run


def flags_of(monkeypatch: pytest.MonkeyPatch, fault: str) -> list[guards.Flag]:
    monkeypatch.setattr(engine, "run_deck", fake(fault))
    return Simulation(scene.from_dict(BASE)).run().flags


def test_a_clean_result_has_no_flags(monkeypatch: pytest.MonkeyPatch) -> None:
    assert flags_of(monkeypatch, "") == []


@pytest.mark.parametrize(
    ("fault", "check", "words"),
    [
        ("energy", "energy", "above what the energy allows"),
        ("ringing", "ringing", "numerical ringing"),
        ("negative", "negative-charge", "negative charge"),
        ("nan", "not-finite", "NaN"),
    ],
)
def test_each_planted_fault_raises_its_flag(
    monkeypatch: pytest.MonkeyPatch, fault: str, check: str, words: str
) -> None:
    flags = flags_of(monkeypatch, fault)
    mine = [f for f in flags if f.check == check]
    # one flag per fault (the starved flyback also starves the cell's total: two there)
    assert len(mine) == (2 if fault == "energy" else 1)
    assert words in mine[0].message
    assert {f.check for f in flags} == {check}


def test_a_steady_state_that_never_came_is_flagged(monkeypatch: pytest.MonkeyPatch) -> None:
    def drifting(deck: str, timeout_s: float = 0.0) -> engine.RunOutput:
        out = fake("")(deck)
        data = dict(out.raw.data)
        data["v(vc1)"] = data["v(vc1)"] + 30.0 * data["time"] / PERIOD  # +30 V a cycle
        raw = engine.RawData("fake", "Transient Analysis", tuple(data), ("",) * len(data), data)
        return engine.RunOutput(raw, out.stats, "")

    monkeypatch.setattr(engine, "run_deck", drifting)
    sc = scene.from_dict(
        {
            **BASE,
            "duration": {"mode": "steady_state", "cycles": 2, "max_cycles": 2, "warm_start": False},
        }
    )
    result = Simulation(sc).run()
    assert not result.steady_state
    (flag,) = [f for f in result.flags if f.check == "not-periodic"]
    assert "within 2 cycles" in flag.message and "> tolerance 0.002" in flag.message
    assert result.as_dict()["flags"][-1]["check"] == "not-periodic"


def test_longest_alternation_counts_runs_above_the_step() -> None:
    v = np.array([0, 1, 0, 1, 0, 1, 2, 3, 2, 3, 2.0])
    assert guards.longest_alternation(v, 0.5) == 4  # 0,1,0,1,0,1: five steps, four flips
    assert guards.longest_alternation(v, 1.5) == 0
    assert guards.longest_alternation(np.linspace(0, 1, 50), 0.0) == 0
