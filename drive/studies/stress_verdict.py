"""The verdicts of ``drive-sim stress``: the physics checks a result must pass, the ratings it
may exceed, and the rules that turn what happened to a point into its verdict and reason.

The checks of one result are the guards' flags, the pulses the solver skipped
and the energy audit's books within :data:`~drive.analysis.guards.ENERGY_TOLERANCE` and
:data:`~drive.analysis.guards.CHARGE_TOLERANCE` (:func:`physics_problems`); the ratings are those a device-level result
exceeds (:func:`over_rating`); :func:`verdict` orders them. Across the fidelity block,
:func:`resolve_corners` settles the retries left to each corner's device/reference run and
fails a level whose V_C peak is more than :data:`AGREEMENT_TOLERANCE` from the corner's
device models. All are pure functions of results and rows that run nothing, so the unit
tests judge hand-made results with them.
"""

from __future__ import annotations

from typing import Any

from drive.analysis import guards, validity
from drive.studies import stress_plan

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
def physics_problems(result: Any) -> list[str]:
    """The physics checks a result fails, in words (empty when it passes): the guards'
    flags but ``not-periodic`` (no point seeks a steady state) and ``outside-envelope`` (the
    stress study runs lower levels off the bench's scenes on purpose), with the pulses skipped
    by the solver and the energy audit's books (:func:`drive.analysis.guards.skipped_pulses`,
    :func:`drive.analysis.guards.books`) judged here from the result itself, so a hand-made
    result is judged as a run's."""
    unchecked = ("not-periodic", "outside-envelope")  # a duration and a warning, not physics
    judged_here = ("skipped-pulses", "books")
    problems = [
        f"{f.check}: {f.message}"
        for f in result.flags
        if f.check not in unchecked and f.check not in judged_here
    ]
    problems += guards.skipped_pulses(result)
    ch = result.channels[0]
    if ch.audit is not None:
        problems += guards.books(ch.audit)
    return problems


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
