"""Plots (matplotlib, Agg backend). Each function returns PNG bytes; drive.io writes them."""

from __future__ import annotations

import io
import itertools
from typing import TYPE_CHECKING

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np

from drive.analysis.stroke import dea_parameters
from drive.dea import dynamics
from drive.dea.params import PAPER_MEASURED, PAPER_VOLTAGE_V

if TYPE_CHECKING:
    from drive.analysis.result import Result


def _png(fig: plt.Figure) -> bytes:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=120)
    plt.close(fig)
    return buffer.getvalue()


def voltage_sweep_png(voltages_V: np.ndarray, sweep: dict[str, dict[str, np.ndarray]]) -> bytes:
    """Displacement and blocking force against voltage (the paper's Fig. 4a-b)."""
    fig, (ax_d, ax_f) = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    styles = {"as_printed": ("tab:gray", "--"), "calibrated": ("tab:blue", "-")}
    for mode, data in sweep.items():
        colour, line = styles.get(mode, ("k", "-"))
        ax_d.plot(
            voltages_V, data["displacement_m"] * 1e6, line, color=colour, label=f"model, {mode}"
        )
        ax_f.plot(
            voltages_V, data["blocking_force_N"] * 1e3, line, color=colour, label=f"model, {mode}"
        )
    ax_d.plot(
        [PAPER_VOLTAGE_V],
        [PAPER_MEASURED["displacement_m"].value * 1e6],
        "o",
        color="tab:red",
        label="paper, measured maximum",
    )
    ax_f.plot(
        [PAPER_VOLTAGE_V],
        [PAPER_MEASURED["blocking_force_N"].value * 1e3],
        "o",
        color="tab:red",
        label="paper, measured maximum",
    )
    ax_d.set(
        xlabel="voltage U [V]", ylabel="static displacement [µm]", title="Displacement (Fig. 4a)"
    )
    ax_f.set(xlabel="voltage U [V]", ylabel="blocking force [mN]", title="Blocking force (Fig. 4b)")
    for ax in (ax_d, ax_f):
        ax.grid(True, alpha=0.3)
        ax.set_xlim(0, 1.04 * float(voltages_V[-1]))
        ax.set_ylim(bottom=0)
        ax.legend(loc="upper left", fontsize=8)
    fig.suptitle(
        "TS-DEA statics: model readings against the paper's 220 V maxima "
        "(Fig. 4 curves are not digitised)",
        fontsize=9,
    )
    return _png(fig)


# Run reports ---------------------------------------------------------------------
def _envelope(t: np.ndarray, y: np.ndarray, bins: int = 3000) -> tuple[np.ndarray, np.ndarray]:
    """Min-max envelope of a long signal: two points per bin, no peak lost."""
    if t.size <= 2 * bins:
        return t, y
    edges = np.linspace(t[0], t[-1], bins + 1)
    idx = np.clip(np.searchsorted(t, edges), 0, t.size)
    ts, ys = [], []
    for a, b in itertools.pairwise(idx):
        if b <= a:
            continue
        seg = y[a:b]
        lo, hi = int(np.argmin(seg)), int(np.argmax(seg))
        for k in sorted((lo, hi)):
            ts.append(t[a + k])
            ys.append(seg[k])
    return np.asarray(ts), np.asarray(ys)


