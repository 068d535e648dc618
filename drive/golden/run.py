"""``drive-sim check``: run golden cases, print one line per check, write what failed.

:func:`run_checks` is the command's one library call. For each case it runs the case's
scene (:func:`drive.golden.case.run_case`), compares it with the gold (:func:`drive.golden.case.compare`)
and prints every check's line. The output folder (``reports/check`` by default) is replaced
whole at the end: ``summary.txt`` (every line) and, for each case with a failed check,
``<case>/overlay.png`` (gold, new, envelope), ``<case>/difference.png`` and
``<case>/new.npz`` (the new run's signals on the grid). ``update=True`` regenerates the
gold instead, deriving every tolerance again, and prints what changed.

Exit status (:attr:`CheckRun.exit_code`): 0 when every check passed (or every update was
written), 1 when any failed, a case could not run, or has no gold.
"""

from __future__ import annotations

import io
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from drive import io as dio
from drive.errors import DriveError, InputError
from drive.golden import case as golden
from drive.golden import compare as check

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
    out: Path | None = Path("reports/check"),
    junit: Path | None = None,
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
    out : Path or None
        Folder replaced whole with ``summary.txt`` and the failed cases' plots; None:
        write nothing.
    junit : Path or None
        Where to write JUnit XML of the checks.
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
        golden.case_scene(case)
    run = CheckRun()

    def say(line: str) -> None:
        run.lines.append(line)
        echo(line)

    failures: dict[str, tuple[golden.Case, golden.Gold, golden.Sample, set[str]]] = {}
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
            f"data {golden.total_size(cases) / 1e3:.1f} kB"
        )
    else:
        say(
            f"{len(run.outcomes)} checks in {len(cases)} case(s): {passed} passed, "
            f"{len(run.outcomes) - passed} failed ({run.wall_s:.1f} s)"
        )
    if out is not None:
        run.written += _write_out(out, run, failures)
    if junit is not None:
        dio.write_text_atomic(junit, check.junit_xml(run.outcomes, run.times_s))
        run.written.append(junit)
    return run


def _check_one(
    case: golden.Case, run: CheckRun, say: Echo, progress: Echo
) -> tuple[golden.Case, golden.Gold, golden.Sample, set[str]] | None:
    try:
        gold = golden.read_gold(case)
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
        sample = golden.run_case(case, progress=progress)
    except InputError:
        raise
    except DriveError as err:
        _run_failure(case, run, say, f"the run failed: {err}")
        return None
    for note in golden.provenance_notes(gold, sample):
        say(f"note {case.name}: {note}")
    changed = golden.case_changes(case, gold)
    if changed:
        say(
            f"note {case.name}: the case file changed since its gold was made ("
            + "; ".join(changed)
            + "): run drive-sim check --update if that was meant"
        )
    outcomes = golden.compare(case, gold, sample)
    for o in outcomes:
        run.outcomes.append(o)
        say(o.line())
    failed = {o.item for o in outcomes if not o.passed}
    return (case, gold, sample, failed) if failed else None


def _run_failure(case: golden.Case, run: CheckRun, say: Echo, message: str) -> None:
    o = check.Outcome(case.name, "run", "run", False, float("inf"), 0.0, "", message)
    run.outcomes.append(o)
    say(o.line())


def _update_one(case: golden.Case, run: CheckRun, say: Echo, progress: Echo) -> None:
    try:
        old = golden.read_gold(case)
    except DriveError as err:
        say(f"note {case.name}: the old gold is unreadable ({err}); writing a new one")
        old = None
    try:
        new, notes = golden.update(case, progress=progress)
    except InputError:
        raise
    except DriveError as err:
        _run_failure(case, run, say, f"the update's run failed, gold left as it was: {err}")
        return
    for note in notes:
        say(f"note {case.name}: {note}")
    for line in golden.changes(case, old, new):
        say(line)
    json_bytes, npz_bytes = golden.write_gold(case, new)
    run.updated.append(case.name)
    run.written += [case.gold_json, case.gold_npz]
    say(
        f"wrote {case.gold_json} ({json_bytes / 1e3:.1f} kB) and {case.gold_npz.name} "
        f"({npz_bytes / 1e3:.1f} kB)"
    )


def _write_out(
    out: Path,
    run: CheckRun,
    failures: dict[str, tuple[golden.Case, golden.Gold, golden.Sample, set[str]]],
) -> list[Path]:
    from drive.report import check as check_plots

    written = [out / "summary.txt"]
    with dio.atomic_directory(out) as tmp:
        dio.write_text_atomic(tmp / "summary.txt", "\n".join(run.lines) + "\n")
        for name, (case, gold, sample, failed) in failures.items():
            folder = tmp / name
            if case.signals:
                dio.write_bytes_atomic(
                    folder / "overlay.png", check_plots.overlay_png(case, gold, sample, failed)
                )
                dio.write_bytes_atomic(
                    folder / "difference.png",
                    check_plots.difference_png(case, gold, sample, failed),
                )
                buffer = io.BytesIO()
                np.savez_compressed(buffer, time_s=sample.time_s, **sample.signals)  # type: ignore[arg-type]
                dio.write_bytes_atomic(folder / "new.npz", buffer.getvalue())
                written += [out / name / f for f in ("overlay.png", "difference.png", "new.npz")]
            lines = [o.line() for o in run.outcomes if o.case == name]
            dio.write_text_atomic(folder / "checks.txt", "\n".join(lines) + "\n")
            written.append(out / name / "checks.txt")
    return written
