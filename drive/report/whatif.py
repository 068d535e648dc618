"""The report of ``drive-sim whatif capacitance``: summary.md, results.csv and the headline.

Pure functions of a finished :class:`drive.studies.whatif_rows.WhatifStudy`; the plots are
:mod:`drive.report.whatif_plots`. :func:`write` writes what they all return, atomically.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

from drive import io as dio
from drive.dea import geometry as geo
from drive.report import whatif_plots
from drive.report.whatif_plots import PLOTS, POLICY_TEXT, _level
from drive.studies.whatif_check import CHECK_ERRORS, benchmarked_error

if TYPE_CHECKING:
    from drive.studies.whatif_plan import Policy
    from drive.studies.whatif_rows import WhatifStudy

NEAR_OPTIMUM = 0.10
"""The answer names the largest area whose stroke is within this fraction of the maximum
[1]: where a plateau starts, and the blocking force kept there."""


def _where(row: dict[str, Any]) -> str:
    fraction = row["area_fraction"]
    return "the paper's own area" if fraction == 1.0 else f"{fraction:g} of the area"


# summary.md -----------------------------------------------------------------------------------
def _f(value: Any, scale: float = 1.0, spec: str = ".3g") -> str:
    if value is None:
        return "-"
    return format(value * scale, spec)


def _pct(value: Any, spec: str = ".1f") -> str:
    return _f(value, 100.0, spec)


def _um(value: Any, spec: str = ".1f") -> str:
    return _f(value, 1e6, spec)


def _table(study: WhatifStudy, policy: Policy) -> list[str]:
    head = (
        "| area fraction | area [mm²] | C [nF] | R [MΩ] | f_n [Hz] | drive [Hz] | V_C peak [V] "
        "| charge deficit [%] | discharge residual [%] | effective stroke [µm] "
        "| reference stroke [µm] | ratio [%] | stroke × f [mm/s] | blocking force [mN] "
        "| cell energy / cycle [µJ] | flyback input / cycle [µJ] | note |"
    )
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for r in study.of(policy):
        note = r["error"][:80] if r["error"] else (r["flags"] or "")
        if not r["error"] and r.get("steady_state") is False:
            note = (note + "; " if note else "") + "not periodic"
        lines.append(
            "| "
            + " | ".join(
                [
                    f"{r['area_fraction']:g}" + (" (paper)" if r["area_fraction"] == 1.0 else ""),
                    _f(r["total_area_m2"], 1e6, ".0f"),
                    _f(r["capacitance_F"], 1e9, ".3f"),
                    _f(r["electrode_resistance_ohm"], 1e-6, ".3g"),
                    _f(r["natural_frequency_Hz"], 1.0, ".2f"),
                    _f(r["actuation_frequency_Hz"], 1.0, ".2f"),
                    _f(r["v_c_peak_V"], 1.0, ".1f"),
                    _pct(r["charge_deficit"], ".2f"),
                    _pct(r["discharge_residual"], ".1f"),
                    _um(r["stroke_pp_m"]),
                    _um(r["reference_stroke_pp_m"]),
                    _pct(r["stroke_ratio"], ".1f"),
                    _f(r["stroke_x_frequency_m_per_s"], 1e3, ".2f"),
                    _f(r["blocking_force_N"], 1e3, ".2f"),
                    _f(r["cell_energy_per_cycle_J"], 1e6, ".1f"),
                    _f(r["flyback_energy_per_cycle_J"], 1e6, ".1f"),
                    note,
                ]
            )
            + " |"
        )
    return lines


def _answer(study: WhatifStudy) -> list[str]:
    """The closing note: the three questions of the issue, answered from the rows."""
    spec = study.spec
    lines: list[str] = []
    verdicts = []
    for policy in spec.policies:
        optima = study.optima(policy)
        if optima is None:
            lines.append(f"- **{POLICY_TEXT[policy]}**: no point ran; no answer.")
            continue
        paper, best, speed, lost = optima.paper, optima.stroke, optima.speed, optima.force_lost
        gain = (
            best["stroke_pp_m"] / paper["stroke_pp_m"] - 1.0
            if paper["stroke_pp_m"] > 0
            else (math.inf if best["stroke_pp_m"] > 0 else 0.0)
        )
        smallest = study.of(policy)[-1]
        edge = ""
        if best["area_fraction"] == spec.fractions[0]:
            edge = " (the largest area swept: the maximum may lie above it)"
        elif best["area_fraction"] == spec.fractions[-1]:
            edge = " (the smallest area swept: the maximum may lie below it)"
        verdicts.append(gain > 0.01)
        where = (
            "**the paper's own area** (fraction 1)"
            if best["area_fraction"] == 1.0
            else f"**{best['area_fraction']:g} of the paper's area**"
        )
        change = (
            ""
            if best is paper
            else f", against {_um(paper['stroke_pp_m'])} µm at the paper's design "
            f"({'+' if gain >= 0 else ''}{gain * 100:.1f} %)"
        )
        force = (
            f"**{lost * 100:.0f} % less** than the paper's "
            f"{_f(paper['blocking_force_N'], 1e3, '.1f')} mN"
            if lost > 1e-6
            else "the paper's own: nothing is lost"
        )
        smaller = [
            r
            for r in study.of(policy)
            if r["area_fraction"] < best["area_fraction"] and r.get("stroke_pp_m") is not None
        ]
        falls = ""
        if smaller and best["stroke_pp_m"] > 0:
            mid = min(smaller, key=lambda r: abs(r["area_fraction"] - 0.5))
            picks = [mid] if mid is smaller[-1] else [mid, smaller[-1]]
            falls = (
                " Smaller areas give less: "
                + ", ".join(
                    f"{_um(r['stroke_pp_m'])} µm at {r['area_fraction']:g} of the area "
                    f"({(r['stroke_pp_m'] / best['stroke_pp_m'] - 1) * 100:+.0f} %)"
                    for r in picks
                )
                + "."
            )
        near = [
            r
            for r in study.of(policy)
            if r.get("stroke_pp_m") is not None
            and r["stroke_pp_m"] >= (1.0 - NEAR_OPTIMUM) * best["stroke_pp_m"]
        ]
        knee = max(near, key=lambda r: r["area_fraction"])
        within = (
            ""
            if knee is best
            else f" Within {NEAR_OPTIMUM:.0%} of that stroke from {knee['area_fraction']:g} of "
            f"the area ({_um(knee['stroke_pp_m'])} µm, blocking force "
            f"{_f(knee['blocking_force_N'], 1e3, '.2f')} mN)."
        )
        lines.append(
            f"- **{POLICY_TEXT[policy]}**: the effective stroke is largest at {where}{edge} "
            f"({_f(best['total_area_m2'], 1e6, '.0f')} mm², C = "
            f"{_f(best['capacitance_F'], 1e9, '.3f')} nF): **{_um(best['stroke_pp_m'])} µm** at "
            f"{_f(best['actuation_frequency_Hz'], 1.0, '.2f')} Hz{change}. The blocking force "
            f"there is {_f(best['blocking_force_N'], 1e3, '.2f')} mN, {force}.{within}{falls}"
            f" Stroke × frequency peaks at {_where(speed)} "
            f"({_f(speed['stroke_x_frequency_m_per_s'], 1e3, '.2f')} mm/s; paper's design "
            f"{_f(paper['stroke_x_frequency_m_per_s'], 1e3, '.2f')} mm/s). At the smallest area "
            f"swept ({smallest['area_fraction']:g}) the discharge residual is "
            f"{_pct(smallest['discharge_residual'])} % (paper's design "
            f"{_pct(paper['discharge_residual'])} %) and the cell gives "
            f"{_f(smallest['cell_energy_per_cycle_J'], 1e6, '.1f')} µJ a cycle, of which the "
            f"flyback takes {_f(smallest['flyback_energy_per_cycle_J'], 1e6, '.1f')} µJ (paper's "
            f"design {_f(paper['cell_energy_per_cycle_J'], 1e6, '.1f')} and "
            f"{_f(paper['flyback_energy_per_cycle_J'], 1e6, '.1f')} µJ; the rest is the MCU's "
            "own draw and the gate resistors)."
        )
    head = "**Is reducing the capacitance worth it under the onboard driver?** "
    if verdicts and not any(verdicts):
        head += (
            "**No**, not for stroke: no smaller area gives more than 1 % more effective stroke "
            "than the paper's design under either policy."
        )
    elif verdicts and all(verdicts):
        head += "**Yes**, for stroke, under every policy swept (numbers below)."
    elif verdicts:
        head += "It depends on the drive policy (below)."
    else:
        head += "No point ran."
    why = []
    first = spec.policies[0]
    paper, smallest = study.paper(first), study.of(first)[-1]
    scaled = spec.tensioner == "scaled"
    if all(
        r.get(k) is not None
        for r in (paper, smallest)
        for k in ("stroke_ratio", "reference_stroke_pp_m")
    ):
        bench = (
            "and the bench drive's own stroke stays "
            f"({_um(paper['reference_stroke_pp_m'])} → {_um(smallest['reference_stroke_pp_m'])} "
            "µm): with the tensioner narrowed too, force, stiffness and mass scale together; "
            "only the blocking force and C fall with the area."
            if scaled
            else "but the bench drive's own stroke falls with the area "
            f"({_um(paper['reference_stroke_pp_m'])} → {_um(smallest['reference_stroke_pp_m'])} "
            "µm): the voltage force scales with the area, against a tensioner that does not."
        )
        weak = (paper.get("discharge_residual") or 0.0) > 0.05
        cause = (
            "Q2 below its threshold sinks a few µA whatever the capacitance, so the charge it "
            "removes in the discharge half is a larger part of a smaller one"
            if weak
            else "the driver already swings the paper's design between the target and zero "
            f"(discharge residual {_pct(paper.get('discharge_residual'))} %), so there is "
            "little for a smaller one to gain"
        )
        why.append(
            f"What a smaller area buys and what it costs ({POLICY_TEXT[first]}): effective over "
            f"reference stroke {_pct(paper['stroke_ratio'])} % at the paper's design, "
            f"{_pct(smallest['stroke_ratio'])} % at {smallest['area_fraction']:g} of the area "
            f"({cause}), " + bench
        )
    d = geo.derive(spec.geometry)
    reason = (
        "the stiffness and the mass scale together"
        if scaled
        else f"the tensioner ({d.k_tensioner_N_per_m:.0f} of the "
        f"{d.k_tensioner_N_per_m + d.k_actuator_N_per_m:.0f} N/m at the paper's design) and "
        f"the frame ({spec.geometry.frame_mass_kg / spec.geometry.mass_kg:.0%} of the mass) "
        "are fixed"
    )
    why.append(
        f"Tracking the resonance changes little: {reason}, so f_n moves from "
        f"{_f(paper['natural_frequency_Hz'], 1.0, '.2f')} Hz to "
        f"{_f(smallest['natural_frequency_Hz'], 1.0, '.2f')} Hz over the sweep."
    )
    return [head, "", *lines, "", *why]


def _fidelity_lines(study: WhatifStudy) -> list[str]:
    spec = study.spec
    err = benchmarked_error(spec.fidelity, spec.preset)
    level = _level(study)
    caps = [r["capacitance_F"] for r in study.rows]
    lines = [f"Fidelity of the sweep: **{level}**."]
    if err is None:
        lines.append("This level and preset were not benchmarked (no rung in ladder.json).")
    else:
        lines.append(
            f"Its error as `drive-sim bench` measured it (commit {err['commit']}; worst over "
            f"the {err['scenes']} bench scenes, DEA 0.4-3 nF, against each scene's device-model "
            f"reference): charge deficit **{err['charge_deficit_pp']:.3g} pp**, V_C peak "
            f"**{err['v_c_peak_rel'] * 100:.3g} %**, stroke **{err['stroke_rel'] * 100:.3g} %** "
            "(of the reference's stroke or 1 % of the bench drive's, whichever is larger)."
        )
    lines.append(
        f"The sweep's capacitances span {min(caps) * 1e9:.3f}-{max(caps) * 1e9:.3f} nF; below "
        "0.4 nF the bench did not go, which the spot check below covers."
    )
    return lines


def _check_lines(study: WhatifStudy) -> list[str]:
    if not study.checks:
        return ["No spot check was run (`--no-check`)."]
    lines = [
        (
            "The sweep's level against the device models at `accurate` (each warm-started and run "
            "to its periodic state) on the paper's design, the optima and the smallest area. "
            "Errors as the bench scores them: deficit and residual in percentage points of the "
            "target, V_C peak relative, stroke relative to the device stroke or 1 % of the "
            "reference drive's."
        ),
        "",
        (
            "| policy | area fraction | C [nF] | stroke, sweep / device [µm] | residual, sweep / "
            "device [%] | err deficit [pp] | err residual [pp] | err V_C peak [%] | err stroke [%] "
            "| err cell energy [%] | device run [s] |"
        ),
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    worst: dict[str, float] = {}
    for c in study.checks:
        if c["error"]:
            lines.append(
                f"| {c['policy']} | {c['area_fraction']:g} | {_f(c['capacitance_F'], 1e9, '.3f')} "
                f"| failed: {c['error'][:100]} | | | | | | | |"
            )
            continue
        for k in CHECK_ERRORS:
            worst[k] = max(worst.get(k, 0.0), c[k])
        lines.append(
            f"| {c['policy']} | {c['area_fraction']:g} | {_f(c['capacitance_F'], 1e9, '.3f')} "
            f"| {_um(c['stroke_pp_m_sweep'], '.2f')} / {_um(c['stroke_pp_m_device'], '.2f')} "
            f"| {_pct(c['discharge_residual_sweep'], '.2f')} / "
            f"{_pct(c['discharge_residual_device'], '.2f')} "
            f"| {_pct(c['err_charge_deficit'], '.3f')} | {_pct(c['err_discharge_residual'], '.3f')} "
            f"| {_pct(c['err_v_c_peak_rel'], '.3f')} | {_pct(c['err_stroke_floored'], '.2f')} "
            f"| {_pct(c['err_cell_energy_rel'], '.2f')} "
            f"| {_f(c['device_wall_s'], 1.0, '.1f')} |"
        )
    if worst:
        lines += [
            "",
            (
                f"Worst over the points checked: deficit {worst['err_charge_deficit'] * 100:.3g} pp, "
                f"residual {worst['err_discharge_residual'] * 100:.3g} pp, V_C peak "
                f"{worst['err_v_c_peak_rel'] * 100:.3g} %, stroke "
                f"{worst['err_stroke_floored'] * 100:.3g} %, cell energy per cycle "
                f"{worst['err_cell_energy_rel'] * 100:.3g} % (not benchmarked)."
            ),
        ]
    return lines


def _geometry_lines(study: WhatifStudy) -> list[str]:
    spec = study.spec
    g = spec.geometry
    d = geo.derive(g, spec.base.target_voltage_V)
    changed = geo.describe_changes(g)
    if spec.by == "width":
        swept = (
            "the active width of every layer (as bonded "
            f"{g.bonded_width_m * 1e3:.0f} mm × fraction); the length along the actuation axis "
            f"stays the tensioner's span ({g.bonded_length_m * 1e3:.0f} mm as bonded), the "
            f"{g.layer_count} layers their {g.bonded_thickness_m * 1e6:.0f} µm"
        )
    else:
        swept = f"the layer count (of {g.layer_count}); each layer keeps its size"
    return [
        f"Swept: {swept}. Base geometry: {changed} (drive/dea/geometry.py).",
        "",
        (
            (
                "Narrowed with the layers (`--tensioner scaled`): the tensioning mechanism, "
                "fewer linkages in parallel, its stiffness and the frame's mass times the "
                f"fraction (at the paper's design {d.k_tensioner_N_per_m:.1f} N/m and "
                f"{g.frame_mass_kg * 1e3:.3f} g). Fixed at every area: "
                if spec.tensioner == "scaled"
                else "Fixed at every area: the tensioning mechanism (Table 2: eq. 5 stiffness "
                f"times the calibrated factor, {d.k_tensioner_N_per_m:.1f} N/m; frame mass "
                f"{g.frame_mass_kg * 1e3:.3f} g), "
            )
            + "the elastomer's Gent constants and ε_r = "
            f"{g.relative_permittivity:g}, the electrodes' calibrated capacitance factor "
            f"κ_C = {g.capacitance_factor:.4f} and sheet resistance "
            f"{g.electrode_sheet_resistance_ohm / 1e6:.3g} MΩ/sq, and the calibrated reading's "
            "force, tensioner and mass factors. Derived at each area: C (∝ n · area / "
            "thickness at the free length), R (∝ length / (width · n): RC stays about "
            f"{d.electrode_resistance_ohm * d.capacitance_F * 1e3:.2f} ms), the free length, the "
            "layers' Gent pretension and stiffness, the voltage and blocking force, the mass and "
            "eq. 7's natural frequency. At the paper's design they give "
            f"{d.capacitance_F * 1e9:.3f} nF, {d.electrode_resistance_ohm / 1e6:.3f} MΩ, "
            f"{d.blocking_force_N * 1e3:.2f} mN, {d.displacement_m * 1e6:.1f} µm and "
            f"{d.natural_frequency_Hz:.2f} Hz (paper: 1.69 nF, 0.41 MΩ, 15 mN, 82 µm, 86 Hz)."
        ),
        "",
        (
            f"Stroke: eq. 7's mass-spring-damper driven by V_C(t), Q = {spec.quality_factor:g} "
            "(an estimate, plausible 2-20: the stroke in µm scales about with Q, the ratios and "
            "the location of the optimum much less)."
        ),
    ]


def summary_text(study: WhatifStudy) -> str:
    """summary.md."""
    spec = study.spec
    info = study.info
    cached = sum(1 for r in study.rows if r.get("cached"))
    computed = [r for r in study.rows if not r.get("cached") and r.get("wall_s") is not None]
    failed = [r for r in study.rows if r["error"]]
    fractions = ", ".join(f"{f:g}" for f in spec.fractions)
    lines = [
        "# What if the TS-DEA were smaller? (`drive-sim whatif capacitance`)",
        "",
        (
            f"Written by `drive-sim whatif capacitance` at commit {info.get('commit', '?')} "
            f"(drive-sim {info.get('tool_version', '?')}), {info.get('date', '?')}. Machine: "
            f"{info.get('cpu', '?')}, {info.get('cores', '?')} cores, {info.get('os', '?')}, Python "
            f"{info.get('python', '?')}, ngspice {info.get('ngspice', '?')}. The whole study took "
            f"**{study.wall_s:.0f} s** ({study.wall_s / 60:.1f} min): {len(study.rows)} points "
            f"({len(spec.fractions)} areas × {len(spec.policies)} policies; {cached} from the "
            f"result cache, {len(computed)} computed, {len(failed)} failed) and "
            f"{len(study.checks)} device-model spot checks."
        ),
        "",
        (
            "The question (paper, section 6): the onboard electronics could not fully charge and "
            "discharge the 1.69 nF TS-DEA, and the authors propose to reduce its capacitance by "
            "reducing its area. Is it worth it under the onboard driver?"
        ),
        "",
        "## The answer",
        "",
        *_answer(study),
        "",
        "## What was run",
        "",
        f"Base scene `{spec.base.name}` (the paper's onboard driver: cell "
        f"{spec.base.cell.open_circuit_voltage_V:g} V, "
        + (
            "the MCU on the cell"
            if spec.base.mcu.supply == "cell"
            else f"the MCU on a {spec.base.mcu.regulator_voltage_V:g} V regulator"
        )
        + ", regulation to "
        + f"{spec.base.target_voltage_V:g} V, Q2 on for the discharge half). Areas (fractions of "
        f"the paper's): {fractions}. Policies: "
        + ", ".join(POLICY_TEXT[p] for p in spec.policies)
        + " (the resonance policy drives at eq. 7's natural frequency of each area).",
        "",
        *_geometry_lines(study),
        "",
        *_fidelity_lines(study),
        "",
    ]
    for policy in spec.policies:
        lines += [f"## Results: {POLICY_TEXT[policy]}", "", *_table(study, policy), ""]
    lines += [
        (
            "Blocking force: the voltage force at 220 V with the length held at the free length "
            "(the driver's V_C does not enter it). Cell energy per cycle: the cell's EMF times "
            "its charge over the last cycle, the MCU's own draw (2 mA, an estimate) and the gate "
            "resistors included; flyback input: what the flyback draws from the rail per cycle. "
            "Stroke × frequency: the effective stroke times the actuation frequency, a proxy of "
            "crawling speed."
        ),
        "",
        "## Spot check against the device models",
        "",
        *_check_lines(study),
        "",
        "## Files",
        "",
        (
            "- `results.csv`: one row per (policy, area), SI units (the unit ends each name; "
            "`charge_deficit`, `discharge_residual` and `stroke_ratio` are fractions)."
        ),
        "- `spot-check.csv`: the spot check, the sweep's and the device models' figures.",
        "- `overview.png` and one PNG per metric ("
        + ", ".join(f"`{p[3]}`" for p in PLOTS)
        + ") against the total active area, the paper's design dotted, the maxima starred.",
        "",
    ]
    return "\n".join(lines)


def write(out: Path, study: WhatifStudy) -> Path:
    """Write ``out`` atomically: summary.md, results.csv, spot-check.csv and the plots.

    The folder is replaced whole once everything is written; on any error the previous one
    stays as it was.
    """
    out = Path(out)
    with dio.atomic_directory(out) as tmp:
        dio.write_text_atomic(tmp / "results.csv", results_csv(study.rows))
        if study.checks:
            dio.write_text_atomic(tmp / "spot-check.csv", results_csv(study.checks))
        for name, png in whatif_plots.plots(study).items():
            dio.write_bytes_atomic(tmp / name, png)
        dio.write_text_atomic(tmp / "summary.md", summary_text(study))
    return out


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value:.9g}"
    return str(value)


def results_csv(rows: list[dict[str, Any]]) -> str:
    """Rows as CSV, the columns of the first row in its order."""
    if not rows:
        return ""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    keys = list(rows[0])
    writer.writerow(keys)
    for r in rows:
        writer.writerow([_cell(r.get(k)) for k in keys])
    return buffer.getvalue()


def headline(study: WhatifStudy) -> list[str]:
    """A few lines for the terminal: per policy the optima and the blocking force lost."""
    lines = [f"whatif capacitance: {len(study.rows)} points in {study.wall_s:.0f} s"]
    for policy in study.spec.policies:
        optima = study.optima(policy)
        if optima is None:
            lines.append(f"  {policy}: no point ran")
            continue
        paper, best, speed, lost = optima.paper, optima.stroke, optima.speed, optima.force_lost
        lines.append(
            f"  {policy:9s} most stroke at {best['area_fraction']:g} of the area: "
            f"{best['stroke_pp_m'] * 1e6:.1f} um (paper's design {paper['stroke_pp_m'] * 1e6:.1f} "
            f"um), blocking force {best['blocking_force_N'] * 1e3:.2f} mN ({lost * 100:.0f} % "
            f"lost); most stroke x frequency at {speed['area_fraction']:g}"
        )
    failed = [r for r in study.rows if r["error"]]
    if failed:
        lines.append(f"  {len(failed)} point(s) failed: see summary.md")
    return lines
