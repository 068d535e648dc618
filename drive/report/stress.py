"""The README of ``drive-sim stress``, and :func:`write`, which writes the study's folder.

:func:`write` puts results.csv (:mod:`drive.report.stress_rows`), the heat maps
(:mod:`drive.report.stress_figures`) and README.md into the study's folder in one atomic swap
(:func:`drive.io.atomic_directory`): an interrupted or failed write leaves the previous
folder whole. The README is written from the rows alone: the verdict counts, every failed
and refused point with its reason, the recovery rungs used, the parts out of rating, the
envelope in which the results are trustworthy, the fidelity block and the validity limits.
"""

from __future__ import annotations

import math
from collections import Counter
from pathlib import Path
from typing import TYPE_CHECKING, Any

from drive import io as dio
from drive.analysis import validity
from drive.analysis.guards import CHARGE_TOLERANCE, ENERGY_TOLERANCE
from drive.report import stress_figures
from drive.report.stress_rows import _axis_text, failure_kind, results_csv, trusted_envelope
from drive.studies.stress_plan import (
    AXES,
    MAPS,
    MIN_SIMULATED_S,
    POINT_BUDGET_S,
    RETRY_BUDGET_S,
    SLOW_BUDGET_S,
    STRESS_RETRY_BUDGET_S,
)
from drive.studies.stress_point import REFERENCE_COST_FACTOR, STRESS_COST_FACTOR
from drive.studies.stress_verdict import (
    AGREEMENT_TOLERANCE,
    RETRY_RUNG,
    RETRY_RUNGS,
    STRESS_RETRY_RUNG,
    TRUSTED,
    VERDICTS,
    _groups,
)

if TYPE_CHECKING:
    from drive.studies.stress import StressStudy


def write(out: Path, study: StressStudy) -> None:
    """Write a study's folder atomically (the previous one stays whole on any error)."""

    rows = study.rows
    with dio.atomic_directory(out) as tmp:
        dio.write_text_atomic(tmp / "results.csv", results_csv(rows))
        for x, y in MAPS:
            if any(f"map:{x}×{y}" in _groups(r) for r in rows):
                dio.write_bytes_atomic(
                    tmp / f"map-{x}-{y}.png", stress_figures.heat_map_png(rows, x, y)
                )
        if any(g.startswith("sweep:") for r in rows for g in _groups(r)):
            dio.write_bytes_atomic(tmp / "sweeps.png", stress_figures.sweeps_png(rows))
        dio.write_text_atomic(tmp / "README.md", readme_text(study))


# README ---------------------------------------------------------------------------------------------
EXPLANATIONS = {
    "time budget": (
        "ngspice was still running when the point's wall-time budget ran out, and was ended "
        "cleanly (its message is in results.csv). The input is valid; the answer costs more "
        "than the grid affords it. The `reference` preset caps the step at 1/200 of the PWM "
        "period (20 ns at 250 kHz), so its cost grows with the simulated time: one 1 s cycle "
        "(1 Hz) is some 50 M time points. Rerun such a point alone with "
        "`drive-sim run --time-budget`."
    ),
    "skipped pulses": (
        "in a charge window, the output sat below the comparator's lower threshold for many "
        "PWM periods with no pulse fired, where the circuit fires one every period: ngspice's "
        "time step grew past the carrier's period and passed over its pulses, so V_C sags "
        "where the driver would hold it. The step grows to the print step, 1/500 of the "
        "actuation period (2 ms at 1 Hz against a 4 us carrier); measured apart at 1 Hz: with "
        "the print step at 20 us the regulation fires 96 pulses in the hold, holds V_C at "
        "219.1-219.3 V instead of letting it sag to 214.3 V, and the charge books close "
        "to 0.8 %. The energy and charge audits of these points fail too."
    ),
    "energy balance": (
        "the cell's energy and what the elements store and dissipate (the audit of "
        "`drive.analysis.metrics.energy_audit`) differ by more than 2 % over the last cycle: the saved "
        "time points do not resolve the switching well enough for the books to close, so the "
        "waveform is uncertain by about as much. A retry at preset `reference` ran where it "
        "fitted its budget; the point is failed where it did not, or did not close them either."
    ),
    "charge conservation": (
        "the charge through D1 and what C1, Q2 and the DEA take on the output node differ by "
        "more than 2 % over the last cycle: the D1 current pulses are not resolved well enough "
        "for their integral to match the capacitors' charge. A retry at preset `reference` ran "
        "where it fitted its budget."
    ),
    "disagrees with the device models": (
        "the level converged and passed its own checks, but its V_C peak is more than 5 % of the "
        "target away from the most accurate trusted device-level run on the same corner: a "
        "wrong answer the lower levels' guards cannot see."
    ),
    "ngspice": "ngspice stopped with the message shown (its own words).",
    "internal": "drive-sim raised the error shown: a bug to fix.",
    "worker": "the worker process running the point died (e.g. out of memory).",
}
"""What each kind of failure means, for the README."""


