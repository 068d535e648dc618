"""``drive-sim whatif capacitance``: is a smaller TS-DEA worth it under the onboard driver?

The paper closes (section 6) by proposing to reduce the actuator's capacitance, "by
decreasing the actuator area to improve charging efficiency". This study sweeps the active
area from the paper's design down to a fraction of it, with everything that follows from the
geometry changing together (:mod:`drive.dea.geometry`): the capacitance and the electrode
resistance the driver sees, and the Gent pretension, stiffness, voltage force, mass and
resonance the stroke comes from. At each area it runs the onboard driver (the scene
``paper-demo``: 3.7 V cell, the MCU on the cell as the paper has it, 220 V regulation, Q2
discharging through the second half of the cycle) and reports the capacitance, charge deficit,
discharge residual and effective stroke, the stroke under the reference drive (an ideal
220 V square wave at the same frequency), the blocking force and natural frequency, and the
energy per cycle drawn from the cell.

Two drive policies (:data:`whatif_plan.POLICIES`): ``fixed``, the paper's 86 Hz whatever the
area, and ``resonance``, the actuation frequency moved to the new natural frequency (eq. 7).
The study finds the area that maximises the effective stroke, and stroke × frequency (a speed
proxy: the stride per cycle times the cycles per second), under each.

How the points run: through :func:`drive.studies.study_run.run_scenes` (a local process pool,
or Dask; finished points cached under a content hash), one scene per (policy, area), all the
``fixed`` points first so that two workers never build the same reduced-model tables at
once (the ``resonance`` points of an area reuse them: the actuation frequency is not in the
characterisation decks). The level is ``averaged`` at preset ``fast`` by default
(:data:`whatif_plan.DEFAULT_FIDELITY`): each new capacitance needs one characterisation of
the reduced-model tables the averaged deck is written from, about 35 s of device-level
ngspice, after which a run takes tens of milliseconds; its error, as the fidelity bench
measured it, is quoted in the report from ``drive/data/ladder.json``. A spot check then runs
the device models at ``accurate`` on the paper's design, the optima and the smallest area,
and reports how far the level's figures are from them there.

Where each part lives: :mod:`drive.studies.whatif_plan` holds the specification
(:class:`~drive.studies.whatif_plan.Spec`) and the points it makes;
:mod:`drive.studies.whatif_rows` a point's row and the finished study
(:class:`~drive.studies.whatif_rows.WhatifStudy`), which reads the optima from the rows;
:mod:`drive.studies.whatif_check` the spot check and the bench's error of the sweep's level.
This module validates the options into a spec (:func:`make_spec`, :func:`parse_fractions`)
and runs the study (:func:`run`).

The library call behind the command::

    spec = drive.studies.whatif.make_spec(min_fraction=0.1, points=10)
    study = drive.studies.whatif.run(spec, progress=print)
    drive.report.whatif.write(Path("reports/whatif-capacitance"), study)
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from typing import Any

from drive import provenance
from drive.dea import dynamics
from drive.dea import geometry as geo
from drive.dea.geometry import Geometry, ScaleBy
from drive.errors import DriveError, InputError
from drive.scene.model import PRESET_NAMES, Scene
from drive.studies import cache as study_cache
from drive.studies import study_run, whatif_check, whatif_plan, whatif_rows

Progress = Callable[[str], None]

PointRunner = Callable[[Sequence[Scene], str], list[dict[str, Any]]]
"""Runs scenes and returns one row per scene with the columns of
:data:`drive.studies.row.ROW_COLUMNS`; the second argument labels its progress lines."""

FIDELITIES = ("reduced", "averaged", "switch", "device")

PRESETS = PRESET_NAMES

DEFAULT_MIN_FRACTION = 0.1
"""Smallest area of the default sweep, as a fraction of the paper's [1]."""

DEFAULT_POINTS = 10
"""Areas of the default sweep, evenly spaced from :data:`DEFAULT_MIN_FRACTION` to 1 [1]."""

MAX_FRACTION = 2.0
"""Largest area the sweep accepts, as a fraction of the paper's [1] (the question is about
smaller actuators; twice the area bounds what one might ask above the paper's)."""

MAX_POINTS = 50
"""Most areas in one sweep [1] (each is one characterisation, ~35 s of ngspice)."""


# Specification -------------------------------------------------------------------------------
def parse_fractions(text: str, option: str = "--areas") -> tuple[float, ...]:
    """Comma-separated fractions, e.g. ``"1, 0.5, 0.25"`` [1].

    Raises
    ------
    InputError
        Naming ``option``: an empty list, a word that is not a number, a value outside
        (0, :data:`MAX_FRACTION`].
    """
    items = [t.strip() for t in text.split(",")]
    if not text.strip() or any(not t for t in items):
        raise InputError(
            option, text, "a comma-separated list of area fractions in (0, 2], e.g. 1,0.5,0.25"
        )
    values = []
    for t in items:
        try:
            v = float(t)
        except ValueError:
            raise InputError(
                option, t, "a number (a fraction of the paper's area, no unit or %)"
            ) from None
        values.append(v)
    return tuple(values)


