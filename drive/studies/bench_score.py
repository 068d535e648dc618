"""The scoring of ``drive-sim bench``: each run's errors against its scene's reference, the
rungs (worst error and speed of each level and preset), the targets table and the
convergence checks, all from the rows of the runs (:mod:`drive.studies.bench`) and free
of ngspice, so the arithmetic is testable on hand-made rows.

A scene's reference is the mean of its reference runs (:data:`drive.studies.bench_plan.ENSEMBLE`),
and half their range is the reference's dither: the spread pulse-skipping regulation puts
on any one run, which the convergence verdicts are read against.
"""

from __future__ import annotations

import json
import math
from typing import Any

from drive.levels import ladder
from drive.studies.bench_plan import ENSEMBLE, TWIN_GROUP

BUDGETS: dict[str, dict[str, float]] = {
    "accurate": {
        "err_charge_deficit_pp": 0.2,
        "err_v_c_peak_rel": 3e-3,
        "err_stroke_floored": 5e-3,
    },
    "stress": {
        "err_charge_deficit_pp": 0.2,
        "err_v_c_peak_rel": 3e-3,
        "err_stroke_floored": 5e-3,
    },
    "fastest ngspice": {
        "err_charge_deficit_pp": 1.0,
        "err_v_c_peak_rel": 1e-2,
        "err_stroke_floored": 2e-2,
    },
    "reduced": {
        "err_charge_deficit_pp": 1.0,
        "err_v_c_peak_rel": 2e-2,
        "err_stroke_floored": 2e-2,
    },
}
"""Error budgets of the targets table (deficit in pp, the others relative)."""

SPEED_TARGETS = {
    "accurate": ("naive", 5.0),
    "stress": ("naive", 1.0),
    "fastest ngspice": ("accurate", 20.0),
    "reduced": ("accurate", 500.0),
}
"""Speed targets: (what the wall time is compared with, the least ratio). ``stress`` pays for
its peaks: it is to be no slower than ngspice's defaults run by hand."""

STROKE_FULL_SCALE_FRACTION = 0.01
"""Floor of the stroke a stroke error is taken relative to, as a fraction of the scene's
full scale [1]: ``err_stroke_floored`` is |stroke − reference| / max(reference, 1 % of the
stroke the reference drive gives the same DEA (the ideal 220 V, 86 Hz square wave of the
paper's bench supply, :func:`drive.dea.dynamics.reference_stroke`: 490 µm at the paper's
DEA). "Of reading or of full scale, whichever is larger", as instruments are specified:
where the onboard driver stalls the actuator (the 3.0 V cell's scene: V_C stuck near
125 V, a residual ripple of 0.11 µm, 0.02 % of full scale, most of it the cycle's own slow
drift), a relative error of that ripple says nothing a user can act on, and it is scored
against 4.9 µm instead. ``err_stroke_rel`` (no floor) and ``err_stroke_um`` are reported
beside it; for every stroke above 1 % of full scale all three agree."""

ERROR_COLUMNS = ("err_charge_deficit_pp", "err_v_c_peak_rel", "err_stroke_floored")
"""The scored errors: budgets, verdicts, the ladder and the Pareto plot use these."""

STRESS_COLUMNS = (
    "err_energy_per_cycle_rel",
    "err_primary_peak_rel",
    "err_d1_reverse_peak_rel",
    "err_q1_vds_peak_rel",
)
"""The errors of the energy per cycle and the part-stress peaks against the reference
(relative): the cell's energy into the flyback per cycle, Q1's (the primary's) peak current,
D1's peak reverse voltage and Q1's peak drain voltage, which the stress lines judge against
the 2N7002K's 800 mA pulsed drain current and 60 V, and the CMSD2004S's 300 V VRRM. Only
the ngspice levels with device or switch models have the nodes; the table levels' cells
stay empty and are not scored."""

STRESS_LEVELS = ("device", "switch")
"""The levels whose runs carry the stress lines in the bench: the others have no drain or
diode node to read them from."""

STRESS_BUDGETS: dict[str, dict[str, float]] = {
    target: dict(ladder.STRESS_BUDGETS) for target in ("stress", "accurate")
}
"""Budgets of :data:`STRESS_COLUMNS` in the targets table, by target (relative): 2 % on
energy, 3 % on peak currents and voltages: the preset a stress answer runs at (``stress``)
and ``accurate``, whose verdict says whether it could serve instead."""

