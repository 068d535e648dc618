"""Shared fixtures."""

from __future__ import annotations

import pytest

from drive.dea import dynamics
from drive.dea.params import PAPER


@pytest.fixture(scope="session")
def paper_oscillator() -> dynamics.Oscillator:
    """The calibrated TS-DEA oscillator with the default Q."""
    return dynamics.oscillator(PAPER, "calibrated")
