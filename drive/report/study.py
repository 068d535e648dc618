"""``summary.md`` of a sweep or a Monte Carlo (:class:`drive.studies.study.SweepStudy`)."""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Any

from drive import io as dio
from drive.studies.study import SweepStudy

POINTS_SHOWN = 60
"""Most points listed one by one in the summary (all are in results.csv)."""

POINT_COLUMNS = (
    "v_c_peak_V",
    "charge_deficit_pp",
    "discharge_residual_pp",
    "stroke_um",
    "cell_energy_per_cycle_J",
)
"""The figures of the per-point table."""


def _num(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        return f"{value:.5g}"
    return str(value)


def _value(value: Any) -> str:
    if value is None:
        return "none"
    return f"{value:g}" if isinstance(value, float) else str(value)


def _what_ran(study: SweepStudy) -> list[str]:
    s = study.settings
    lines = [
        f"- scene: `{study.base.name}`"
        + (f" ({study.base.description})" if study.base.description else "")
    ]
    if study.kind == "sweep":
        lines.append(
            f"- {len(study.rows)} points, parameters combined as a "
            + (
                "grid (cartesian product):"
                if s["combine"] == "grid"
                else "zip (i-th values together):"
            )
        )
        for path, values in s["params"].items():
            lines.append(f"  - `{path}`: {', '.join(_value(v) for v in values)} ({len(values)})")
    else:
        lines.append(
            f"- {s['samples']} samples, seed {s['seed']}, limits read as "
            + (
                "uniform between them"
                if s["distribution"] == "uniform"
                else "a normal distribution peaked at the centre with each limit at 3 sigma of "
                "its own side, truncated at them"
            )
            + " (the state of charge is always uniform):"
        )
        lines += [
            "",
            "| tolerance | field | low | centre | high | drawn | source |",
            "|---|---|---|---|---|---|---|",
        ]
        for name, t in s["tolerances"].items():
            low, centre, high = t["limits"]
            drawn = "uniform" if t["uniform"] else "truncated normal"
            lines.append(
                f"| {name} | `{t['path']}` | {low:.4g} | {centre:.4g} | {high:.4g} | {drawn} | "
                f"{t['source']} |"
            )
        lines.append("")
    ran = Counter(f"{r.get('fidelity')}/{r.get('preset')}" for r in study.rows if r.get("fidelity"))
    lines.append(
        f"- fidelity asked: `{s['fidelity']}` (preset `{s['preset']}`); ran: "
        + ", ".join(f"{k} x {n}" for k, n in sorted(ran.items()))
    )
    q = s.get("quality_factor")
    lines.append(f"- quality factor of the stroke: {'the default' if q is None else q}")
    hits = study.cache_hits
    computed = [r for r in study.rows if not r.get("cached")]
    spent = sum(r.get("wall_s") or 0.0 for r in computed)
    lines.append(
        f"- ran on {s['where']}; cache `{s['cache']}`: {hits} of {len(study.rows)} points from "
        f"the cache, {len(computed)} computed ({spent:.1f} s of point time), "
        f"{len(study.failed)} failed; the study took {study.wall_s:.1f} s"
    )
    return lines


def summary_md(study: SweepStudy) -> str:
    """The summary of a study as Markdown."""
    info = study.info
    command = "drive-sim sweep" if study.kind == "sweep" else "drive-sim montecarlo"
    lines = [
        f"# {command}: {study.base.name}",
        "",
        (
            f"Commit {info.get('commit', '?')} (drive-sim {info.get('tool_version', '?')}), "
            f"{info.get('date', '?')}. Machine: {info.get('cpu', '?')}, {info.get('cores', '?')} "
            f"cores, {info.get('os', '?')}, Python {info.get('python', '?')}, ngspice "
            f"{info.get('ngspice', '?')}."
        ),
        "",
        "## What ran",
        "",
        *_what_ran(study),
        "",
    ]
    yields = study.yields()
    if yields:
        lines += [
            "## Yield",
            "",
            (
                "A point meets a requirement when it ran without an error and its figure meets "
                "it; failed points count as not meeting it. Interval: Wilson, 95 %."
            ),
            "",
            "| requirement | met | of | yield | 95 % interval |",
            "|---|---|---|---|---|",
        ]
        for y in yields:
            lo, hi = y.interval
            lines.append(
                f"| `{y.requirement}` | {y.met} | {y.n} | {y.fraction * 100:.1f} % | "
                f"{lo * 100:.1f}-{hi * 100:.1f} % |"
            )
        lines.append("")
    ok = len(study.rows) - len(study.failed)
    lines += [
        f"## Percentiles (over the {ok} points without an error)",
        "",
        (
            "Units in the names: pp = percentage points of the target voltage; "
            "`wall_s` is the time a point took when it was computed."
        ),
        "",
        "| metric | n | mean | std | min | p5 | p25 | p50 | p75 | p95 | max |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for metric, st in study.summary().items():
        if not st["n"]:
            continue
        cells = [
            _num(st[k]) for k in ("mean", "std", "min", "p5", "p25", "p50", "p75", "p95", "max")
        ]
        lines.append(f"| {metric} | {st['n']} | " + " | ".join(cells) + " |")
    lines.append("")
    table = study.table()
    if table:
        shown = table[:POINTS_SHOWN]
        cols = ["point", *study.input_paths, *POINT_COLUMNS, "fidelity", "cached"]
        more = (
            f" (the first {POINTS_SHOWN} of {len(table)}; all in results.csv)"
            if len(table) > POINTS_SHOWN
            else ""
        )
        lines += [f"## Points{more}", "", "| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
        for row in shown:
            cells = [
                _num(row.get(c)) if c not in study.input_paths else _value(row.get(c)) for c in cols
            ]
            if row.get("error"):
                cells[len(study.input_paths) + 1] = "failed"
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    if study.failed:
        lines += ["## Failed points", ""]
        for k in study.failed:
            inp = ", ".join(f"{p}={_value(v)}" for p, v in study.inputs[k].items())
            lines.append(f"- point {k + 1} ({inp}): {study.rows[k]['error']}")
        lines.append("")
    lines += [
        "## Files",
        "",
        (
            "- `results.csv`: one row per point: `point`, the inputs (scene fields by dotted "
            "path, SI units), then the figures (`drive.studies.row.ROW_COLUMNS`; the first active "
            "channel's, and `ch<id>_...` for the others), `fidelity` and `preset` as run, "
            "`cycles`, `steady_state`, `recovered`, `flags`, `error`, `wall_s`, `cached`."
        ),
        "- `summary.md`: this file.",
        "",
    ]
    return "\n".join(lines)


def write(study: SweepStudy, folder: str | Path) -> Path:
    """Write a sweep's or a Monte Carlo's ``results.csv`` and ``summary.md`` into ``folder``,
    replaced whole (:func:`drive.io.atomic_directory`)."""
    target = Path(folder)
    csv_text, md = study.results_csv(), summary_md(study)
    with dio.atomic_directory(target) as tmp:
        dio.write_text_atomic(tmp / "results.csv", csv_text)
        dio.write_text_atomic(tmp / "summary.md", md)
    return target
