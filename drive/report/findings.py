"""The findings' report (``reports/findings/``): ``summary.md`` (the verdict over Q2's
threshold, the cell's state of charge and the MCU's supply), ``sensitivity.csv`` and
``stroke_map.png``, from :func:`drive.studies.findings.run`.

``python -m drive.report.findings [--quick] [--jobs N] [--out FOLDER]`` runs and writes it.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np

matplotlib.use("Agg")

import matplotlib.pyplot as plt

from drive import io as dio
from drive.errors import DriveError, InputError
from drive.studies import row as row_mod
from drive.studies.findings import SUPPLIES, Findings, knife_edge, run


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


def summary_md(f: Findings) -> str:
    """``summary.md`` of the findings."""
    lines = [
        "# Findings: what the board's answer depends on",
        "",
        (
            "Made by `python -m drive.report.findings` (reduced level, its ngspice characterisation per "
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
    """``python -m drive.report.findings [--quick] [--jobs N] [--out FOLDER]``."""
    ap = argparse.ArgumentParser(
        prog="python -m drive.report.findings",
        description="Run the findings study (Q2 threshold x cell voltage x MCU supply) and write its report.",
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
        print(f"python -m drive.report.findings: input error: {err}", file=sys.stderr)
        raise SystemExit(2) from None
    except (DriveError, OSError) as err:
        print(f"python -m drive.report.findings: {err}", file=sys.stderr)
        raise SystemExit(1) from None
    print(f"findings written to {out}/")


if __name__ == "__main__":
    main()
