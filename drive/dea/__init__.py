"""The TS-DEA model of the UTS-Robot paper (eq. 1-11, Table 2), pure functions in SI units.

- :mod:`drive.dea.params`: the cited parameter set and the fitted calibration.
- :mod:`drive.dea.statics`: eq. 1-8 in the ``as_printed`` and ``calibrated`` readings.
- :mod:`drive.dea.calibration`: the fit of the calibration and the lumped-spring check.
- :mod:`drive.dea.dynamics`: the mass-spring-damper driven by V_C(t), and the reference drive.
- :mod:`drive.dea.efficiency`: eq. 9-11.
"""

from __future__ import annotations

from drive.dea.dynamics import (
    QUALITY_FACTOR,
    Oscillator,
    oscillator,
    reference_drive,
    reference_stroke,
)
from drive.dea.params import (
    MODES,
    PAPER,
    PAPER_CALIBRATION,
    PAPER_MEASURED,
    Calibration,
    Mode,
    TSDEAParameters,
    with_overrides,
)
from drive.dea.statics import StaticSummary, summarize

__all__ = [
    "MODES",
    "PAPER",
    "PAPER_CALIBRATION",
    "PAPER_MEASURED",
    "QUALITY_FACTOR",
    "Calibration",
    "Mode",
    "Oscillator",
    "StaticSummary",
    "TSDEAParameters",
    "oscillator",
    "reference_drive",
    "reference_stroke",
    "summarize",
    "with_overrides",
]
