"""The recovery ladder's rungs change how ngspice solves, not the answer (issue 5, point 2).

The deck of the default scene (device models, preset ``accurate``, periodic steady state
from the warm start) is run by the real ngspice as built and with each cumulative set of
rungs of :data:`drive.engine.recovery.LADDER` forced onto it, exactly as the engine applies them
when a run fails. Every run must give charge deficit, V_C peak and stroke within the
``accurate`` preset's budgets (the scene's ``[tolerance]`` defaults: 0.2 pp, 0.3 %, 0.5 %)
of the deck as built.

Why forced: ngspice 39 with Gear integration converged on every corner of the stress grid
(reports/stress/README.md), and on decks made fragile on purpose (trapezoidal rule,
``itl4=1``, reltol 1e-9, no operating-point stepping), so no scene in the envelope needs
the ladder on this engine. The escalation itself (a failing deck retried rung by rung,
stopped after the last, each try reported) is tested with a stand-in for ngspice in
tests/unit/test_recovery.py.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import pytest

from drive.engine import recovery
from drive.scene import model as scene
from drive.simulation import Simulation

pytestmark = [pytest.mark.ngspice, pytest.mark.slow]


def _scene() -> scene.Scene:
    base = scene.resolve("paper-demo")
    return dataclasses.replace(
        base,
        fidelity="device",
        preset="accurate",
        outputs=dataclasses.replace(base.outputs, stress=False, plots=False, waveforms=False),
    )


def _run(monkeypatch: pytest.MonkeyPatch, rungs: tuple[recovery.Remedy, ...]) -> dict[str, Any]:
    """One run of the default scene with ``rungs`` applied to every deck it runs."""
    real = recovery.run

    def forced(deck: str, **kwargs: Any) -> Any:
        return real(recovery.apply(deck, rungs), **kwargs)

    with monkeypatch.context() as m:
        m.setattr(recovery, "run", forced)
        result = Simulation(_scene()).run()
    ch = result.channels[0]
    ngspice_runs = [a for a in result.attempts if a.fidelity != "reduced" and not a.warm_up]
    return {
        "deficit_pp": 100.0 * ch.final.charge_deficit(ch.target_V),
        "v_c_peak_V": ch.final.v_c_peak_V,
        "stroke_m": ch.stroke_pp_m,
        "full_scale_m": ch.reference_stroke_pp_m,
        "points": sum(a.stats.accepted_points or 0 for a in ngspice_runs),
    }


def test_every_rung_agrees_with_the_deck_as_built_within_the_accurate_budget(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    budget = _scene().tolerance
    built = _run(monkeypatch, ())
    assert built["stroke_m"] and built["full_scale_m"]
    seen: dict[str, dict[str, Any]] = {}
    for k in range(1, len(recovery.LADDER) + 1):
        rungs = recovery.LADDER[:k]
        got = _run(monkeypatch, rungs)
        name = "+".join(r.name for r in rungs)
        seen[name] = got
        d_deficit = abs(got["deficit_pp"] - built["deficit_pp"])
        d_peak = abs(got["v_c_peak_V"] / built["v_c_peak_V"] - 1.0)
        floor = max(built["stroke_m"], 0.01 * built["full_scale_m"])
        d_stroke = abs(got["stroke_m"] - built["stroke_m"]) / floor
        assert d_deficit <= budget.charge_deficit_pp, (name, d_deficit)
        assert d_peak <= budget.v_c_peak_rel, (name, d_peak)
        assert d_stroke <= budget.stroke_rel, (name, d_stroke)
    # the rungs really reached ngspice: a tenth of the step cap (T/5000, 2.3 us, against
    # accurate's own steps of well under a PWM period while charging) adds time points
    step_rung = next(n for n in seen if n.endswith("step/10"))
    assert seen[step_rung]["points"] > built["points"], (seen[step_rung], built)
