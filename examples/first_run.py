"""Run the default scene (the paper's board) at the reduced level and write its report.

    python examples/first_run.py [REPORT_FOLDER]

The reduced level runs in Python from tables characterised on the device models (shipped
for the built-in scenes), so this takes about a second; ``fidelity="device"`` runs the
device models in ngspice instead (about a minute).
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

from drive.report.run import write_report
from drive.scene.model import resolve
from drive.simulation import Simulation

scene = dataclasses.replace(resolve("paper-demo"), fidelity="reduced")
result = Simulation(scene).run()
ch = result.channels[0]
print(result.verdict(ch).sentence)
print(f"V_C peak {ch.final.v_c_peak_V:.2f} V, stroke ratio {ch.stroke_ratio:.3f}")
if len(sys.argv) > 1:
    folder = write_report(result, Path(sys.argv[1]))
    print(f"report in {folder}")