def _fmt(value: Any, spec: str = ".4g", scale: float = 1.0) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return ""
    return format(float(value) * scale, spec)


def readme_text(study: StressStudy) -> str:
    """README.md of the study folder: counts, explanations, rungs, envelope, limits."""
    rows = study.rows
    info = study.info
    counts = study.counts
    command = "drive-sim stress" + (" --quick" if study.quick else "")
    lines = [
        "# drive-sim stress: a verdict at every corner of the envelope",
        "",
        (
            f"Written by `{command}` at commit {info.get('commit', '?')} (drive-sim "
            f"{info.get('tool_version', '?')}), {info.get('date', '?')}, on {info.get('cpu', '?')}, "
            f"{info.get('cores', '?')} cores, ngspice {info.get('ngspice', '?')}, Python "
            f"{info.get('python', '?')}: {len(rows)} points, {study.jobs} at once, "
            f"{study.wall_s / 60:.1f} min in all."
        ),
        "",
        "## Verdicts",
        "",
        "| verdict | points | meaning |",
        "|---|---|---|",
    ]
    meaning = {
        "ok": "converged; physics checks pass; parts within their ratings",
        "recovered": "needed a retry (which one: below); then as ok",
        "out-of-rating": "a trustworthy answer whose parts exceed their ratings (named)",
        "refused": (
            "outside what the models are valid for (found before or after the run), or not "
            "run: a lower level outside the bench's envelope, or a run its step cap alone "
            "puts over its time budget (the reason: below)"
        ),
        "failed": "no trustworthy answer (ngspice's message, the time budget or the check that failed)",
    }
    for v in VERDICTS:
        lines.append(f"| {v} | {counts[v]} | {meaning[v]} |")
    lines += ["", _groups_table(rows), ""]
    lines += _summary(rows)
    lines += [
        "## How the points run",
        "",
        (
            "Baseline: the paper's demonstration (`paper-demo`, channel 1: 1.69 nF behind "
            "0.41 MΩ, 3.7 V cell behind 2.5 Ω, 250 kHz PWM with 0.8 µs on-time, 86 Hz, 220 V "
            "target, the MCU on the cell driving the gates). Every point starts from rest "
            f"and runs a fixed number of cycles: one, and at least {MIN_SIMULATED_S * 1e3:.1f} ms "
            "of simulated time (12 cycles at 1 kHz). No periodic steady state is sought, so no "
            "point needs the reduced model's tables but the `averaged` and `reduced` ones; the "
            "figures are the last cycle's, and `cycle_change` in results.csv says how far that "
            "cycle is from periodic. `discharge_residual` is V_C at the end of the run over the "
            "target."
        ),
        "",
        (
            "Physics checks. Device models (`device`): part stress and the energy audit are on; "
            f"the audit's energy balance must close within {ENERGY_TOLERANCE * 100:g} % and its "
            f"charge conservation within {CHARGE_TOLERANCE * 100:g} % over the last cycle, the "
            "guards must pass (energy gained by the DEA at most what the flyback drew, no negative "
            "DEA charge, no numerical ringing, no NaN), and no PWM pulse may be skipped by the "
            "solver (the output below the comparator's lower threshold for more than three PWM "
            "periods with no pulse: `drive.analysis.guards.skipped_pulses`). The `switch` level has the "
            "guards and the skipped-pulse check, the `averaged` and `reduced` levels the guards "
            "only (no device branches to audit, no carrier); in the fidelity block each level's "
            "V_C peak is also compared with the most accurate trusted device-level run on the "
            f"same corner (within {AGREEMENT_TOLERANCE * 100:g} % of the target). Part "
            "ratings are checked at the device level only (the switch level reads the drain "
            "spike and D1's current low; the others have no switching)."
        ),
        "",
        (
            "Time budgets: each ngspice run of a point has "
            f"{POINT_BUDGET_S:g} s (a sweep point below 1 Hz {SLOW_BUDGET_S:g} s). A "
            "device-level point whose physics checks fail at `accurate` or `fast` is rerun at "
            "`reference` when that is estimated to fit in "
            f"{RETRY_BUDGET_S:g} s ({REFERENCE_COST_FACTOR:g} × its first run, or the time points "
            "the reference's step cap forces, whichever is more), else at `stress` (the "
            "undamped trapezoidal rule at reltol 1e-4, no step cap: the audit's trapezoidal "
            "sums follow its integration) when that is estimated to fit in "
            f"{STRESS_RETRY_BUDGET_S:g} s ({STRESS_COST_FACTOR:g} × its first run); if the rerun "
            "passes, the point is `recovered` by the rung `preset reference` or `preset stress` "
            "and its figures are the rerun's. In the fidelity block the retry is the corner's "
            "own device/reference point (the same deck), so it is not run twice."
        ),
        "",
    ]
    if study.tables:
        t = study.tables
        lines += [
            (
                f"Reduced-model tables for the `averaged` and `reduced` points: {t.get('built', 0)} "
                f"built ({t.get('cost_s', 0.0):.0f} s of ngspice), {t.get('cached', 0)} read from "
                f"the cache, {t.get('failed', 0)} failed."
            ),
            "",
        ]
    lines += _rungs_section(rows)
    lines += _failed_section(rows)
    lines += _refused_section(rows)
    lines += _rating_section(rows)
    lines += _envelope_section(rows)
    lines += _fidelity_section(rows)
    lines += _limits_section()
    lines += [
        "## Files",
        "",
        (
            "- `results.csv`: one row per point; the columns are described in `drive/studies/stress_point.py` "
            "(`COLUMNS`), SI units, the verdict and its reason in the last columns."
        ),
        (
            "- `map-<x>-<y>.png`: a heat map per pair of parameters, the verdict as colour and the "
            "V_C peak written in each cell."
        ),
    ]
    if any(g.startswith("sweep:") for r in rows for g in _groups(r)):
        lines.append("- `sweeps.png`: the one-at-a-time sweeps, one row per axis.")
    lines += [
        "",
        f"Rerun: `{command}` (`--jobs N`, `--out DIR`).",
        "",
    ]
    return "\n".join(lines)


