"""The commands of studies over scenes: ``sweep``, ``montecarlo`` and ``whatif capacitance``;
each runs its study, then writes its report."""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import click

from drive import io as dio
from drive.cli.app import (
    OUT_FOLDER,
    PRESET_CHOICES,
    F,
    fail,
    interrupted,
    main,
    model_failures,
    parse_overrides,
)
from drive.errors import DriveError, InputError


# sweep and montecarlo -------------------------------------------------------------
def _study_options(f: F) -> F:
    """The options that ``sweep`` and ``montecarlo`` share."""
    options: list[Callable[[Any], Any]] = [
        click.argument("scene", required=False),
        click.option(
            "--fidelity",
            type=click.Choice(["auto", "device", "switch", "averaged", "reduced"]),
            default=None,
            help="Model level of every point (default: the scene's).",
        ),
        click.option(
            "--preset",
            type=click.Choice(PRESET_CHOICES),
            default=None,
            help="Accuracy preset of every point (default: the scene's).",
        ),
        click.option(
            "--require",
            "requirements",
            multiple=True,
            metavar="METRIC<=VALUE",
            help="A requirement for the yield, e.g. 'charge_deficit_pp<=5' (repeatable; "
            "<=, <, >=, >).",
        ),
        click.option(
            "--jobs",
            type=click.IntRange(1, 256),
            default=None,
            help="Local worker processes [default: the machine's cores].",
        ),
        click.option(
            "--scheduler",
            default=None,
            metavar="tcp://HOST:PORT",
            help="Run the points on this Dask scheduler instead of the local pool "
            "(pip install 'drive-sim[dask]').",
        ),
        click.option(
            "--cache-dir",
            type=click.Path(path_type=Path, file_okay=False),
            default=None,
            help="Cache of finished points [default: $XDG_CACHE_HOME/drive-sim/study].",
        ),
        click.option("--no-cache", is_flag=True, help="Run every point; cache nothing."),
        click.option(
            "--out",
            type=OUT_FOLDER,
            default=None,
            help="Folder for results.csv and summary.md, replaced whole "
            "[default: reports/<command>/<scene name>].",
        ),
        click.option(
            "--quality-factor", type=float, default=None, help="Mechanical Q for the stroke [1]."
        ),
        click.option(
            "--time-budget",
            type=float,
            default=1800.0,
            show_default=True,
            help="Wall-time budget of each point [s]: its reduced-model tables, warm start and "
            "ngspice runs.",
        ),
    ]
    for option in reversed(options):
        f = option(f)
    return f


def _study_progress(message: str) -> None:
    """Progress on stderr; on a terminal the bar lines overwrite each other."""
    stream = sys.stderr
    bar = " [" in message and " points" in message
    if bar and stream.isatty():
        end = "\n" if " done," in message else ""
        stream.write("\r\x1b[K" + message + end)
        stream.flush()
    else:
        click.echo(message, err=True)


def _study_run_options(
    preset: str | None,
    requirements: tuple[str, ...],
    jobs: int | None,
    scheduler: str | None,
    quality_factor: float | None,
    time_budget: float,
) -> dict[str, Any]:
    """The keyword arguments every study command passes on to :mod:`drive.studies.study` from the
    options of :func:`_study_options`."""
    return {
        "preset": preset,
        "require": requirements,
        "jobs": jobs,
        "scheduler": scheduler,
        "progress": _study_progress,
        "quality_factor": quality_factor,
        "timeout_s": time_budget,
    }