def overview_png(result: Result) -> bytes:
    """V_C and terminal voltage per channel over the run, and the shared rail."""
    wave = result.waveforms
    assert wave is not None, "the result holds no waveforms"
    scene = result.scene
    n = len(result.channels)
    fig, axes = plt.subplots(
        n + 1, 1, figsize=(10, 2.6 * (n + 1)), sharex=True, constrained_layout=True
    )
    t = wave.time_s
    for ax, ch in zip(axes[:-1], result.channels, strict=True):
        k = ch.channel_id
        tt, vo = _envelope(t, wave[f"v(out{k})"])
        ax.plot(tt * 1e3, vo, color="tab:gray", lw=0.7, label="terminal V(out) (C1)")
        tt, vc = _envelope(t, wave[f"v(vc{k})"])
        label = f"V_C (inside {scene.load.resistance_ohm / 1e6:g} Mohm)"
        ax.plot(tt * 1e3, vc, color="tab:blue", lw=1.2, label=label)
        ax.axhline(scene.target_voltage_V, color="tab:red", ls="--", lw=0.8, label="target")
        ax.set_ylabel(f"channel {k} [V]")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="lower right", fontsize=8)
        ax.set_title(
            f"channel {k}: V_C peak {ch.final.v_c_peak_V:.1f} V, "
            f"residual {ch.final.discharge_residual(scene.target_voltage_V) * 100:.1f} %",
            fontsize=9,
        )
    ax = axes[-1]
    tt, vb = _envelope(t, wave["v(vbus)"])
    ax.plot(tt * 1e3, vb, color="tab:green", lw=0.8)
    ax.axhline(scene.cell.open_circuit_voltage_V, color="k", ls=":", lw=0.8, label="cell EMF")
    ax.set_ylabel("rail V(vbus) [V]")
    ax.set_xlabel("time [ms]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    ax.set_title(
        f"shared cell rail: {result.vbus_min_V:.3f} to {result.vbus_max_V:.3f} V", fontsize=9
    )
    fig.suptitle(f"{scene.name}: {scene.description}", fontsize=10)
    return _png(fig)


def switching_png(result: Result) -> bytes:
    """Gate, drain and primary current over the first PWM pulses of the last cycle."""
    wave = result.waveforms
    assert wave is not None, "the result holds no waveforms"
    scene = result.scene
    ch = result.channels[0]
    k = ch.channel_id
    channel = next(c for c in scene.active_channels if c.id == k)
    period = 1.0 / channel.charge.pwm_frequency_Hz
    start = ch.final.start_s
    w = wave.window(start, start + 6 * period)
    t_us = (w.time_s - start) * 1e6
    panels = []
    if w.has(f"v(x{k}.g1)"):
        panels.append((f"v(x{k}.g1)", "Q1 gate [V]", "tab:purple"))
    if w.has(f"v(x{k}.drain)"):
        panels.append((f"v(x{k}.drain)", "Q1 drain [V]", "tab:orange"))
    panels.append((f"i(v.x{k}.vip)", "primary current [A]", "tab:blue"))
    panels.append((f"v(out{k})", "terminal V(out) [V]", "tab:gray"))
    fig, axes = plt.subplots(
        len(panels), 1, figsize=(10, 2.0 * len(panels)), sharex=True, constrained_layout=True
    )
    for ax, (name, label, colour) in zip(axes, panels, strict=True):
        ax.plot(t_us, w[name], color=colour, lw=0.9)
        ax.set_ylabel(label, fontsize=8)
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel(f"time from the start of cycle {ch.final.index + 1} [us]")
    fig.suptitle(
        f"{scene.name}, channel {k}: first PWM pulses of the last cycle "
        f"({channel.charge.on_time_s * 1e6:g} us on, {channel.charge.pwm_frequency_Hz / 1e3:g} kHz)",
        fontsize=10,
    )
    return _png(fig)