def _summary(rows: list[dict[str, Any]]) -> list[str]:
    """The closing note, first: counts, rungs, and where the results are trustworthy."""
    counts = Counter(r["verdict"] for r in rows)
    rungs: Counter[str] = Counter(
        x.strip() for r in rows for x in str(r.get("recovery_rungs") or "").split(";") if x.strip()
    )
    ladder = {k: v for k, v in rungs.items() if k not in RETRY_RUNGS}
    ladder_text = (
        "the convergence ladder was needed by no run"
        if not ladder
        else "the convergence ladder's rungs: "
        + ", ".join(f"`{k}` {v}x" for k, v in ladder.items())
    )
    env = trusted_envelope(rows)
    ranges = []
    for key, e in env.items():
        axis = AXES[key]
        if not e.trusted:
            ranges.append(f"{axis.label}: not at the baseline")
            continue
        text = f"{axis.label} {_axis_text(axis, e.low)}-{_axis_text(axis, e.high)} {axis.unit}"
        if e.outside:
            text += f" (not {', '.join(o.split(':')[0] for o in e.outside)})"
        ranges.append(text)
    lines = [
        "## Summary",
        "",
        (
            f"{len(rows)} points: "
            + ", ".join(f"{counts.get(v, 0)} {v}" for v in VERDICTS)
            + f". Recovery: {ladder_text}; the retry at preset `reference` recovered "
            f"{rungs.get(RETRY_RUNG, 0)} point(s), the one at `stress` "
            f"{rungs.get(STRESS_RETRY_RUNG, 0)}."
        ),
    ]
    if ranges:
        lines += [
            "",
            (
                "Trustworthy, one axis at a time from the baseline with device models (at "
                "`accurate`, or at `reference` where the retry was needed): "
                + "; ".join(ranges)
                + ". Pairs of axes, lower levels and the reasons: below."
            ),
        ]
    return [*lines, ""]


