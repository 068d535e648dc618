"""The same scene at two levels of the fidelity ladder, side by side.

    python examples/two_levels.py

The reduced level (Python) and the averaged level (ngspice, a cycle-averaged flyback) are
both calibrated from the device models; the bench (``drive-sim bench``) measures how far
each is from the device-level reference.
"""

from __future__ import annotations

import dataclasses

from drive.scene.model import resolve
from drive.simulation import Simulation

base = resolve("paper-demo")
for fidelity in ("reduced", "averaged"):
    result = Simulation(dataclasses.replace(base, fidelity=fidelity, preset="accurate")).run()
    ch = result.channels[0]
    print(
        f"{fidelity:9s} V_C peak {ch.final.v_c_peak_V:7.2f} V  "
        f"stroke {ch.stroke_pp_m * 1e6:6.1f} um  ({result.wall_s:.2f} s)"
    )
