"""The recovery ladder's deck edits and retry logic, on a fake runner (the ladder against
real ngspice is in tests/integration/test_recovery.py)."""

from __future__ import annotations

import pytest

from drive import parts
from drive.engine import ngspice as engine
from drive.engine import recovery
from drive.engine.ngspice import ConvergenceError, NgspiceError, NgspiceTimeout

DECK = """title
V1 a 0 1
R1 a 0 1k
.options reltol=0.001 method=gear
.save v(a)
.tran 2.32558e-05 0.0116279
.end
"""


def test_options_go_after_the_decks_own_so_they_win() -> None:
    out = recovery.apply(DECK, recovery.LADDER[:2])
    lines = out.splitlines()
    own = lines.index(".options reltol=0.001 method=gear")
    added = lines[own + 1]
    assert added.startswith(".options method=gear maxord=2 gminsteps=100 srcsteps=100 itl1=1000")
    assert "gear2+op-stepping" in added
    assert out.rstrip().endswith(".end")


def test_the_step_rung_caps_the_step_at_a_tenth_of_the_default_tmax() -> None:
    step = next(r for r in recovery.LADDER if r.max_step_factor)
    out = recovery.apply(DECK, (step,))
    tran = next(ln for ln in out.splitlines() if ln.startswith(".tran"))
    tokens = tran.split()
    # no TMAX in the deck: ngspice's default is min(TSTEP, TSTOP/50) = 2.32558e-5 s
    assert float(tokens[4]) == pytest.approx(2.32558e-6, rel=1e-5)
    assert float(tokens[1]) == pytest.approx(2.32558e-6, rel=1e-5)  # TSTEP <= TMAX
    assert tokens[2] == "0.0116279"


def test_an_explicit_tmax_and_uic_are_kept_and_scaled() -> None:
    deck = DECK.replace(".tran 2.32558e-05 0.0116279", ".tran 1u 10m 0 20n uic")
    step = next(r for r in recovery.LADDER if r.max_step_factor)
    tran = next(ln for ln in recovery.apply(deck, (step,)).splitlines() if ".tran" in ln)
    assert tran.split()[1:] == ["2e-09", "10m", "0", "2e-09", "uic"]


def test_spice_numbers_with_suffixes() -> None:
    """What the ``.tran`` amendment reads (:func:`drive.parts.spice_number`)."""
    assert parts.spice_number("2.5meg") == pytest.approx(2.5e6)
    assert parts.spice_number("10n") == pytest.approx(1e-8)
    assert parts.spice_number("1e-3") == pytest.approx(1e-3)
    assert parts.spice_number("3ms") == pytest.approx(3e-3)  # SPICE ignores a trailing unit
    with pytest.raises(ValueError):
        parts.spice_number("abc")


class FakeRunner:
    """Fails with a convergence error until the deck carries ``cure`` in its options."""

    def __init__(self, cure: str | None, error: type[NgspiceError] = ConvergenceError) -> None:
        self.cure = cure
        self.error = error
        self.decks: list[str] = []

    def __call__(self, deck: str, *, timeout_s: float) -> engine.RunOutput:
        self.decks.append(deck)
        if self.cure is not None and self.cure in deck:
            return "ok"  # type: ignore[return-value]
        raise self.error("ngspice did not converge: timestep too small")


def test_the_ladder_escalates_until_a_rung_cures_and_says_which() -> None:
    runner = FakeRunner("itl4=100")
    progress: list[str] = []
    out, how = recovery.run(DECK, runner=runner, progress=progress.append)
    assert out == "ok"
    assert how.recovered and how.rung == "itl4"
    assert [t.rungs for t in how.tries] == [
        (),
        ("gear2",),
        ("gear2", "op-stepping"),
        ("gear2", "op-stepping", "itl4"),
    ]
    assert len(runner.decks) == 4 and runner.decks[0] == DECK
    assert len(progress) == 3 and "100 Newton iterations" in progress[-1]
    assert "recovered by itl4 after 3 failed tries" in how.describe()


def test_a_deck_that_converges_as_built_runs_once() -> None:
    runner = FakeRunner("reltol")
    _, how = recovery.run(DECK, runner=runner)
    assert not how.recovered and how.rung == "" and len(runner.decks) == 1


def test_after_the_last_rung_it_fails_listing_every_try() -> None:
    runner = FakeRunner(None)
    with pytest.raises(recovery.RecoveryFailed) as info:
        recovery.run(DECK, runner=runner)
    assert len(runner.decks) == recovery.MAX_TRIES
    text = str(info.value)
    assert "did not converge in 6 tries" in text
    assert "as built: ngspice did not converge: timestep too small" in text
    assert "gear2+op-stepping+itl4+step/10+rshunt" in text
    assert isinstance(info.value, ConvergenceError)


@pytest.mark.parametrize("error", [NgspiceError, NgspiceTimeout])
def test_other_failures_are_not_retried(error: type[NgspiceError]) -> None:
    runner = FakeRunner(None, error=error)
    with pytest.raises(error):
        recovery.run(DECK, runner=runner)
    assert len(runner.decks) == 1


def test_the_time_budget_covers_all_tries() -> None:
    runner = FakeRunner(None)
    with pytest.raises(NgspiceTimeout, match="during recovery"):
        recovery.run(DECK, runner=runner, timeout_s=0.0)
