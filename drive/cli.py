"""The ``drive-sim`` command line. It parses, calls the library once, and reports.

Exit codes: 0 success, 1 a documented run failure (:class:`DriveError`), 2 bad
input (:class:`InputError`, or a usage error caught by click).
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
import signal
import sys
import threading
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, TypeVar

import click

from drive import io as dio
from drive.errors import DriveError, InputError, Terminated

F = TypeVar("F", bound=Callable[..., Any])


def _fail(err: DriveError) -> None:
    kind = "input error" if isinstance(err, InputError) else "error"
    click.echo(f"drive-sim: {kind}: {err}", err=True)
    sys.exit(err.exit_code)


def _interrupted(message: str) -> None:
    """Report an interruption once and exit: 128 + the signal after SIGTERM (143) or SIGHUP
    (129), 130 after Ctrl-C."""
    err = sys.exc_info()[1]
    if isinstance(err, Terminated):
        name = signal.Signals(err.signum).name
        click.echo(f"drive-sim: terminated ({name}): {message}", err=True)
        sys.exit(128 + err.signum)
    click.echo(f"drive-sim: interrupted: {message}", err=True)
    sys.exit(130)


_MAIN_PID = os.getpid()
"""The process the CLI's handlers were installed in; a worker forked from it keeps them
until its own start-up replaces them, and is ended quietly meanwhile."""

_STOPPING = (signal.SIGTERM, signal.SIGHUP)


def _raise_terminated(signum: int, frame: Any) -> None:
    if os.getpid() != _MAIN_PID:  # a worker not yet started: end it without a word
        os._exit(128 + signum)
    raise Terminated(signum)


def _raise_interrupt(signum: int, frame: Any) -> None:
    if os.getpid() != _MAIN_PID:
        os._exit(130)
    raise KeyboardInterrupt


def _os_error(err: OSError) -> DriveError:
    """A file system failure (disk full, permission denied, a closed pipe) as a run
    failure, naming the path; every write is atomic, so what was there before is still
    there."""
    where = f" ({err.filename})" if err.filename else ""
    return DriveError(
        f"{err.strerror or err}{where}; nothing on disk was left half-written (every file "
        "and report folder is written whole or not at all)"
    )


class _OutFolder(click.ParamType):
    """A report folder, refused at parse time (exit 2, nothing changed) where replacing it
    whole would lose what is not ours: see :func:`drive.io.check_out_folder`."""

    name = "folder"

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Path:
        option = "--out" if param is None else param.opts[0]
        try:
            path = dio.check_out_folder(Path(value), option)
            if ctx is not None and param is not None and param.name is not None:
                source = ctx.get_parameter_source(param.name)
                if source == click.core.ParameterSource.DEFAULT:
                    dio.check_default_folder(path)  # no link on the way: a default's lock
            return path
        except InputError as err:
            self.fail(err.allowed, param, ctx)


OUT_FOLDER = _OutFolder()


class _Main(click.Group):
    """The command group: SIGTERM handled as Ctrl-C is, and any documented failure or
    file system error turned into one line and its exit code, never a traceback."""

    def invoke(self, ctx: click.Context) -> Any:
        global _MAIN_PID
        _MAIN_PID = os.getpid()
        main_thread = threading.current_thread() is threading.main_thread()
        previous = (
            {sig: signal.signal(sig, _raise_terminated) for sig in _STOPPING} if main_thread else {}
        )
        if main_thread and signal.getsignal(signal.SIGINT) is signal.default_int_handler:
            previous[signal.SIGINT] = signal.signal(signal.SIGINT, _raise_interrupt)
        try:
            return super().invoke(ctx)
        except KeyboardInterrupt:
            _interrupted("stopped before the end; nothing written")
        except DriveError as err:
            _fail(err)
        except OSError as err:
            _fail(_os_error(err))
        except (click.exceptions.ClickException, click.exceptions.Exit, click.exceptions.Abort):
            raise  # click's own: usage errors (exit 2), --help, --version
        except Exception as err:
            if os.environ.get("DRIVE_SIM_DEBUG", "") not in ("", "0"):
                raise
            _fail(
                DriveError(
                    f"internal error ({type(err).__name__}: {err}); this is a bug in "
                    "drive-sim: rerun with DRIVE_SIM_DEBUG=1 for the traceback and report it"
                )
            )
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)
        return None


@contextlib.contextmanager
def _model_failures(overrides: tuple[str, ...]) -> Iterator[None]:
    """The TS-DEA model's numerical failures (no root in a bracket, a division by zero, an
    overflow, a RuntimeWarning of numpy) for parameters given with ``--set``, as a run
    failure naming them: such values lie outside what the model can solve."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        try:
            yield
        except (
            ValueError,
            ZeroDivisionError,
            OverflowError,
            FloatingPointError,
            RuntimeWarning,
        ) as err:
            given = ", ".join(overrides) or "the paper's parameters"
            raise DriveError(
                f"the TS-DEA model has no solution for {given} ({type(err).__name__}: {err}); "
                "choose values nearer the paper's (drive-sim dea lists them)"
            ) from None


