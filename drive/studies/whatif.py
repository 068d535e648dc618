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

Two drive policies (:data:`POLICIES`): ``fixed``, the paper's 86 Hz whatever the area, and
``resonance``, the actuation frequency moved to the new natural frequency (eq. 7). The
study finds the area that maximises the effective stroke, and stroke × frequency (a speed
proxy: the stride per cycle times the cycles per second), under each.

How the points run: through :func:`drive.studies.study_run.run_scenes` (a local process pool,
or Dask; finished points cached under a content hash), one scene per (policy, area), all the
``fixed`` points first so that two workers never build the same reduced-model tables at
once (the ``resonance`` points of an area reuse them: the actuation frequency is not in the
characterisation decks). The level is ``averaged`` at preset ``fast`` by default
(:data:`DEFAULT_FIDELITY`): each new capacitance needs one characterisation of the
reduced-model tables the averaged deck is written from, about 35 s of device-level ngspice,
after which a run takes tens of milliseconds; its error, as the fidelity bench measured it,
is quoted in the report from ``drive/data/ladder.json``. A spot check then runs the device
models at ``accurate`` on the paper's design, the optima and the smallest area, and reports
how far the level's figures are from them there.

The library call behind the command::

    spec = drive.studies.whatif.make_spec(min_fraction=0.1, points=10)
    study = drive.studies.whatif.run(spec, progress=print)
    drive.report.whatif.write(Path("reports/whatif-capacitance"), study)
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from importlib import resources
from typing import Any, Literal

from drive import provenance
from drive.dea import dynamics
from drive.dea import geometry as geo
from drive.dea.dynamics import QUALITY_FACTOR
from drive.dea.geometry import Geometry, ScaleBy, TensionerScaling
from drive.errors import DriveError, InputError
from drive.levels import ladder
from drive.scene import model as scene_mod
from drive.scene import paths as scenepath
from drive.scene.model import Scene
from drive.studies import cache as study_cache
from drive.studies import study_run

Progress = Callable[[str], None]
PointRunner = Callable[[Sequence[Scene], str], list[dict[str, Any]]]
"""Runs scenes and returns one row per scene with the columns of
:data:`drive.studies.row.ROW_COLUMNS`; the second argument labels its progress lines."""

Policy = Literal["fixed", "resonance"]
POLICIES: tuple[Policy, ...] = ("fixed", "resonance")

FIDELITIES = ("reduced", "averaged", "switch", "device")
PRESETS = ("reference", "accurate", "fast")

DEFAULT_MIN_FRACTION = 0.1
"""Smallest area of the default sweep, as a fraction of the paper's [1]."""
DEFAULT_POINTS = 10
"""Areas of the default sweep, evenly spaced from :data:`DEFAULT_MIN_FRACTION` to 1 [1]."""
DEFAULT_FIDELITY = "averaged"
"""Level of the sweep's points: ngspice with the flyback averaged over its PWM period, ~30 ms
a run once the tables of a capacitance are made (~35 s each, the same tables the reduced
level needs). Chosen over ``reduced``, which costs the same tables: on this sweep's first
run the reduced level overshot the regulation at small capacitance (V_C peak 238.8 V at
0.18 nF where the device models give 219.8 V; 8.6 pp of charge deficit, 4 % of stroke),
while ``averaged``/``fast`` stayed within 0.03 pp and 0.13 % of them there."""
DEFAULT_PRESET = "fast"
"""Preset of the sweep's points: the bench's fastest ngspice rung (averaged/fast)."""
MAX_FRACTION = 2.0
"""Largest area the sweep accepts, as a fraction of the paper's [1] (the question is about
smaller actuators; twice the area bounds what one might ask above the paper's)."""
MAX_POINTS = 50
"""Most areas in one sweep [1] (each is one characterisation, ~35 s of ngspice)."""
CHECK_FIDELITY = ("device", "accurate")
"""Level and preset of the spot check: the device models at the preset the reduced tables
are measured with."""
STROKE_FLOOR_OF_REFERENCE = 0.01
"""Stroke errors of the spot check are relative to the device run's stroke or to this
fraction of the reference drive's stroke, whichever is larger [1] (the bench's scoring)."""
SCENE = "paper-demo"
"""The base scene: the paper's onboard driver, channel 1."""