def stroke_png(result: Result) -> bytes:
    """Displacement in periodic steady state against the reference drive."""
    wave = result.waveforms
    assert wave is not None, "the result holds no waveforms"
    scene = result.scene
    params = dea_parameters(scene)
    period = scene.period_s
    n = 2048
    grid = np.arange(n) * (period / n)
    fig, (ax_v, ax_x) = plt.subplots(2, 1, figsize=(10, 6), sharex=True, constrained_layout=True)
    vmax = max(
        1.5 * scene.target_voltage_V, max(ch.final.v_c_peak_V for ch in result.channels) * 1.01
    )
    osc = dynamics.oscillator(params, quality_factor=result.quality_factor, max_voltage_V=vmax)
    _, v_ref, _ = dynamics.reference_drive(
        params, grid, scene.target_voltage_V, scene.actuation_frequency_Hz
    )
    x_ref = osc.periodic_response(v_ref, period)
    ax_v.plot(grid * 1e3, v_ref, "k--", lw=1, label="reference drive V_C")
    ax_x.plot(
        grid * 1e3,
        (x_ref - x_ref.mean()) * 1e6,
        "k--",
        lw=1,
        label=f"reference: {np.ptp(x_ref) * 1e6:.0f} um pp",
    )
    for ch in result.channels:
        k = ch.channel_id
        start = ch.final.start_s
        v = np.interp(start + grid, wave.time_s, wave[f"v(vc{k})"])
        x = osc.periodic_response(v, period)
        ax_v.plot(grid * 1e3, v, lw=1.2, label=f"channel {k} V_C")
        ax_x.plot(
            grid * 1e3,
            (x - x.mean()) * 1e6,
            lw=1.2,
            label=f"channel {k}: {np.ptp(x) * 1e6:.0f} um pp",
        )
    ax_v.set_ylabel("V_C [V]")
    ax_x.set_ylabel("displacement about the mean [um]")
    ax_x.set_xlabel("time within the cycle [ms]")
    for ax in (ax_v, ax_x):
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    fig.suptitle(
        f"{scene.name}: TS-DEA stroke in periodic steady state at {scene.actuation_frequency_Hz:g} Hz "
        f"(calibrated model, Q = {result.quality_factor:g})",
        fontsize=10,
    )
    return _png(fig)


def pareto_png(rows: list[dict[str, object]]) -> bytes:
    """Wall time against error, one mark per grid run, a panel per metric (log-log).

    Runs with zero error (each scene's reference against itself) sit on the panel's floor."""
    panels = [
        ("err_charge_deficit_pp", "charge deficit error [pp]", 1.0),
        ("err_v_c_peak_rel", "V_C peak error [%]", 100.0),
        ("err_stroke_floored", "stroke error [% of max(stroke, 1 µm)]", 100.0),
    ]
    budgets = {
        "err_charge_deficit_pp": (0.2, 1.0),
        "err_v_c_peak_rel": (0.3, 1.0, 2.0),
        "err_stroke_floored": (0.5, 2.0),
    }
    grid = [r for r in rows if r.get("group") == "grid" and not r.get("error")]
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.8), constrained_layout=True)
    markers = {"device": "o", "switch": "s", "averaged": "D", "reduced": "^"}
    colours = {
        "reference": "black",
        "reference/2": "tab:gray",
        "reference+1mV": "dimgray",
        "reference-1mV": "dimgray",
        "naive": "tab:red",
        "accurate": "tab:blue",
        "fast": "tab:orange",
        "-": "tab:green",
    }
    floor = 1e-4
    for ax, (column, label, scale) in zip(axes, panels, strict=True):
        seen = set()
        for r in grid:
            value = r.get(column)
            wall = r.get("wall_s")
            if value is None or wall is None:
                continue
            y = max(float(value) * scale, floor)  # type: ignore[arg-type]
            key = (r["fidelity"], r["preset"])
            name = f"{r['fidelity']}/{r['preset']}" if key not in seen else None
            seen.add(key)
            ax.scatter(
                [float(wall)],  # type: ignore[arg-type]
                [y],
                marker=markers.get(str(r["fidelity"]), "x"),
                color=colours.get(str(r["preset"]), "tab:purple"),
                label=name,
                alpha=0.8,
            )
        for b in budgets[column]:
            ax.axhline(b, color="tab:gray", lw=0.8, ls=":")
        ax.set(xscale="log", yscale="log", xlabel="wall time [s]", ylabel=label)
        ax.set_ylim(bottom=floor * 0.7)
        ax.grid(True, which="both", alpha=0.25)
    axes[0].legend(fontsize=7, loc="upper right")
    fig.suptitle(
        "drive-sim bench: one mark per run; dotted lines are the error budgets; "
        f"zero errors are drawn at {floor:g}"
    )
    return _png(fig)
