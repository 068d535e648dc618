"""Shared fixtures."""

from __future__ import annotations

import signal
from collections.abc import Iterator

import pytest

from drive.dea import dynamics
from drive.dea.params import PAPER


@pytest.fixture(scope="session")
def paper_oscillator() -> dynamics.Oscillator:
    """The calibrated TS-DEA oscillator with the default Q."""
    return dynamics.oscillator(PAPER, "calibrated")


@pytest.fixture(autouse=True)
def ctrl_c_raises() -> Iterator[None]:
    """Ctrl-C raises KeyboardInterrupt in every test, as in a terminal, even when the suite
    was started in the background (a shell starts background jobs with SIGINT ignored,
    which Python then keeps): the tests that send SIGINT to themselves need it."""
    previous = signal.getsignal(signal.SIGINT)
    if previous is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    if previous is signal.SIG_IGN:
        signal.signal(signal.SIGINT, previous)