# Specification ---------------------------------------------------------------------------
@dataclass(frozen=True)
class Spec:
    """A whole study, validated: what to sweep, how to drive and how to run.

    Attributes
    ----------
    fractions : tuple of float
        Areas (``by = "width"``) or layer counts (``by = "layers"``) as fractions of the
        base geometry's, largest first; 1.0 (the paper's design) is always among them [1].
    by : {"width", "layers"}
        What is scaled (:func:`drive.dea.geometry.scaled`).
    policies : tuple of {"fixed", "resonance"}
        The drive policies.
    fidelity, preset : str
        The level and preset of the sweep's points.
    base : Scene
        The scene every point starts from (its outputs trimmed to what the study reads).
    geometry : Geometry
        The geometry the fractions scale (the paper's unless ``--set`` changed it).
    quality_factor : float
        Q of the TS-DEA's first mode [1].
    check : bool
        Whether to run the device-model spot check.
    tensioner : {"fixed", "scaled"}
        The tensioning mechanism stays the paper's (default), or is narrowed with the
        layers (:func:`drive.dea.geometry.scaled`).
    """

    fractions: tuple[float, ...]
    by: ScaleBy = "width"
    policies: tuple[Policy, ...] = POLICIES
    fidelity: str = DEFAULT_FIDELITY
    preset: str = DEFAULT_PRESET
    base: Scene = field(default_factory=lambda: _base_scene(None))
    geometry: Geometry = geo.PAPER_GEOMETRY
    quality_factor: float = QUALITY_FACTOR
    check: bool = True
    tensioner: TensionerScaling = "fixed"

    @property
    def fixed_frequency_Hz(self) -> float:
        """The ``fixed`` policy's actuation frequency: the base scene's (86 Hz) [Hz]."""
        return self.base.actuation_frequency_Hz


