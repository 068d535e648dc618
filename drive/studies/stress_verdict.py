"""The verdicts of ``drive-sim stress``: the physics checks a result must pass, the ratings it
may exceed, and the rules that turn what happened to a point into its verdict and reason.

The checks of one result are the guards' flags, the pulses the solver skipped
(:func:`skipped_pulses`), and the energy audit's books within :data:`ENERGY_TOLERANCE` and
:data:`CHARGE_TOLERANCE` (:func:`physics_problems`); the ratings are those a device-level result
exceeds (:func:`over_rating`); :func:`verdict` orders them. Across the fidelity block,
:func:`resolve_corners` settles the retries left to each corner's device/reference run and
fails a level whose V_C peak is more than :data:`AGREEMENT_TOLERANCE` from the corner's
device models. All are pure functions of results and rows that run nothing, so the unit
tests judge hand-made results with them.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from drive.analysis import validity
from drive.circuit import deck as circuit
from drive.studies import stress_plan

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


# One result ----------------------------------------------------------------------------------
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
    flags but ``not-periodic`` (no point seeks a steady state) and ``outside-envelope`` (the
    stress study runs lower levels off the bench's scenes on purpose), pulses skipped by the solver
    (:func:`skipped_pulses`), and, where the level has the energy audit, the energy balance
    and the charge books."""
    unchecked = ("not-periodic", "outside-envelope")  # a duration and a warning, not physics
    problems = [f"{f.check}: {f.message}" for f in result.flags if f.check not in unchecked]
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
"""How a physics retry at ``reference`` is named among the recovery rungs."""

STRESS_RETRY_RUNG = "preset stress"
"""How a physics retry at ``stress`` is named among the recovery rungs: the retry taken where
the reference's would not fit its budget (:func:`drive.studies.stress_point.retry_plan`)."""

RETRY_RUNGS = (RETRY_RUNG, STRESS_RETRY_RUNG)
"""The physics retries' rungs, as distinct from the convergence ladder's."""


# The fidelity block's corners ----------------------------------------------------------------
POINT_FIGURES = (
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
)
"""The figures of a point's run, as its row in results.csv holds them (SI units, deficit and
residual as fractions of the target)."""

FIGURES = (
    "preset_used",
    *POINT_FIGURES,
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
