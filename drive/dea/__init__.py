"""The TS-DEA model of the UTS-Robot paper (eq. 1-11, Table 2), pure functions in SI units.

- :mod:`drive.dea.params`: the cited parameter set and the fitted calibration.
- :mod:`drive.dea.statics`: eq. 1-8 in the ``as_printed`` and ``calibrated`` readings.
- :mod:`drive.dea.calibration`: the fit of the calibration and the lumped-spring check.
- :mod:`drive.dea.dynamics`: the mass-spring-damper driven by V_C(t), and the reference drive.
- :mod:`drive.dea.efficiency`: eq. 9-11.
- :mod:`drive.dea.geometry`: the elastomer geometry and everything that follows from it.

The names below are imported on first use (PEP 562), so that importing a light submodule
(:mod:`drive.dea.params`, :mod:`drive.dea.geometry`'s dataclass, which scenes read) does
not import scipy.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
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

_WHERE = {
    "QUALITY_FACTOR": "dynamics",
    "Oscillator": "dynamics",
    "oscillator": "dynamics",
    "reference_drive": "dynamics",
    "reference_stroke": "dynamics",
    "MODES": "params",
    "PAPER": "params",
    "PAPER_CALIBRATION": "params",
    "PAPER_MEASURED": "params",
    "Calibration": "params",
    "Mode": "params",
    "TSDEAParameters": "params",
    "with_overrides": "params",
    "StaticSummary": "statics",
    "summarize": "statics",
}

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


def __getattr__(name: str) -> Any:
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f"module 'drive.dea' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"drive.dea.{module}"), name)
    globals()[name] = value
    return value