def _base_scene(name: str | None) -> Scene:
    sc = scene_mod.resolve(name or SCENE)
    outputs = dataclasses.replace(
        sc.outputs, stroke=True, stress=False, plots=False, waveforms=False, energy_audit=False
    )
    return dataclasses.replace(sc, outputs=outputs)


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
    fidelity: str = DEFAULT_FIDELITY,
    preset: str = DEFAULT_PRESET,
    scene: str | None = None,
    changes: dict[str, float] | None = None,
    quality_factor: float | None = None,
    check: bool = True,
    tensioner: str = "fixed",
) -> Spec:
    """Validate a study's options into a :class:`Spec`, before anything runs.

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
    policies: tuple[Policy, ...]
    if policy == "both":
        policies = POLICIES
    elif policy in POLICIES:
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
    spec = Spec(
        fractions=fractions,
        by=by,
        policies=policies,
        fidelity=fidelity,
        preset=preset,
        base=_base_scene(scene),
        geometry=geometry,
        quality_factor=q,
        check=check,
        tensioner=tensioner,
    )
    plan(spec)  # every point's geometry and scene, so a bad one is refused now
    return spec


# Plan ----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class WhatifPoint:
    """One (policy, area) of the study, with what its geometry gives."""

    policy: Policy
    fraction: float
    geometry: Geometry
    derived: geo.Derived
    scene: Scene

    @property
    def label(self) -> str:
        """E.g. ``fixed 0.5`` [text]."""
        return f"{self.policy} {self.fraction:g}"


def _point_scene(spec: Spec, policy: Policy, fraction: float, geometry: Geometry) -> Scene:
    sc = scene_mod.with_geometry(spec.base, geometry)
    frequency = (
        spec.fixed_frequency_Hz
        if policy == "fixed"
        else geo.derive(geometry, spec.base.target_voltage_V).natural_frequency_Hz
    )
    data = dataclasses.asdict(
        dataclasses.replace(
            sc,
            name=f"whatif-{policy}-{fraction:g}",
            actuation_frequency_Hz=frequency,
            fidelity=spec.fidelity,  # type: ignore[arg-type]
            preset=spec.preset,  # type: ignore[arg-type]
        )
    )

    return scene_mod.from_dict(scenepath.strip_none(data))  # timing checked at the frequency


def plan(spec: Spec) -> list[WhatifPoint]:
    """Every point of the study, ``fixed`` ones first, each area largest first.

    Raises
    ------
    InputError
        When an area's geometry has no free state (named by its fraction) or its scene is
        refused (e.g. a resonance the charge window cannot follow).
    """
    option = "--areas"
    points = []
    for policy in spec.policies:
        for fraction in spec.fractions:
            try:
                g = geo.scaled(spec.geometry, fraction, spec.by, spec.tensioner)
            except InputError as err:
                raise InputError(option, fraction, err.allowed) from None
            try:
                derived = geo.derive(g, spec.base.target_voltage_V)
            except DriveError as err:
                raise InputError(
                    option,
                    fraction,
                    f"an area whose TS-DEA has a free state ({geo.describe_changes(g)}): {err}",
                ) from None
            try:
                sc = _point_scene(spec, policy, fraction, g)
            except InputError as err:
                raise InputError(option, fraction, f"an area whose scene is valid: {err}") from None
            points.append(WhatifPoint(policy, fraction, g, derived, sc))
    return points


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


@dataclass
class WhatifStudy:
    """A finished study: its points' rows, the spot check and how it ran."""

    spec: Spec
    rows: list[dict[str, Any]]
    """One per point (:func:`row_of`), in plan order."""
    checks: list[dict[str, Any]]
    """The spot check: one row per point checked (:func:`check_row`)."""
    wall_s: float
    info: dict[str, str] = field(default_factory=dict)

    def of(self, policy: Policy) -> list[dict[str, Any]]:
        """The rows of one policy, largest area first."""
        return [r for r in self.rows if r["policy"] == policy]

    def paper(self, policy: Policy) -> dict[str, Any]:
        """The row of the paper's design (fraction 1) under ``policy``."""
        return next(r for r in self.of(policy) if r["area_fraction"] == 1.0)

    def optimum(self, policy: Policy, metric: str) -> dict[str, Any] | None:
        """The row that maximises ``metric`` under ``policy`` (None if no point ran)."""
        good = [r for r in self.of(policy) if r.get(metric) is not None and not r.get("error")]
        return max(good, key=lambda r: r[metric]) if good else None

    def optima(self, policy: Policy) -> Optima | None:
        """The answer's rows under ``policy``: the paper's design, the most stroke and the
        most stroke x frequency (None if no point ran or the paper's design has no stroke)."""
        paper = self.paper(policy)
        best = self.optimum(policy, "stroke_pp_m")
        speed = self.optimum(policy, "stroke_x_frequency_m_per_s")
        if best is None or speed is None or paper.get("stroke_pp_m") is None:
            return None
        return Optima(paper=paper, stroke=best, speed=speed)


@dataclass(frozen=True)
class Optima:
    """The rows that answer the study under one policy (:meth:`WhatifStudy.optima`)."""

    paper: dict[str, Any]
    """The paper's design (fraction 1)."""
    stroke: dict[str, Any]
    """The most stroke (it may be ``paper`` itself)."""
    speed: dict[str, Any]
    """The most stroke x frequency."""

    @property
    def force_lost(self) -> float:
        """The fraction of the paper's blocking force lost at the most stroke [1]."""
        return 1.0 - self.stroke["blocking_force_N"] / self.paper["blocking_force_N"]


def _si(value: Any, scale: float) -> Any:
    return None if value is None else value * scale


