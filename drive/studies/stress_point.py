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

from drive.analysis import guards, validity
from drive.circuit import deck as circuit
from drive.engine import ngspice as engine
from drive.errors import DriveError, InputError
from drive.levels import ladder
from drive.scene import paths as scenepath
from drive.scene.model import Scene
from drive.simulation import MAX_RAW_BYTES, Simulation
from drive.studies import stress_plan, stress_verdict

REFERENCE_COST_FACTOR = 6.0
"""Wall time of a device-level run at ``reference`` over the same run at ``accurate`` [1]:
measured 3.2-5.6 on five stress corners (5.5 on paper-demo in the bench), rounded up."""

STRESS_COST_FACTOR = 5.0
"""Wall time of a device-level run at ``stress`` over the same run at ``accurate`` [1]:
measured 4.1 on the 1 MHz PWM, 0.1 us point with the energy audit (257 against 62 s, the
other core busy) and 4.6-5 on the quick bench's scenes; no step cap, so no floor from the
simulated span."""

REFERENCE_POINTS_PER_S = 45e3
"""Time points per second of a device-level run at ``reference`` [1/s] (measured 45-46 k on
two stress corners, one run per core), for :func:`retry_estimate_s`."""

REFERENCE_POINTS_PER_STEP = 2.0
"""Accepted time points per step cap of simulated time at ``reference`` [1]: paper-demo takes
1.09 M points for 0.58 M step caps (20 ns over 11.6 ms)."""

DEFERRED = "deferred to the corner's device/reference run"
"""The ``retry`` of a fidelity-block point that leaves it to its corner's reference run."""


def step_cap_points(scene: Scene, preset_name: str = "reference") -> float:
    """Time points a device-level run's step cap forces [1]: :data:`REFERENCE_POINTS_PER_STEP`
    per cap of simulated time (0 for a preset with no cap tied to the PWM period)."""
    preset = circuit.PRESETS[preset_name]
    if preset.max_step_per_pwm is None:
        return 0.0
    pwm = min(1.0 / c.charge.pwm_frequency_Hz for c in scene.active_channels)
    cap = pwm * preset.max_step_per_pwm
    steps = circuit.stop_time(scene, scene.duration.cycles) / cap
    return REFERENCE_POINTS_PER_STEP * steps


def retry_estimate_s(scene: Scene, first_wall_s: float) -> float:
    """Estimated wall time of a device-level point rerun at ``reference`` [s]: the larger of
    :data:`REFERENCE_COST_FACTOR` times its first run and the time points its step cap
    forces (:func:`step_cap_points`, at :data:`REFERENCE_POINTS_PER_S`)."""
    return max(
        REFERENCE_COST_FACTOR * first_wall_s,
        step_cap_points(scene) / REFERENCE_POINTS_PER_S,
    )


def retry_plan(
    scene: Scene, first_wall_s: float, point: stress_plan.StressPoint
) -> tuple[str, float]:
    """The preset a device-level point whose physics checks failed is rerun at, and its
    estimated wall time [s]: ``reference`` where :func:`retry_estimate_s` fits the point's
    ``retry_budget_s``; else ``stress`` (the undamped trapezoidal rule at reltol 1e-4 with no
    step cap: the energy audit's trapezoidal sums follow its integration, and it resolves
    the part-stress edges) where :data:`STRESS_COST_FACTOR` times the first run fits its
    ``stress_retry_budget_s``; else ("", the reference's estimate)."""
    reference = retry_estimate_s(scene, first_wall_s)
    if reference <= point.retry_budget_s:
        return "reference", reference
    stress = STRESS_COST_FACTOR * first_wall_s
    if scene.preset != "stress" and stress <= point.stress_retry_budget_s:
        return "stress", stress
    return "", reference