def _parse_overrides(pairs: tuple[str, ...]) -> dict[str, float]:
    overrides: dict[str, float] = {}
    for pair in pairs:
        name, sep, text = pair.partition("=")
        name = name.strip()
        if not sep or not name:
            raise InputError("--set", pair, "NAME=VALUE, e.g. --set mass_kg=1.0e-3")
        try:
            value = float(text)
        except ValueError:
            raise InputError(name, text, "a number in SI units (no unit suffix)") from None
        overrides[name] = value
    return overrides


@click.group(cls=_Main, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="drive-sim", prog_name="drive-sim")
def main() -> None:
    """drive-sim: can a 2-gram flyback charge a DEA at resonance?

    Simulates the UTS-Robot's onboard driver and the paper's TS-DEA model.
    """


# dea ---------------------------------------------------------------------------
_ROWS: tuple[tuple[str, str, float, str], ...] = (
    # key, label, scale, format
    ("free_length_m", "free length l_DEA [mm]", 1e3, ".4f"),
    ("stretch_y", "stretch lambda_y [1]", 1.0, ".4f"),
    ("k_actuator_N_per_m", "k_actuator [N/m]", 1.0, ".3f"),
    ("k_tensioner_N_per_m", "k_tensioner [N/m]", 1.0, ".2f"),
    ("natural_frequency_Hz", "natural frequency [Hz]", 1.0, ".2f"),
    ("displacement_m", "static displacement [um]", 1e6, ".2f"),
    ("blocking_force_N", "blocking force [mN]", 1e3, ".3f"),
    ("cutoff_frequency_Hz", "RC cutoff (eq. 8) [Hz]", 1.0, ".1f"),
    ("reference_stroke_pp_m", "stroke, ref. drive 86 Hz [um pp]", 1e6, ".1f"),
    ("mechanical_power_W", "P_DEA (eq. 10) [mW]", 1e3, ".4f"),
    ("efficiency", "efficiency (eq. 9) [%]", 100.0, ".3f"),
)


def _cell(value: float | None, scale: float, fmt: str) -> str:
    if value is None:
        return "-"
    return format(value * scale, fmt)


def _dea_table(data: dict[str, Any]) -> str:
    lines = [f"TS-DEA model against the UTS-Robot paper, U = {data['voltage_V']:g} V", ""]
    header = f"{'quantity':34s} {'as_printed':>12s} {'calibrated':>12s} {'paper':>12s}"
    lines += [header, "-" * len(header)]
    for key, label, scale, fmt in _ROWS:
        cells = [_cell(data[m][key], scale, fmt) for m in ("as_printed", "calibrated", "paper")]
        lines.append(f"{label:34s} {cells[0]:>12s} {cells[1]:>12s} {cells[2]:>12s}")
    cal = data["calibration"]
    lump = data["lumped_check"]
    ratio = lump["effective_mass_kg"] / lump["mass_kg"]
    lines += [
        "",
        "as_printed: eq. 1-7 as written (eq. 5's SI number read as N/m, eq. 3 secant, m = 1.2 g).",
        "calibrated: Maxwell-stress eq. 4, tangent stiffness in eq. 7, and three fitted factors:",
        f"  force_factor               = {cal['force_factor']:.4f}  (fitted to 15 mN at 220 V)",
        f"  tensioner_stiffness_factor = {cal['tensioner_stiffness_factor']:.4f}  (fitted to 82 um)",
        f"  mass_factor                = {cal['mass_factor']:.4f}  (fitted to 86 Hz)",
        (
            f"lumped check: 15 mN / 82 um = {lump['stiffness_from_statics_N_per_m']:.1f} N/m;"
            f" with m = {lump['mass_kg'] * 1e3:.2f} g that resonates at"
            f" {lump['frequency_with_full_mass_Hz']:.1f} Hz, not"
            f" {lump['measured_frequency_Hz']:.0f} Hz;"
        ),
        (
            "  the measurements agree only with an effective mass of"
            f" {lump['effective_mass_kg'] * 1e3:.3f} g ({ratio:.0%})."
        ),
        (
            f"stroke: mass-spring-damper, Q = {data['quality_factor']:g} (estimate, range 2-20);"
            " efficiency: reference drive into R-C."
        ),
    ]
    return "\n".join(lines)


