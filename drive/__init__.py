"""drive-sim: the onboard flyback driver of a thin DEA soft robot, simulated.

The package is layered, each layer importing only those below it (a test checks this,
``tests/unit/test_import_graph.py``): ``errors``, ``io``, ``numeric``, ``parts``,
``deckguard``; ``dea`` (the TS-DEA model of the UTS-Robot paper); ``scene``; ``circuit``
(SPICE text); ``engine`` (ngspice); ``provenance``; ``analysis`` (metrics, results,
verdict); ``levels`` (the reduced and averaged models, the choice of a level);
``simulation``; ``studies``; ``golden``; ``report``; ``cli``. This module is the top:
``drive.Simulation`` and the subpackages, each imported on first use.
"""

from __future__ import annotations

import os

BLAS_THREADS_DEFAULT = "1"
"""Threads of numpy's BLAS, unless the user set them: drive-sim's matrices are 2x2 to 4x4,
where a threaded BLAS only spins. Takes effect only when drive is imported before numpy."""
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, BLAS_THREADS_DEFAULT)

__all__ = ["Simulation", "__version__"]

SUBPACKAGES = frozenset(
    {
        "analysis",
        "circuit",
        "dea",
        "engine",
        "errors",
        "golden",
        "io",
        "levels",
        "parts",
        "provenance",
        "report",
        "scene",
        "simulation",
        "studies",
    }
)
"""The names ``drive.<name>`` imports on first use."""


def __getattr__(name: str) -> object:
    """``drive.Simulation``, ``drive.__version__`` and the subpackages, imported on first use
    (``drive-sim --help`` and ``drive-sim dea`` need none of ngspice's layers)."""
    import importlib  # lazy: the facade loads nothing until asked

    if name == "Simulation":
        return importlib.import_module("drive.simulation").Simulation
    if name == "__version__":
        return importlib.import_module("drive.provenance").__version__
    if name in SUBPACKAGES:
        return importlib.import_module(f"drive.{name}")
    raise AttributeError(f"module 'drive' has no attribute {name!r}")
