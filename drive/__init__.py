"""drive-sim: the onboard flyback driver of a thin DEA soft robot, simulated.

The TS-DEA model of the UTS-Robot paper lives in :mod:`drive.dea`.
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("drive-sim")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"

__all__ = ["Simulation", "__version__"]


def __getattr__(name: str) -> object:
    """``drive.Simulation`` and the submodules, imported on first use (PySpice is slow
    to import, and ``drive-sim dea`` does not need it)."""
    import importlib

    if name == "Simulation":
        from drive.pipeline import Simulation

        return Simulation
    if name in {"scene", "pipeline", "circuit", "engine", "analysis", "dea", "parts", "report"}:
        return importlib.import_module(f"drive.{name}")
    raise AttributeError(f"module 'drive' has no attribute {name!r}")