def row_of(point: WhatifPoint, run: dict[str, Any]) -> dict[str, Any]:
    """A point's row, SI units (the unit ends each name; ``charge_deficit``,
    ``discharge_residual`` and ``stroke_ratio`` are fractions): its geometry's figures and
    its run's (``run`` is a row of :func:`drive.studies.study_point.run_point`, in pp and µm)."""
    d = point.derived
    sc = point.scene
    stroke = _si(run.get("stroke_um"), 1e-6)
    cell = run.get("cell_energy_per_cycle_J")
    f = sc.actuation_frequency_Hz
    return {
        "policy": point.policy,
        "area_fraction": point.fraction,
        "layer_count": point.geometry.layer_count,
        "active_width_m": point.geometry.active_width_m,
        "bonded_area_m2": d.bonded_area_m2,
        "total_area_m2": d.bonded_area_m2 * point.geometry.layer_count,
        "capacitance_F": d.capacitance_F,
        "electrode_resistance_ohm": d.electrode_resistance_ohm,
        "cutoff_frequency_Hz": d.cutoff_frequency_Hz,
        "natural_frequency_Hz": d.natural_frequency_Hz,
        "actuation_frequency_Hz": f,
        "blocking_force_N": d.blocking_force_N,
        "static_displacement_m": d.displacement_m,
        "moving_mass_kg": d.moving_mass_kg,
        "v_c_peak_V": run.get("v_c_peak_V"),
        "charge_deficit": _si(run.get("charge_deficit_pp"), 1e-2),
        "discharge_residual": _si(run.get("discharge_residual_pp"), 1e-2),
        "stroke_pp_m": stroke,
        "reference_stroke_pp_m": _si(run.get("reference_stroke_um"), 1e-6),
        "stroke_ratio": run.get("stroke_ratio"),
        "stroke_x_frequency_m_per_s": None if stroke is None else stroke * f,
        "cell_energy_per_cycle_J": cell,
        "flyback_energy_per_cycle_J": run.get("energy_per_cycle_J"),
        "stroke_per_cell_energy_m_per_J": None if stroke is None or not cell else stroke / cell,
        "fidelity": run.get("fidelity"),
        "preset": run.get("preset"),
        "steady_state": run.get("steady_state"),
        "flags": run.get("flags") or "",
        "error": run.get("error") or "",
        "wall_s": run.get("wall_s"),
        "cached": run.get("cached"),
    }


CHECK_ERRORS = (
    "err_charge_deficit",
    "err_discharge_residual",
    "err_v_c_peak_rel",
    "err_stroke_floored",
    "err_cell_energy_rel",
)
"""The spot check's error columns (:func:`check_row`)."""


def check_row(point: WhatifPoint, fast: dict[str, Any], device: dict[str, Any]) -> dict[str, Any]:
    """The spot check of one point: the sweep level's figures against the device models'.

    Errors: charge deficit and discharge residual absolute [fraction of the target]; V_C
    peak relative; stroke relative to the device stroke or :data:`STROKE_FLOOR_OF_REFERENCE`
    of the reference drive's stroke, whichever is larger (the bench's scoring); the cell's
    energy per cycle relative (not benchmarked: the bench scores the first three only).
    """
    dev = row_of(point, device)
    out: dict[str, Any] = {
        "policy": point.policy,
        "area_fraction": point.fraction,
        "capacitance_F": point.derived.capacitance_F,
        "fidelity": fast.get("fidelity"),
        "device_fidelity": dev.get("fidelity"),
        "device_preset": dev.get("preset"),
        "error": dev["error"] or fast.get("error") or "",
    }
    names = (
        "charge_deficit",
        "discharge_residual",
        "v_c_peak_V",
        "stroke_pp_m",
        "cell_energy_per_cycle_J",
    )
    for name in names:
        out[f"{name}_sweep"] = fast.get(name)
        out[f"{name}_device"] = dev.get(name)
    ok = not out["error"] and all(
        out[f"{n}_{w}"] is not None for n in names for w in ("sweep", "device")
    )
    if ok:
        floor = STROKE_FLOOR_OF_REFERENCE * (dev["reference_stroke_pp_m"] or 0.0)
        out["err_charge_deficit"] = abs(out["charge_deficit_sweep"] - out["charge_deficit_device"])
        out["err_discharge_residual"] = abs(
            out["discharge_residual_sweep"] - out["discharge_residual_device"]
        )
        out["err_v_c_peak_rel"] = abs(out["v_c_peak_V_sweep"] / out["v_c_peak_V_device"] - 1.0)
        out["err_stroke_floored"] = abs(out["stroke_pp_m_sweep"] - out["stroke_pp_m_device"]) / max(
            out["stroke_pp_m_device"], floor, 1e-30
        )
        out["err_cell_energy_rel"] = abs(
            out["cell_energy_per_cycle_J_sweep"] / out["cell_energy_per_cycle_J_device"] - 1.0
        )
    else:
        for k in CHECK_ERRORS:
            out[k] = None
    out["device_wall_s"] = dev.get("wall_s")
    return out


