"""The benchmark's report (``reports/bench/``): ``results.csv``, ``pareto.png``, ``README.md``
(what ran, the targets, the ladder, the convergence and the scaling tables) and
``ladder.json`` (what ``--fidelity auto`` weighs), from a finished
:class:`drive.studies.bench.BenchRun`."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from drive import io as dio
from drive.circuit import deck as circuit
from drive.errors import DriveError, InputError
from drive.report import plots
from drive.studies.bench import COLUMNS, BenchRun
from drive.studies.bench_plan import NUDGE_V, TWIN_CYCLES
from drive.studies.bench_score import (
    ERROR_COLUMNS,
    STRESS_COLUMNS,
    STROKE_FULL_SCALE_FRACTION,
    channel_split,
    find_row,
)


def results_csv(rows: list[dict[str, Any]]) -> str:
    """``results.csv``: one row per run, SI units except where the name says."""
    return dio.csv_text(rows, COLUMNS)


def _first_runs(rows: list[dict[str, Any]]) -> str:
    """The sentence on the reduced model's first runs (``first_run_s``) against accurate."""
    pairs = []
    for r in rows:
        if r["group"] != "grid" or r["fidelity"] != "reduced" or not r.get("first_run_s"):
            continue
        acc = find_row(rows, group="grid", scene=r["scene"], fidelity="device", preset="accurate")
        if acc is not None and acc.get("wall_s"):
            pairs.append((acc["wall_s"] / r["first_run_s"], r["scene"], r["first_run_s"]))
    if not pairs:
        return "The reduced model's runs were timed alone (no first run recorded)."
    worst = min(pairs)
    middle = sorted(pairs)[len(pairs) // 2]
    return (
        "The reduced model's times are each scene's second run in its worker process: the "
        "first also loads the scene's tables, builds its matrices and the DEA's static "
        "table, which a sweep or a what-if study pays once per scene and process (as every "
        "run here leaves out the imports). That first run (`first_run_s`) is "
        f"{worst[0]:.0f}x faster than `accurate` at worst ({worst[1]}, "
        f"{worst[2] * 1e3:.1f} ms), median {middle[0]:.0f}x."
    )


def ladder_json(rung_list: list[dict[str, Any]], info: dict[str, str], quick: bool) -> str:
    """``ladder.json``: what ``--fidelity auto`` weighs."""
    return (
        json.dumps(
            {
                "source": "drive-sim bench" + (" --quick" if quick else ""),
                "machine": info,
                "rungs": [
                    {
                        **r,
                        "errors": {k: _json_float(v) for k, v in r["errors"].items()},
                        "stress_errors": {
                            k: None if v is None else _json_float(v)
                            for k, v in r.get("stress_errors", {}).items()
                        },
                    }
                    for r in rung_list
                ],
            },
            indent=2,
        )
        + "\n"
    )


STRESS_HEADS = (
    "energy per cycle [%]",
    "Q1 peak current [%]",
    "D1 peak reverse voltage [%]",
    "Q1 peak drain voltage [%]",
)
"""Column heads of :data:`drive.studies.bench_score.STRESS_COLUMNS`, in order."""


def _stress_targets(target_rows: list[dict[str, Any]]) -> list[str]:
    """The targets' stress and energy errors against their budgets (targets with none)."""
    with_budget = [t for t in target_rows if t.get("stress_budget")]
    if not with_budget:
        return []
    lines = [
        "",
        ("Stress and energy, worst scene, against the reference (the verdict above counts them):"),
        "",
        "| target | rung | " + " | ".join(STRESS_HEADS) + " |",
        "|---|---|" + "---|" * len(STRESS_HEADS),
    ]
    for t in with_budget:
        cells = []
        for c in STRESS_COLUMNS:
            value, limit = t["stress_errors"].get(c), t["stress_budget"][c]
            shown = "not measured" if value is None else _pct(value, 100.0, ".2f")
            cells.append(f"{shown} (≤ {limit * 100:g})")
        lines.append(f"| {t['target']} | {t['rung']} | " + " | ".join(cells) + " |")
    return lines


def _stress_rungs(rung_list: list[dict[str, Any]]) -> list[str]:
    """Every rung's worst stress and energy errors ("" for levels without the nodes)."""
    scored = [r for r in rung_list if r.get("stress_errors")]
    if not scored:
        return []
    lines = [
        "",
        (
            "Stress and energy errors of each rung (worst scene; empty: the level has no "
            "drain or diode node, so it gives no stress figure):"
        ),
        "",
        "| fidelity | preset | " + " | ".join(STRESS_HEADS) + " |",
        "|---|---|" + "---|" * len(STRESS_HEADS),
    ]
    for r in sorted(scored, key=lambda r: -r["speedup_vs_accurate"]):
        e = r["stress_errors"]
        cells = ["" if e.get(c) is None else _pct(e[c], 100.0, ".2f") for c in STRESS_COLUMNS]
        lines.append(f"| {r['fidelity']} | {r['preset']} | " + " | ".join(cells) + " |")
    return lines


def _json_float(v: float) -> float | str:
    return "inf" if math.isinf(v) else v


def _pct(v: float | None, scale: float = 100.0, fmt: str = ".3f") -> str:
    if v is None or (isinstance(v, float) and math.isinf(v)):
        return "n/a"
    return f"{v * scale:{fmt}}"


def _change_cells(values: dict[str, Any], limits: dict[str, float]) -> str:
    """The deficit, V_C peak and stroke cells of a convergence table: each change beside its
    limit (a tenth of the accurate budget), joined by the table's separators."""
    return " | ".join(
        f"{_pct(values[c], scale, '.4f')} (≤ {limits[c] * scale:g})"
        for c, scale in zip(ERROR_COLUMNS, (1.0, 100.0, 100.0), strict=True)
    )


def readme_text(
    rows: list[dict[str, Any]],
    rung_list: list[dict[str, Any]],
    target_rows: list[dict[str, Any]],
    conv: list[dict[str, Any]],
    info: dict[str, str],
    quick: bool,
    jobs: int,
    twins: list[dict[str, Any]] | None = None,
) -> str:
    """``README.md`` of the bench folder: what ran, where, and what the figures mean."""
    twins = twins or []
    scenes = sorted({r["scene"] for r in rows if r["group"] == "grid"})
    lines = [
        "# drive-sim bench: run time against error",
        "",
        (
            f"Written by `drive-sim bench{' --quick' if quick else ''}` at commit {info['commit']} "
            f"(drive-sim {info['tool_version']}), {info['date']}."
        ),
        (
            f"Machine: {info['cpu']}, {info['cores']} cores, {info['os']}, Python {info['python']}, "
            f"ngspice {info['ngspice']}. {jobs} runs at once, each in its own process; the whole "
            f"bench took {info.get('bench_wall_s', '?')} s. Times are wall-clock seconds of one run "
            "of `drive-sim run` as a user would start it (warm start, steady-state loop and analysis "
            "included, plot writing excluded); ratios are taken within this one bench run."
        ),
        "",
        (
            "Errors are against each scene's reference: the mean of three runs of the device "
            "models at preset `reference` (the warm start's V_C as it is and "
            f"±{NUDGE_V * 1e3:g} mV: regulation by pulse skipping makes one run a sample of a "
            "spread, shown below as the dither). Charge deficit absolute in percentage points "
            "of the target, V_C peak relative; stroke relative to the reference stroke or "
            f"{STROKE_FULL_SCALE_FRACTION:.0%} of the full scale (the stroke of the reference "
            "drive, an ideal 220 V square wave), whichever is larger (`err_stroke_floored`; "
            "the strictly "
            "relative `err_stroke_rel` and the absolute `err_stroke_um` are in results.csv: "
            "they differ only on a stalled actuator). The reduced model's one-time "
            "characterisation (ngspice runs of the device models, cached on disk) is in "
            "`calibration_s`, not in its `wall_s`."
        ),
        "",
        f"Scenes: {', '.join(scenes)}.",
        "",
        "## Targets",
        "",
        (
            "| target | rung | charge deficit [pp] | V_C peak [%] | stroke [%] | speed (worst scene) "
            "| verdict |"
        ),
        "|---|---|---|---|---|---|---|",
    ]
    for t in target_rows:
        e, b = t["errors"], t["budget"]
        cells = [
            f"{_pct(e['err_charge_deficit_pp'], 1.0)} (≤ {b['err_charge_deficit_pp']:g})",
            f"{_pct(e['err_v_c_peak_rel'])} (≤ {b['err_v_c_peak_rel'] * 100:g})",
            f"{_pct(e['err_stroke_floored'])} (≤ {b['err_stroke_floored'] * 100:g})",
            (
                f"{t['speed_worst']:.1f}x vs {t['speed_versus']} (≥ {t['speed_least']:g}x; "
                f"median {t['speed_median']:.1f}x)"
            ),
        ]
        missed = [c for c, ok in t["errors_ok"].items() if not ok]
        if not t["speed_ok"]:
            missed.append("speed")
        verdict = "met" if not missed else "MISSED: " + ", ".join(missed)
        lines.append(f"| {t['target']} | {t['rung']} | " + " | ".join(cells) + f" | {verdict} |")
    lines += _stress_targets(target_rows)
    lines += ["", _first_runs(rows)]
    lines += [
        "",
        "## Every rung (worst error over the scenes, median speed-up against device/accurate)",
        "",
        (
            "| fidelity | preset | charge deficit [pp] | V_C peak [%] | stroke [%] | speed-up | "
            "scenes | failed |"
        ),
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in sorted(rung_list, key=lambda r: -r["speedup_vs_accurate"]):
        e = r["errors"]
        lines.append(
            f"| {r['fidelity']} | {r['preset']} | {_pct(e['err_charge_deficit_pp'], 1.0)} | "
            f"{_pct(e['err_v_c_peak_rel'])} | {_pct(e['err_stroke_floored'])} | "
            f"{r['speedup_vs_accurate']:.1f}x | {r['scenes']} | {r['failed']} |"
        )
    lines += _stress_rungs(rung_list)
    ref_preset = circuit.PRESETS["reference"]
    lines += [
        "",
        "## Has the reference converged?",
        "",
        (
            f"The reference is the device models at preset `reference` ({ref_preset.method}"
            f"{'' if ref_preset.xmu is None else f' xmu {ref_preset.xmu:g}'}, reltol "
            f"{ref_preset.reltol:g}, a step cap of 1/{1 / (ref_preset.max_step_per_pwm or 1):g} "
            "of the PWM period). The criterion: halving its step cap and tolerances moves the "
            "charge deficit, V_C peak and stroke by less than a tenth of the `accurate` budgets. "
            "On a regulated scene no run can show that: whether a pulse fires near the "
            "threshold turns on microvolts, so a 1 mV change of the start moves the metrics "
            "by the dither below, as halving does. The check is therefore made on each "
            "scene's **open-loop twin**: the same parts, load, drive and PWM, but each cycle's "
            "charge a burst of N pulses back to back (N the fewest whose burst brings V_C to "
            "the regulated scene's V_C peak in the reduced model, so the twin delivers the "
            "regulation's charge by the reduced model's count; the device models' bursts "
            "deliver less, so the twins peak lower, as the table shows), no comparator; "
            f"{TWIN_CYCLES} cycle from the twin's periodic state (reduced model), the "
            "reference and the halved reference from the same state. A scene whose "
            "regulation cuts no pulse is its own twin: its regulated runs are the check."
        ),
        "",
        (
            "| scene | twin | V_C peak [V] | charge deficit [pp] | V_C peak [%] | stroke [%] "
            "| wall_s (reference, halved) | converged |"
        ),
        "|---|---|---|---|---|---|---|---|",
    ]
    for t in twins:
        v, lim = t["values"], t["limits"]
        ref_row, half = t["reference"], t["halved"] or {}
        verdict = "failed" if t["ok"] is None else "yes" if t["ok"] else "NO"
        walls = ", ".join(
            f"{r['wall_s']:.0f}" if r.get("wall_s") is not None else "-" for r in (ref_row, half)
        )
        peak = ref_row.get("v_c_peak_V")
        lines.append(
            f"| {t['scene']} | {t['variant']} | {'' if peak is None else f'{peak:.2f}'} | "
            f"{_change_cells(v, lim)} | {walls} | {verdict} |"
        )
    twinned = {t["scene"] for t in twins}
    own = [c for c in conv if c["scene"] not in twinned]
    why = (
        "none in `--quick` (its regulated runs below)"
        if quick
        else "none: the regulation cuts no pulse (its regulated runs below)"
    )
    for c in own:
        lines.append(f"| {c['scene']} | {why} | | | | | | {'yes' if c['ok'] else 'NO'} |")
    strict = [bool(t["ok"]) for t in twins] + [bool(c["ok"]) for c in own]
    scenes_run = {r["scene"] for r in rows if r["group"] == "grid"}
    unchecked = sorted(scenes_run - twinned - {c["scene"] for c in own})
    lines += [
        "",
        (
            f"Converged on every scene: **{'yes' if strict and all(strict) and not unchecked else 'NO'}** "
            f"({sum(strict)} of {len(scenes_run)} scenes"
            + (
                f"; not checked, a reference run failed: {', '.join(unchecked)}"
                if unchecked
                else ""
            )
            + ")."
        ),
        "",
        "The regulated scenes themselves:",
        "",
        (
            "How far the reference moves when its step cap and tolerances are halved "
            "(`reference/2` against `reference`, the same warm start), against a tenth of the "
            "`accurate` budgets; beside it, the reference's dither: half the range of its three "
            f"runs whose warm starts differ by ±{NUDGE_V * 1e3:g} mV in V_C, the spread "
            "that pulse-skipping regulation (a pulse fires or it does not) puts on any one "
            "run, which no step or tolerance can go below. `within dither`: halving moved "
            "the result no more than the full range of those three runs (twice the dither)."
        ),
        "",
        (
            "| scene | charge deficit [pp] | V_C peak [%] | stroke [%] | converged | "
            "dither of deficit / V_C peak / stroke |"
        ),
        "|---|---|---|---|---|---|",
    ]
    for c in conv:
        v, lim, fl = c["values"], c["limits"], c["floor"]
        lines.append(
            f"| {c['scene']} | {_change_cells(v, lim)} | {c['verdict']} | "
            f"{_pct(fl['err_charge_deficit_pp'], 1.0, '.4f')} pp / "
            f"{_pct(fl['err_v_c_peak_rel'], 100, '.4f')} % / "
            f"{_pct(fl['err_stroke_floored'], 100, '.4f')} % |"
        )
    lines += ["", "## Grid, per scene", ""]
    lines += _row_table(
        [r for r in rows if r["group"] == "grid"],
        [
            "scene",
            "fidelity",
            "preset",
            "wall_s",
            "cycles",
            "accepted_points",
            "raw_bytes",
            "v_c_peak_V",
            "charge_deficit_pp",
            "stroke_um",
            *ERROR_COLUMNS,
            "err_stroke_rel",
            *STRESS_COLUMNS,
            "speedup_vs_accurate",
        ],
    )
    lines += [
        "",
        "## Skips: each one undone, on the first scene, device models at `accurate`",
        "",
    ]
    lines += _row_table(
        [r for r in rows if r["group"] == "skip"],
        ["variant", "wall_s", "cycles", "accepted_points", "raw_bytes", "v_c_peak_V"],
    )
    lines += [
        "",
        (
            "Parallel runs are separate processes (ngspice in batch mode, one subprocess per "
            f"run, never threads in one ngspice): the bench runs its cases in {jobs} worker "
            "processes, and the last two rows time the same runs one after another and two "
            "at once."
        ),
        "",
        "## Scaling (device models at `accurate`, warm start, a fixed count of cycles)",
        "",
    ]
    lines += _row_table(
        [r for r in rows if r["group"] == "scaling"],
        ["scene", "variant", "wall_s", "cycles", "accepted_points", "raw_bytes"],
    )
    lines += _channels_section(rows)
    failed = [r for r in rows if r.get("error")]
    if failed:
        lines += ["", "## Runs that failed", ""]
        for r in failed:
            lines.append(
                f"- {r['group']} {r['scene']} {r['fidelity']}/{r['preset']} "
                f"{r.get('variant', '')}: {r['error']}"
            )
    lines += [
        "",
        "## Files",
        "",
        (
            "- `results.csv`: one row per run (columns as in the tables; `group` is grid, skip, "
            "scaling or convergence (the open-loop twins); empty cells are figures that do not apply)."
        ),
        "- `pareto.png`: wall time against each error, one mark per grid run.",
        (
            "- `ladder.json`: the worst error and median speed-up of each rung, what "
            "`--fidelity auto` weighs (copied to `drive/data/ladder.json` from a full run)."
        ),
        "",
        (
            "Rerun: `drive-sim bench` (full, about "
            f"{info.get('bench_wall_s', '?')} s here) or `drive-sim bench --quick`."
        ),
        "",
    ]
    return "\n".join(lines)


SPLIT_HEADS = {
    "err_charge_deficit_pp": "deficit [pp]",
    "err_v_c_peak_rel": "V_C peak [%]",
    "err_stroke_floored": "stroke [%]",
    "err_energy_per_cycle_rel": "energy [%]",
    "err_primary_peak_rel": "Q1 peak current [%]",
    "err_d1_reverse_peak_rel": "D1 peak reverse [%]",
    "err_q1_vds_peak_rel": "Q1 peak drain V [%]",
}
"""Column heads of the channels table, by error column."""


def _channels_section(rows: list[dict[str, Any]]) -> list[str]:
    """The split solution against the monolithic deck (:func:`channel_split`)."""
    scored = channel_split(rows)
    if scored is None:
        return []
    budget = scored["budget"]
    lines = [
        "",
        f"## Channels: the split solution against the monolithic deck ({scored['scene']})",
        "",
        (
            "Device models at `accurate`, warm start, one cycle: one deck of every channel "
            "(`--multichannel monolithic`) and one deck per channel with the shared rail "
            "iterated (`split`, the default; `drive/engine/relaxation.py`). Each cell is the "
            "split run's error against the monolithic deck's, with the `accurate` budget "
            "(a cell over it is marked **over**)."
        ),
        "",
        "| channel | " + " | ".join(SPLIT_HEADS.values()) + " |",
        "|---|" + "---|" * len(SPLIT_HEADS),
    ]
    budget_row = []
    for col in SPLIT_HEADS:
        scale = 1.0 if col.endswith("_pp") else 100.0
        budget_row.append(f"{budget[col] * scale:g}")
    for ch in scored["channels"]:
        cells = []
        for col in SPLIT_HEADS:
            scale = 1.0 if col.endswith("_pp") else 100.0
            value = ch["errors"].get(col)
            text = _pct(value, scale, ".3f")
            cells.append(text if ch["within"].get(col) else f"{text} **over**")
        lines.append(f"| {ch['channel']} | " + " | ".join(cells) + " |")
    lines.append("| budget | " + " | ".join(budget_row) + " |")
    mono, split = scored["cost_monolithic"], scored["cost_split"]
    lines += [
        "",
        "Cost over the first channel alone (the same scene, one channel active):",
        "",
        "| run | time points | ngspice's time | largest raw file |",
        "|---|---|---|---|",
    ]
    for name, c in (("monolithic", mono), ("split", split)):
        lines.append(
            f"| {name} | {c['accepted_points']:.2f}x | {c['ngspice_s']:.2f}x | "
            f"{c['raw_bytes']:.2f}x ({scored['raw_bytes'][name] / 1e6:.1f} MB) |"
        )
    return lines


def _row_table(rows: list[dict[str, Any]], cols: list[str]) -> list[str]:
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for r in rows:
        cells = []
        for c in cols:
            v = r.get(c)
            if r.get("error") and c == "wall_s":
                cells.append("failed")
            elif c == "raw_bytes" and v is not None:
                cells.append(f"{v / 1e6:.1f} MB")
            elif isinstance(v, float):
                cells.append("inf" if math.isinf(v) else f"{v:.4g}")
            elif v is None:
                cells.append("")
            else:
                cells.append(str(v))
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def write(out: Path, run: BenchRun) -> None:
    """Write ``out`` atomically: results.csv, pareto.png, README.md and ladder.json."""
    readme = readme_text(
        run.rows,
        run.rungs,
        run.targets,
        run.convergence,
        run.info,
        run.quick,
        run.jobs,
        run.twin_convergence,
    )
    readme += startup_section(run.startup)
    with dio.atomic_directory(out) as tmp:
        dio.write_text_atomic(tmp / "results.csv", results_csv(run.rows))
        dio.write_bytes_atomic(tmp / "pareto.png", plots.pareto_png(run.rows))
        dio.write_text_atomic(tmp / "README.md", readme)
        dio.write_text_atomic(tmp / "ladder.json", ladder_json(run.rungs, run.info, run.quick))


STARTUP_HEADING = "## Start-up: whole processes"
"""The heading of the README's start-up section (:func:`startup_section`)."""


def startup_section(rows: list[dict[str, Any]], separately: dict[str, str] | None = None) -> str:
    """The README's section on whole-process start-up times ("" without measurements).

    ``separately``: the :func:`drive.provenance.machine` record of a measurement made on
    its own (``drive-sim bench --startup-only``), not before this report's grid; the
    section then says when, where and at which commit."""
    if not rows:
        return ""
    if separately is None:
        how = (
            "Each command run as a user starts it, one at a time before the grid (nothing "
            "else on the cores); the minimum wall time is the figure, against its target."
        )
    else:
        how = (
            "Each command run as a user starts it, one at a time, by `drive-sim bench "
            f"--startup-only` on its own: commit {separately.get('commit', '?')}, "
            f"{separately.get('date', '?')}, {separately.get('cpu', '?')} "
            f"({separately.get('cores', '?')} cores), Python {separately.get('python', '?')}; "
            "not with the grid above. The minimum wall time is the figure, against its target."
        )
    lines = [
        "",
        STARTUP_HEADING,
        "",
        how,
        "",
        "| command | runs | wall min [s] | median [s] | max [s] | CPU min [s] | target [s] | |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        if r.get("error"):
            lines.append(
                f"| `{r['command']}` | {r['runs']} | | | | | {r['target_s']:g} | "
                f"FAILED: {r['error']} |"
            )
            continue
        lines.append(
            f"| `{r['command']}` | {r['runs']} | {r['wall_min_s']:.3f} | {r['wall_median_s']:.3f} "
            f"| {r['wall_max_s']:.3f} | {r['cpu_min_s']:.3f} | {r['target_s']:g} | "
            f"{'met' if r['met'] else 'MISSED'} |"
        )
    return "\n".join(lines) + "\n"


def with_startup_section(readme: str, section: str) -> str:
    """``readme`` with its start-up section (from :data:`STARTUP_HEADING` to the next
    heading of its level, or the end) replaced by ``section``, or ``section`` appended where
    it has none."""
    start = readme.find("\n" + STARTUP_HEADING + "\n")
    if start < 0:
        return readme.rstrip("\n") + "\n" + section
    end = readme.find("\n## ", start + 1)
    rest = "" if end < 0 else readme[end:]
    return readme[:start].rstrip("\n") + "\n" + section + rest


def startup_readme(out: Path) -> Path:
    """The README.md of the bench report in ``out`` that ``--startup-only`` rewrites, or an
    :class:`~drive.errors.InputError` naming ``--out`` when there is none (checked before
    anything is measured)."""
    readme = out / "README.md"
    if not readme.is_file():
        raise InputError("--out", str(out), "a folder holding a bench report (its README.md)")
    return readme


def write_startup(out: Path, rows: list[dict[str, Any]], info: dict[str, str]) -> Path:
    """Replace the start-up section of the bench report in ``out`` by ``rows`` measured on
    their own (``info``: where and when); every other file and section is left as it is. A
    failed measurement writes nothing (a :class:`~drive.errors.DriveError`): the section
    already there stays. Returns the README's path."""
    readme = startup_readme(out)
    failed = [r for r in rows if r.get("error")]
    if failed:
        shown = "; ".join(f"{r['command']}: {r['error']}" for r in failed)
        raise DriveError(f"a start-up measurement failed, {readme} left as it was: {shown}")
    text = dio.read_input_text(readme, "--out")
    dio.write_text_atomic(readme, with_startup_section(text, startup_section(rows, info)))
    return readme
