"""drive-sim: the onboard flyback driver of a thin DEA soft robot, simulated.

The TS-DEA model of the UTS-Robot paper lives in :mod:`drive.dea`.
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("drive-sim")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
