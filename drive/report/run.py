"""The report of a run: ``summary.md``, PNG plots, ``result.json``, the deck, and
a resampled copy of the main waveforms, written into ``reports/<scene>/`` as one
atomic folder swap (an interrupted run leaves the previous report whole)."""

from __future__ import annotations

import io
import json
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from drive import deckguard
from drive import io as dio
from drive.analysis import verdict as verdict_mod

if TYPE_CHECKING:
    from drive.analysis.result import ChannelResult, Result

WAVEFORM_RATE_HZ = 200e3
"""Sample rate of the resampled waveforms kept in ``waveforms.npz`` [Hz]: enough
for V_C and the rail, far below the switching detail (which is in the plots)."""


def _fmt(
    value: float | None, scale: float = 1.0, spec: str = ".3g", none: str = "not reached"
) -> str:
    return none if value is None else format(value * scale, spec)


def _verdict(result: Result, ch: ChannelResult) -> verdict_mod.Verdict:
    """The channel's verdict: the one its run set, or judged now (a result made by hand)."""
    return ch.verdict if ch.verdict is not None else verdict_mod.judge(result, ch)


def channel_lines(result: Result) -> list[str]:
    """The per-channel figures as text lines (shared by the CLI and summary.md)."""
    target = result.scene.target_voltage_V
    lines: list[str] = []
    for ch in result.channels:
        f = ch.final
        lines.append(f"channel {ch.channel_id}:")
        lines += [f"  {line}" for line in _verdict(result, ch).lines()]
        lines.append(
            f"  V_C peak            {f.v_c_peak_V:8.2f} V   (target {target:g} V, inside the "
            f"{result.scene.load.resistance_ohm / 1e6:g} Mohm)"
        )
        lines.append(f"  charge deficit      {f.charge_deficit(target) * 100:8.2f} %")
        lines.append(
            f"  discharge residual  {f.discharge_residual(target) * 100:8.2f} %   (min V_C "
            f"{f.v_c_min_V:.1f} V)"
        )
        lines.append(f"  t95                 {_fmt(f.t95_s, 1e3, '8.3f'):>8s} ms")
        lines.append(
            f"  energy per cycle    {ch.energy_per_cycle_J * 1e6:8.2f} uJ  (flyback input from the rail)"
        )
        lines.append(
            f"  rail during charge  {f.rail_min_V:8.3f} V   minimum (cell EMF "
            f"{result.scene.cell.open_circuit_voltage_V:g} V, shared by all channels)"
        )
        eff = ch.efficiency
        lines.append(
            f"  efficiency          {_fmt(eff, 100, '8.1f', 'n/a'):>8s} %   (rail -> DEA capacitance)"
        )
        if ch.stroke_pp_m is not None:
            lines.append(
                f"  effective stroke    {ch.stroke_pp_m * 1e6:8.1f} um  pp, "
                f"{_fmt(ch.stroke_ratio, 100, '.1f')} % of the reference drive "
                f"({(ch.reference_stroke_pp_m or 0) * 1e6:.1f} um, Q = {result.quality_factor:g})"
            )
        for s in ch.stress:
            lines.append(f"  stress {s.describe()}")
            if s.meaning:
                lines.append(f"         {'':4s} {s.meaning}")
    return lines


def _periodic_text(result: Result) -> str:
    """How far the last cycle is from periodic, beside the steady-state test's tolerance."""
    change = result.last_cycle_change
    if change is None:
        return ""
    tolerance = result.scene.duration.tolerance
    return f" (last cycle {change * 100:.2g} % from periodic; tolerance {tolerance * 100:g} %)"


def header_lines(result: Result) -> list[str]:
    """Run-level figures."""
    scene = result.scene
    last = result.attempts[-1].stats
    pts = sum((a.stats.accepted_points or 0) for a in result.attempts if a.fidelity != "reduced")
    warm = [a for a in result.attempts if a.warm_up]
    if scene.fidelity == "reduced":
        engine_text = "reduced model (Python)"
        start = {
            "rest": " from rest",
            "given": " from a given state",
            "floor": " from the discharge floor of the target",
            "rest after floor": " from rest (a start from the discharge floor failed its first cycle)",
        }.get(result.attempts[-1].start, "")
    else:
        engine_text = f"preset {scene.preset}, ngspice {last.ngspice_version}"
        if not warm:
            start = " from rest"
        elif warm[0].fidelity == "reduced":
            start = " from the reduced model's periodic state"
        else:
            start = f" after {result.warm_up_cycles} warm-up cycle(s) from rest at the fast preset"
    return [
        f"scene {scene.name}: {deckguard.comment_text(scene.description)}",
        (
            f"{len(result.channels)} active channel(s), {scene.actuation_frequency_Hz:g} Hz, target "
            f"{scene.target_voltage_V:g} V, {scene.fidelity} models, {engine_text}"
        ),
        f"fidelity: {result.fidelity_reason}" if result.fidelity_reason else "",
        (
            f"wall {result.wall_s:.2f} s, {result.cycles_simulated} cycle(s) simulated"
            + start
            + f", steady state: {'yes' if result.steady_state else 'NO'}"
            + _periodic_text(result)
            + (f", {pts:,} accepted points" if scene.fidelity != "reduced" else "")
        ),
        (
            f"cell: {result.cell_energy_per_cycle_J * 1e6:.1f} uJ per cycle from the EMF "
            f"(MCU included), rail {result.vbus_min_V:.3f}-{result.vbus_max_V:.3f} V, "
            f"system efficiency {_fmt(result.system_efficiency, 100, '.2f', 'n/a')} %"
        ),
        *(
            f"RECOVERED: {a.recovery.describe()}"
            for a in result.attempts
            if a.recovery is not None and a.recovery.recovered
        ),
        *(f"WARNING ({f.check}): {f.message}" for f in result.flags),
    ]


