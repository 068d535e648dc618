"""The TS-DEA model alone (paper eq. 1-8): its steady stroke at 86 Hz against the square
wave's amplitude, no circuit and no ngspice.

    python examples/dea_alone.py
"""

from __future__ import annotations

from drive.dea import dynamics
from drive.dea.params import PAPER

osc = dynamics.oscillator(PAPER, max_voltage_V=300.0)
for amplitude in (100.0, 150.0, 220.0, 300.0):
    stroke = dynamics.reference_stroke(PAPER, osc, amplitude, 86.0)
    print(f"{amplitude:5.0f} V square wave at 86 Hz: stroke {stroke * 1e6:6.1f} um peak to peak")
