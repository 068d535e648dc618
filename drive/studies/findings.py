"""The findings: how the board's answer depends on the estimates it turns on.

``python -m drive.studies.findings`` writes ``reports/findings/``: the stroke ratio and the
discharge residual of ``paper-demo`` (the MCU on the cell, the paper's text) and of
``paper-demo-regulated`` (the MCU on a 3.3 V regulator) over

* Q2's threshold across the BSS127S-7's datasheet range, VGS(th) 3.0-4.5 V at 250 µA
  (Diodes DS35476), set through the VDMOS Vto (Vth = Vto − 0.04 V in
  ``spice/bss127s.lib``), against
* the cell's state of charge, 3.0-4.2 V (generic LiPo chemistry, estimate),

at the reduced level (its own ngspice characterisation per point); then Q2's subthreshold
swing (VDMOS ksubthres 0.08-0.14 V, about 100-165 mV/decade, estimate) at the model's
threshold; then device-level spot checks of a few grid points, whose difference from the
reduced level is the grid's own error. Every point is a row of a sweep (:mod:`drive.studies.study`,
cached: a rerun reads the finished points back).

Files: ``summary.md`` (the tables and what they say), ``sensitivity.csv`` (every point),
``stroke_map.png`` (the stroke ratio over threshold × cell voltage, one panel per supply).
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import math
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from drive import io as dio
from drive import parts, provenance
from drive.analysis.verdict import Q2_VTO_OFFSET_V
from drive.errors import DriveError, InputError
from drive.scene import model as scene_mod
from drive.scene import paths as scenepath
from drive.studies import row as row_mod
from drive.studies import study

THRESHOLDS_V = (3.0, 3.25, 3.5, 3.75, 4.0, 4.5)
"""Q2 thresholds of the grid [V]: the datasheet's 3.0-4.5 V, finer near the gate voltages."""

CELLS_V = (3.0, 3.4, 3.7, 4.2)
"""Cell EMFs of the grid [V]: empty, low, nominal, full."""

SUBTHRESHOLD_V = (0.08, 0.1, 0.12, 0.14)
"""Q2 VDMOS ksubthres values [V] (about 98, 121, 144, 167 mV/decade from 2.5 to 25 µA at
VDS 10 V, by a DC sweep of ``spice/bss127s.lib``)."""

SUPPLIES = {"cell": "paper-demo", "regulator": "paper-demo-regulated"}
"""The two readings of the MCU's supply and the built-in scene of each."""

SPOT_CHECKS: tuple[tuple[str, float, float], ...] = (
    ("cell", 3.5, 3.7),
    ("cell", 3.5, 3.4),
    ("cell", 4.0, 4.2),
    ("regulator", 3.5, 3.7),
    ("regulator", 3.25, 3.7),
)
"""Grid points run again at device level (preset accurate): (supply, Q2 Vth [V], cell [V])."""

QUICK_THRESHOLDS_V = (3.25, 3.75)
QUICK_CELLS_V = (3.7,)
"""The grid of ``--quick`` (a test of the plumbing, four reduced points, no spot checks)."""

Progress = Callable[[str], None]


@dataclasses.dataclass
class Findings:
    """The points of the findings, each a dict: ``supply``, ``q2_vth_V``, ``cell_V``,
    ``q2_ksub_V``, ``fidelity``, and the row's figures (:data:`drive.studies.row_mod.ROW_COLUMNS`)."""

    grid: list[dict[str, Any]]
    subthreshold: list[dict[str, Any]]
    spots: list[dict[str, Any]]
    thresholds_V: tuple[float, ...]
    cells_V: tuple[float, ...]
    wall_s: float = 0.0
    info: dict[str, str] = dataclasses.field(default_factory=dict)

    def point(self, supply: str, vth: float, cell: float) -> dict[str, Any] | None:
        """The grid point at ``(supply, vth, cell)``, or None."""
        for p in self.grid:
            if p["supply"] == supply and _near(p["q2_vth_V"], vth) and _near(p["cell_V"], cell):
                return p
        return None


def _near(a: float, b: float) -> bool:
    return abs(a - b) < 1e-9


def _scene(supply: str, vth: float, cell: float, ksub: float | None = None) -> scene_mod.Scene:
    changes: dict[str, Any] = {
        "parts.q2_vto_V": round(vth + Q2_VTO_OFFSET_V, 6),
        "cell.open_circuit_voltage_V": cell,
    }
    if ksub is not None:
        changes["parts.q2_subthreshold_V"] = ksub
    return scenepath.with_changes(scene_mod.resolve(SUPPLIES[supply]), changes)