def _groups_table(rows: list[dict[str, Any]]) -> str:
    kinds: dict[str, Counter[str]] = {}
    for r in rows:
        for g in _groups(r) or ["(none)"]:
            kind = g.split(":", 1)[0]
            kinds.setdefault(kind, Counter())[r["verdict"]] += 1
    head = "| group | " + " | ".join(VERDICTS) + " |"
    lines = [head, "|---|" + "---|" * len(VERDICTS)]
    for kind, c in kinds.items():
        lines.append(f"| {kind} | " + " | ".join(str(c.get(v, 0)) for v in VERDICTS) + " |")
    return "Per group (a point shared by a sweep and a map counts in both):\n\n" + "\n".join(lines)


def _rungs_section(rows: list[dict[str, Any]]) -> list[str]:
    used: Counter[str] = Counter()
    for r in rows:
        for rung in str(r.get("recovery_rungs") or "").split(";"):
            if rung.strip():
                used[rung.strip()] += 1
    lines = ["## Recovery: rungs used and how often", ""]
    ladder = {k: v for k, v in used.items() if k not in RETRY_RUNGS}
    if ladder:
        lines.append("ngspice's convergence ladder (`drive/engine/recovery.py`) was needed:")
        lines.append("")
        lines += [f"- `{k}`: {v} run(s)" for k, v in sorted(ladder.items())]
    else:
        lines.append(
            "ngspice's convergence ladder (`drive/engine/recovery.py`) was needed by no point: every "
            "deck converged as built (Gear integration, the presets' method)."
        )
    lines.append("")
    considered = [r for r in rows if r.get("retry")]
    ran = [r for r in considered if str(r["retry"]).startswith("run")]
    passed = used.get(RETRY_RUNG, 0) + used.get(STRESS_RETRY_RUNG, 0)
    lines.append(
        f"The physics retry (rung `{RETRY_RUNG}`, or `{STRESS_RETRY_RUNG}` where the "
        f"reference's would not fit its budget) was considered for {len(considered)} "
        f"point(s), ran on {len(ran)} (the others' estimate was over its budget) and passed "
        f"on {passed}:"
    )
    lines.append("")
    for r in considered:
        lines.append(
            f"- {r['point']} ({r['fidelity']}/{r['preset']}): {r['verdict']}; retry {r['retry']}"
        )
    lines.append("")
    return lines


