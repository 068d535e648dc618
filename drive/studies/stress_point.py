"""One point of ``drive-sim stress`` run into its row of results.csv (:data:`COLUMNS`).

:func:`run_point` runs in a worker process: it builds the point's scene, refuses it when it
lies outside the models' validity, runs it under its time budget, retries a device-level
point at preset ``reference`` when the physics checks fail at a coarser preset (if the
retry's estimated cost, :func:`retry_estimate_s`, fits its budget; in the fidelity block the
retry is left to the corner's reference run), and fills in the figures and the verdict. What
the checks and verdicts are is :mod:`drive.studies.stress_verdict`'s; running the points of
a grid together is :mod:`drive.studies.stress`'s.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import numpy as np

from drive.analysis import validity
from drive.circuit import deck as circuit
from drive.engine import ngspice as engine
from drive.errors import DriveError, InputError
from drive.scene import paths as scenepath
from drive.scene.model import Scene
from drive.simulation import Simulation
from drive.studies import stress_plan, stress_verdict

REFERENCE_COST_FACTOR = 6.0
"""Wall time of a device-level run at ``reference`` over the same run at ``accurate`` [1]:
measured 3.2-5.6 on five stress corners (5.5 on paper-demo in the bench), rounded up."""

REFERENCE_POINTS_PER_S = 45e3
"""Time points per second of a device-level run at ``reference`` [1/s] (measured 45-46 k on
two stress corners, one run per core), for :func:`retry_estimate_s`."""

REFERENCE_POINTS_PER_STEP = 2.0
"""Accepted time points per step cap of simulated time at ``reference`` [1]: paper-demo takes
1.09 M points for 0.58 M step caps (20 ns over 11.6 ms)."""

DEFERRED = "deferred to the corner's device/reference run"
"""The ``retry`` of a fidelity-block point that leaves it to its corner's reference run."""


def retry_estimate_s(scene: Scene, first_wall_s: float) -> float:
    """Estimated wall time of a device-level point rerun at ``reference`` [s]: the larger of
    :data:`REFERENCE_COST_FACTOR` times its first run and the time points its step cap
    forces (:data:`REFERENCE_POINTS_PER_STEP` per cap of simulated time, at
    :data:`REFERENCE_POINTS_PER_S`)."""
    ref = circuit.PRESETS["reference"]
    assert ref.max_step_per_pwm is not None
    pwm = min(1.0 / c.charge.pwm_frequency_Hz for c in scene.active_channels)
    cap = pwm * ref.max_step_per_pwm
    steps = circuit.stop_time(scene, scene.duration.cycles) / cap
    return max(
        REFERENCE_COST_FACTOR * first_wall_s,
        REFERENCE_POINTS_PER_STEP * steps / REFERENCE_POINTS_PER_S,
    )


# Running a point -----------------------------------------------------------------------------
COLUMNS = [
    "point",
    "groups",
    "fidelity",
    "preset",
    "preset_used",
    "cycles",
    *stress_plan.AXES,
    *stress_plan.OTHER_COLUMNS,
    *stress_verdict.POINT_FIGURES,
    "recovery_rungs",
    "retry",
    "out_of_rating",
    "vs_device_v_c_peak",
    "compared_with",
    "wall_s",
    "ngspice_s",
    "accepted_points",
    "verdict",
    "reason",
    "message",
]
"""results.csv, in order. Inputs in SI units (``leakage_ohm`` empty: none); ``fidelity`` and
``preset`` as asked (``preset_used`` what the figures come from: ``reference`` after a physics
retry); figures of the last simulated cycle: ``charge_deficit`` 1 − V_C peak/target,
``discharge_residual`` V_C at the end of the run over the target (after the last discharge),
``stroke_pp_m`` that cycle's stroke as if it repeated; ``energy_error`` and ``charge_error``
the audit's (device level); ``primary_peak_A`` over the run (device and switch); ``flags``
the guards' checks; ``recovery_rungs`` the ladder's rungs and the physics retry;
``vs_device_v_c_peak`` (fidelity block) the V_C peak less that of the corner's most accurate
trusted device-level run (``compared_with``), over the target; ``wall_s`` the point's whole
time (a retry included), ``ngspice_s`` and ``accepted_points`` those of the run its figures
come from; ``reason`` why the verdict; ``message`` ngspice's or the error's own words. A
failed point that ran keeps its figures (for diagnosis: they are not an answer)."""


def inputs_of(point: stress_plan.StressPoint) -> dict[str, Any]:
    """The point's input columns (the baseline's value where the point leaves one alone)."""
    data = stress_plan.baseline_data()
    for path, value in point.changes:
        scenepath.set_path(data, path, value)
    row: dict[str, Any] = {}
    for key, path in [
        *((a.key, a.path) for a in stress_plan.AXES.values()),
        *stress_plan.OTHER_COLUMNS.items(),
    ]:
        row[key] = scenepath.get_path(data, path)
    row["cycles"] = point.cycles or stress_plan.cycles_for(float(data["actuation_frequency_Hz"]))
    return row


