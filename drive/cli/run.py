"""``drive-sim run`` (one scene end to end) and ``drive-sim dea`` (the TS-DEA model alone)."""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
from pathlib import Path
from typing import Any

import click

from drive import io as dio
from drive.cli.app import (
    MULTICHANNEL_CHOICES,
    OUT_FOLDER,
    PRESET_CHOICES,
    fail,
    interrupted,
    main,
    model_failures,
    parse_overrides,
)
from drive.errors import DriveError, InputError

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


@main.command(short_help="The TS-DEA model alone, beside the paper's measurements.")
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
    """The TS-DEA model (the paper's equations 1-11) beside the paper's measurements."""
    # heavy: numpy, scipy and PySpice load with these; --help needs none of them
    from drive.dea import dynamics
    from drive.dea.compare import compare_with_paper, voltage_sweep
    from drive.dea.params import PAPER, PAPER_VOLTAGE_V, with_overrides

    try:
        params = with_overrides(PAPER, parse_overrides(overrides))
        q = dynamics.QUALITY_FACTOR if quality_factor is None else quality_factor
        with model_failures(overrides):
            data = compare_with_paper(params, voltage, quality_factor=q)
        written: list[Path] = []
        if sweep_voltage:
            # heavy: numpy, scipy and PySpice load with these; --help needs none of them
            import numpy as np

            from drive.report import plots

            volts = np.linspace(0.0, PAPER_VOLTAGE_V, 45)
            with model_failures(overrides):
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
        fail(err)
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
    type=click.Choice(PRESET_CHOICES),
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
@click.option(
    "--multichannel",
    type=click.Choice(MULTICHANNEL_CHOICES),
    default="split",
    show_default=True,
    help="How a scene of two or more active channels runs at the device and switch levels: "
    "one deck per channel with the shared rail iterated to a fixed point (split), or one "
    "deck of all of them (monolithic).",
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
    multichannel: str,
) -> None:
    """Simulate a scene (default: the paper's demonstration) and report per channel.

    SCENE is a built-in scene name (paper-demo, paper-demo-regulated,
    three-channel) or a path to a scene TOML file.
    """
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
            multichannel=multichannel,
        )
        folder = None
        # --no-report writes nothing, so no report folder is looked at either
        target = Path() if no_report else out or dio.default_report_folder(sc.name)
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
                interrupted(f"after the report was written: {target} is complete")
            kept = "" if no_report else f"; {target} is as it was before"
            interrupted(f"ngspice ended, nothing written{kept}")
    except DriveError as err:
        fail(err)
        return
    if as_json:
        click.echo(json.dumps(result.as_dict(), indent=2))
    else:
        click.echo("\n".join(header_lines(result) + [""] + channel_lines(result)))
    if folder is not None:
        click.echo(f"report: {folder}/summary.md", err=as_json)