STRESS_METRICS = {
    "err_energy_per_cycle_rel": "energy_per_cycle_J",
    "err_primary_peak_rel": "primary_peak_A",
    "err_d1_reverse_peak_rel": "d1_reverse_peak_V",
    "err_q1_vds_peak_rel": "q1_vds_peak_V",
}
"""The row figure each stress error compares."""


def find_row(rows: list[dict[str, Any]], **match: str) -> dict[str, Any] | None:
    for row in rows:
        if all(row.get(k) == v for k, v in match.items()) and not row.get("error"):
            return row
    return None


REFERENCE_METRICS = (
    "charge_deficit_pp",
    "v_c_peak_V",
    "stroke_um",
    "reference_stroke_um",
    *STRESS_METRICS.values(),
)


def _members(rows: list[dict[str, Any]], scene: str) -> list[dict[str, Any]]:
    """The reference runs of a scene that succeeded."""
    found = (
        find_row(rows, group="grid", scene=scene, fidelity="device", preset=p) for p in ENSEMBLE
    )
    return [r for r in found if r is not None]


def reference_values(rows: list[dict[str, Any]], scene: str) -> dict[str, float] | None:
    """A scene's reference: the mean of each metric over its reference runs (the warm start
    as it is and nudged by ±1 mV, :data:`ENSEMBLE`), with ``members`` their count; None
    when none ran."""
    members = _members(rows, scene)
    if not members:
        return None
    out: dict[str, float] = {"members": float(len(members))}
    for key in REFERENCE_METRICS:
        values = [r[key] for r in members if r.get(key) is not None]
        if len(values) == len(members):
            out[key] = sum(values) / len(values)
    return out


def _errors(row: dict[str, Any], ref: dict[str, float]) -> dict[str, float]:
    """The error columns of a row against reference values (a dict with the metrics)."""
    out = {
        "err_charge_deficit_pp": abs(row["charge_deficit_pp"] - ref["charge_deficit_pp"]),
        "err_v_c_peak_rel": abs(row["v_c_peak_V"] / ref["v_c_peak_V"] - 1.0),
    }
    if row.get("stroke_um") is not None and ref.get("stroke_um"):
        diff = abs(row["stroke_um"] - ref["stroke_um"])
        out["err_stroke_um"] = diff
        out["err_stroke_rel"] = diff / abs(ref["stroke_um"])
        full = ref.get("reference_stroke_um") or 0.0
        floor = STROKE_FULL_SCALE_FRACTION * abs(full)
        out["err_stroke_floored"] = diff / max(abs(ref["stroke_um"]), floor)
    for col, metric in STRESS_METRICS.items():
        if row.get(metric) is not None and ref.get(metric):
            out[col] = abs(row[metric] / ref[metric] - 1.0)
    return out


def dither(rows: list[dict[str, Any]], scene: str) -> dict[str, float] | None:
    """Half the range of the error columns over a scene's reference runs: how far one run
    of the reference may sit from the ensemble's mean by the regulation's pulse skipping
    alone; None with fewer than two members."""
    ref = reference_values(rows, scene)
    members = _members(rows, scene)
    if ref is None or len(members) < 2 or not all(k in ref for k in REFERENCE_METRICS[:2]):
        return None
    half = {
        k: ref[k] + (max(r[k] for r in members) - min(r[k] for r in members)) / 2
        for k in REFERENCE_METRICS
        if k in ref
    }
    return _errors(half, ref)


def fill_errors(rows: list[dict[str, Any]]) -> None:
    """Errors against each scene's reference (the ensemble's mean), and the speed ratios,
    in place."""
    refs = {r["scene"]: reference_values(rows, r["scene"]) for r in rows if r["group"] == "grid"}
    for row in rows:
        if row["group"] != "grid" or row.get("error"):
            continue
        match = {"group": "grid", "scene": row["scene"], "fidelity": "device"}
        ref = refs.get(row["scene"])
        acc = find_row(rows, **match, preset="accurate")
        naive = find_row(rows, **match, preset="naive")
        if ref is not None and "v_c_peak_V" in ref:
            row.update(_errors(row, ref))
        if acc is not None and row.get("wall_s"):
            row["speedup_vs_accurate"] = acc["wall_s"] / row["wall_s"]
        if naive is not None and row.get("wall_s"):
            row["speedup_vs_naive"] = naive["wall_s"] / row["wall_s"]