def _checked_points(spec: Spec, points: list[WhatifPoint], rows: list[dict[str, Any]]) -> list[int]:
    """Indices of the points the spot check runs: per policy the paper's design, the
    optimum of stroke and of stroke × frequency, and the smallest area."""
    wanted: list[int] = []
    for policy in spec.policies:
        idx = [i for i, p in enumerate(points) if p.policy == policy]
        ran = [i for i in idx if not rows[i]["error"] and rows[i]["stroke_pp_m"] is not None]
        picks = [i for i in idx if points[i].fraction == 1.0]
        for metric in ("stroke_pp_m", "stroke_x_frequency_m_per_s"):
            if ran:
                picks.append(max(ran, key=lambda i: rows[i][metric]))
        picks.append(min(idx, key=lambda i: points[i].fraction))
        for i in picks:
            if i not in wanted:
                wanted.append(i)
    return wanted


def run(
    spec: Spec,
    *,
    runner: PointRunner | None = None,
    progress: Progress | None = None,
    jobs: int | None = None,
    cache_dir: Any = study_cache.DEFAULT_CACHE,
) -> WhatifStudy:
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
    points = plan(spec)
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
    rows = [row_of(p, r) for p, r in zip(points, runs, strict=True)]
    checks: list[dict[str, Any]] = []
    if spec.check:
        chosen = _checked_points(spec, points, rows)
        level, preset = CHECK_FIDELITY
        scenes = [
            dataclasses.replace(points[i].scene, fidelity=level, preset=preset)  # type: ignore[arg-type]
            for i in chosen
        ]
        say(f"whatif: spot check of {len(chosen)} points with the device models at {preset}")
        device = run_scenes(scenes, "check")
        checks = [check_row(points[i], rows[i], d) for i, d in zip(chosen, device, strict=True)]
    info["run_s"] = f"{time.perf_counter() - start:.0f}"
    return WhatifStudy(spec, rows, checks, time.perf_counter() - start, info)


# Benchmarked error ---------------------------------------------------------------------------
def benchmarked_error(fidelity: str, preset: str) -> dict[str, Any] | None:
    """The worst error of a level and preset over the bench scenes (``ladder.json``), with
    the bench's machine: charge deficit [pp], V_C peak [1] and stroke [1] (floored), or None
    when the level was not benchmarked."""
    wanted = "-" if fidelity == "reduced" else preset
    for rung in ladder.load_rungs():
        if rung.fidelity == fidelity and rung.preset == wanted:
            data = json.loads((resources.files("drive") / "data" / "ladder.json").read_text())
            return {
                "charge_deficit_pp": rung.errors.get("err_charge_deficit_pp"),
                "v_c_peak_rel": rung.errors.get("err_v_c_peak_rel"),
                "stroke_rel": rung.errors.get("err_stroke_floored"),
                "scenes": rung.scenes,
                "commit": data.get("machine", {}).get("commit", "?"),
            }
    return None


# Report ----------------------------------------------------------------------------------------
