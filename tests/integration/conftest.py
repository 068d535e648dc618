"""Helpers for tests that run the real ngspice on small decks of the spice/ models."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from drive.engine import ngspice as engine
from drive.parts import SPICE_DIR

Runner = Callable[..., dict[str, np.ndarray]]


def _libraries(*names: str) -> str:
    return "\n".join((SPICE_DIR / name).read_text() for name in names)


@pytest.fixture(scope="session")
def ngspice() -> Runner:
    """Run ``body`` (elements) plus ``analysis`` (one .dc/.op/.tran line) with the
    named spice/ libraries inlined; return the saved vectors."""
    engine.ngspice_version()  # fails with the install hint when ngspice is missing

    def run(body: str, analysis: str, *libs: str, options: str = "") -> dict[str, np.ndarray]:
        deck = "\n".join(["* test deck", _libraries(*libs), body, options, analysis, ".end"])
        return engine.run_deck(deck, timeout_s=120).raw.data

    return run