def over_budget(scene: Scene, budget_s: float) -> str:
    """Why a device-level point cannot finish within its budget, known before it runs (""
    when that is not known): the time points its preset's step cap forces, at the
    reference's measured speed (:data:`REFERENCE_POINTS_PER_S`), take longer than the budget.
    Only presets with a step cap tied to the PWM period have such a floor."""
    if scene.fidelity != "device":
        return ""
    points = step_cap_points(scene, scene.preset)
    estimate = points / REFERENCE_POINTS_PER_S
    if estimate <= budget_s:
        return ""
    cap = circuit.PRESETS[scene.preset].max_step_per_pwm
    assert cap is not None  # a preset without a cap forces no points
    span = circuit.stop_time(scene, scene.duration.cycles)
    return (
        f"about {estimate:.0f} s at preset {scene.preset}, over the point's budget of "
        f"{budget_s:g} s: its step cap (1/{1 / cap:.0f} of the PWM period) forces some "
        f"{points / 1e6:.3g} M time points over the {span:.4g} s simulated; run at preset "
        "stress or accurate, which have no such cap, or fewer cycles"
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
    unlike = ladder.outside_inputs(sc)
    if unlike:
        label = sc.fidelity if sc.fidelity == "reduced" else f"{sc.fidelity}/{sc.preset}"
        return done(
            "refused",
            f"outside the bench's envelope for {label}: the bench measured no level on "
            f"{unlike}; run device models (--fidelity device), the level validated there",
        )
    slow = over_budget(sc, point.budget_s)
    if slow:
        return done("refused", f"before the run: {slow}")

    max_raw = MAX_RAW_BYTES if point.max_raw_bytes is None else point.max_raw_bytes
    try:
        Simulation(sc, max_raw_bytes=max_raw).check_size(sc, sc.duration.cycles)
    except InputError as err:
        return done("refused", f"before the run: {_first_line(str(err))}", str(err))

    def attempt(scene: Scene, budget: float) -> tuple[Any, str, str]:
        try:
            return Simulation(scene, timeout_s=budget, max_raw_bytes=max_raw).run(), "", ""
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
        again_at, estimate = retry_plan(sc, result.wall_s, point)
        if point.defer_retry:
            retry = f"{DEFERRED} after, at {sc.preset}: {first}"
            row["_first"] = first
            problems = [f"at preset {sc.preset}: {first} (its retry is the corner's reference run)"]
        elif not again_at:
            why = (
                f"about {estimate:.0f} s, over the retry budget of {point.retry_budget_s:g} s, "
                f"and at stress about {STRESS_COST_FACTOR * result.wall_s:.0f} s, over its "
                f"{point.stress_retry_budget_s:g} s"
            )
            retry = f"not run ({why}) after, at {sc.preset}: {first}"
            problems = [f"at preset {sc.preset}: {first} (no retry at reference: {why})"]
        else:
            retry = f"run at {again_at} after, at {sc.preset}: {first}"
            strict = dataclasses.replace(sc, preset=again_at)  # type: ignore[arg-type]
            budget = (
                point.retry_budget_s if again_at == "reference" else point.stress_retry_budget_s
            )
            second, error, message = attempt(strict, budget)
            if second is None:
                _fill_figures(row, result)
                row["retry"] = retry
                return done(
                    "failed",
                    f"at preset {sc.preset}: {first}; the retry at {again_at} failed: {error}",
                    message,
                )
            result = second
            rung = (
                stress_verdict.RETRY_RUNG
                if again_at == "reference"
                else (stress_verdict.STRESS_RETRY_RUNG)
            )
            rungs += [*second.recovery_rungs, rung]
            left = validity.after_run(result)
            again = [] if left else stress_verdict.physics_problems(result)
            if again:
                problems = [
                    f"at preset {sc.preset}: {first}; at {again_at} too: {'; '.join(again)}"
                ]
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
        energy_error=None if audit is None else guards.fraction(lambda: audit.energy_error),
        charge_error=None if audit is None else guards.fraction(lambda: audit.charge_error),
        primary_peak_A=validity.primary_peak_A(result),
        cycle_change=runs[-1].max_change if runs else None,
        flags="; ".join(fl.check for fl in result.flags),
        ngspice_s=sum(a.stats.wall_s for a in result.attempts if a.fidelity != "reduced"),
        accepted_points=sum(a.stats.accepted_points or 0 for a in runs),
    )