def _jsonable(data: dict[str, Any]) -> dict[str, Any]:
    def clean(value: Any) -> Any:
        if isinstance(value, dict):
            return {k: clean(v) for k, v in value.items()}
        if isinstance(value, float) and not math.isfinite(value):
            return None
        return value

    return clean(data)


@main.command()
@click.option(
    "--voltage",
    "voltage",
    type=float,
    default=220.0,
    show_default=True,
    help="Voltage U across each layer [V].",
)
@click.option("--json", "as_json", is_flag=True, help="Print JSON (SI units) instead of a table.")
@click.option(
    "--sweep-voltage",
    is_flag=True,
    help="Also write displacement and force against 0-220 V (Fig. 4a-b) to --out.",
)
@click.option(
    "--set",
    "overrides",
    multiple=True,
    metavar="NAME=VALUE",
    help="Override a TS-DEA parameter (SI units), e.g. --set mass_kg=1.0e-3.",
)
@click.option(
    "--quality-factor",
    type=float,
    default=None,
    help="Mechanical Q of the first mode [1] (default: the documented estimate).",
)
@click.option(
    "--out",
    type=OUT_FOLDER,
    default=None,
    help="Folder for --sweep-voltage [default: reports/dea].",
)
def dea(
    voltage: float,
    as_json: bool,
    sweep_voltage: bool,
    overrides: tuple[str, ...],
    quality_factor: float | None,
    out: Path | None,
) -> None:
    """The TS-DEA model (paper eq. 1-11) beside the paper's measurements."""
    # heavy: numpy, scipy and PySpice load with these; --help needs none of them
    from drive.dea import dynamics
    from drive.dea.compare import compare_with_paper, voltage_sweep
    from drive.dea.params import PAPER, PAPER_VOLTAGE_V, with_overrides

    try:
        params = with_overrides(PAPER, _parse_overrides(overrides))
        q = dynamics.QUALITY_FACTOR if quality_factor is None else quality_factor
        with _model_failures(overrides):
            data = compare_with_paper(params, voltage, quality_factor=q)
        written: list[Path] = []
        if sweep_voltage:
            # heavy: numpy, scipy and PySpice load with these; --help needs none of them
            import numpy as np

            from drive.report import plots

            volts = np.linspace(0.0, PAPER_VOLTAGE_V, 45)
            with _model_failures(overrides):
                sweep = voltage_sweep(params, volts)
            png = plots.voltage_sweep_png(volts, sweep)
            text = io.StringIO()
            writer = csv.writer(text, lineterminator="\n")
            writer.writerow(["voltage_V"] + [f"{m}_{q_}" for m in sweep for q_ in sweep[m]])
            for i, u in enumerate(volts):
                writer.writerow(
                    [f"{u:.6g}"] + [f"{sweep[m][q_][i]:.6e}" for m in sweep for q_ in sweep[m]]
                )
            if out is None:
                out = dio.default_report_folder("dea")
            with dio.atomic_directory(out) as tmp:
                dio.write_bytes_atomic(tmp / "voltage-sweep.png", png)
                dio.write_text_atomic(tmp / "voltage-sweep.csv", text.getvalue())
            written = [out / "voltage-sweep.png", out / "voltage-sweep.csv"]
    except DriveError as err:
        _fail(err)
        return
    if as_json:
        click.echo(json.dumps(_jsonable(data), indent=2))
    else:
        click.echo(_dea_table(data))
    for path in written:
        click.echo(f"wrote {path}", err=as_json)


