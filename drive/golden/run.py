"""``drive-sim check``: run golden cases, print one line per check.

:func:`run_checks` runs each case's scene (:func:`drive.golden.sample.run_case`), compares it
with the gold (:func:`drive.golden.gold.compare`) and prints every check's line;
``update=True`` regenerates the gold instead, deriving every tolerance again, and prints
what changed. What failed is written by :func:`drive.report.check.write`: the output folder
(``reports/check`` by default), replaced whole, with ``summary.txt`` (every line) and, for
each case with a failed check, ``<case>/overlay.png`` (gold, new, envelope),
``<case>/difference.png`` and ``<case>/new.npz`` (the new run's signals on the grid).

Exit status (:attr:`CheckRun.exit_code`): 0 when every check passed (or every update was
written), 1 when any failed, a case could not run, or has no gold.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from drive.errors import DriveError, InputError
from drive.golden import case as golden
from drive.golden import compare as check
from drive.golden import gold as gold_files
from drive.golden import sample as golden_sample

Echo = Callable[[str], None]


@dataclass
class CheckRun:
    """What a ``drive-sim check`` did."""

    outcomes: list[check.Outcome] = field(default_factory=list)
    lines: list[str] = field(default_factory=list)
    times_s: dict[str, float] = field(default_factory=dict)
    written: list[Path] = field(default_factory=list)
    updated: list[str] = field(default_factory=list)
    wall_s: float = 0.0
    failures: dict[
        str, tuple[golden.GoldenCase, gold_files.Gold, golden_sample.Sample, set[str]]
    ] = field(default_factory=dict)
    """Each case with a failed check: its case, gold, new sample and failed checks' names
    (what :func:`drive.report.check.write` plots)."""

    @property
    def failed(self) -> list[check.Outcome]:
        """The checks that failed."""
        return [o for o in self.outcomes if not o.passed]

    @property
    def exit_code(self) -> int:
        """0 when nothing failed, else 1."""
        return 1 if self.failed else 0


def _quiet(_: str) -> None:
    pass


def run_checks(
    specs: Sequence[str],
    *,
    update: bool = False,
    echo: Echo = _quiet,
    progress: Echo = _quiet,
) -> CheckRun:
    """Run (or with ``update``, regenerate) the golden cases named by ``specs``.

    Parameters
    ----------
    specs : sequence of str
        Case names of the project, ``.check.toml`` files or folders; empty: the project's.
    update : bool
        Regenerate each case's gold and tolerances instead of checking.
    echo : callable
        Receives each result line (the CLI prints them on stdout).
    progress : callable
        Receives progress lines (the CLI prints them on stderr).

    Raises
    ------
    InputError
        A case file is wrong (before anything runs) or names a vector the run did not save.
    """
    began = time.perf_counter()
    cases = golden.find_cases(specs)
    for case in cases:  # every scene resolves before any ngspice run
        golden_sample.case_scene(case)
    run = CheckRun()

    def say(line: str) -> None:
        run.lines.append(line)
        echo(line)

    failures = run.failures
    for case in cases:
        start = time.perf_counter()
        if update:
            _update_one(case, run, say, progress)
        else:
            failed = _check_one(case, run, say, progress)
            if failed is not None:
                failures[case.name] = failed
        run.times_s[case.name] = time.perf_counter() - start
    run.wall_s = time.perf_counter() - began
    passed = sum(o.passed for o in run.outcomes)
    if update:
        say(
            f"updated {len(run.updated)} of {len(cases)} case(s) in {run.wall_s:.1f} s; gold "
            f"data {gold_files.total_size(cases) / 1e3:.1f} kB"
        )
    else:
        say(
            f"{len(run.outcomes)} checks in {len(cases)} case(s): {passed} passed, "
            f"{len(run.outcomes) - passed} failed ({run.wall_s:.1f} s)"
        )
    return run


def _check_one(
    case: golden.GoldenCase, run: CheckRun, say: Echo, progress: Echo
) -> tuple[golden.GoldenCase, gold_files.Gold, golden_sample.Sample, set[str]] | None:
    try:
        gold = gold_files.read_gold(case)
    except DriveError as err:
        _run_failure(case, run, say, str(err))
        return None
    if gold is None:
        _run_failure(
            case,
            run,
            say,
            f"no gold data ({case.gold_json.name}): run drive-sim check --update {case.path}",
        )
        return None
    try:
        sample = golden_sample.run_case(case, progress=progress)
    except InputError:
        raise
    except DriveError as err:
        _run_failure(case, run, say, f"the run failed: {err}")
        return None
    for note in gold_files.provenance_notes(gold, sample):
        say(f"note {case.name}: {note}")
    changed = gold_files.case_changes(case, gold)
    if changed:
        say(
            f"note {case.name}: the case file changed since its gold was made ("
            + "; ".join(changed)
            + "): run drive-sim check --update if that was meant"
        )
    outcomes = gold_files.compare(case, gold, sample)
    for o in outcomes:
        run.outcomes.append(o)
        say(o.line())
    failed = {o.item for o in outcomes if not o.passed}
    return (case, gold, sample, failed) if failed else None


def _run_failure(case: golden.GoldenCase, run: CheckRun, say: Echo, message: str) -> None:
    o = check.Outcome(case.name, "run", "run", False, float("inf"), 0.0, "", message)
    run.outcomes.append(o)
    say(o.line())


def _update_one(case: golden.GoldenCase, run: CheckRun, say: Echo, progress: Echo) -> None:
    try:
        old = gold_files.read_gold(case)
    except DriveError as err:
        say(f"note {case.name}: the old gold is unreadable ({err}); writing a new one")
        old = None
    try:
        new, notes = gold_files.update(case, progress=progress)
    except InputError:
        raise
    except DriveError as err:
        _run_failure(case, run, say, f"the update's run failed, gold left as it was: {err}")
        return
    for note in notes:
        say(f"note {case.name}: {note}")
    for line in gold_files.changes(case, old, new):
        say(line)
    json_bytes, npz_bytes = gold_files.write_gold(case, new)
    run.updated.append(case.name)
    run.written += [case.gold_json, case.gold_npz]
    say(
        f"wrote {case.gold_json} ({json_bytes / 1e3:.1f} kB) and {case.gold_npz.name} "
        f"({npz_bytes / 1e3:.1f} kB)"
    )