def _check_fraction(option: str, value: float) -> None:
    if not (math.isfinite(value) and 0.0 < value <= MAX_FRACTION):
        raise InputError(
            option,
            value,
            f"must lie in (0, {MAX_FRACTION:g}] (a fraction of the paper's area; 1 is the paper's)",
        )


def _fractions(
    areas: Sequence[float] | None,
    min_fraction: float | None,
    points: int | None,
    by: ScaleBy,
    geometry: Geometry,
) -> tuple[float, ...]:
    if areas is not None and (min_fraction is not None or points is not None):
        raise InputError(
            "--areas",
            ",".join(f"{a:g}" for a in areas),
            "either --areas or --min-fraction/--points",
        )
    if areas is not None:
        if not areas:
            raise InputError("--areas", "", "at least one area fraction in (0, 2]")
        for a in areas:
            _check_fraction("--areas", a)
        chosen = set(areas)
    else:
        low = DEFAULT_MIN_FRACTION if min_fraction is None else min_fraction
        if isinstance(low, bool) or not (math.isfinite(low) and 0.0 < low < 1.0):
            raise InputError(
                "--min-fraction", low, "must lie in (0, 1) (the smallest area over the paper's)"
            )
        if by == "layers":
            if points is not None:
                raise InputError(
                    "--points",
                    points,
                    "not with --by layers (every layer count from the smallest up is run)",
                )
            n = geometry.layer_count
            counts = range(max(1, math.ceil(low * n - 1e-9)), n + 1)
            chosen = {k / n for k in counts}
        else:
            count = DEFAULT_POINTS if points is None else points
            if (
                isinstance(count, bool)
                or not isinstance(count, int)
                or not 2 <= count <= MAX_POINTS
            ):
                raise InputError(
                    "--points", count, f"a whole number in [2, {MAX_POINTS}] (areas, ends included)"
                )
            step = (1.0 - low) / (count - 1)
            chosen = {round(1.0 - k * step, 12) for k in range(count)}
    chosen.add(1.0)
    return tuple(sorted(chosen, reverse=True))


def make_spec(
    *,
    areas: Sequence[float] | None = None,
    min_fraction: float | None = None,
    points: int | None = None,
    by: str = "width",
    policy: str = "both",
    fidelity: str = whatif_plan.DEFAULT_FIDELITY,
    preset: str = whatif_plan.DEFAULT_PRESET,
    scene: str | None = None,
    changes: dict[str, float] | None = None,
    quality_factor: float | None = None,
    check: bool = True,
    tensioner: str = "fixed",
) -> whatif_plan.Spec:
    """Validate a study's options into a :class:`whatif_plan.Spec`, before anything runs.

    Parameters
    ----------
    areas : sequence of float, optional
        The area fractions to run (1.0 is added); or else
    min_fraction, points : float, int, optional
        ``points`` areas evenly spaced from ``min_fraction`` to 1 (defaults 0.1 and 10;
        with ``by = "layers"``, every layer count from ``min_fraction`` of them up).
    by : {"width", "layers"}
        Scale the active width (default) or the layer count.
    policy : {"fixed", "resonance", "both"}
        The drive policies.
    fidelity, preset : str
        Level and preset of the points.
    scene : str, optional
        Base scene (default ``paper-demo``).
    changes : dict, optional
        Geometry fields to change before scaling (``--set NAME=VALUE``, SI units).
    quality_factor : float, optional
        Q of the TS-DEA's first mode [1] (default 5).
    check : bool
        Run the device-model spot check.
    tensioner : {"fixed", "scaled"}
        Keep the paper's tensioning mechanism, or narrow it with the layers.

    Raises
    ------
    InputError
        Naming the option, the value and what is allowed: an unknown parameter, an empty
        or out-of-range sweep, a geometry without a free state at any of its areas.
    """
    if by not in geo.SCALE_BY:
        raise InputError("--by", by, f"one of {', '.join(geo.SCALE_BY)}")
    if tensioner not in geo.TENSIONER_SCALING:
        raise InputError("--tensioner", tensioner, f"one of {', '.join(geo.TENSIONER_SCALING)}")
    policies: tuple[whatif_plan.Policy, ...]
    if policy == "both":
        policies = whatif_plan.POLICIES
    elif policy in whatif_plan.POLICIES:
        policies = (policy,)
    else:
        raise InputError("--policy", policy, "one of fixed, resonance, both")
    if fidelity not in FIDELITIES:
        raise InputError("--fidelity", fidelity, f"one of {', '.join(FIDELITIES)}")
    if preset not in PRESETS:
        raise InputError("--preset", preset, f"one of {', '.join(PRESETS)}")
    q = dynamics.QUALITY_FACTOR if quality_factor is None else quality_factor
    dynamics.check_quality_factor(q, "--quality-factor")
    try:
        geometry = geo.with_changes(geo.PAPER_GEOMETRY, changes or {})
    except InputError as err:
        unknown = err.field == "geometry field"
        raise InputError(
            "--set" if unknown else f"--set {err.field}", err.value, err.allowed
        ) from None
    if changes:
        geo.check_physical(geometry, "--set")
    fractions = _fractions(areas, min_fraction, points, by, geometry)
    spec = whatif_plan.Spec(
        fractions=fractions,
        by=by,
        policies=policies,
        fidelity=fidelity,
        preset=preset,
        base=whatif_plan._base_scene(scene),
        geometry=geometry,
        quality_factor=q,
        check=check,
        tensioner=tensioner,
    )
    whatif_plan.plan(spec)  # every point's geometry and scene, so a bad one is refused now
    return spec


