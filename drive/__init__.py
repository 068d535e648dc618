"""drive-sim: the onboard flyback driver of a thin DEA soft robot, simulated.

The TS-DEA model of the UTS-Robot paper lives in :mod:`drive.dea`.
"""

from __future__ import annotations

import os
from importlib.metadata import PackageNotFoundError, version

BLAS_THREADS_DEFAULT = "1"
"""Threads of numpy's BLAS, unless the user set them: drive-sim's matrices are 2x2 to 4x4,
where a threaded BLAS only spins. Measured: two bench workers running the reduced model at
once took 0.16-0.19 s a run with OpenBLAS's default threads, 0.01 s with one thread each.
Takes effect only when drive is imported before numpy."""
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, BLAS_THREADS_DEFAULT)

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
        from drive.simulation import Simulation

        return Simulation
    if name in {
        "analysis",
        "circuit",
        "dea",
        "engine",
        "errors",
        "golden",
        "io",
        "levels",
        "parts",
        "report",
        "scene",
        "simulation",
        "studies",
    }:
        return importlib.import_module(f"drive.{name}")
    raise AttributeError(f"module 'drive' has no attribute {name!r}")
