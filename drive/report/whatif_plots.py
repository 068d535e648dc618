"""The plots of ``drive-sim whatif capacitance``: each metric against the active area.

One PNG per metric of :data:`PLOTS` and ``overview.png`` with all of them (matplotlib, Agg
backend), pure functions of a finished :class:`drive.studies.whatif_rows.WhatifStudy`. The
policy names and the level's label live here because both the plots and summary.md
(:mod:`drive.report.whatif`, which writes these PNGs) use them.
"""

from __future__ import annotations

import io
from typing import TYPE_CHECKING, Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt

if TYPE_CHECKING:
    from drive.studies.whatif_rows import WhatifStudy

POLICY_TEXT = {"fixed": "fixed 86 Hz", "resonance": "tracking the resonance"}
STYLE = {"fixed": ("tab:blue", "-", "o"), "resonance": ("tab:orange", "--", "s")}

PLOTS: tuple[tuple[str, str, float, str, bool], ...] = (
    # row key, axis label, scale, file, depends on the policy
    ("capacitance_F", "DEA capacitance C [nF]", 1e9, "capacitance.png", False),
    ("charge_deficit", "charge deficit [% of 220 V]", 100.0, "charge-deficit.png", True),
    (
        "discharge_residual",
        "discharge residual [% of 220 V]",
        100.0,
        "discharge-residual.png",
        True,
    ),
    ("stroke_pp_m", "effective stroke [µm pp]", 1e6, "stroke.png", True),
    ("reference_stroke_pp_m", "stroke, reference drive [µm pp]", 1e6, "reference-stroke.png", True),
    ("stroke_ratio", "effective / reference stroke [%]", 100.0, "stroke-ratio.png", True),
    (
        "stroke_x_frequency_m_per_s",
        "stroke × frequency [mm/s]",
        1e3,
        "stroke-x-frequency.png",
        True,
    ),
    ("blocking_force_N", "blocking force at 220 V [mN]", 1e3, "blocking-force.png", False),
    ("natural_frequency_Hz", "natural frequency f_n [Hz]", 1.0, "natural-frequency.png", False),
    ("cell_energy_per_cycle_J", "energy per cycle from the cell [µJ]", 1e6, "energy.png", True),
)
"""What is plotted against the active area, one PNG each (and all in overview.png)."""

AREA_LABEL = "active area, all layers as bonded [mm²]"


def _level(study: WhatifStudy) -> str:
    spec = study.spec
    return spec.fidelity if spec.fidelity == "reduced" else f"{spec.fidelity}/{spec.preset}"


def _png(fig: Any) -> bytes:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110)
    plt.close(fig)
    return buffer.getvalue()


def _area_mm2(row: dict[str, Any]) -> float:
    return float(row["total_area_m2"]) * 1e6


def _panel(
    ax: Any, study: WhatifStudy, key: str, label: str, scale: float, per_policy: bool
) -> None:
    spec = study.spec
    policies = spec.policies if per_policy else spec.policies[:1]
    for policy in policies:
        rows = [r for r in study.of(policy) if r.get(key) is not None]
        if not rows:
            continue
        colour, line, marker = STYLE[policy] if per_policy else ("tab:gray", "-", "o")
        name = POLICY_TEXT[policy] if per_policy else "geometry only (both policies)"
        ax.plot(
            [_area_mm2(r) for r in rows],
            [r[key] * scale for r in rows],
            line,
            marker=marker,
            color=colour,
            label=name,
            markersize=4,
        )
        if per_policy and key in ("stroke_pp_m", "stroke_x_frequency_m_per_s"):
            best = study.optimum(policy, key)
            if best is not None:
                ax.plot(
                    [_area_mm2(best)],
                    [best[key] * scale],
                    "*",
                    color=colour,
                    markersize=14,
                    label=f"maximum, {POLICY_TEXT[policy]}",
                )
    paper = study.paper(spec.policies[0])
    ax.axvline(_area_mm2(paper), color="tab:red", linestyle=":", label="paper's design")
    ax.set_xlabel(AREA_LABEL)
    ax.set_ylabel(label)
    ax.grid(True, alpha=0.3)
    top = ax.secondary_xaxis(
        "top",
        functions=(
            lambda a: a / _area_mm2(paper),
            lambda f: f * _area_mm2(paper),
        ),
    )
    top.set_xlabel("fraction of the paper's area [1]")


def plots(study: WhatifStudy) -> dict[str, bytes]:
    """One PNG per metric of :data:`PLOTS` and ``overview.png`` with all of them."""
    out: dict[str, bytes] = {}
    for key, label, scale, name, per_policy in PLOTS:
        fig, ax = plt.subplots(figsize=(6.4, 4.4), constrained_layout=True)
        _panel(ax, study, key, label, scale, per_policy)
        ax.set_title(label.split(" [")[0])
        ax.legend(fontsize=8)
        out[name] = _png(fig)
    fig, axes = plt.subplots(2, 5, figsize=(24, 9), constrained_layout=True)
    for ax, (key, label, scale, _name, per_policy) in zip(axes.flat, PLOTS, strict=True):
        _panel(ax, study, key, label, scale, per_policy)
    axes.flat[0].legend(fontsize=8)
    axes.flat[3].legend(fontsize=8)
    fig.suptitle(
        "TS-DEA area under the onboard driver (drive-sim whatif capacitance); "
        f"{_level(study)} level, Q = {study.spec.quality_factor:g}"
    )
    out["overview.png"] = _png(fig)
    return out