# run ---------------------------------------------------------------------------
@main.command()
@click.argument("scene", required=False)
@click.option("--json", "as_json", is_flag=True, help="Print the figures as JSON (SI units).")
@click.option(
    "--out",
    type=OUT_FOLDER,
    default=None,
    help="Report folder [default: reports/<scene name>].",
)
@click.option("--no-report", is_flag=True, help="Print only; write no report folder.")
@click.option(
    "--preset",
    type=click.Choice(["reference", "accurate", "fast"]),
    default=None,
    help="Accuracy preset of the ngspice levels (overrides the scene's; with --fidelity "
    "auto, auto keeps it).",
)
@click.option(
    "--fidelity",
    type=click.Choice(["auto", "device", "switch", "averaged", "reduced"]),
    default=None,
    help="Model level: device models, simplified switches, the flyback averaged over its "
    "PWM period (ngspice), or the reduced Python model; "
    "auto (the scenes' default) picks the cheapest whose benchmarked error meets the "
    "scene's [tolerance] (device models whenever stress is asked for).",
)
@click.option(
    "--quality-factor",
    type=float,
    default=None,
    help="Mechanical Q of the TS-DEA for the stroke [1].",
)
@click.option(
    "--time-budget",
    type=float,
    default=1800.0,
    show_default=True,
    help="Wall-time budget of the whole run [s]: the reduced model's characterisation, the "
    "warm start, every ngspice run and its recovery retries; past it ngspice is ended and "
    "the run fails with the reason (exit 1).",
)
@click.option(
    "--max-span",
    type=float,
    default=600.0,
    show_default=True,
    help="Longest simulated span of one ngspice run [s]; a longer run is refused before it "
    "starts (exit 2), with the estimate.",
)
@click.option(
    "--max-raw-mb",
    type=float,
    default=16000.0,
    show_default=True,
    help="Largest raw file of one ngspice run, as estimated from the step cap and the PWM "
    "slots (an upper estimate) [MB]; a larger run is refused before it starts (exit 2).",
)
def run(
    scene: str | None,
    as_json: bool,
    out: Path | None,
    no_report: bool,
    preset: str | None,
    fidelity: str | None,
    quality_factor: float | None,
    time_budget: float,
    max_span: float,
    max_raw_mb: float,
) -> None:
    """Simulate a scene (default: the paper's demonstration) and report per channel.

    SCENE is a built-in scene name (paper-demo, paper-demo-regulated,
    three-channel) or a path to a scene TOML file.
    """
    # heavy: numpy, scipy and PySpice load with these; --help needs none of them
    import dataclasses

    # heavy: numpy, scipy and PySpice load with these; --help needs none of them
    from drive.dea import dynamics
    from drive.report.run import channel_lines, header_lines
    from drive.scene import model as scene_mod
    from drive.simulation import Simulation

    def progress(message: str) -> None:
        click.echo(message, err=True)

    try:
        sc = scene_mod.resolve(scene)
        if preset is not None:
            sc = dataclasses.replace(sc, preset=preset)  # type: ignore[arg-type]
        if fidelity is not None:
            sc = dataclasses.replace(sc, fidelity=fidelity)  # type: ignore[arg-type]
        q = dynamics.QUALITY_FACTOR if quality_factor is None else quality_factor
        dynamics.check_quality_factor(q, "--quality-factor")  # before ngspice starts
        if not (math.isfinite(time_budget) and 0.0 < time_budget <= 86400.0):
            raise InputError("--time-budget", time_budget, "must lie in (0, 86400] s")
        if not (math.isfinite(max_span) and max_span > 0.0):
            raise InputError("--max-span", max_span, "a positive number of seconds")
        if not (math.isfinite(max_raw_mb) and max_raw_mb > 0.0):
            raise InputError("--max-raw-mb", max_raw_mb, "a positive number of MB")
        sim = Simulation(
            sc,
            quality_factor=q,
            progress=progress,
            keep_preset=preset is not None,
            timeout_s=time_budget,
            max_span_s=max_span,
            max_raw_bytes=max_raw_mb * 1e6,
        )
        folder = None
        target = out if out is not None else dio.default_report_folder(sc.name)
        # heavy: numpy, scipy and PySpice load with these; --help needs none of them
        from drive.engine import ngspice as engine
        from drive.report import run as run_report

        try:
            with engine.time_budget(time_budget):  # characterisation and warm start included
                result = sim.run()
            if not no_report:
                folder = run_report.write_report(result, target)
        except KeyboardInterrupt:
            if not no_report and dio.swapped_in(target):
                _interrupted(f"after the report was written: {target} is complete")
            kept = "" if no_report else f"; {target} is as it was before"
            _interrupted(f"ngspice ended, nothing written{kept}")
    except DriveError as err:
        _fail(err)
        return
    if as_json:
        click.echo(json.dumps(result.as_dict(), indent=2))
    else:
        click.echo("\n".join(header_lines(result) + [""] + channel_lines(result)))
    if folder is not None:
        click.echo(f"report: {folder}/summary.md", err=as_json)


