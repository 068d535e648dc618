"""The figures of ``drive-sim stress``: the heat maps of the pairs of axes and the sweeps.

Each function takes the study's rows and returns PNG bytes (matplotlib, Agg backend), the
verdict as the colour of each cell; :func:`drive.report.stress.write` puts them in the
study's folder.
"""

from __future__ import annotations

import io
import math
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
from matplotlib.colors import ListedColormap
from matplotlib.patches import Patch

from drive.report.stress_rows import _axis_text, _same
from drive.studies.stress_plan import AXES
from drive.studies.stress_verdict import VERDICTS, _groups

COLOURS = {
    "ok": "#4caf50",
    "recovered": "#2196f3",
    "out-of-rating": "#ff9800",
    "refused": "#9e9e9e",
    "failed": "#e53935",
}
"""Verdict colours of the heat maps."""


def heat_map_png(rows: list[dict[str, Any]], x: str, y: str) -> bytes:
    """The verdict of each point of a map as a coloured cell, V_C peak written in it."""

    ax_x, ax_y = AXES[x], AXES[y]
    group = f"map:{x}×{y}"
    mine = [r for r in rows if group in _groups(r)]
    xs = [v for v in ax_x.coarse if any(_same(r.get(x), v) for r in mine)] or list(ax_x.coarse)
    ys = [v for v in ax_y.coarse if any(_same(r.get(y), v) for r in mine)] or list(ax_y.coarse)
    grid = [[math.nan] * len(xs) for _ in ys]
    fig, ax = plt.subplots(figsize=(1.3 * len(xs) + 2.8, 0.9 * len(ys) + 1.8), layout="constrained")
    cmap = ListedColormap([COLOURS[v] for v in VERDICTS])
    for j, vy in enumerate(ys):
        for i, vx in enumerate(xs):
            row = next((r for r in mine if _same(r.get(x), vx) and _same(r.get(y), vy)), None)
            if row is None:
                continue
            grid[j][i] = VERDICTS.index(row["verdict"])
            peak = row.get("v_c_peak_V")
            text = row["verdict"] if peak is None else f"{row['verdict']}\n{peak:.0f} V"
            ax.text(i, j, text, ha="center", va="center", fontsize=7)
    ax.imshow(grid, cmap=cmap, vmin=-0.5, vmax=len(VERDICTS) - 0.5, origin="lower", aspect="auto")
    ax.set_xticks(range(len(xs)), [_axis_text(ax_x, v) for v in xs])
    ax.set_yticks(range(len(ys)), [_axis_text(ax_y, v) for v in ys])
    ax.set_xlabel(f"{ax_x.label} [{ax_x.unit}]")
    ax.set_ylabel(f"{ax_y.label} [{ax_y.unit}]")
    ax.set_title(
        f"drive-sim stress: {ax_x.label} × {ax_y.label}\n(verdict, V_C peak of the last cycle)",
        fontsize=9,
    )
    return _with_legend_png(fig, ax)


def sweeps_png(rows: list[dict[str, Any]]) -> bytes:
    """The one-at-a-time sweeps: one row of coloured cells per axis."""

    axes = [a for a in AXES.values() if any(f"sweep:{a.key}" in _groups(r) for r in rows)]
    width = max((len(a.sweep) for a in axes), default=1)
    fig, ax = plt.subplots(
        figsize=(1.2 * width + 3.5, 0.6 * max(len(axes), 1) + 1.5), layout="constrained"
    )
    for j, axis in enumerate(axes):
        mine = [r for r in rows if f"sweep:{axis.key}" in _groups(r)]
        for i, value in enumerate(axis.sweep):
            row = next((r for r in mine if _same(r.get(axis.key), value)), None)
            if row is None:
                continue
            ax.add_patch(
                plt.Rectangle((i - 0.45, j - 0.4), 0.9, 0.8, color=COLOURS[row["verdict"]])
            )
            ax.text(i, j, _axis_text(axis, value), ha="center", va="center", fontsize=7)
    ax.set_xlim(-0.6, width - 0.4)
    ax.set_ylim(-0.6, len(axes) - 0.4)
    ax.set_yticks(range(len(axes)), [f"{a.label} [{a.unit}]" for a in axes], fontsize=8)
    ax.set_xticks([])
    ax.set_title(
        "drive-sim stress: one axis at a time around the baseline (verdict colour)", fontsize=9
    )
    return _with_legend_png(fig, ax)


def _with_legend_png(fig: Any, ax: Any) -> bytes:
    """The figure as PNG bytes, with the verdicts' colour legend beside ``ax`` (closed)."""

    ax.legend(
        handles=[Patch(color=COLOURS[v], label=v) for v in VERDICTS],
        loc="upper left",
        bbox_to_anchor=(1.01, 1.0),
        fontsize=7,
    )
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110)
    plt.close(fig)
    return buffer.getvalue()
