"""The findings' tables, threshold crossing and files from hand-made points (no ngspice: the
points themselves are rows of drive.studies.study_run.run_scenes, tested in test_study.py)."""

from __future__ import annotations

from pathlib import Path

import pytest

from drive.report import findings as findings_report
from drive.studies import findings


def point(supply: str, vth: float, cell: float, ratio: float, residual_pp: float) -> dict:
    return {
        "part": "grid",
        "supply": supply,
        "q2_vth_V": vth,
        "cell_V": cell,
        "q2_ksub_V": 0.1,
        "stroke_ratio": ratio,
        "discharge_residual_pp": residual_pp,
        "error": "",
    }


def made() -> findings.Findings:
    grid = []
    for supply, edge in (("cell", 3.9), ("regulator", 3.4)):
        for vth in (3.0, 3.5, 4.0):
            for cell in (3.4, 3.7):
                ratio = 1.0 if vth < edge else 0.2
                grid.append(point(supply, vth, cell, ratio, 0.0 if ratio == 1.0 else 80.0))
    return findings.Findings(grid, [], [], (3.0, 3.5, 4.0), (3.4, 3.7))


def test_grid_table_rows_are_thresholds_and_columns_cells() -> None:
    lines = findings_report.grid_table(made(), "regulator", "stroke_ratio", 100.0)
    assert lines[0] == "| Q2 Vth \\ cell | 3.4 V | 3.7 V |"
    assert lines[2] == "| 3 V | 100 | 100 |" and lines[3] == "| 3.5 V | 20 | 20 |"
    # the residual is already in percentage points: shown as it is
    res = findings_report.grid_table(made(), "regulator", "discharge_residual_pp", 1.0)
    assert res[3] == "| 3.5 V | 80 | 80 |"


def test_the_knife_edge_interpolates_the_50_percent_crossing() -> None:
    f = made()
    # 1.0 at 3.5 V, 0.2 at 4.0 V: 0.5 is crossed at 3.5 + 0.5 x (0.5/0.8) = 3.8125 V
    assert findings.knife_edge(f, "cell", 3.7) == pytest.approx(3.8125)
    assert findings.knife_edge(f, "regulator", 3.7) == pytest.approx(3.0 + 0.5 * 0.5 / 0.8)
    flat = findings.Findings(
        [point("cell", v, 3.7, 1.0, 0.0) for v in (3.0, 3.5)], [], [], (3.0, 3.5), (3.7,)
    )
    assert findings.knife_edge(flat, "cell", 3.7) is None


def test_the_summary_and_the_files(tmp_path: Path) -> None:
    f = made()
    md = findings_report.summary_md(f)
    assert "MCU on the cell (paper-demo, the paper's text)" in md
    assert "MCU on a 3.3 V regulator (paper-demo-regulated, not in the paper)" in md
    assert "is **not** a measure" in md or "does not measure the driver's stroke" in md
    out = findings_report.write(f, tmp_path / "findings")
    assert {p.name for p in out.iterdir()} >= {"summary.md", "sensitivity.csv", "stroke_map.png"}
    assert (out / "sensitivity.csv").read_text().startswith("part,supply,q2_vth_V,cell_V")