def run(
    *,
    quick: bool = False,
    jobs: int | None = None,
    progress: Progress | None = None,
    spot_checks: bool = True,
) -> Findings:
    """Run the grid, the subthreshold points and the spot checks (see the module)."""
    start = time.perf_counter()
    thresholds = QUICK_THRESHOLDS_V if quick else THRESHOLDS_V
    cells = QUICK_CELLS_V if quick else CELLS_V
    labels: list[dict[str, Any]] = []
    scenes: list[scene_mod.Scene] = []
    for supply in SUPPLIES:
        for vth in thresholds:
            for cell in cells:
                labels.append({"part": "grid", "supply": supply, "q2_vth_V": vth, "cell_V": cell})
                scenes.append(_scene(supply, vth, cell))
    if not quick:
        model_vth = parts.subckt_defaults("bss127s.lib", "bss127s")["vto"] - Q2_VTO_OFFSET_V
        for supply in SUPPLIES:
            for ksub in SUBTHRESHOLD_V:
                labels.append(
                    {
                        "part": "subthreshold",
                        "supply": supply,
                        "q2_vth_V": model_vth,
                        "cell_V": 3.7,
                        "q2_ksub_V": ksub,
                    }
                )
                scenes.append(_scene(supply, model_vth, 3.7, ksub))
    scenes = [study.with_level(s, "reduced", None) for s in scenes]
    if spot_checks and not quick:
        for supply, vth, cell in SPOT_CHECKS:
            labels.append({"part": "spot", "supply": supply, "q2_vth_V": vth, "cell_V": cell})
            scenes.append(study.with_level(_scene(supply, vth, cell), "device", "accurate"))
    rows = study.run_scenes(scenes, jobs=jobs, progress=progress, label="findings")
    points = []
    for lab, sc, row in zip(labels, scenes, rows, strict=True):
        points.append(
            {**lab, "q2_ksub_V": lab.get("q2_ksub_V", 0.1), **row, "fidelity": sc.fidelity}
        )
    return Findings(
        grid=[p for p in points if p["part"] == "grid"],
        subthreshold=[p for p in points if p["part"] == "subthreshold"],
        spots=[p for p in points if p["part"] == "spot"],
        thresholds_V=tuple(thresholds),
        cells_V=tuple(cells),
        wall_s=time.perf_counter() - start,
        info=provenance.machine(),
    )


# Text ----------------------------------------------------------------------------------
def _pct(x: Any, scale: float = 100.0) -> str:
    if not isinstance(x, int | float) or math.isnan(x):
        return "-"
    return f"{x * scale:.0f}"


def grid_table(f: Findings, supply: str, column: str, scale: float) -> list[str]:
    """A markdown table of ``column`` (× ``scale``) over Q2's threshold (rows) and the cell
    voltage (columns) for one supply."""
    head = "| Q2 Vth \\ cell | " + " | ".join(f"{c:g} V" for c in f.cells_V) + " |"
    lines = [head, "|---" * (len(f.cells_V) + 1) + "|"]
    for vth in f.thresholds_V:
        cells = []
        for c in f.cells_V:
            p = f.point(supply, vth, c)
            cells.append("-" if p is None or p.get("error") else _pct(p.get(column), scale))
        lines.append(f"| {vth:g} V | " + " | ".join(cells) + " |")
    return lines


def knife_edge(f: Findings, supply: str, cell: float) -> float | None:
    """The Q2 threshold where the stroke ratio crosses 0.5 at one cell voltage [V], by
    linear interpolation over the grid (None when it does not cross)."""
    pts = [f.point(supply, v, cell) for v in f.thresholds_V]
    xs = [
        (v, p["stroke_ratio"])
        for v, p in zip(f.thresholds_V, pts, strict=True)
        if p and isinstance(p.get("stroke_ratio"), float)
    ]
    for (v0, r0), (v1, r1) in itertools.pairwise(xs):
        if (r0 - 0.5) * (r1 - 0.5) <= 0 and r0 != r1:
            return v0 + (0.5 - r0) * (v1 - v0) / (r1 - r0)
    return None