def _run_study(kind: str, out: Path | None, make: Callable[[Any], Any], cache: Any) -> None:
    # heavy: numpy, scipy and PySpice load with these; --help needs none of them
    from drive.report import study as study_report

    target: Path | None = None
    # a DriveError or a file system error ends the command through the group
    try:
        result = make(cache)
        target = out if out is not None else dio.default_report_folder(kind, result.base.name)
        folder = study_report.write(result, target)
    except KeyboardInterrupt:
        where = (
            "nothing is cached (--no-cache)"
            if cache is None
            else ("the points that finished are cached; rerun the same command to resume")
        )
        if target is not None and dio.swapped_in(target):
            interrupted(f"after the study was written: {target} is complete")
        interrupted(f"{where}; nothing written")
    failed = len(result.failed)
    click.echo(
        f"{len(result.rows)} points in {result.wall_s:.1f} s: {result.cache_hits} from the "
        f"cache, {failed} failed"
    )
    summary = result.summary()
    for metric in ("charge_deficit_pp", "discharge_residual_pp", "stroke_um"):
        st = summary.get(metric)
        if st and st["n"]:
            click.echo(
                f"  {metric:22s} p5 {st['p5']:.4g}  p50 {st['p50']:.4g}  p95 {st['p95']:.4g}"
            )
    for y in result.yields():
        lo, hi = y.interval
        click.echo(
            f"  yield {y.requirement}: {y.met}/{y.n} = {y.fraction * 100:.1f} % "
            f"(95 %: {lo * 100:.1f}-{hi * 100:.1f} %)"
        )
    click.echo(f"wrote {folder}/summary.md, results.csv")


def _cache_choice(cache_dir: Path | None, no_cache: bool) -> Any:
    """The study cache a command asked for: None with ``--no-cache``, else its folder."""
    # heavy: the cache module loads the scene model and numpy; --help needs neither
    from drive.studies import cache as study_cache

    if no_cache and cache_dir is not None:
        raise InputError("--no-cache", True, "either --no-cache or --cache-dir, not both")
    if no_cache:
        return None
    return study_cache.DEFAULT_CACHE if cache_dir is None else cache_dir


@main.command()
@_study_options
@click.option(
    "--param",
    "params",
    multiple=True,
    metavar="PATH=VALUES",
    help="A scene field and its values: a list (0.5n,1n,2n), a range START:STOP:N or "
    "START:STOP:N:log; SI prefixes f p n u m k M G meg (repeatable).",
)
@click.option("--zip", "zipped", is_flag=True, help="Zip the parameters instead of a grid.")
@click.option(
    "--spec",
    type=click.Path(path_type=Path, dir_okay=False),
    default=None,
    help="A TOML file with [params] (and combine = 'grid' or 'zip') instead of --param.",
)
def sweep(
    scene: str | None,
    fidelity: str | None,
    preset: str | None,
    requirements: tuple[str, ...],
    jobs: int | None,
    scheduler: str | None,
    cache_dir: Path | None,
    no_cache: bool,
    out: Path | None,
    quality_factor: float | None,
    time_budget: float,
    params: tuple[str, ...],
    zipped: bool,
    spec: Path | None,
) -> None:
    """Run a scene at every point of a sweep of scene fields (reports/sweep/<scene>/).

    PATH is a scene field by its dotted path, as in the scene file, channels by index:
    load.capacitance_F, channels.0.charge.on_time_s, parts.t1_lp_H,
    cell.open_circuit_voltage_V. Every point is checked before any runs; bad input exits
    with code 2 and writes nothing. Finished points are cached, so a rerun after Ctrl-C
    (exit 130) resumes.
    """
    # heavy: numpy, scipy and PySpice load with these; --help needs none of them
    from drive.scene import model as scene_mod
    from drive.studies import study as study_mod
    from drive.studies import sweep as sweepspec

    try:
        cache = _cache_choice(cache_dir, no_cache)
        base = study_mod.with_level(scene_mod.resolve(scene), fidelity, preset)
        if spec is not None and params:
            raise InputError("--spec", str(spec), "either --spec or --param, not both")
        if spec is not None:
            if zipped:
                raise InputError("--zip", True, "set combine = 'zip' in the spec file instead")
            sweep_spec = sweepspec.load_spec_file(base, spec)
        else:
            sweep_spec = sweepspec.parse_cli_params(base, params, zipped)
    except DriveError as err:
        fail(err)
        return

    common = _study_run_options(preset, requirements, jobs, scheduler, quality_factor, time_budget)

    def make(cache: Any) -> Any:
        return study_mod.sweep(base, sweep_spec, cache_dir=cache, **common)

    _run_study("sweep", out, make, cache)