# bench ---------------------------------------------------------------------------
@main.command()
@click.option(
    "--quick",
    is_flag=True,
    help="A small grid (two short scenes, a few skips, two scaling points): under 3 minutes (2.5 min on 2 cores).",
)
@click.option(
    "--out",
    type=OUT_FOLDER,
    default=None,
    help="Folder for results.csv, pareto.png, README.md and ladder.json, replaced whole "
    "[default: reports/bench, or build/bench-quick with --quick, so a quick run never "
    "replaces the committed full results].",
)
@click.option(
    "--jobs",
    type=click.IntRange(1, 64),
    default=2,
    show_default=True,
    help="Runs at once, each in its own process.",
)
@click.option(
    "--strict",
    is_flag=True,
    help="Exit 1 when a target of the targets table is missed (not only when a run fails).",
)
def bench(quick: bool, out: Path | None, jobs: int, strict: bool) -> None:
    """Run time against error for every fidelity level and preset (reports/bench/)."""
    # heavy: numpy, scipy and PySpice load with these; --help needs none of them
    from drive.report import bench as bench_report
    from drive.studies import bench as bench_mod

    if out is None:  # a refused default is an input error: the command group says it
        out = dio.check_default_folder(
            Path("build/bench-quick") if quick else Path("reports/bench")
        )

    def progress(message: str) -> None:
        click.echo(message, err=True)

    try:
        done = bench_mod.run_bench(quick=quick, jobs=jobs, progress=progress)
        bench_report.write(out, done)
    except DriveError as err:
        _fail(err)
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
        _fail(DriveError(f"{len(failed)} bench run(s) failed; see {out}/README.md"))
    missed_any = any(not t["speed_ok"] or not all(t["errors_ok"].values()) for t in target_rows)
    if strict and missed_any:
        _fail(DriveError("a target was missed (--strict); see the targets table above"))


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
@click.option(
    "--jobs",
    type=click.IntRange(1, 64),
    default=2,
    show_default=True,
    help="Points at once, each in its own process.",
)
def stress(quick: bool, out: Path | None, jobs: int) -> None:
    """A verdict at every corner of the envelope (reports/stress/).

    Exit 0 once every point has its verdict, failed and refused ones included (each is
    explained in the README); 1 when the study cannot run (no ngspice, the folder cannot
    be written); 2 on bad options; 130 on Ctrl-C (the previous folder is left whole).
    """
    # heavy: numpy, scipy and PySpice load with these; --help needs none of them
    from drive.report import stress as stress_report
    from drive.studies import stress as stress_mod

    if out is None:  # a refused default is an input error: the command group says it
        out = dio.check_default_folder(
            Path("build/stress-quick") if quick else Path("reports/stress")
        )

    def progress(message: str) -> None:
        click.echo(message, err=True)

    try:
        study = stress_mod.run_study(quick=quick, jobs=jobs, progress=progress)
        stress_report.write(out, study)
    except KeyboardInterrupt:
        if dio.swapped_in(out):
            _interrupted(f"after the study was written: {out} is complete")
        _interrupted(f"nothing written; {out} is as it was before")
    except DriveError as err:
        _fail(err)
        return
    except OSError as err:
        _fail(DriveError(f"cannot write {out}: {err}"))
        return
    counts = ", ".join(f"{n} {v}" for v, n in study.counts.items())
    click.echo(f"{len(study.rows)} points in {study.wall_s / 60:.1f} min: {counts}")
    click.echo(f"wrote {out}/README.md, results.csv and the heat maps")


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
            type=click.Choice(["reference", "accurate", "fast"]),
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
    try:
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
                _interrupted(f"after the study was written: {target} is complete")
            _interrupted(f"{where}; nothing written")
    except DriveError as err:
        _fail(err)
        return
    except OSError as err:
        _fail(DriveError(f"cannot write the study: {err}"))
        return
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
    # heavy: numpy, scipy and PySpice load with these; --help needs none of them
    from drive.studies import study as study_mod

    if no_cache and cache_dir is not None:
        raise InputError("--no-cache", True, "either --no-cache or --cache-dir, not both")
    if no_cache:
        return None
    return study_mod.DEFAULT_CACHE if cache_dir is None else cache_dir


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
        _fail(err)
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
        _fail(err)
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


