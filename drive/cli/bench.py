"""The commands that measure the tool over its envelope: ``bench`` (run time against error
of every fidelity level and preset, and start-up) and ``stress`` (a verdict at every corner);
each runs its study, then writes its report."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import click

from drive import io as dio
from drive.cli.app import OUT_FOLDER, F, fail, interrupted, main
from drive.errors import DriveError


def _jobs(unit: str) -> Callable[[F], F]:
    """The ``--jobs`` option of a study over a fixed plan: ``unit`` at once, 2 by default
    (the machine the committed reports ran on has 2 cores; the wall times count on it)."""
    return click.option(
        "--jobs",
        type=click.IntRange(1, 64),
        default=2,
        show_default=True,
        help=f"{unit} at once, each in its own process.",
    )


# bench ---------------------------------------------------------------------------
@main.command()
@click.option(
    "--quick",
    is_flag=True,
    help="A small grid (two short scenes, a few skips, two scaling points): about 4 minutes on 2 cores.",
)
@click.option(
    "--out",
    type=OUT_FOLDER,
    default=None,
    help="Folder for results.csv, pareto.png, README.md and ladder.json, replaced whole "
    "[default: reports/bench, or build/bench-quick with --quick, so a quick run never "
    "replaces the committed full results].",
)
@_jobs("Runs")
@click.option(
    "--strict",
    is_flag=True,
    help="Exit 1 when a target of the targets table is missed (not only when a run fails).",
)
@click.option(
    "--startup-only",
    is_flag=True,
    help="Measure only the start-up of whole drive-sim processes (about 10 s) and replace "
    "that section of the bench report already in --out; its other files stay as they are.",
)
def bench(quick: bool, out: Path | None, jobs: int, strict: bool, startup_only: bool) -> None:
    """Run time against error for every fidelity level and preset (reports/bench/)."""
    # heavy: numpy, scipy and PySpice load with these; --help needs none of them
    from drive.report import bench as bench_report
    from drive.studies import bench as bench_mod

    out = out if out is not None else _default_folder("bench", quick)
    if startup_only:
        _startup_only(out, strict)
        return

    try:
        done = bench_mod.run_bench(quick=quick, jobs=jobs, progress=_to_stderr)
        bench_report.write(out, done)
    except DriveError as err:
        fail(err)
        return
    rows, target_rows = done.rows, done.targets
    for t in target_rows:
        missed = [c for c, ok in t["errors_ok"].items() if not ok]
        if not t["speed_ok"]:
            missed.append("speed")
        verdict = "met" if not missed else "MISSED " + ", ".join(missed)
        e = t["errors"]
        click.echo(
            f"{t['target']:16s} {t['rung']:16s} deficit {e['err_charge_deficit_pp']:.3g} pp, "
            f"V_C peak {e['err_v_c_peak_rel'] * 100:.3g} %, stroke {e['err_stroke_floored'] * 100:.3g} %, "
            f"speed {t['speed_worst']:.1f}x vs {t['speed_versus']}: {verdict}"
        )
    click.echo(f"wrote {out}/README.md, results.csv, pareto.png, ladder.json")
    failed = [r for r in rows if r.get("error")]
    if failed:
        fail(DriveError(f"{len(failed)} bench run(s) failed; see {out}/README.md"))
    missed_any = any(not t["speed_ok"] or not all(t["errors_ok"].values()) for t in target_rows)
    if strict and missed_any:
        fail(DriveError("a target was missed (--strict); see the targets table above"))


# stress --------------------------------------------------------------------------
@main.command()
@click.option(
    "--quick",
    is_flag=True,
    help="A small grid that takes every verdict path (about a minute; CI runs it).",
)
@click.option(
    "--out",
    type=OUT_FOLDER,
    default=None,
    help="Folder for results.csv, the heat maps, sweeps.png and README.md, replaced whole "
    "[default: reports/stress, or build/stress-quick with --quick, so a quick run never "
    "replaces the committed full results].",
)
@_jobs("Points")
def stress(quick: bool, out: Path | None, jobs: int) -> None:
    """A verdict at every corner of the envelope (reports/stress/).

    Exit 0 once every point has its verdict, failed and refused ones included (each is
    explained in the README); 1 when the study cannot run (no ngspice, the folder cannot
    be written); 2 on bad options; 130 on Ctrl-C (the previous folder is left whole).
    """
    # heavy: numpy, scipy and PySpice load with these; --help needs none of them
    from drive.report import stress as stress_report
    from drive.studies import stress as stress_mod

    out = out if out is not None else _default_folder("stress", quick)

    try:
        study = stress_mod.run_study(quick=quick, jobs=jobs, progress=_to_stderr)
        stress_report.write(out, study)
    except KeyboardInterrupt:
        if dio.swapped_in(out):
            interrupted(f"after the study was written: {out} is complete")
        interrupted(f"nothing written; {out} is as it was before")
    counts = ", ".join(f"{n} {v}" for v, n in study.counts.items())
    click.echo(f"{len(study.rows)} points in {study.wall_s / 60:.1f} min: {counts}")
    click.echo(f"wrote {out}/README.md, results.csv and the heat maps")


def _to_stderr(message: str) -> None:
    """A study's progress line, on stderr (stdout keeps the results)."""
    click.echo(message, err=True)


def _startup_only(out: Path, strict: bool) -> None:
    """``bench --startup-only``: the start-up rows measured now, into the report in ``out``."""
    # heavy: the report module loads numpy and matplotlib; --help needs neither
    from drive import provenance
    from drive.report import bench as bench_report
    from drive.studies import startup

    bench_report.startup_readme(out)  # a wrong --out is said before ten runs, not after
    rows = startup.startup_times(progress=_to_stderr)
    readme = bench_report.write_startup(out, rows, provenance.machine())
    for r in rows:
        shown = r.get("error") or f"{r['wall_min_s']:.3f} s (target {r['target_s']:g} s)"
        click.echo(f"{r['command']}: {shown}")
    click.echo(f"wrote the start-up section of {readme}")
    if strict and not all(r["met"] for r in rows):
        fail(DriveError("a start-up target was missed (--strict)"))


def _default_folder(name: str, quick: bool) -> Path:
    """Where a study writes when ``--out`` is not given: ``reports/<name>``, or
    ``build/<name>-quick`` with ``--quick`` (a refused default is an input error: the
    command group says it)."""
    return dio.check_default_folder(
        Path(f"build/{name}-quick") if quick else Path(f"reports/{name}")
    )