def run_point(point: stress_plan.StressPoint) -> dict[str, Any]:
    """Run one point (in a worker process) and return its row with its verdict."""
    start = time.perf_counter()
    row: dict[str, Any] = {
        "point": point.label,
        "groups": "; ".join(point.groups),
        "fidelity": point.fidelity,
        "preset": point.preset,
        **inputs_of(point),
    }

    def done(kind: str, reason: str, message: str = "") -> dict[str, Any]:
        row.update(verdict=kind, reason=reason, message=message)
        row["wall_s"] = time.perf_counter() - start
        return row

    try:
        sc = stress_plan.scene_for(point)
    except InputError as err:
        return done("refused", f"the scene is refused: {err}", str(err))
    why = validity.before_run(sc)
    if why:
        return done("refused", f"outside the models' validity: {why}")

    def attempt(scene: Scene, budget: float) -> tuple[Any, str, str]:
        try:
            return Simulation(scene, timeout_s=budget).run(), "", ""
        except engine.NgspiceTimeout as err:
            return None, f"time budget: {err}", str(err)
        except DriveError as err:
            return None, f"{type(err).__name__}: {_first_line(str(err))}", str(err)
        except Exception as err:  # noqa: BLE001 (one point's crash is that point's verdict)
            return None, f"internal error {type(err).__name__}: {_first_line(str(err))}", repr(err)

    result, error, message = attempt(sc, point.budget_s)
    if result is None:
        return done("failed", error, message)
    rungs = list(result.recovery_rungs)
    left = validity.after_run(result)
    problems = [] if left else stress_verdict.physics_problems(result)
    retry = ""
    if problems and sc.fidelity == "device" and sc.preset != "reference":
        first = "; ".join(problems)
        estimate = retry_estimate_s(sc, result.wall_s)
        if point.defer_retry:
            retry = f"{DEFERRED} after, at {sc.preset}: {first}"
            row["_first"] = first
            problems = [f"at preset {sc.preset}: {first} (its retry is the corner's reference run)"]
        elif estimate > point.retry_budget_s:
            retry = (
                f"not run (about {estimate:.0f} s, over the retry budget of "
                f"{point.retry_budget_s:g} s) after, at {sc.preset}: {first}"
            )
            problems = [
                (
                    f"at preset {sc.preset}: {first} (no retry at reference: about {estimate:.0f} s, "
                    f"over the retry budget of {point.retry_budget_s:g} s)"
                )
            ]
        else:
            retry = f"run after, at {sc.preset}: {first}"
            strict = dataclasses.replace(sc, preset="reference")
            second, error, message = attempt(strict, point.retry_budget_s)
            if second is None:
                _fill_figures(row, result)
                row["retry"] = retry
                return done(
                    "failed",
                    f"at preset {sc.preset}: {first}; the retry at reference failed: {error}",
                    message,
                )
            result = second
            rungs += [*second.recovery_rungs, stress_verdict.RETRY_RUNG]
            left = validity.after_run(result)
            again = [] if left else stress_verdict.physics_problems(result)
            if again:
                problems = [f"at preset {sc.preset}: {first}; at reference too: {'; '.join(again)}"]
            else:
                problems = []
    _fill_figures(row, result)
    row.update(recovery_rungs="; ".join(rungs), retry=retry)
    over = [] if (left or problems) else stress_verdict.over_rating(result)
    row["out_of_rating"] = "; ".join(over)
    kind, reason = stress_verdict.verdict(
        left_validity=left, problems=problems, over=over, rungs=rungs
    )
    return done(kind, reason)


def _first_line(text: str) -> str:
    return text.strip().splitlines()[0] if text.strip() else ""


def _fill_figures(row: dict[str, Any], result: Any) -> None:
    """The figures of a finished run into its row."""
    sc = result.scene
    ch = result.channels[0]
    f = ch.final
    target = sc.target_voltage_V
    end = None
    wave = result.waveforms
    if wave is not None and wave.has(f"v(vc{ch.channel_id})"):
        stop = min(circuit.stop_time(sc, len(ch.cycles)), float(wave.time_s[-1]))
        end = float(np.interp(stop, wave.time_s, wave[f"v(vc{ch.channel_id})"]))
    audit = ch.audit
    runs = [a for a in result.attempts if not a.warm_up]
    row.update(
        preset_used="-" if sc.fidelity == "reduced" else sc.preset,
        v_c_peak_V=f.v_c_peak_V,
        charge_deficit=f.charge_deficit(target),
        discharge_residual=None if end is None else end / target,
        stroke_pp_m=ch.stroke_pp_m,
        energy_per_cycle_J=ch.energy_per_cycle_J,
        cell_energy_per_cycle_J=result.cell_energy_per_cycle_J,
        energy_error=None if audit is None else stress_verdict._ratio(lambda: audit.energy_error),
        charge_error=None if audit is None else stress_verdict._ratio(lambda: audit.charge_error),
        primary_peak_A=validity.primary_peak_A(result),
        cycle_change=runs[-1].max_change if runs else None,
        flags="; ".join(fl.check for fl in result.flags),
        ngspice_s=sum(a.stats.wall_s for a in result.attempts if a.fidelity != "reduced"),
        accepted_points=sum(a.stats.accepted_points or 0 for a in runs),
    )