def summary_markdown(result: Result) -> str:
    """The text of ``summary.md``."""
    scene = result.scene
    lines = [f"# drive-sim report: {scene.name}", "", "## Verdict", ""]
    for ch in result.channels:
        v = _verdict(result, ch)
        limits = ", ".join(v.limited_by) or "nothing"
        lines.append(
            f"- **channel {ch.channel_id}** ({v.answer}; limited by {limits}): {v.sentence}"
        )
        lines += [f"  - condition: {c}" for c in v.conditions]
    lines += ["", "## Figures", ""]
    lines += ["```", *header_lines(result), "", *channel_lines(result), "```", ""]
    lines += [
        "## Per cycle",
        "",
        (
            "| channel | cycle | V_C start [V] | V_C peak [V] | V_C min [V] | t95 [ms] | energy [uJ] "
            "| rail min in charge [V] |"
        ),
        "|---|---|---|---|---|---|---|---|",
    ]
    for ch in result.channels:
        for c in ch.cycles:
            lines.append(
                f"| {ch.channel_id} | {c.index + 1} | {c.v_c_start_V:.2f} | {c.v_c_peak_V:.2f} | "
                f"{c.v_c_min_V:.2f} | {_fmt(c.t95_s, 1e3, '.3f', '-')} | {c.energy_J * 1e6:.2f} | "
                f"{c.rail_min_V:.3f} |"
            )
    lines += [
        "",
        "## Runs",
        "",
        (
            "| cycles | fidelity | preset | wall [s] | accepted points | rejected points "
            "| raw [MB] | change over the last cycle |"
        ),
        "|---|---|---|---|---|---|---|---|",
    ]
    for a in result.attempts:
        lines.append(
            f"| {a.cycles}{' (warm-up)' if a.warm_up else ''} | {a.fidelity} | {a.preset or '-'} | "
            f"{a.stats.wall_s:.2f} | "
            f"{a.stats.accepted_points or 0:,} | "
            f"{a.stats.rejected_points or 0:,} | {a.stats.raw_bytes / 1e6:.1f} | "
            f"{_fmt(a.max_change, 1, '.2e', '-')} |"
        )
    lines += [
        "",
        "## Files",
        "",
        "- `overview.png`: V_C and the terminal voltage of each channel over the run, and the",
        "  shared rail (cell voltage droop).",
        "- `switching.png`: gate, drain and primary current over the first PWM pulses of the",
        "  last cycle.",
        "- `stroke.png`: displacement in periodic steady state against the reference drive.",
        "- `result.json`: every figure in SI units; `deck.cir`: the deck that was run",
        "  (self-contained: `ngspice -b deck.cir`; the reduced model writes `model.txt` and no",
        "  `switching.png`, nor does the averaged level); `waveforms.npz`: V_C, terminal and rail",
        f"  voltages resampled at {WAVEFORM_RATE_HZ / 1e3:g} kHz.",
        "",
        "Definitions: V_C is the voltage across the DEA capacitance inside the electrode",
        "resistance; charge deficit = 1 - max(V_C)/target; discharge residual = min(V_C)/target;",
        "stroke from the calibrated TS-DEA model (eq. 7 mass-spring-damper, Q an estimate);",
        "the reference drive is an ideal square wave of the target voltage at the DEA terminals.",
        "",
    ]
    return "\n".join(lines)


def _resampled(result: Result) -> dict[str, np.ndarray]:
    wave = result.waveforms
    assert wave is not None
    t = wave.time_s
    grid = np.arange(t[0], t[-1], 1.0 / WAVEFORM_RATE_HZ)
    out = {"time_s": grid}
    for name, values in wave.signals.items():
        if name.startswith(("v(vc", "v(out", "v(vbus")):
            out[name] = np.interp(grid, t, values).astype(np.float32)
    return out


def write_report(result: Result, folder: str | Path) -> Path:
    """Write the whole report folder atomically (``summary.md``, plots, ``result.json``, the
    deck); returns the folder."""
    from drive.report import plots  # heavy: matplotlib, loaded only when a report is written

    folder = Path(folder)
    scene = result.scene
    pngs: dict[str, bytes] = {}
    if scene.outputs.plots and result.waveforms is not None:
        pngs["overview.png"] = plots.overview_png(result)
        if scene.fidelity not in ("reduced", "averaged"):  # no switching detail there
            pngs["switching.png"] = plots.switching_png(result)
        if all(ch.stroke_pp_m is not None for ch in result.channels):
            pngs["stroke.png"] = plots.stroke_png(result)
    with dio.atomic_directory(folder) as tmp:
        dio.write_text_atomic(tmp / "summary.md", summary_markdown(result))
        dio.write_text_atomic(tmp / "result.json", json.dumps(result.as_dict(), indent=2) + "\n")
        if scene.fidelity == "reduced":
            dio.write_text_atomic(tmp / "model.txt", result.deck)
        else:
            dio.write_text_atomic(tmp / "deck.cir", result.deck)
        for name, data in pngs.items():
            dio.write_bytes_atomic(tmp / name, data)
        if scene.outputs.waveforms and result.waveforms is not None:
            buffer = io.BytesIO()
            np.savez_compressed(buffer, **_resampled(result))  # type: ignore[arg-type]
            dio.write_bytes_atomic(tmp / "waveforms.npz", buffer.getvalue())
    return folder
