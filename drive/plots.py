"""Plots (matplotlib, Agg backend). Each function returns PNG bytes; drive.io writes them."""

from __future__ import annotations

import io

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from drive.dea.params import PAPER_MEASURED, PAPER_VOLTAGE_V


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