def _failed_section(rows: list[dict[str, Any]]) -> list[str]:
    failed = [r for r in rows if r["verdict"] == "failed"]
    lines = ["## Failed points, each explained", ""]
    if not failed:
        return lines + ["None.", ""]
    by_kind: dict[str, list[dict[str, Any]]] = {}
    for r in failed:
        by_kind.setdefault(failure_kind(str(r.get("reason") or "")), []).append(r)
    for kind, mine in by_kind.items():
        lines.append(f"**{kind}** ({len(mine)}): {EXPLANATIONS[kind]}")
        lines.append("")
        for r in mine:
            text = str(r.get("reason") or "").replace("\n", " ")
            lines.append(f"- {r['point']} ({r['fidelity']}/{r['preset']}, {r['groups']}): {text}")
        lines.append("")
    return lines


def _refused_section(rows: list[dict[str, Any]]) -> list[str]:
    refused = [r for r in rows if r["verdict"] == "refused"]
    lines = ["## Refused points", ""]
    if not refused:
        return lines + ["None.", ""]
    for r in refused:
        lines.append(f"- {r['point']} ({r['fidelity']}/{r['preset']}): {r['reason']}")
    return [*lines, ""]


def _rating_section(rows: list[dict[str, Any]]) -> list[str]:
    over: Counter[str] = Counter()
    for r in rows:
        if r["verdict"] != "out-of-rating":
            continue
        for item in str(r.get("out_of_rating") or "").split(";"):
            name = item.strip().split(" (limit")[0].rsplit(" ", 2)[0]
            if name:
                over[name] += 1
    lines = ["## Out of rating: which parts, how often", ""]
    if not over:
        return lines + ["No point.", ""]
    lines += ["| rating exceeded | points |", "|---|---|"]
    lines += [f"| {k} | {v} |" for k, v in over.most_common()]
    lines += ["", "Each point's values are in `out_of_rating` in results.csv."]
    if over.get("D1 reverse current (avalanche)"):
        lines += [
            "",
            (
                "D1 out of rating is the paper's design, not a corner: during Q1's on-time D1 "
                "blocks V(out) plus n × V(bus), 220 V + 10 × 3.7 V at the target, and the leakage "
                "ring on top takes it to the model's 300 V breakdown (the 2004 family's VRRM), "
                "where it conducts in avalanche. Every point whose output reaches the target "
                "does so; `drive-sim run paper-demo` reports the same."
            ),
        ]
    return [*lines, ""]


def _envelope_section(rows: list[dict[str, Any]]) -> list[str]:
    env = trusted_envelope(rows)
    lines = ["## Where the results are trustworthy", ""]
    if not env:
        return [*lines, "This grid has no one-at-a-time sweeps (the full grid has).", ""]
    lines += [
        (
            "One axis at a time from the baseline (device models at `accurate`, or `reference` "
            "where the retry was needed), the unbroken range of trustworthy verdicts "
            f"({', '.join(TRUSTED)}) that holds the baseline:"
        ),
        "",
        "| axis | trustworthy from | to | outside it |",
        "|---|---|---|---|",
    ]
    for key, e in env.items():
        axis = AXES[key]
        if not e.trusted:
            lines.append(
                f"| {axis.label} [{axis.unit}] | (baseline not trusted) | | {'; '.join(e.outside)} |"
            )
            continue
        lines.append(
            f"| {axis.label} [{axis.unit}] | {_axis_text(axis, e.low)} | "
            f"{_axis_text(axis, e.high)} | {'; '.join(e.outside) or '-'} |"
        )
    lines += ["", "On the maps (pairs of axes at once), the untrusted cells:", ""]
    for x, y in MAPS:
        group = f"map:{x}×{y}"
        mine = [r for r in rows if group in _groups(r)]
        if not mine:
            continue
        bad = [r for r in mine if r["verdict"] not in TRUSTED]
        shown = "; ".join(
            f"{_axis_text(AXES[x], r.get(x))} {AXES[x].unit} × {_axis_text(AXES[y], r.get(y))} "
            f"{AXES[y].unit}: {r['verdict']}"
            for r in bad
        )
        lines.append(
            f"- {AXES[x].label} × {AXES[y].label}: {len(mine) - len(bad)} of {len(mine)} trusted"
            + (f"; {shown}" if bad else "")
        )
    return [*lines, ""]