def summary_md(f: Findings) -> str:
    """``summary.md`` of the findings."""
    lines = [
        "# Findings: what the board's answer depends on",
        "",
        (
            "Made by `python -m drive.studies.findings` (reduced level, its ngspice characterisation per "
            "point; device-level spot checks at the end). Every figure below is from that run."
        ),
        "",
        (
            "The paper says the microcontroller and the flyback are both powered by the 3.7 V "
            "battery and lists no regulator (Table 1), so `paper-demo` puts the LPC1102, and with "
            "it the gates of Q1 and Q2, on the raw cell. `paper-demo-regulated` is the same board "
            "with a 3.3 V regulator for the MCU, which the paper does not describe. Q2's gate "
            "voltage decides the discharge: the BSS127S-7's threshold is 3.0-4.5 V (DS35476) and "
            "no typical value is published; the model's is 3.48 V."
        ),
        "",
    ]
    for supply in SUPPLIES:
        title = (
            "MCU on the cell (paper-demo, the paper's text)"
            if supply == "cell"
            else "MCU on a 3.3 V regulator (paper-demo-regulated, not in the paper)"
        )
        lines += [f"## {title}", "", "Stroke ratio [% of the bench drive's stroke]:", ""]
        lines += grid_table(f, supply, "stroke_ratio", 100.0)
        lines += [
            "",
            "Discharge residual [% of the 220 V target left at the end of the discharge]:",
            "",
        ]
        lines += grid_table(f, supply, "discharge_residual_pp", 1.0)
        edges = []
        for c in f.cells_V:
            e = knife_edge(f, supply, c)
            edges.append(f"{c:g} V: {'none in range' if e is None else f'{e:.2f} V'}")
        lines += [
            "",
            "Q2 threshold where the stroke ratio crosses 50 %, by cell voltage: "
            + "; ".join(edges)
            + ".",
            "",
        ]
    if f.subthreshold:
        lines += [
            "## Q2's subthreshold swing (model threshold 3.48 V, cell 3.7 V)",
            "",
            "| supply | ksubthres [V] | stroke ratio [%] | residual [%] |",
            "|---|---|---|---|",
        ]
        for p in f.subthreshold:
            lines.append(
                f"| {p['supply']} | {p['q2_ksub_V']:g} | "
                f"{_pct(p.get('stroke_ratio'))} | {_pct(p.get('discharge_residual_pp'), 1.0)} |"
            )
        lines += [
            "",
            (
                "VDMOS ksubthres 0.08, 0.1, 0.12 and 0.14 V give about 98, 121, 144 and 167 "
                "mV/decade between 2.5 and 25 µA at VDS 10 V (a DC sweep of spice/bss127s.lib; "
                "the threshold at 250 µA also moves, by about -0.02 V per 0.01 V of ksubthres)."
            ),
            "",
        ]
    if f.spots:
        lines += [
            "## Device-level spot checks (preset accurate) against the reduced grid",
            "",
            "| supply | Q2 Vth | cell | stroke ratio device / reduced [%] | residual device / reduced [%] |",
            "|---|---|---|---|---|",
        ]
        for s in f.spots:
            g = f.point(s["supply"], s["q2_vth_V"], s["cell_V"]) or {}
            lines.append(
                f"| {s['supply']} | {s['q2_vth_V']:g} V | {s['cell_V']:g} V | "
                f"{_pct(s.get('stroke_ratio'))} / {_pct(g.get('stroke_ratio'))} | "
                f"{_pct(s.get('discharge_residual_pp'), 1.0)} / {_pct(g.get('discharge_residual_pp'), 1.0)} |"
            )
        lines.append("")
    failed = [p for p in (*f.grid, *f.subthreshold, *f.spots) if p.get("error")]
    if failed:
        lines += ["## Points that failed", ""]
        lines += [
            f"- {p['supply']} Vth {p['q2_vth_V']:g} V cell {p['cell_V']:g} V: {p['error']}"
            for p in failed
        ]
        lines.append("")
    lines += [
        "## What the paper does and does not show",
        "",
        (
            "- It shows the robot moving untethered at 0.5 mm/s against 12.36 mm/s for the bare "
            "robot on the bench amplifier; the two ran on different substrates (acrylic against "
            "the polyimide carrying the electronics) and the paper's Table 3 shows a 0.5-1 g "
            "payload alone cuts the speed to 4.7-4.0 mm/s. The speed ratio therefore does not "
            "measure the driver's stroke, and these findings do not use it as a validation."
        ),
        (
            "- It does not give the BSS127S-7's threshold on the board, the cell's state of charge "
            "during the runs, or a regulator: the answer turns on the first two (above) and on "
            "the third only through the gate voltage."
        ),
        "",
        f"Run: {f.wall_s:.0f} s; " + ", ".join(f"{k} {v}" for k, v in sorted(f.info.items())),
        "",
    ]
    return "\n".join(lines)