def rungs(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Worst error and median speed-up of each (fidelity, preset) over the grid's scenes."""
    out = []
    keys = sorted({(r["fidelity"], r["preset"]) for r in rows if r["group"] == "grid"})
    scenes = {r["scene"] for r in rows if r["group"] == "grid"}
    for fidelity, preset in keys:
        if preset in ("reference/2", "naive", *ENSEMBLE):
            continue
        mine = [
            r
            for r in rows
            if r["group"] == "grid" and r["fidelity"] == fidelity and r["preset"] == preset
        ]
        ok = [r for r in mine if not r.get("error")]
        errors = {}
        for col in ERROR_COLUMNS:
            values = [r.get(col) for r in ok]
            errors[col] = (
                max(v for v in values if v is not None)
                if ok and all(v is not None for v in values) and len(ok) == len(scenes)
                else math.inf
            )
        speed = sorted(r["speedup_vs_accurate"] for r in ok if r.get("speedup_vs_accurate"))
        stress: dict[str, float | None] = {}
        for col in STRESS_COLUMNS:
            values = [r.get(col) for r in ok]
            if fidelity not in STRESS_LEVELS:
                stress[col] = None  # a level without the nodes: not scored
            elif ok and all(v is not None for v in values) and len(ok) == len(scenes):
                stress[col] = max(v for v in values if v is not None)
            else:
                stress[col] = math.inf
        out.append(
            {
                "fidelity": fidelity,
                "preset": preset,
                "errors": errors,
                "stress_errors": stress,
                "speedup_vs_accurate": speed[len(speed) // 2] if speed else 0.0,
                "min_speedup_vs_accurate": speed[0] if speed else 0.0,
                "scenes": len(ok),
                "failed": len(mine) - len(ok),
            }
        )
    return out


def targets(rows: list[dict[str, Any]], rung_list: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The issue's targets table against what this bench measured."""
    ngspice = [r for r in rung_list if r["fidelity"] != "reduced" and r["scenes"]]
    fastest = max(ngspice, key=lambda r: r["speedup_vs_accurate"], default=None)
    chosen = {
        "stress": next(
            (r for r in rung_list if (r["fidelity"], r["preset"]) == ("device", "stress")), None
        ),
        "accurate": next(
            (r for r in rung_list if (r["fidelity"], r["preset"]) == ("device", "accurate")), None
        ),
        "fastest ngspice": fastest,
        "reduced": next((r for r in rung_list if r["fidelity"] == "reduced"), None),
    }
    out = []
    for name, rung in chosen.items():
        if rung is None:
            continue
        versus, least = SPEED_TARGETS[name]
        mine = [
            r
            for r in rows
            if r["group"] == "grid"
            and (r["fidelity"], r["preset"]) == (rung["fidelity"], rung["preset"])
            and not r.get("error")
        ]
        col = "speedup_vs_naive" if versus == "naive" else "speedup_vs_accurate"
        speeds = [r[col] for r in mine if r.get(col)]
        worst_speed = min(speeds) if speeds else 0.0
        budget = BUDGETS[name]
        err_ok = {c: rung["errors"][c] <= budget[c] for c in ERROR_COLUMNS}
        stress_budget = STRESS_BUDGETS.get(name, {})
        stress = rung.get("stress_errors", {})
        for c, limit in stress_budget.items():
            value = stress.get(c)
            err_ok[c] = value is not None and value <= limit
        out.append(
            {
                "target": name,
                "rung": f"{rung['fidelity']}/{rung['preset']}",
                "errors": rung["errors"],
                "budget": budget,
                "stress_errors": {c: stress.get(c) for c in stress_budget},
                "stress_budget": stress_budget,
                "errors_ok": err_ok,
                "speed_versus": versus,
                "speed_least": least,
                "speed_worst": worst_speed,
                "speed_median": sorted(speeds)[len(speeds) // 2] if speeds else 0.0,
                "speed_ok": worst_speed >= least,
            }
        )
    return out


def convergence(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The halved reference against the reference from the same warm start, per scene,
    against a tenth of the accurate budgets (the issue's convergence criterion), and against
    the reference's dither (:func:`dither`).

    ``verdict`` is ``yes`` when every change is within a tenth of the budget, ``within
    dither`` when each is within the larger of that and the full range of the reference's
    three runs (twice the dither: halving the step moves the result no more than a 1 mV
    change of the start does, so the step's error is below what the regulation lets any
    run resolve), else ``NO``."""
    out = []
    for row in rows:
        if row["group"] != "grid" or row["preset"] != "reference/2" or row.get("error"):
            continue
        same = find_row(rows, group="grid", scene=row["scene"], preset="reference")
        if same is None:
            continue
        tenth = {c: BUDGETS["accurate"][c] / 10 for c in ERROR_COLUMNS}
        changes = _errors(row, same)
        values = {c: changes.get(c) for c in ERROR_COLUMNS}
        spread = dither(rows, row["scene"]) or {}
        floor = {c: spread.get(c) for c in ERROR_COLUMNS}
        ok = all(v is not None and v <= tenth[c] for c, v in values.items())
        loose = all(
            v is not None and v <= max(tenth[c], 2.0 * (floor[c] or 0.0)) for c, v in values.items()
        )
        out.append(
            {
                "scene": row["scene"],
                "values": values,
                "limits": tenth,
                "floor": floor,
                "ok": ok,
                "verdict": "yes" if ok else "within dither" if loose else "NO",
            }
        )
    return out


def twin_convergence(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The halved reference against the reference on each scene's open-loop twin (same
    start, same cycle), against a tenth of the accurate budgets: the issue's convergence
    criterion where no comparator decides a pulse. ``ok`` None when a run failed."""
    out = []
    for row in rows:
        if row["group"] != TWIN_GROUP or row["preset"] != "reference":
            continue
        half = next(
            (
                r
                for r in rows
                if r["group"] == TWIN_GROUP
                and r["scene"] == row["scene"]
                and r["preset"] == "reference/2"
            ),
            None,
        )
        tenth = {c: BUDGETS["accurate"][c] / 10 for c in ERROR_COLUMNS}
        entry: dict[str, Any] = {
            "scene": row["scene"],
            "variant": row.get("variant", ""),
            "limits": tenth,
            "reference": row,
            "halved": half,
            "values": dict.fromkeys(ERROR_COLUMNS),
            "ok": None,
        }
        if half is not None and not row.get("error") and not half.get("error"):
            changes = _errors(half, row)
            entry["values"] = {c: changes.get(c) for c in ERROR_COLUMNS}
            entry["ok"] = all(v is not None and v <= tenth[c] for c, v in entry["values"].items())
        out.append(entry)
    return out


SPLIT_BUDGET = "accurate"
"""The budgets (:data:`BUDGETS`, :data:`STRESS_BUDGETS`) the split solution's figures are
held to against the monolithic deck's: it stands in for that deck at the same preset."""


def channel_split(rows: list[dict[str, Any]]) -> dict[str, Any] | None:
    """The channels group scored: per channel, the split run's errors against the monolithic
    deck's (the grid's error columns, :func:`_errors`), each against the ``accurate``
    budgets; and the time points, ngspice's time and the largest raw file of each run over
    those of the first channel alone. None when the group did not run whole."""
    group = [r for r in rows if r["group"] == "channels" and not r.get("error")]
    by = {r["variant"]: r for r in group}
    alone, mono, split = (by.get(v) for v in ("channel 1 alone", "monolithic", "split"))
    if alone is None or mono is None or split is None:
        return None
    budget = {**BUDGETS[SPLIT_BUDGET], **STRESS_BUDGETS[SPLIT_BUDGET]}
    channels = []
    for m, s in zip(json.loads(mono["per_channel"]), json.loads(split["per_channel"]), strict=True):
        errors = _errors(s, m)
        channels.append(
            {
                "channel": m["channel"],
                "errors": errors,
                "within": {c: errors.get(c, math.inf) <= limit for c, limit in budget.items()},
            }
        )

    def cost(r: dict[str, Any]) -> dict[str, float]:
        return {
            k: (r[k] / alone[k]) if alone.get(k) else math.nan
            for k in ("accepted_points", "ngspice_s", "raw_bytes")
        }

    return {
        "scene": mono["scene"],
        "budget": budget,
        "channels": channels,
        "cost_monolithic": cost(mono),
        "cost_split": cost(split),
        "raw_bytes": {"monolithic": mono["raw_bytes"], "split": split["raw_bytes"]},
    }