def _fidelity_section(rows: list[dict[str, Any]]) -> list[str]:
    corners: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        for g in _groups(r):
            if g.startswith("fidelity:"):
                corners.setdefault(g.split(":", 1)[1], []).append(r)
    if not corners:
        return []
    lines = [
        "## Fidelity levels and presets on the corners",
        "",
        (
            "V_C peak of the last cycle, and its distance from the most accurate trusted "
            "device-level run on the same corner (`reference`, else `accurate`, else `fast`; in % "
            "of the target); energy per cycle from the rail; wall time."
        ),
        "",
        (
            "| corner | level/preset | verdict | V_C peak [V] | vs device [% of target] | "
            "compared with | energy/cycle [uJ] | wall [s] |"
        ),
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, mine in corners.items():
        for r in mine:
            lines.append(
                f"| {name} | {r['fidelity']}/{r['preset']} | {r['verdict']} | "
                f"{_fmt(r.get('v_c_peak_V'), '.1f')} | "
                f"{_fmt(r.get('vs_device_v_c_peak'), '+.2f', 100)} | {r.get('compared_with') or ''} | "
                f"{_fmt(r.get('energy_per_cycle_J'), '.3g', 1e6)} | {_fmt(r.get('wall_s'), '.1f')} |"
            )
    lines.append("")
    lines += _agreement_lines(corners)
    return [*lines, ""]


def _agreement_lines(corners: dict[str, list[dict[str, Any]]]) -> list[str]:
    """Per level and preset: on how many corners it agreed with the device models, where it
    did not, and the corners with no trusted device-level run to compare with."""
    unverified = [
        name for name, mine in corners.items() if not any(r.get("compared_with") for r in mine)
    ]
    per: dict[str, list[str]] = {}
    for name, mine in corners.items():
        if name in unverified:
            continue
        for r in mine:
            if r["fidelity"] == "device":
                continue
            label = f"{r['fidelity']}/{r['preset']}"
            agrees = r.get("vs_device_v_c_peak") is not None and r["verdict"] in TRUSTED
            per.setdefault(label, []).append("" if agrees else name)
    lines = []
    for label, marks in per.items():
        bad = [m for m in marks if m]
        where = f"; not on: {', '.join(bad)}" if bad else ""
        lines.append(f"- {label}: agrees on {len(marks) - len(bad)} of {len(marks)} corners{where}")
    if unverified:
        lines.append(
            f"- no trusted device-level run to compare with on: {', '.join(unverified)} (the "
            "lower levels' figures there are unverified)"
        )
    return lines


def _limits_section() -> list[str]:
    lines = [
        "## Validity limits applied (`drive/analysis/validity.py`)",
        "",
        "| limit | value | applies to | checked | source | uncertainty |",
        "|---|---|---|---|---|---|",
    ]
    for lim in validity.limits_table():
        lines.append(
            f"| {lim.name} | {lim.value:.4g} {lim.unit} | {lim.applies_to} | {lim.checked} | "
            f"{lim.source} | {lim.uncertainty} |"
        )
    lines += [
        "",
        (
            "Besides these, the scene's own validation refuses what the driver cannot produce "
            "(an on-time at or past the PWM period, windows longer than the cycle), naming the "
            "field. Mean-power ratings checked beside the peak stresses: "
            + "; ".join(
                f"{p.rating.name} ≤ {p.rating.limit:g} {p.rating.unit} ({p.rating.source})"
                for p in validity.POWER_RATINGS
            )
            + f"; {validity.T1_RMS.name} ≤ {validity.T1_RMS.limit:g} {validity.T1_RMS.unit} "
            f"({validity.T1_RMS.source})."
        ),
        "",
    ]
    return lines