# Running -------------------------------------------------------------------------------------
def study_runner(
    *,
    jobs: int | None = None,
    cache_dir: Any = study_cache.DEFAULT_CACHE,
    progress: Progress | None = None,
    quality_factor: float | None = None,
) -> PointRunner:
    """The default :data:`PointRunner`: :func:`drive.studies.study_run.run_scenes` (a local
    process pool or nothing but this process with ``jobs = 1``; finished points cached in
    ``cache_dir``, whose default is the study cache and None is no cache), the stroke at
    ``quality_factor`` [1] (None: the model's default)."""

    def run(scenes: Sequence[Scene], label: str) -> list[dict[str, Any]]:
        return study_run.run_scenes(
            scenes,
            jobs=jobs,
            cache_dir=cache_dir,
            progress=progress,
            label=label,
            keep_preset=True,
            quality_factor=quality_factor,
        )

    return run


def run(
    spec: whatif_plan.Spec,
    *,
    runner: PointRunner | None = None,
    progress: Progress | None = None,
    jobs: int | None = None,
    cache_dir: Any = study_cache.DEFAULT_CACHE,
) -> whatif_rows.WhatifStudy:
    """Run the study: the sweep's points, then the spot check.

    Parameters
    ----------
    spec : Spec
        From :func:`make_spec`.
    runner : callable, optional
        What runs the scenes (tests give a fake); default :func:`study_runner`.
    progress : callable, optional
        Receives progress lines (points done, rate, time left).
    jobs : int, optional
        Worker processes of the default runner (default: the cores).
    cache_dir : path or None
        The default runner's result cache (default :func:`drive.studies.cache.default_cache_dir`;
        None: no cache).
    """

    say = progress or (lambda _m: None)
    start = time.perf_counter()
    # the commit and machine the points are made of, taken before they run; a runner given
    # by the caller (a test's fake) runs no ngspice, so none is asked for its version
    info = provenance.machine("drive", "spice") if runner is None else {"runner": repr(runner)}
    points = whatif_plan.plan(spec)
    run_scenes = runner or study_runner(
        jobs=jobs, cache_dir=cache_dir, progress=progress, quality_factor=spec.quality_factor
    )
    areas = len(spec.fractions)
    say(
        f"whatif capacitance: {areas} areas ({spec.fractions[-1]:g}-{spec.fractions[0]:g} of the "
        f"paper's, by {spec.by}, tensioner {spec.tensioner}) x {len(spec.policies)} policies "
        f"at {spec.fidelity}"
        f"{'' if spec.fidelity == 'reduced' else '/' + spec.preset}; a new capacitance costs one "
        "characterisation of the reduced-model tables (~35 s of ngspice) the first time"
    )
    runs = run_scenes([p.scene for p in points], "whatif")
    if len(runs) != len(points):
        raise DriveError(f"the runner returned {len(runs)} rows for {len(points)} points")
    rows = [whatif_rows.row_of(p, r) for p, r in zip(points, runs, strict=True)]
    checks: list[dict[str, Any]] = []
    if spec.check:
        chosen = whatif_check._checked_points(spec, points, rows)
        level, preset = whatif_check.CHECK_FIDELITY
        scenes = [
            dataclasses.replace(points[i].scene, fidelity=level, preset=preset)  # type: ignore[arg-type]
            for i in chosen
        ]
        say(f"whatif: spot check of {len(chosen)} points with the device models at {preset}")
        device = run_scenes(scenes, "check")
        checks = [
            whatif_check.check_row(points[i], rows[i], d)
            for i, d in zip(chosen, device, strict=True)
        ]
    info["run_s"] = f"{time.perf_counter() - start:.0f}"
    return whatif_rows.WhatifStudy(spec, rows, checks, time.perf_counter() - start, info)