@main.command()
@_study_options
@click.option("--samples", type=int, default=100, show_default=True, help="Boards drawn [1].")
@click.option(
    "--seed", type=int, default=0, show_default=True, help="Seed: the same seed, the same study."
)
@click.option(
    "--tolerance",
    "tolerance_names",
    multiple=True,
    metavar="NAME",
    help="A named tolerance to spread (repeatable; default all; --list-tolerances).",
)
@click.option(
    "--distribution",
    type=click.Choice(["truncnormal", "uniform"]),
    default="truncnormal",
    show_default=True,
    help="How datasheet limits are read: normal with each limit at 3 sigma of its side of "
    "the centre, truncated; or uniform between them.",
)
@click.option(
    "--vary",
    "varied",
    multiple=True,
    metavar="PATH=LOW:HIGH",
    help="A tolerance of your own on any numeric scene field: LOW:HIGH or LOW:CENTRE:HIGH "
    "(SI, prefixes allowed; repeatable). With --vary, the named tolerances are used only "
    "when --tolerance names them.",
)
@click.option("--list-tolerances", is_flag=True, help="Print the named tolerances and exit.")
def montecarlo(
    scene: str | None,
    fidelity: str | None,
    preset: str | None,
    requirements: tuple[str, ...],
    jobs: int | None,
    scheduler: str | None,
    cache_dir: Path | None,
    no_cache: bool,
    out: Path | None,
    quality_factor: float | None,
    time_budget: float,
    samples: int,
    seed: int,
    tolerance_names: tuple[str, ...],
    distribution: str,
    varied: tuple[str, ...],
    list_tolerances: bool,
) -> None:
    """Run a scene on boards drawn from the parts' tolerances (reports/montecarlo/<scene>/).

    Seeded and reproducible: the same seed gives the same inputs and figures. Yield
    against --require; percentiles of every figure. Bad input exits with code 2 before
    any runs.
    """
    # heavy: numpy, scipy and PySpice load with these; --help needs none of them
    from drive.scene import model as scene_mod
    from drive.studies import study as study_mod
    from drive.studies import tolerances as tol_mod

    if list_tolerances:
        base = scene_mod.resolve(scene)
        for t in tol_mod.TOLERANCES.values():
            low, centre, high = t.limits(base)
            click.echo(f"{t.name:18s} {t.path:30s} {low:.4g} .. {centre:.4g} .. {high:.4g}")
            click.echo(f"{'':18s} {t.source}")
        return
    try:
        cache = _cache_choice(cache_dir, no_cache)
        base = study_mod.with_level(scene_mod.resolve(scene), fidelity, preset)
        own = [tol_mod.parse_vary(base, text) for text in varied]
        chosen = [*(tol_mod.named(tolerance_names) if tolerance_names or not own else []), *own]
    except DriveError as err:
        fail(err)
        return

    common = _study_run_options(preset, requirements, jobs, scheduler, quality_factor, time_budget)

    def make(cache: Any) -> Any:
        return study_mod.montecarlo(
            base,
            samples=samples,
            seed=seed,
            tolerances=chosen,
            distribution=distribution,
            cache_dir=cache,
            **common,
        )

    _run_study("montecarlo", out, make, cache)


# whatif --------------------------------------------------------------------------
@main.group()
def whatif() -> None:
    """What-if studies of the TS-DEA's design under the onboard driver."""


