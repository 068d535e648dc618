"""Convergence recovery: what the engine retries when ngspice gives up, and in which order.

When ngspice stops with "timestep too small", or finds no operating point, the deck is run
again with the next remedy of :data:`LADDER` added to those already tried (each retry keeps
the remedies before it: the ladder escalates). After the last rung the run fails with
:class:`RecoveryFailed`, whose message lists every try and ngspice's own words for each.
A run that needed a retry is *recovered*: :class:`Recovered` says by which rung, and the
pipeline labels the result so (``Result.recovered``). Anything but a convergence failure
(a deck ngspice cannot read, a time budget spent, a missing binary) is raised at once:
no remedy here changes those.

The remedies change how ngspice solves the circuit, never the circuit: integration method,
operating-point continuation, iteration limits, the step cap, and a shunt far too large to
load any node of this driver (1 TΩ draws 0.2 nA at 220 V against the DEA's µA currents).
That results from different rungs agree within a preset's error budget is checked by
``tests/integration/test_recovery_rungs.py``: the default scene's deck run by ngspice with
each cumulative set of rungs forced onto it (ngspice 39 with Gear needed the ladder on no
corner of the stress grid, nor on decks made fragile on purpose, so no deck here *needs* it).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

from drive.circuit import netlist
from drive.engine import ngspice as engine
from drive.engine.ngspice import ConvergenceError, RunOutput

Progress = Callable[[str], None]


@dataclass(frozen=True)
class Remedy:
    """One rung of the recovery ladder."""

    name: str
    what: str
    """The remedy in plain words, as the output and the report show it."""
    options: tuple[str, ...] = ()
    """``.options`` settings added to the deck (after its own, so they win)."""
    max_step_factor: float | None = None
    """Factor on the ``.tran`` maximum step (its print step when it has none) [1]."""


LADDER: tuple[Remedy, ...] = (
    Remedy(
        "gear2",
        "Gear integration of order 2 (damps the ringing the trapezoidal rule keeps)",
        ("method=gear", "maxord=2"),
    ),
    Remedy(
        "op-stepping",
        "gmin and source stepping in 100 steps each, 1000 operating-point iterations",
        ("gminsteps=100", "srcsteps=100", "itl1=1000"),
    ),
    Remedy(
        "itl4",
        "100 Newton iterations per time point instead of 10",
        ("itl4=100",),
    ),
    Remedy(
        "step/10",
        "a maximum time step a tenth of the deck's",
        max_step_factor=0.1,
    ),
    Remedy(
        "rshunt",
        "1 TΩ from every node to ground (a path to ground for any floating node)",
        ("rshunt=1e12",),
    ),
)
"""The remedies in the order they are added. Cheapest and least intrusive first: Gear is
the method of ``fast`` (and of ``accurate`` when the energy audit is asked for), the first
rung's change for the trapezoidal rule of ``reference`` and ``accurate`` (and for decks a user
wrote with trap); stepping
the operating point costs nothing once it is found; a smaller step multiplies the points."""

MAX_TRIES = 1 + len(LADDER)
"""The deck as built, then once per rung: the bound on ngspice runs of one deck."""


@dataclass(frozen=True)
class Try:
    """One run of the deck: the rungs applied (empty for the deck as built) and, when it
    failed, ngspice's message."""

    rungs: tuple[str, ...]
    error: str = ""
    wall_s: float = 0.0


@dataclass(frozen=True)
class Recovered:
    """How a run got its answer: every try, the last one the successful one."""

    tries: tuple[Try, ...] = field(default_factory=tuple)
    deck: str = field(default="", repr=False)
    """The deck as it ran the last time (the rungs applied)."""

    @property
    def recovered(self) -> bool:
        """True when the deck as built failed and a rung of the ladder succeeded."""
        return len(self.tries) > 1

    @property
    def rung(self) -> str:
        """The rung that succeeded ('' for the deck as built)."""
        return self.tries[-1].rungs[-1] if self.tries and self.tries[-1].rungs else ""

    def describe(self) -> str:
        """One line for the output: what was tried and what worked."""
        if not self.recovered:
            return "converged as built"
        failed = "; ".join(_shown(t) for t in self.tries[:-1])
        return f"recovered by {self.rung} after {len(self.tries) - 1} failed tries ({failed})"


class RecoveryFailed(ConvergenceError):
    """Every rung of the ladder failed; the message lists each try."""

    def __init__(self, tries: tuple[Try, ...]) -> None:
        self.tries = tries
        lines = "\n".join(f"  {k}. {_shown(t)}" for k, t in enumerate(tries, 1))
        super().__init__(
            f"ngspice did not converge in {len(tries)} tries (the deck as built, then the "
            f"recovery ladder, each rung added to the ones before):\n{lines}"
        )


def _shown(t: Try) -> str:
    what = "as built" if not t.rungs else "+".join(t.rungs)
    return f"{what}: {t.error}" if t.error else what


def apply(deck: str, rungs: tuple[Remedy, ...]) -> str:
    """The deck with ``rungs`` applied (:func:`drive.circuit.netlist.amend`): their
    ``.options`` after the deck's own, their step factors multiplied into the ``.tran``
    line."""
    if not rungs:
        return deck
    factor = 1.0
    for r in rungs:
        if r.max_step_factor is not None:
            factor *= r.max_step_factor
    options = [o for r in rungs for o in r.options]
    note = "drive-sim recovery: " + "+".join(r.name for r in rungs)
    return netlist.amend(deck, options, factor, note)


def run(
    deck: str,
    *,
    timeout_s: float = 600.0,
    progress: Progress | None = None,
    runner: Callable[..., RunOutput] | None = None,
    ladder: tuple[Remedy, ...] = LADDER,
) -> tuple[RunOutput, Recovered]:
    """Run ``deck``; on a convergence failure retry along ``ladder``.

    ``timeout_s`` bounds all tries together [s]: each retry gets what is left, and a
    budget spent ends the run with :class:`drive.engine.ngspice.NgspiceTimeout` whatever rung it
    was on. ``runner`` runs one deck (default :func:`drive.engine.ngspice.run_deck`, looked up at
    the call, so a test's stand-in for it is used)."""
    runner = runner or engine.run_deck
    deadline = time.monotonic() + timeout_s
    tries: list[Try] = []
    for k in range(len(ladder) + 1):
        rungs = ladder[:k]
        left = deadline - time.monotonic()
        if left <= 0:
            raise engine.NgspiceTimeout(
                f"ngspice ran past its time budget of {timeout_s:g} s during recovery "
                f"(tries: {', '.join(_shown(t) for t in tries)})"
            )
        start = time.monotonic()
        text = apply(deck, rungs)
        try:
            out = runner(text, timeout_s=left)
        except engine.NgspiceTimeout as err:
            if "left for this run" in str(err):  # a command's budget, not this run's, bound it
                raise
            before = f" (after {', '.join(_shown(t) for t in tries)})" if tries else ""
            raise engine.NgspiceTimeout(
                f"ngspice ran past its time budget of {timeout_s:g} s and was ended{before}"
            ) from None
        except ConvergenceError as err:
            tries.append(Try(tuple(r.name for r in rungs), str(err), time.monotonic() - start))
            if progress is not None and k < len(ladder):
                progress(f"ngspice did not converge; retrying with {ladder[k].what}")
            continue
        tries.append(Try(tuple(r.name for r in rungs), "", time.monotonic() - start))
        return out, Recovered(tuple(tries), text)
    raise RecoveryFailed(tuple(tries))