def sensitivity_csv(f: Findings) -> str:
    """Every point of the findings as CSV."""
    cols = ["part", "supply", "q2_vth_V", "cell_V", "q2_ksub_V", *row_mod.ROW_COLUMNS]
    return dio.csv_text([*f.grid, *f.subthreshold, *f.spots], cols, exact=True)


def stroke_map(f: Findings, path: Path) -> None:
    """``stroke_map.png``: the stroke ratio over Q2's threshold × the cell voltage, one
    panel per supply, each grid point labelled with its value."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2), sharey=True, layout="constrained")
    for ax, supply in zip(axes, SUPPLIES, strict=True):
        z = np.full((len(f.thresholds_V), len(f.cells_V)), np.nan)
        for i, v in enumerate(f.thresholds_V):
            for j, c in enumerate(f.cells_V):
                p = f.point(supply, v, c)
                if p and isinstance(p.get("stroke_ratio"), float):
                    z[i, j] = 100 * p["stroke_ratio"]
        mesh = ax.pcolormesh(
            np.arange(len(f.cells_V) + 1) - 0.5,
            np.arange(len(f.thresholds_V) + 1) - 0.5,
            z,
            vmin=0,
            vmax=100,
            cmap="viridis",
        )
        for i in range(z.shape[0]):
            for j in range(z.shape[1]):
                if not np.isnan(z[i, j]):
                    ax.text(j, i, f"{z[i, j]:.0f}", ha="center", va="center",
                            color="white" if z[i, j] < 60 else "black", fontsize=10)  # fmt: skip
        ax.set_xticks(range(len(f.cells_V)), [f"{c:g}" for c in f.cells_V])
        ax.set_yticks(range(len(f.thresholds_V)), [f"{v:g}" for v in f.thresholds_V])
        ax.set_xlabel("cell EMF [V]")
        ax.set_title(
            "MCU on the cell (paper-demo)" if supply == "cell" else "MCU on 3.3 V regulator"
        )
    axes[0].set_ylabel("Q2 threshold VGS(th) at 250 µA [V]")
    fig.colorbar(mesh, ax=axes, label="stroke ratio [% of the bench drive]")
    fig.suptitle("Stroke at 86 Hz over Q2's datasheet threshold range and the cell's charge")
    fig.savefig(path, dpi=120)
    plt.close(fig)


def write(f: Findings, folder: Path) -> Path:
    """Write the findings into ``folder``, replaced whole."""
    with dio.atomic_directory(folder) as tmp:
        dio.write_text_atomic(tmp / "summary.md", summary_md(f))
        dio.write_text_atomic(tmp / "sensitivity.csv", sensitivity_csv(f))
        stroke_map(f, tmp / "stroke_map.png")
    return folder


def main(argv: Sequence[str] | None = None) -> None:
    """``python -m drive.studies.findings [--quick] [--jobs N] [--out FOLDER]``."""
    ap = argparse.ArgumentParser(
        prog="python -m drive.studies.findings", description=__doc__.split("\n")[0]
    )
    ap.add_argument("--quick", action="store_true", help="four reduced points (a plumbing test)")
    ap.add_argument("--jobs", type=int, default=None, help="worker processes [default: cores]")
    ap.add_argument("--out", default=None, help="folder [default: reports/findings]")
    args = ap.parse_args(argv)

    out = Path(args.out) if args.out else Path("reports") / "findings"
    try:
        dio.check_out_folder(out)
        f = run(
            quick=args.quick,
            jobs=args.jobs,
            progress=lambda s: print(s, file=sys.stderr, flush=True),
        )
        write(f, out)
    except InputError as err:
        print(f"python -m drive.studies.findings: input error: {err}", file=sys.stderr)
        raise SystemExit(2) from None
    except (DriveError, OSError) as err:
        print(f"python -m drive.studies.findings: {err}", file=sys.stderr)
        raise SystemExit(1) from None
    print(f"findings written to {out}/")


if __name__ == "__main__":
    main()