@whatif.command("capacitance")
@click.option(
    "--areas",
    default=None,
    metavar="F1,F2,...",
    help="Area fractions of the paper's design to run, e.g. 1,0.5,0.25 (1 is always run).",
)
@click.option(
    "--min-fraction",
    type=float,
    default=None,
    help="Smallest area of an even sweep from the paper's down to it [default: 0.1].",
)
@click.option(
    "--points",
    type=int,
    default=None,
    help="Areas of the even sweep, both ends included [default: 10].",
)
@click.option(
    "--by",
    type=click.Choice(["width", "layers"]),
    default="width",
    show_default=True,
    help="Scale the active width (the length stays the tensioner's span) or the layer count.",
)
@click.option(
    "--tensioner",
    type=click.Choice(["fixed", "scaled"]),
    default="fixed",
    show_default=True,
    help="Keep the paper's tensioning mechanism, or narrow it with the layers (its stiffness "
    "and mass times the fraction: a smaller copy of the actuator).",
)
@click.option(
    "--policy",
    type=click.Choice(["fixed", "resonance", "both"]),
    default="both",
    show_default=True,
    help="Drive at a fixed 86 Hz, at each area's natural frequency, or both.",
)
@click.option(
    "--fidelity",
    type=click.Choice(["reduced", "averaged", "switch", "device"]),
    default="averaged",
    show_default=True,
    help="Model level of the sweep's points (its benchmarked error is in the report).",
)
@click.option(
    "--preset",
    type=click.Choice(PRESET_CHOICES),
    default="fast",
    show_default=True,
    help="Accuracy preset of the ngspice levels.",
)
@click.option(
    "--set",
    "overrides",
    multiple=True,
    metavar="NAME=VALUE",
    help="Change a geometry field before scaling (SI units), e.g. --set "
    "layer_thickness_m=40e-6; an unknown NAME lists the valid ones.",
)
@click.option(
    "--scene",
    "scene_name",
    default=None,
    metavar="SCENE",
    help="The onboard driver to run: a built-in scene or a scene file [default: paper-demo; "
    "paper-demo-regulated puts the MCU on a 3.3 V regulator].",
)
@click.option("--quality-factor", type=float, default=None, help="Mechanical Q for the stroke [1].")
@click.option("--no-check", is_flag=True, help="Skip the device-model spot check.")
@click.option(
    "--jobs",
    type=click.IntRange(1, 256),
    default=None,
    help="Local worker processes [default: the machine's cores].",
)
@click.option(
    "--cache-dir",
    type=click.Path(path_type=Path, file_okay=False),
    default=None,
    help="Cache of finished points [default: $XDG_CACHE_HOME/drive-sim/study].",
)
@click.option("--no-cache", is_flag=True, help="Run every point; cache nothing.")
@click.option(
    "--out",
    type=OUT_FOLDER,
    default=Path("reports/whatif-capacitance"),
    show_default=True,
    help="Folder for summary.md, results.csv and the plots, replaced whole.",
)
def whatif_capacitance(
    areas: str | None,
    min_fraction: float | None,
    points: int | None,
    by: str,
    tensioner: str,
    policy: str,
    fidelity: str,
    preset: str,
    overrides: tuple[str, ...],
    scene_name: str | None,
    quality_factor: float | None,
    no_check: bool,
    jobs: int | None,
    cache_dir: Path | None,
    no_cache: bool,
    out: Path,
) -> None:
    """Sweep the TS-DEA's area under the onboard driver (reports/whatif-capacitance/).

    Is a smaller actuator (less capacitance) worth it? Each area runs the paper's driver
    with everything its geometry gives (C, R, forces, stiffness, mass, resonance), at a
    fixed 86 Hz and at its own resonance; the report names the area of the most stroke
    and of the most stroke x frequency, and the blocking force lost there. Bad options
    exit 2 before anything runs.
    """
    # heavy: numpy, scipy and PySpice load with these; --help needs none of them
    from drive.report import whatif as whatif_report
    from drive.studies import whatif as whatif_mod

    # a DriveError or a file system error ends the command through the group
    try:
        with model_failures(overrides):
            spec = whatif_mod.make_spec(
                areas=None if areas is None else whatif_mod.parse_fractions(areas),
                min_fraction=min_fraction,
                points=points,
                by=by,
                policy=policy,
                fidelity=fidelity,
                preset=preset,
                scene=scene_name,
                changes=parse_overrides(overrides),
                quality_factor=quality_factor,
                check=not no_check,
                tensioner=tensioner,
            )
        cache = _cache_choice(cache_dir, no_cache)
        study = whatif_mod.run(spec, progress=_study_progress, jobs=jobs, cache_dir=cache)
        folder = whatif_report.write(out, study)
    except KeyboardInterrupt:
        if dio.swapped_in(out):
            interrupted(f"after the study was written: {out} is complete")
        interrupted(
            f"nothing written, {out} is as it was; the points that finished are cached "
            "(rerun to resume)"
        )
    click.echo("\n".join(whatif_report.headline(study)))
    click.echo(f"wrote {folder}/summary.md, results.csv and the plots")
