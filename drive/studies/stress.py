"""``drive-sim stress``: the whole envelope a user may ask for, a verdict at every point.

What runs (:func:`stress_plan.plan`; ``--quick`` runs a small grid that takes every verdict path):

* **sweeps**: each axis of :data:`stress_plan.AXES` alone, around the baseline (the paper's
  demonstration, channel 1), over the issue's range: DEA capacitance 0.1-20 nF, electrode
  resistance 1 kΩ-10 MΩ, parallel leakage none to 10 MΩ, cell EMF 2.8-4.3 V and internal
  resistance 0.1-20 Ω, PWM 20 kHz-1 MHz, on-time 0.1 µs up to past the transformer's
  saturation, actuation 1 Hz-1 kHz;
* **maps**: pairs of axes on a coarser grid (:data:`stress_plan.MAPS`), one heat map each;
* **saturation**: long on-times with the gate driven from a full cell and Q1 at its low
  threshold corner, where the transformer does saturate (at a 3.3 V gate Q1 holds the
  primary near 0.37 A whatever the on-time);
* **fidelity**: every fidelity level and preset on a few corners (:data:`stress_plan.CORNERS`), each
  compared with the device models at ``reference`` on the same corner.

How each point runs: from rest, for a fixed number of cycles (:func:`stress_plan.cycles_for`), so no
point needs the reduced model's tables (35 s of ngspice for each new set of parts, drive
and cell) except those of the ``averaged`` and ``reduced`` levels, which are built before
the points run (:func:`build_tables`). Device-level points ask for the part stress and the
energy audit (one active channel): the physics checks are the audit's energy balance and
charge conservation within 2 % (:data:`ENERGY_TOLERANCE`, :data:`CHARGE_TOLERANCE`) and
the guards of :mod:`drive.analysis.guards` (energy gained above drawn, negative DEA charge, ringing,
NaN). The other levels have the guards only (no device branches to audit).

Verdicts (:func:`verdict`): ``ok``; ``recovered`` (ngspice's recovery ladder was needed, or
the physics checks failed at the point's preset and passed on a retry at ``reference``:
:func:`retry_estimate_s`); ``out-of-rating`` (a trustworthy answer whose parts exceed their
ratings, named); ``refused`` (outside what the models are valid for: a scene the driver
cannot produce, or a limit of :mod:`drive.analysis.validity`, before or after the run); ``failed``
(ngspice's own message, the time budget, or the physics checks that did not pass).
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import dataclasses
import math
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from drive import provenance
from drive.analysis import validity
from drive.circuit import deck as circuit
from drive.engine import ngspice as engine
from drive.errors import DriveError, InputError
from drive.levels import tables
from drive.scene import paths as scenepath
from drive.scene.model import Scene
from drive.simulation import Simulation
from drive.studies import pool as workers
from drive.studies import stress_plan

Progress = Callable[[str], None]

# Settings of every point --------------------------------------------------------------------


REFERENCE_COST_FACTOR = 6.0
"""Wall time of a device-level run at ``reference`` over the same run at ``accurate`` [1]:
measured 3.2-5.6 on five stress corners (5.5 on paper-demo in the bench), rounded up."""

REFERENCE_POINTS_PER_S = 45e3
"""Time points per second of a device-level run at ``reference`` [1/s] (measured 45-46 k on
two stress corners, one run per core), for :func:`retry_estimate_s`."""

REFERENCE_POINTS_PER_STEP = 2.0
"""Accepted time points per step cap of simulated time at ``reference`` [1]: paper-demo takes
1.09 M points for 0.58 M step caps (20 ns over 11.6 ms)."""

ENERGY_TOLERANCE = 0.02
"""Energy balance of a device-level point: the cell's energy less every element's stored and
dissipated energy, over the last cycle, within 2 % of the cell's energy [1] (the issue's
figure; a 400 Hz scene closes to 0.8-1.2 % at ``accurate``)."""

CHARGE_TOLERANCE = 0.02
"""Charge conservation on the output node: charge in through D1 against C1, Q2 and the DEA,
within 2 % of the charge in [1] (the issue's figure; 1.8 % seen at ``accurate`` on a 400 Hz
scene, 0.34 % at ``reference``: tests/integration/test_flyback_physics.py)."""

AGREEMENT_TOLERANCE = 0.05
"""How far a level's V_C peak may sit from the device models' at ``reference`` on the same
corner, relative to the target [1] (11 V at 220 V). A gross check: it catches a level that is
wrong, not one that is a little off (``drive-sim bench`` measures that, within 0.2-2 %); it
is wider than one pulse's step of V_C on the smallest DEA (about 4 % at 0.1 nF), the
dither that regulation by pulse skipping puts on any run."""

TRUSTED = ("ok", "recovered", "out-of-rating")
"""Verdicts whose figures are a trustworthy answer (out-of-rating: the board is not)."""

VERDICTS = ("ok", "recovered", "out-of-rating", "refused", "failed")


# Axes, maps, corners ------------------------------------------------------------------------


# Points ---------------------------------------------------------------------------------------


# Verdicts -------------------------------------------------------------------------------------
SKIP_SPAN_PWM_PERIODS = 3
"""A stretch of the charge window with the output below the comparator's lower threshold and
no PWM pulse fired counts as skipped pulses when it lasts more than this many PWM periods [1]
(plus five sense lags): the latch enables Q1 within one sense lag of the sensed output
crossing the threshold, and the carrier fires once per period."""

SKIP_MARGIN_V = 0.5
"""How far below the lower threshold (target − hysteresis) the output must be for the
regulation to be certainly enabled [V]: clear of the comparator's 0.02 V step and of the
sense lag's smoothing of a pulse's sawtooth."""

PULSE_CURRENT_A = 0.01
"""Primary current that marks a fired pulse [A]: the shortest on-time of the grid, 0.1 µs,
raises it to about 40-55 mA at 2.8-3.7 V (V·t/L_p with 7 µH)."""


def skipped_pulses(result: Any) -> str:
    """Where the solver stepped over the PWM carrier ("" when it did not): in a charge
    window of a regulated channel, the output below the lower threshold for longer than
    :data:`SKIP_SPAN_PWM_PERIODS` PWM periods with no primary pulse. The circuit fires a
    pulse every period then; a time step longer than the carrier's period passes over them,
    so V_C sags where the driver would hold it (device and switch levels, whose decks have
    the carrier)."""
    sc = result.scene
    wave = result.waveforms
    if sc.fidelity not in ("device", "switch") or wave is None:
        return ""
    channel = sc.active_channels[0]
    if channel.charge.mode != "regulate":
        return ""
    k = channel.id
    if not (wave.has(f"v(out{k})") and wave.has(f"i(v.x{k}.vip)")):
        return ""
    timing = circuit.channel_timing(sc, channel)
    low = sc.target_voltage_V - channel.charge.hysteresis_V - SKIP_MARGIN_V
    longest = (0.0, 0.0, 0.0)  # duration, start, lowest V(out)
    for cycle in result.channels[0].cycles:
        w = wave.window(cycle.start_s, cycle.start_s + timing.charge_window_s)
        below = w[f"v(out{k})"] < low
        fired = w[f"i(v.x{k}.vip)"] > PULSE_CURRENT_A
        edges = np.flatnonzero(np.diff(np.concatenate(([0], below.astype(np.int8), [0]))))
        for a, b in zip(edges[::2], edges[1::2], strict=True):
            if fired[a:b].any():
                continue
            span = float(w.time_s[b - 1] - w.time_s[a])
            if span > longest[0]:
                longest = (span, float(w.time_s[a]), float(w[f"v(out{k})"][a:b].min()))
    allowed = SKIP_SPAN_PWM_PERIODS * timing.pwm_period_s + 5 * channel.charge.sense_delay_s
    span, at, lowest = longest
    if span <= allowed:
        return ""
    return (
        f"regulation: V(out) stayed below the comparator's lower threshold "
        f"({low + SKIP_MARGIN_V:g} V) for {span * 1e3:.3g} ms from t = {at * 1e3:.4g} ms, down "
        f"to {lowest:.1f} V, with no PWM pulse fired: the solver's time steps passed over the "
        f"carrier's pulses (allowed: {allowed * 1e6:.3g} us)"
    )


def physics_problems(result: Any) -> list[str]:
    """The physics checks a result fails, in words (empty when it passes): the guards'
    flags but ``not-periodic`` (no point seeks a steady state), pulses skipped by the solver
    (:func:`skipped_pulses`), and, where the level has the energy audit, the energy balance
    and the charge books."""
    problems = [f"{f.check}: {f.message}" for f in result.flags if f.check != "not-periodic"]
    skipped = skipped_pulses(result)
    if skipped:
        problems.append(skipped)
    ch = result.channels[0]
    if ch.audit is not None:
        energy = _ratio(lambda: ch.audit.energy_error)
        charge = _ratio(lambda: ch.audit.charge_error)
        if not abs(energy) <= ENERGY_TOLERANCE:
            problems.append(
                f"energy balance: {energy * 100:+.2f} % of the cell's energy is not accounted "
                f"for (limit {ENERGY_TOLERANCE * 100:g} %)"
            )
        if not abs(charge) <= CHARGE_TOLERANCE:
            problems.append(
                f"charge conservation: {charge * 100:+.2f} % of the charge through D1 is not "
                f"accounted for on the output node (limit {CHARGE_TOLERANCE * 100:g} %)"
            )
    return problems


def _ratio(get: Callable[[], float]) -> float:
    try:
        return float(get())
    except ZeroDivisionError:
        return math.nan


def over_rating(result: Any) -> list[str]:
    """The stress ratings a device-level result exceeds, each with its value and the rating's
    kind (empty elsewhere). The MCU's operating range is not one of them: past it the part is
    not stressed but out of its specified conditions, which every point with the MCU on a
    cell above 3.6 V is; ``drive-sim run`` and its verdict report it."""
    if result.scene.fidelity != "device":
        return []
    ch = result.channels[0]
    checks = [*ch.stress, *validity.power_checks(result)]
    return [
        f"{s.name} {s.value:.4g} {s.unit} ({s.kind} {s.limit:g} {s.unit})"
        for s in checks
        if not s.ok and s.kind != "operating range"
    ]


def verdict(
    *,
    refused: str = "",
    error: str = "",
    left_validity: str = "",
    problems: list[str] | None = None,
    over: list[str] | None = None,
    rungs: list[str] | None = None,
) -> tuple[str, str]:
    """A point's verdict and its reason, from what happened to it.

    In this order: ``refused`` before the run (``refused``: the scene's or a validity
    limit's reason); ``failed`` when the run raised (``error``); ``refused`` when the run
    left the models' validity (``left_validity``); ``failed`` when physics checks did not
    pass (``problems``); ``out-of-rating`` when parts exceed ratings (``over``), also when a
    retry was needed (the reason says so); ``recovered`` when a retry was needed (``rungs``);
    else ``ok``."""
    problems, over, rungs = problems or [], over or [], rungs or []
    if refused:
        return "refused", refused
    if error:
        return "failed", error
    if left_validity:
        return "refused", left_validity
    if problems:
        return "failed", "; ".join(problems)
    needed = f" (needed {', '.join(rungs)})" if rungs else ""
    if over:
        return "out-of-rating", "exceeds " + "; ".join(over) + needed
    if rungs:
        return "recovered", f"needed {', '.join(rungs)}"
    return "ok", ""


RETRY_RUNG = "preset reference"
"""How a physics retry is named among the recovery rungs."""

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


# Running a point --------------------------------------------------------------------------------
COLUMNS = [
    "point",
    "groups",
    "fidelity",
    "preset",
    "preset_used",
    "cycles",
    *stress_plan.AXES,
    *stress_plan.OTHER_COLUMNS,
    "v_c_peak_V",
    "charge_deficit",
    "discharge_residual",
    "stroke_pp_m",
    "energy_per_cycle_J",
    "cell_energy_per_cycle_J",
    "energy_error",
    "charge_error",
    "primary_peak_A",
    "cycle_change",
    "flags",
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
    problems = [] if left else physics_problems(result)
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
            rungs += [*second.recovery_rungs, RETRY_RUNG]
            left = validity.after_run(result)
            again = [] if left else physics_problems(result)
            if again:
                problems = [f"at preset {sc.preset}: {first}; at reference too: {'; '.join(again)}"]
            else:
                problems = []
    _fill_figures(row, result)
    row.update(recovery_rungs="; ".join(rungs), retry=retry)
    over = [] if (left or problems) else over_rating(result)
    row["out_of_rating"] = "; ".join(over)
    kind, reason = verdict(left_validity=left, problems=problems, over=over, rungs=rungs)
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
        energy_error=None if audit is None else _ratio(lambda: audit.energy_error),
        charge_error=None if audit is None else _ratio(lambda: audit.charge_error),
        primary_peak_A=validity.primary_peak_A(result),
        cycle_change=runs[-1].max_change if runs else None,
        flags="; ".join(fl.check for fl in result.flags),
        ngspice_s=sum(a.stats.wall_s for a in result.attempts if a.fidelity != "reduced"),
        accepted_points=sum(a.stats.accepted_points or 0 for a in runs),
    )


FIGURES = (
    "preset_used",
    "v_c_peak_V",
    "charge_deficit",
    "discharge_residual",
    "stroke_pp_m",
    "energy_per_cycle_J",
    "cell_energy_per_cycle_J",
    "energy_error",
    "charge_error",
    "primary_peak_A",
    "cycle_change",
    "flags",
    "out_of_rating",
    "ngspice_s",
    "accepted_points",
)
"""The columns a deferred retry takes from its corner's reference run."""


def resolve_corners(rows: list[dict[str, Any]]) -> None:
    """In place, on the fidelity block: settle each deferred retry (:attr:`stress_plan.StressPoint.defer_retry`)
    from its corner's device/reference row, then compare every row's V_C peak with the
    corner's most accurate trusted device-level row (``reference``, else ``accurate``, else
    ``fast``; columns ``vs_device_v_c_peak`` and ``compared_with``): a trusted row off by more
    than :data:`AGREEMENT_TOLERANCE` of the target is made ``failed`` with the reason."""
    references = {
        g: r
        for r in rows
        if r["fidelity"] == "device" and r["preset"] == "reference"
        for g in _groups(r)
        if g.startswith("fidelity:")
    }
    for r in rows:
        if "_first" not in r:
            continue
        first = r.pop("_first")
        ref = next((references[g] for g in _groups(r) if g in references), None)
        if ref is None or ref["verdict"] not in TRUSTED:
            shown = "none" if ref is None else f"{ref['verdict']}: {ref.get('reason') or ''}"
            r["reason"] = (
                f"at preset {r['preset']}: {first}; the corner's device/reference run: {shown}"
            )
            continue
        for column in FIGURES:
            r[column] = ref.get(column)
        rungs = [x for x in str(ref.get("recovery_rungs") or "").split("; ") if x]
        r["recovery_rungs"] = "; ".join([*rungs, RETRY_RUNG])
        r["retry"] = f"run after, at {r['preset']}: {first} (the corner's device/reference run)"
        over = [x for x in str(ref.get("out_of_rating") or "").split("; ") if x]
        r["verdict"], r["reason"] = verdict(over=over, rungs=[*rungs, RETRY_RUNG])
    compare_with_reference(rows)


def compare_with_reference(rows: list[dict[str, Any]]) -> None:
    """The comparison step of :func:`resolve_corners`."""
    best: dict[str, dict[str, Any]] = {}
    for preset in reversed(stress_plan.PRESETS):  # fast first, so reference wins where trusted
        for r in rows:
            if r["fidelity"] != "device" or r["preset"] != preset or r["verdict"] not in TRUSTED:
                continue
            for g in _groups(r):
                if g.startswith("fidelity:"):
                    best[g] = r
    target = _target_V()
    for r in rows:
        ref = next((best[g] for g in _groups(r) if g in best), None)
        if ref is None or r is ref or r.get("v_c_peak_V") is None:
            continue
        diff = (r["v_c_peak_V"] - ref["v_c_peak_V"]) / target
        name = f"device/{ref['preset']}"
        r["vs_device_v_c_peak"] = diff
        r["compared_with"] = name
        if r["verdict"] in TRUSTED and abs(diff) > AGREEMENT_TOLERANCE:
            r["verdict"] = "failed"
            r["reason"] = (
                f"disagrees with {name} on this corner: V_C peak {r['v_c_peak_V']:.1f} V "
                f"against {ref['v_c_peak_V']:.1f} V ({diff * 100:+.1f} % of the target; limit "
                f"{AGREEMENT_TOLERANCE * 100:g} %)"
            )


def _groups(row: dict[str, Any]) -> list[str]:
    return [g.strip() for g in str(row.get("groups") or "").split(";") if g.strip()]


def _target_V() -> float:
    return float(stress_plan.baseline_data()["target_voltage_V"])


# Tables and workers ---------------------------------------------------------------------------
def _characterise(point: stress_plan.StressPoint) -> tuple[float, bool]:
    """The reduced model's tables of a point's scene (worker process): cost [s], cached."""
    sc = stress_plan.scene_for(point)
    made = [tables.characterise(sc, ch) for ch in sc.active_channels]
    return sum(c.cost_s for c in made), all(c.cached for c in made)


def build_tables(
    points: list[stress_plan.StressPoint], jobs: int, progress: Progress
) -> dict[str, Any]:
    """Build the reduced model's tables of every ``averaged`` and ``reduced`` point before
    the points run (two workers building the same tables at once would both pay for them).
    Returns the count built, read from the cache, failed, and the ngspice time of those
    built [s]."""
    wanted: dict[str, stress_plan.StressPoint] = {}
    for p in points:
        if p.fidelity not in ("averaged", "reduced"):
            continue
        try:
            sc = stress_plan.scene_for(p)
        except InputError:
            continue
        if validity.before_run(sc):
            continue
        wanted.setdefault(tables.cache_name(sc, sc.active_channels[0]), p)
    out: dict[str, Any] = {"built": 0, "cached": 0, "failed": 0, "cost_s": 0.0}
    if not wanted:
        return out
    progress(f"stress: reduced-model tables for {len(wanted)} sets of parts and drive")
    with workers.process_pool(jobs) as pool:
        futures = {pool.submit(_characterise, p): p for p in wanted.values()}
        for fut in cf.as_completed(futures):
            p = futures[fut]
            try:
                cost, cached = fut.result()
            except Exception as err:  # noqa: BLE001 (its points then fail with the reason)
                out["failed"] += 1
                progress(f"  tables for {p.label}: failed ({_first_line(str(err))})")
                continue
            out["cached" if cached else "built"] += 1
            if not cached:
                out["cost_s"] += cost
            how = "from the cache" if cached else f"built in {cost:.1f} s"
            progress(f"  tables for {p.label}: {how}")
    return out


def cost_guess_s(point: stress_plan.StressPoint) -> float:
    """A rough wall time of a point, to run the longest first and to tell the time left [s].

    Fitted by eye to device-level runs at ``accurate`` from rest (8-10 s for the baseline's
    one cycle, 41 s at 20 nF, 79 s at 1 MHz, 13-24 s at 1-10 Hz): the cost follows the
    pulses fired and the PWM rate far more than the simulated time."""
    try:
        sc = stress_plan.scene_for(point)
    except InputError:
        return 0.0
    if validity.before_run(sc):
        return 0.0
    ch = sc.active_channels[0]
    simulated = circuit.stop_time(sc, sc.duration.cycles)
    base = 10.0 * max(0.1, simulated / stress_plan.MIN_SIMULATED_S) ** 0.2
    base *= (ch.charge.pwm_frequency_Hz / 250e3) ** 1.2
    base *= max(0.2, sc.load.capacitance_F / 1.69e-9) ** 0.5
    factor = {"reference": REFERENCE_COST_FACTOR, "fast": 0.5}.get(sc.preset, 1.0)
    level = {"device": 1.0, "switch": 0.8, "averaged": 0.02, "reduced": 0.01}[sc.fidelity]
    return min(base * factor * level, point.budget_s) + 0.3


def execute(
    points: list[stress_plan.StressPoint], jobs: int, progress: Progress
) -> list[dict[str, Any]]:
    """Run the points, ``jobs`` worker processes at once, the longest first; rows in stress_plan.plan
    order. A worker that dies takes its point down as ``failed`` with the reason."""
    guesses = [cost_guess_s(p) for p in points]
    rows: list[dict[str, Any] | None] = [None] * len(points)
    left_guess = sum(guesses)
    done_guess = done_wall = 0.0
    start = time.perf_counter()
    with contextlib.closing(workers.longest_first(run_point, points, jobs, guesses)) as done:
        for n, (i, row, err) in enumerate(done, 1):
            p = points[i]
            if row is None:  # a crashed worker: that point's verdict
                row = {
                    "point": p.label,
                    "groups": "; ".join(p.groups),
                    "fidelity": p.fidelity,
                    "preset": p.preset,
                    **inputs_of(p),
                    "verdict": "failed",
                    "reason": f"the worker process died: {type(err).__name__}: {err}",
                    "message": repr(err),
                }
            rows[i] = row
            elapsed = time.perf_counter() - start
            done_guess += guesses[i]
            left_guess -= guesses[i]
            done_wall += float(row.get("wall_s") or 0.0)
            rate = n / elapsed * 60.0 if elapsed > 0 else 0.0
            # the guesses scaled by how far off they were on the points done
            scale = done_wall / done_guess if done_guess > 0 else 1.0
            left = max(0.0, left_guess) * scale / jobs
            wall = row.get("wall_s")
            took = f" in {wall:.1f} s" if isinstance(wall, float) else ""
            reason = (
                f": {_first_line(str(row.get('reason') or ''))[:140]}" if row.get("reason") else ""
            )
            progress(
                f"[{n}/{len(points)}, {rate:.1f} points/min, {elapsed / 60:.1f} min, about "
                f"{left / 60:.0f} min left] {p.label} {p.fidelity}/{p.preset}: "
                f"{row['verdict']}{took}{reason}"
            )
    return [r for r in rows if r is not None]


@dataclass
class StressStudy:
    """A finished grid: its rows and how it ran."""

    rows: list[dict[str, Any]]
    quick: bool
    jobs: int
    wall_s: float
    tables: dict[str, Any] = field(default_factory=dict)
    info: dict[str, str] = field(default_factory=dict)

    @property
    def counts(self) -> dict[str, int]:
        """Points per verdict, every verdict listed."""
        c = Counter(r["verdict"] for r in self.rows)
        return {v: c.get(v, 0) for v in VERDICTS}


def run_study(*, quick: bool, jobs: int, progress: Progress) -> StressStudy:
    """The whole study: stress_plan.plan, tables, points and comparison (its report:
    :func:`drive.report.stress.write`)."""
    engine.ngspice_version()  # a missing ngspice fails here, not at every point
    points = stress_plan.plan(quick)
    progress(f"stress: {len(points)} points, {jobs} at once{' (quick grid)' if quick else ''}")
    start = time.perf_counter()
    tables = build_tables(points, jobs, progress)
    rows = execute(points, jobs, progress)
    resolve_corners(rows)
    info = provenance.machine("drive", "spice")  # uncommitted changes count there only
    return StressStudy(rows, quick, jobs, time.perf_counter() - start, tables, info)
