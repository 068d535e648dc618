"""The findings: how the board's answer depends on the estimates it turns on.

``python -m drive.report.findings`` writes ``reports/findings/``: the stroke ratio and the
discharge residual of ``paper-demo`` (the MCU on the cell, the paper's text) and of
``paper-demo-regulated`` (the MCU on a 3.3 V regulator) over

* Q2's threshold across the BSS127S-7's datasheet range, VGS(th) 3.0-4.5 V at 250 µA
  (Diodes DS35476), set through the VDMOS Vto (Vth = Vto − 0.04 V in
  ``spice/bss127s.lib``), against
* the cell's state of charge, 3.0-4.2 V (generic LiPo chemistry, estimate),

at the reduced level (its own ngspice characterisation per point); then Q2's subthreshold
swing (VDMOS ksubthres 0.08-0.14 V, about 100-165 mV/decade, estimate) at the model's
threshold; then device-level spot checks of a few grid points, whose difference from the
reduced level is the grid's own error. Every point is a row of a study
(:func:`drive.studies.study_run.run_scenes`, cached: a rerun reads the finished points back).

Files: ``summary.md`` (the tables and what they say), ``sensitivity.csv`` (every point),
``stroke_map.png`` (the stroke ratio over threshold × cell voltage, one panel per supply).
"""

from __future__ import annotations

import dataclasses
import itertools
import time
from collections.abc import Callable
from typing import Any

from drive import parts, provenance
from drive.analysis.verdict import Q2_VTO_OFFSET_V
from drive.scene import model as scene_mod
from drive.scene import paths as scenepath
from drive.studies import study, study_run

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
    ``q2_ksub_V``, ``fidelity``, and the row's figures (:data:`drive.studies.row.ROW_COLUMNS`)."""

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
    rows = study_run.run_scenes(scenes, jobs=jobs, progress=progress, label="findings")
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