# check ---------------------------------------------------------------------------
@main.command()
@click.argument("cases", nargs=-1)
@click.option(
    "--update",
    is_flag=True,
    help="Regenerate the gold and its tolerances (the case and its perturbed runs) and "
    "print what changed, old against new, per item.",
)
@click.option(
    "--junit",
    type=click.Path(path_type=Path, dir_okay=False),
    default=None,
    help="Also write JUnit XML of the checks here (for CI systems).",
)
@click.option(
    "--out",
    type=OUT_FOLDER,
    default=Path("reports/check"),
    show_default=True,
    help="Folder replaced whole with summary.txt and, per failed case, overlay.png, "
    "difference.png and new.npz.",
)
def check(cases: tuple[str, ...], update: bool, junit: Path | None, out: Path) -> None:
    """Golden waveform checks: run each case, one line per check (pass or fail, the
    error, its tolerance).

    CASES are case names of the project (default: all of them, drive/scenes/*.check.toml),
    .check.toml files or folders of them. Exit 0 when every check passes, 1 when one fails
    (or a case cannot run or has no gold), 2 on a bad case file.
    """
    # heavy: numpy, scipy and PySpice load with these; --help needs none of them
    from drive.golden import run as checkrun
    from drive.report import check as check_report

    def progress(message: str) -> None:
        click.echo(message, err=True)

    try:
        done = checkrun.run_checks(cases, update=update, echo=click.echo, progress=progress)
        check_report.write(done, out=out, junit=junit)
    except DriveError as err:
        _fail(err)
        return
    except OSError as err:
        _fail(DriveError(f"cannot write the check's output: {err}"))
        return
    for path in done.written:
        if path.name in ("summary.txt",) or path.suffix == ".xml" or path == junit:
            click.echo(f"wrote {path}", err=True)
    if done.failed:
        click.echo(f"failed: plots and the new signals in {out}/", err=True)
    sys.exit(done.exit_code)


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
    type=click.Choice(["reference", "accurate", "fast"]),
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

    try:
        try:
            with _model_failures(overrides):
                spec = whatif_mod.make_spec(
                    areas=None if areas is None else whatif_mod.parse_fractions(areas),
                    min_fraction=min_fraction,
                    points=points,
                    by=by,
                    policy=policy,
                    fidelity=fidelity,
                    preset=preset,
                    scene=scene_name,
                    changes=_parse_overrides(overrides),
                    quality_factor=quality_factor,
                    check=not no_check,
                    tensioner=tensioner,
                )
            cache = _cache_choice(cache_dir, no_cache)
            study = whatif_mod.run(spec, progress=_study_progress, jobs=jobs, cache_dir=cache)
            folder = whatif_report.write(out, study)
        except KeyboardInterrupt:
            if dio.swapped_in(out):
                _interrupted(f"after the study was written: {out} is complete")
            _interrupted(
                f"nothing written, {out} is as it was; the points that finished are cached "
                "(rerun to resume)"
            )
    except DriveError as err:
        _fail(err)
        return
    except OSError as err:
        _fail(DriveError(f"cannot write {out}: {err}"))
        return
    click.echo("\n".join(whatif_report.headline(study)))
    click.echo(f"wrote {folder}/summary.md, results.csv and the plots")


if __name__ == "__main__":  # pragma: no cover
    main()
