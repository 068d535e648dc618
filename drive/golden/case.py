"""Golden cases: a scene, the signals and metrics to hold, a tolerance per item, the gold.

Layout (``drive-sim check``): a case is a file ``<name>.check.toml`` beside its scene
(``drive/scenes/paper-demo.check.toml`` beside ``paper-demo.toml``); its gold is written by
``drive-sim check --update`` beside it, in two files:

* ``<name>.gold.json``: what made the gold (the case, the resolved scene, the tool's and
  ngspice's versions, the fidelity and preset, the commit), every point and metric value,
  every tolerance with how it was derived (the spread of each perturbed run, the factor,
  the floor) and the SHA-256 of the ``.npz``;
* ``<name>.gold.npz``: the signals on the case's common time grid (compressed, float32
  where its rounding is under a thousandth of the tolerance).

A case file, every key but one of ``signals``/``points``/``metrics`` optional::

    description = "my board, channel 1"
    scene = "my-board.toml"        # a path (beside this file) or a built-in name;
                                   # default: <name>.toml beside this file
    fidelity = "device"            # default: the scene's
    preset = "accurate"            # default: the scene's
    window = "last_cycle"          # or "all": the whole run (fixed-duration scenes only)
    signals = ["v(vc1)", { name = "v(out1)", average_s = 20e-6 }]
    metrics = ["ch1.v_c_peak_V", "ch1.t95_s", { name = "ch1.stroke_pp_m", reltol = 0.01 }]
    [[points]]
    name = "V_C mid-ramp"
    signal = "v(vc1)"
    at = "ch1.charge_start"
    offset_s = 0.3e-3
    [derive]
    factor = 3.0
    perturbations = [{ name = "reltol x0.8", reltol_scale = 0.8 }]

``stress_corner = "<name>"`` instead of ``scene`` takes a corner of
:data:`drive.studies.stress.CORNERS` as the stress study builds it (from rest, fixed cycles).
``[changes]`` sets scene fields by dotted path on top (:func:`drive.scene.paths.with_changes`).

Tolerances (:mod:`drive.golden.compare` for the comparisons): an item's ``abstol`` is derived from
measured solver noise unless the case fixes it. ``drive-sim check --update`` runs the case
as it stands (the gold) and under each perturbation of ``[derive]`` (another preset,
another step or tolerance, a start nudged by a millivolt); a perturbation whose charge
deficit, V_C peak or stroke moves by more than the scene's own ``[tolerance]`` budget is
not solver noise within budget and is left out, with the reason recorded (a case whose
scene is more sensitive than its ``[tolerance]`` sets ``[derive] budget``, the same keys). Each item's
abstol is then the least at which the worst remaining perturbed run uses ``1/factor`` of
its tolerance, and never below its floor.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import math
import re
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from drive import io as dio
from drive import provenance
from drive.circuit import deck as circuit
from drive.deckguard import check_label
from drive.errors import DriveError, InputError, unknown_name_error
from drive.golden import compare as check
from drive.io import read_input_toml
from drive.scene import model as scene_mod
from drive.scene import paths as scenepath
from drive.scene.model import Scene
from drive.simulation import Simulation
from drive.studies import stress

Array = NDArray[np.float64]
Progress = Callable[[str], None]

CASE_SUFFIX = ".check.toml"
GOLD_JSON_SUFFIX = ".gold.json"
GOLD_NPZ_SUFFIX = ".gold.npz"
FORMAT_VERSION = 1
"""Version of the gold files' layout; a gold of another version is reported, not read."""

DEFAULT_FACTOR = 3.0
"""How far above the measured noise a derived tolerance sits [1]: the worst perturbed run
uses a third of its tolerance."""

DEFAULT_GRID_POINTS = 2000
"""Samples of the common time grid over the case's window [1] (5.8 µs at 86 Hz)."""

DEFAULT_FLOOR_REL = 1e-4
"""Least abstol of an item whose noise is nil or nearly (a deterministic level), as a
fraction of the gold's largest magnitude (of the value, for points and metrics) [1]."""

DEFAULT_TIME_TOLERANCE_PWM_PERIODS = 5.0
"""Default time tolerance of the envelope, in PWM periods of the scene's fastest channel
[1] (20 µs at 250 kHz): pulse skipping moves the instant a ramp ends by a few pulses."""

DEFAULT_TIME_BUDGET_S = 900.0
"""Wall-time budget of each ngspice run of a case [s]."""

NUDGE_V = 1e-3
"""The warm start's nudge of the default perturbations [V] (the bench's dither probe)."""

EVENTS = ("charge_start", "charge_end", "discharge_start", "discharge_end")
"""Named instants of a channel's cycle (``ch1.charge_end``); ``window_start`` and
``window_end`` are the window's own."""

RUN_METRICS = {
    "cell_energy_per_cycle_J": "J",
    "system_efficiency": "1",
    "vbus_min_V": "V",
    "vbus_max_V": "V",
}
CHANNEL_METRICS = {
    "v_c_peak_V": "V",
    "charge_deficit": "1",
    "discharge_residual": "1",
    "v_c_start_V": "V",
    "rail_min_during_charge_V": "V",
    "t95_s": "s",
    "energy_per_cycle_J": "J",
    "delivered_per_cycle_J": "J",
    "efficiency": "1",
    "stroke_pp_m": "m",
    "reference_stroke_pp_m": "m",
    "stroke_ratio": "1",
}
"""Metrics a case may hold: the run's, and each channel's as ``ch<k>.<name>`` (the keys of
``drive-sim run --json``; SI units)."""


# The case file -------------------------------------------------------------------------------
@dataclass(frozen=True)
class Perturbation:
    """A change of solver settings or start that should move nothing but noise."""

    name: str
    preset: str | None = None
    """Another accuracy preset (``reference``, ``accurate``, ``fast``)."""
    reltol_scale: float = 1.0
    """ngspice RELTOL times this [1]."""
    max_step_s: float | None = None
    """A cap on ngspice's time step (TMAX) [s]."""
    print_step_scale: float = 1.0
    """The ``.tran`` print step (ngspice's default TMAX) times this [1]."""
    nudge_V: float = 0.0
    """Added to each V_C of the warm start [V] (no effect on a run from rest)."""


DEFAULT_PERTURBATIONS = (
    Perturbation("reltol x0.8", reltol_scale=0.8),
    Perturbation("reltol x1.2", reltol_scale=1.2),
    Perturbation("start +1 mV", nudge_V=NUDGE_V),
    Perturbation("start -1 mV", nudge_V=-NUDGE_V),
)
"""Perturbations of a case without its own list (the nudges only where the scene starts
warm). One RELTOL alone samples the noise thinly: on the stress corner's case RELTOL x0.8
moved the cell's energy by 10 nJ where x0.9 and x1.2 moved it by 130 and 630 nJ."""


@dataclass(frozen=True)
class SignalSpec:
    """A signal held on the case's grid."""

    name: str
    """A saved vector, as in ``drive-sim run``'s ``waveforms.npz`` (``v(vc1)``)."""
    average_s: float | None = None
    """Each grid sample is the signal's mean over this span centred on it [s]; None: one
    grid step (the mean over the sample's own cell, robust to step jitter); 0: the
    interpolated value."""
    reltol: float = 0.0
    """Relative part of each sample's tolerance [1]."""
    rms_abstol: float | None = None
    """Fixed abstol of the rms check [unit]; None: derived."""
    envelope_abstol: float | None = None
    """Fixed abstol (band half-width) of the envelope check [unit]; None: derived."""
    floor: float | None = None
    """Least derived abstol [unit]; None: :data:`DEFAULT_FLOOR_REL` of max |gold|."""
    time_tolerance_s: float | None = None
    """The envelope's time tolerance [s]; None: :data:`DEFAULT_TIME_TOLERANCE_PWM_PERIODS`."""
    checks: tuple[str, ...] = ("rms", "envelope")

    @property
    def unit(self) -> str:
        """``V`` for a node voltage, ``A`` for a branch current."""
        return unit_of_vector(self.name)


@dataclass(frozen=True)
class PointSpec:
    """A signal's value at a named instant."""

    name: str
    signal: str
    at: str | None = None
    """``ch<k>.<event>`` (:data:`EVENTS`), ``window_start`` or ``window_end``."""
    time_s: float | None = None
    """Instead of ``at``: the time from the window's start [s]."""
    offset_s: float = 0.0
    cycle: int = -1
    """With ``window = "all"``: which cycle's event (0 the first, −1 the last)."""
    average_s: float = 0.0
    """Mean over this span centred on the instant [s]; 0: the interpolated value."""
    reltol: float = 0.0
    abstol: float | None = None
    floor: float | None = None

    @property
    def unit(self) -> str:
        """The signal's unit."""
        return unit_of_vector(self.signal)


@dataclass(frozen=True)
class MetricSpec:
    """A metric held (:data:`RUN_METRICS`, ``ch<k>.`` + :data:`CHANNEL_METRICS`)."""

    name: str
    reltol: float = 0.0
    abstol: float | None = None
    floor: float | None = None

    @property
    def unit(self) -> str:
        """The metric's SI unit (``1`` for a ratio)."""
        return metric_unit(self.name)


@dataclass(frozen=True)
class GoldenCase:
    """A golden case, as its ``.check.toml`` says."""

    name: str
    path: Path
    description: str = ""
    scene: str | None = None
    stress_corner: str | None = None
    changes: tuple[tuple[str, Any], ...] = ()
    fidelity: str | None = None
    preset: str | None = None
    window: str = "last_cycle"
    grid_points: int = DEFAULT_GRID_POINTS
    signals: tuple[SignalSpec, ...] = ()
    points: tuple[PointSpec, ...] = ()
    metrics: tuple[MetricSpec, ...] = ()
    factor: float = DEFAULT_FACTOR
    perturbations: tuple[Perturbation, ...] = DEFAULT_PERTURBATIONS
    time_budget_s: float = DEFAULT_TIME_BUDGET_S
    budget: tuple[tuple[str, float], ...] = ()
    """``[derive] budget``: the accuracy budget a perturbed run must stay within to count as
    solver noise, where a case's scene is more sensitive than its ``[tolerance]`` (keys of
    :class:`drive.scene.model.Tolerance`); empty: the scene's own."""

    @property
    def gold_json(self) -> Path:
        """The gold's record."""
        return self.path.with_name(self.name + GOLD_JSON_SUFFIX)

    @property
    def gold_npz(self) -> Path:
        """The gold's signals."""
        return self.path.with_name(self.name + GOLD_NPZ_SUFFIX)

    def items(self) -> list[str]:
        """The keys of every check (``rms v(vc1)``, ``point V_C mid-ramp``,
        ``metric ch1.t95_s``), in order."""
        keys = [f"{c} {s.name}" for s in self.signals for c in s.checks]
        keys += [f"point {p.name}" for p in self.points]
        keys += [f"metric {m.name}" for m in self.metrics]
        return keys


def unit_of_vector(name: str) -> str:
    """``V`` for ``v(...)``, ``A`` for ``i(...)``, else empty."""
    low = name.strip().lower()
    return "V" if low.startswith("v(") else "A" if low.startswith("i(") else ""


def metric_unit(name: str) -> str:
    """The unit of a metric name (:data:`RUN_METRICS`, ``ch<k>.``:data:`CHANNEL_METRICS`)."""
    if name in RUN_METRICS:
        return RUN_METRICS[name]
    head, _, key = name.partition(".")
    if head.startswith("ch") and head[2:].isdigit() and key in CHANNEL_METRICS:
        return CHANNEL_METRICS[key]
    known = list(RUN_METRICS) + [f"ch1.{k}" for k in CHANNEL_METRICS]
    raise unknown_name_error("metrics[].name", name, known)


_TOP_KEYS = {
    "description": str,
    "scene": str,
    "stress_corner": str,
    "changes": dict,
    "fidelity": str,
    "preset": str,
    "window": str,
    "grid_points": int,
    "signals": list,
    "points": list,
    "metrics": list,
    "derive": dict,
    "time_budget_s": float,
}
_SIGNAL_KEYS = {
    "name": str,
    "average_s": float,
    "reltol": float,
    "rms_abstol": float,
    "envelope_abstol": float,
    "floor": float,
    "time_tolerance_s": float,
    "checks": list,
}
_POINT_KEYS = {
    "name": str,
    "signal": str,
    "at": str,
    "time_s": float,
    "offset_s": float,
    "cycle": int,
    "average_s": float,
    "reltol": float,
    "abstol": float,
    "floor": float,
}
_METRIC_KEYS = {"name": str, "reltol": float, "abstol": float, "floor": float}
_DERIVE_KEYS = {"factor": float, "perturbations": list, "budget": dict}
_BUDGET_KEYS: dict[str, type] = {
    "charge_deficit_pp": float,
    "v_c_peak_rel": float,
    "stroke_rel": float,
}
_PERTURBATION_KEYS = {
    "name": str,
    "preset": str,
    "reltol_scale": float,
    "max_step_s": float,
    "print_step_scale": float,
    "nudge_V": float,
}
_NONNEGATIVE = {"average_s", "reltol", "floor", "time_tolerance_s"}
_POSITIVE = {
    "rms_abstol",
    "envelope_abstol",
    "abstol",
    "factor",
    "reltol_scale",
    "max_step_s",
    "print_step_scale",
    "time_budget_s",
    "charge_deficit_pp",
    "v_c_peak_rel",
    "stroke_rel",
}


def _table(data: Any, where: str, keys: dict[str, type], required: Sequence[str] = ()) -> dict:
    """``data`` checked against ``keys`` (types, signs); errors name the field."""
    if not isinstance(data, dict):
        raise InputError(where, data, "a table")
    out: dict[str, Any] = {}
    for key, value in data.items():
        if key not in keys:
            raise unknown_name_error(f"{where}.key" if where else "key", key, keys)
        kind = keys[key]
        path = f"{where}.{key}" if where else key
        if kind is float:
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise InputError(path, value, "a number in SI units")
            value = float(value)
            if not math.isfinite(value):
                raise InputError(path, value, "a finite number")
            if key in _NONNEGATIVE and value < 0:
                raise InputError(path, value, "at least 0")
            if key in _POSITIVE and value <= 0:
                raise InputError(path, value, "greater than 0")
        elif kind is int:
            if isinstance(value, bool) or not isinstance(value, int):
                raise InputError(path, value, "a whole number")
        elif not isinstance(value, kind):
            raise InputError(path, value, f"a {kind.__name__}")
        out[key] = value
    for key in required:
        if key not in out:
            raise InputError(f"{where}.{key}" if where else key, None, "required")
    return out


def _entries(values: list, where: str, keys: dict[str, type]) -> list[dict[str, Any]]:
    """A list of names or tables (``"v(vc1)"`` or ``{ name = "v(vc1)", ... }``)."""
    out = []
    for k, value in enumerate(values):
        item = {"name": value} if isinstance(value, str) else value
        out.append(_table(item, f"{where}[{k}]", keys, ("name",)))
    return out


def load_case(path: str | Path) -> GoldenCase:
    """Read and validate a ``.check.toml`` file (an :class:`InputError` names the field)."""
    path = Path(path)
    if not path.name.endswith(CASE_SUFFIX):
        raise InputError("case", str(path), f"a file named <name>{CASE_SUFFIX}")

    data = read_input_toml(path, "case")
    try:
        return _case_of(path, data)
    except OverflowError:
        raise InputError("case", str(path), "numbers within range (one is too large)") from None


def _case_of(path: Path, data: dict[str, Any]) -> GoldenCase:
    """The body of :func:`load_case` once the file is parsed."""
    name = path.name[: -len(CASE_SUFFIX)]
    top = _table(data, "", _TOP_KEYS)
    if "scene" in top and "stress_corner" in top:
        raise InputError("stress_corner", top["stress_corner"], "either scene or stress_corner")
    window = top.get("window", "last_cycle")
    if window not in ("last_cycle", "all"):
        raise InputError("window", window, "'last_cycle' or 'all'")
    grid = top.get("grid_points", DEFAULT_GRID_POINTS)
    if not 16 <= grid <= 200_000:
        raise InputError("grid_points", grid, "16 to 200000")
    for key, choices in (
        ("fidelity", ("auto", "device", "switch", "averaged", "reduced")),
        ("preset", ("reference", "accurate", "fast")),
    ):
        if key in top and top[key] not in choices:
            raise InputError(key, top[key], "one of " + ", ".join(choices))
    signals = []
    for k, s in enumerate(_entries(top.get("signals", []), "signals", _SIGNAL_KEYS)):
        checks = tuple(s.pop("checks", ("rms", "envelope")))
        if not checks or any(c not in ("rms", "envelope") for c in checks):
            raise InputError(f"signals[{k}].checks", list(checks), "'rms' and/or 'envelope'")
        if not unit_of_vector(s["name"]) or not _VECTOR.fullmatch(s["name"]):
            raise InputError(f"signals[{k}].name", s["name"], "a saved vector: v(node) or i(v.x)")
        signals.append(SignalSpec(checks=checks, **s))
    points = []
    for k, p in enumerate(_entries(top.get("points", []), "points", _POINT_KEYS)):
        where = f"points[{k}]"
        if "signal" not in p:
            raise InputError(f"{where}.signal", None, "required (a saved vector)")
        if ("at" in p) == ("time_s" in p):
            raise InputError(f"{where}.at", p.get("at"), "exactly one of at and time_s")
        if "at" in p:
            _check_event(p["at"], f"{where}.at")
        check_label(f"{where}.name", p.get("name"))
        if not _VECTOR.fullmatch(p["signal"]):
            raise InputError(f"{where}.signal", p["signal"], "a saved vector: v(node) or i(v.x)")
        points.append(PointSpec(**p))
    metrics = []
    for k, m in enumerate(_entries(top.get("metrics", []), "metrics", _METRIC_KEYS)):
        try:
            metric_unit(m["name"])
        except InputError as err:
            raise InputError(f"metrics[{k}].name", m["name"], err.allowed) from None
        metrics.append(MetricSpec(**m))
    if not (signals or points or metrics):
        raise InputError("signals", [], "at least one signal, point or metric to hold")
    names = [p.name for p in points]
    if len(set(names)) != len(names):
        raise InputError("points[].name", names, "each point named once")
    derive = _table(top.get("derive", {}), "derive", _DERIVE_KEYS)
    perturbations: tuple[Perturbation, ...] = DEFAULT_PERTURBATIONS
    if "perturbations" in derive:
        found = []
        for k, p in enumerate(
            _entries(derive["perturbations"], "derive.perturbations", _PERTURBATION_KEYS)
        ):
            if "preset" in p and p["preset"] not in ("reference", "accurate", "fast"):
                raise InputError(
                    f"derive.perturbations[{k}].preset", p["preset"], "reference, accurate, fast"
                )
            # the name labels the run's settings, which its deck's comment carries
            check_label(f"derive.perturbations[{k}].name", p.get("name"))
            found.append(Perturbation(**p))
        perturbations = tuple(found)
    changes = tuple((str(k), v) for k, v in top.get("changes", {}).items())
    return GoldenCase(
        name=name,
        path=path.resolve(),
        description=top.get("description", ""),
        scene=top.get("scene"),
        stress_corner=top.get("stress_corner"),
        changes=changes,
        fidelity=top.get("fidelity"),
        preset=top.get("preset"),
        window=window,
        grid_points=grid,
        signals=tuple(signals),
        points=tuple(points),
        metrics=tuple(metrics),
        factor=derive.get("factor", DEFAULT_FACTOR),
        perturbations=perturbations,
        time_budget_s=top.get("time_budget_s", DEFAULT_TIME_BUDGET_S),
        budget=tuple(
            sorted(_table(derive.get("budget", {}), "derive.budget", _BUDGET_KEYS).items())
        ),
    )


_VECTOR = re.compile(r"[vViI]\([A-Za-z0-9_.]{1,64}\)")
"""A saved vector's name as a case may give it: ``v(node)``, ``i(v.x1.vip)``."""


def _check_event(at: str, where: str) -> None:
    if at in ("window_start", "window_end"):
        return
    head, _, event = at.partition(".")
    if not (head.startswith("ch") and head[2:].isdigit() and event in EVENTS):
        allowed = ", ".join(f"ch<k>.{e}" for e in EVENTS) + ", window_start, window_end"
        raise InputError(where, at, f"one of {allowed}")


def builtin_dir() -> Path:
    """The project's cases: ``drive/scenes`` (beside the built-in scenes)."""
    with resources.as_file(resources.files("drive") / "scenes") as folder:
        return Path(folder)


def find_cases(specs: Sequence[str]) -> list[GoldenCase]:
    """The cases named: none, the project's own; each spec a case name of the project, a
    ``.check.toml`` file or a folder (every ``*.check.toml`` in it, sorted)."""
    if not specs:
        return [load_case(p) for p in sorted(builtin_dir().glob("*" + CASE_SUFFIX))]
    cases: list[GoldenCase] = []
    for spec in specs:
        path = Path(spec)
        if path.is_dir():
            found = sorted(path.glob("*" + CASE_SUFFIX))
            if not found:
                raise InputError("CASE", spec, f"a folder with at least one *{CASE_SUFFIX}")
            cases += [load_case(p) for p in found]
        elif path.name.endswith(CASE_SUFFIX) or path.exists():
            cases.append(load_case(path))
        else:
            own = builtin_dir() / (spec + CASE_SUFFIX)
            if not own.exists():
                names = [p.name[: -len(CASE_SUFFIX)] for p in builtin_dir().glob("*" + CASE_SUFFIX)]
                raise unknown_name_error("CASE", spec, names)
            cases.append(load_case(own))
    seen: dict[Path, GoldenCase] = {}
    for c in cases:
        seen.setdefault(c.path, c)
    return list(seen.values())


# The case's scene and its runs -----------------------------------------------------------------
def case_scene(case: GoldenCase) -> Scene:
    """The scene the case runs: its scene file or stress corner, its changes, its
    fidelity and preset."""
    if case.stress_corner is not None:
        corners = {c.name: c for c in stress.CORNERS}
        if case.stress_corner not in corners:
            raise unknown_name_error("stress_corner", case.stress_corner, corners)
        corner = corners[case.stress_corner]
        sc = stress.scene_for(
            stress.StressPoint(
                corner.changes,
                case.fidelity or "device",
                case.preset or "accurate",
                corner.cycles,
            )
        )
    else:
        ref = case.scene or f"{case.name}.toml"
        beside = case.path.parent / ref
        if beside.exists() or (case.scene is None):
            sc = scene_mod.load(beside)
        else:
            sc = scene_mod.resolve(ref)
    if case.changes:
        name = sc.name
        sc = dataclasses.replace(scenepath.with_changes(sc, case.changes), name=name)
    if case.fidelity is not None:
        sc = dataclasses.replace(sc, fidelity=case.fidelity)  # type: ignore[arg-type]
    if case.preset is not None:
        sc = dataclasses.replace(sc, preset=case.preset)  # type: ignore[arg-type]
    if case.window == "all" and sc.duration.mode != "fixed":
        raise InputError(
            "window",
            "all",
            "only for a scene with duration.mode = 'fixed' (a steady-state "
            "run's length varies with its noise); use 'last_cycle'",
        )
    return sc


def perturbed_settings(scene: Scene, p: Perturbation) -> tuple[Scene, Any]:
    """The scene and accuracy preset of a perturbed run (None: the scene's own preset)."""
    if p.preset is not None:
        scene = dataclasses.replace(scene, preset=p.preset)  # type: ignore[arg-type]
    changed = p.reltol_scale != 1.0 or p.max_step_s is not None or p.print_step_scale != 1.0
    if not changed:
        return scene, None
    if scene.fidelity == "averaged":
        base = circuit.AVERAGED_PRESETS[scene.preset]
    else:  # the settings the unperturbed run has (Gear for accurate with the energy audit)
        base = circuit.preset_of(scene)
    preset = dataclasses.replace(
        base,
        name=f"{base.name} ({p.name})",
        reltol=base.reltol * p.reltol_scale,
        print_step_per_period=base.print_step_per_period * p.print_step_scale,
    )
    if p.max_step_s is not None:
        if scene.fidelity == "averaged":
            cap = p.max_step_s * scene.actuation_frequency_Hz
            if preset.max_step_per_period is not None:
                cap = min(cap, preset.max_step_per_period)
            preset = dataclasses.replace(preset, max_step_per_period=cap)
        else:
            pwm = max(c.charge.pwm_frequency_Hz for c in scene.active_channels)
            cap = p.max_step_s * pwm
            if preset.max_step_per_pwm is not None:
                cap = min(cap, preset.max_step_per_pwm)
            preset = dataclasses.replace(preset, max_step_per_pwm=cap)
    return scene, preset


@dataclass
class Sample:
    """What a run of a case gives: its signals on the grid, its points and metrics.

    Attributes
    ----------
    time_s : array
        The grid, from the window's start [s].
    signals : dict
        Each held signal on the grid [V] or [A].
    points : dict
        Each point's value (None where the signal is missing).
    metrics : dict
        Every metric of the run (:data:`RUN_METRICS`, per channel), not only the held ones.
    info : dict
        The fidelity, preset, versions, wall time, cycles, the resolved scene's table.
    """

    time_s: Array
    signals: dict[str, Array]
    points: dict[str, float | None]
    metrics: dict[str, float | None]
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def step_s(self) -> float:
        """Grid spacing [s]."""
        return float(self.time_s[1] - self.time_s[0])


def running_mean(time_s: Array, values: Array, at_s: Array, width_s: float) -> Array:
    """The mean of a piecewise-linear signal over ``[t − width/2, t + width/2]`` at each
    ``t`` of ``at_s``, the span clipped to the data [unit]; the interpolated value where
    ``width_s`` is 0.

    Parameters
    ----------
    time_s, values : array
        The signal's samples (time increasing) [s], [unit].
    at_s : array
        Where to take the mean [s].
    width_s : float
        The span [s].
    """
    if width_s <= 0:
        return np.interp(at_s, time_s, values)
    steps = np.diff(time_s)
    cumulative = np.concatenate([[0.0], np.cumsum(0.5 * (values[1:] + values[:-1]) * steps)])
    low = np.clip(at_s - width_s / 2, time_s[0], time_s[-1])
    high = np.clip(at_s + width_s / 2, time_s[0], time_s[-1])

    def integral(t: Array) -> Array:
        k = np.clip(np.searchsorted(time_s, t, side="right") - 1, 0, time_s.size - 2)
        dt = t - time_s[k]
        slope = (values[k + 1] - values[k]) / np.where(steps[k] > 0, steps[k], 1.0)
        return cumulative[k] + values[k] * dt + 0.5 * slope * dt**2

    span = high - low
    inside = span > 0
    out = np.interp(at_s, time_s, values)
    out[inside] = (integral(high[inside]) - integral(low[inside])) / span[inside]
    return out


def event_time_s(
    case: GoldenCase, scene: Scene, at: str, cycle: int, window: tuple[float, float]
) -> float:
    """When a named instant falls, absolute [s]."""
    start, stop = window
    if at == "window_start":
        return start
    if at == "window_end":
        return stop
    head, _, event = at.partition(".")
    k = int(head[2:])
    channel = next((c for c in scene.active_channels if c.id == k), None)
    if channel is None:
        raise InputError("points[].at", at, f"a channel of the scene ({_active_ids(scene)})")
    timing = circuit.channel_timing(scene, channel)
    offset = {
        "charge_start": 0.0,
        "charge_end": timing.charge_window_s,
        "discharge_start": timing.discharge_start_s - timing.start_s,
        "discharge_end": timing.discharge_start_s - timing.start_s + timing.discharge_on_s,
    }[event]
    period = scene.period_s
    if case.window == "last_cycle":
        # the channel's first cycle start in the window (a start a hair after the window's
        # own, from rounding in the stop time, is that same instant)
        first = timing.start_s + math.ceil((start - timing.start_s) / period - 1e-6) * period
        return first + offset
    cycles = scene.duration.cycles
    index = cycle if cycle >= 0 else cycles + cycle
    if not 0 <= index < cycles:
        raise InputError("points[].cycle", cycle, f"a cycle of the run (0 to {cycles - 1})")
    return timing.start_s + index * period + offset


def _active_ids(scene: Scene) -> str:
    return ", ".join(f"ch{c.id}" for c in scene.active_channels)


def sample_of(case: GoldenCase, scene: Scene, result: Any) -> Sample:
    """The case's signals, points and metrics from a finished run."""
    wave = result.waveforms
    if wave is None:
        raise DriveError(f"case {case.name}: the run kept no waveforms")
    t = wave.time_s
    stop = float(t[-1])
    start = stop - scene.period_s if case.window == "last_cycle" else float(t[0])
    start = max(start, float(t[0]))
    grid = np.linspace(start, stop, case.grid_points)
    step = float(grid[1] - grid[0])
    signals = {}
    for s in case.signals:
        values = _vector(wave, s.name, "signals[].name")
        width = step if s.average_s is None else s.average_s
        signals[s.name] = running_mean(t, values, grid, width)
    points: dict[str, float | None] = {}
    for p in case.points:
        values = _vector(wave, p.signal, f"points[{p.name}].signal")
        if p.at is not None:
            when = event_time_s(case, scene, p.at, p.cycle, (start, stop)) + p.offset_s
        else:
            when = start + float(p.time_s or 0.0) + p.offset_s
        when = min(max(when, start), stop)
        points[p.name] = float(running_mean(t, values, np.array([when]), p.average_s)[0])
    data = result.as_dict()
    metrics: dict[str, float | None] = {k: data.get(k) for k in RUN_METRICS}
    for ch in data["channels"]:
        for key in CHANNEL_METRICS:
            metrics[f"ch{ch['channel']}.{key}"] = ch.get(key)

    info = {
        "fidelity": result.scene.fidelity,
        "preset": result.scene.preset,
        "tool_version": data.get("tool_version"),
        "ngspice_version": data.get("ngspice_version"),
        "wall_s": data.get("wall_s"),
        "cycles_simulated": data.get("cycles_simulated"),
        "steady_state": data.get("steady_state"),
        "recovered": data.get("recovered"),
        "flags": [f["check"] for f in data.get("flags", [])],
        "window_start_s": start,
        "window_length_s": stop - start,
        "scene": _jsonable(scenepath.scene_table(result.scene)),
    }
    return Sample(grid - start, signals, points, metrics, info)


def _vector(wave: Any, name: str, where: str) -> Array:
    if not wave.has(name):
        saved = ", ".join(sorted(wave.signals))
        raise InputError(where, name, f"a vector the run saved: {saved}")
    return np.asarray(wave[name], dtype=float)


def run_case(
    case: GoldenCase,
    perturbation: Perturbation | None = None,
    *,
    scene: Scene | None = None,
    progress: Progress | None = None,
) -> Sample:
    """Run a case (as it stands, or perturbed) and take its sample.

    Parameters
    ----------
    case : GoldenCase
    perturbation : Perturbation, optional
    scene : Scene, optional
        Run this scene instead of the case's own (a what-if against the case's gold).
    progress : callable, optional
    """
    sc = case_scene(case) if scene is None else scene
    preset = None
    nudge = 0.0
    if perturbation is not None:
        sc, preset = perturbed_settings(sc, perturbation)
        nudge = perturbation.nudge_V
    sim = Simulation(
        sc,
        preset=preset,
        nudge_V=nudge,
        keep_preset=True,
        timeout_s=case.time_budget_s,
        progress=progress,
    )
    result = sim.run()
    sample = sample_of(case, sim.scene, result)
    sample.info["perturbation"] = None if perturbation is None else perturbation.name
    if preset is not None:
        sample.info["preset_settings"] = dataclasses.asdict(preset)
    return sample


# Gold files -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class CheckTolerance:
    """The tolerance of one check: ``abstol + reltol·|gold|`` (per sample for signals)."""

    reltol: float
    abstol: float
    unit: str = ""
    how: str = ""
    """``fixed`` (the case says), ``derived`` (factor × the noise) or ``floor``."""
    noise: float | None = None
    """The worst perturbed run's error, in the check's own terms (the RMS difference or
    excursion for signals) [unit]."""
    worst: str = ""
    """The perturbation that made it."""
    per_perturbation: dict[str, float] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        """JSON form."""
        return _jsonable(dataclasses.asdict(self))


@dataclass
class Gold:
    """A case's gold: the nominal run's sample and the tolerance of every check."""

    sample: Sample
    tolerances: dict[str, CheckTolerance]
    record: dict[str, Any]
    """What made it (versions, commit, date, the derivation's perturbations)."""


def read_gold(case: GoldenCase) -> Gold | None:
    """The case's gold, or None when it has none yet; a :class:`DriveError` when its
    files do not belong together or cannot be read (not JSON, a missing key, a broken
    npz), naming the file."""
    if not case.gold_json.exists():
        return None
    try:
        return _read_gold(case)
    except DriveError:
        raise
    except (
        OSError,
        ValueError,
        KeyError,
        TypeError,
        AttributeError,
        EOFError,
        OverflowError,
        RecursionError,
    ) as err:
        raise DriveError(
            f"{case.gold_json} (or {case.gold_npz.name} beside it) cannot be read: "
            f"{type(err).__name__}: {err}; regenerate both with drive-sim check --update "
            f"{case.name}"
        ) from None


def _read_gold(case: GoldenCase) -> Gold:
    record = json.loads(case.gold_json.read_text(encoding="utf-8"))
    if not isinstance(record, dict):
        raise TypeError("the record is not a JSON object")
    if record.get("format") != FORMAT_VERSION:
        raise DriveError(
            f"{case.gold_json}: gold format {record.get('format')}, this drive-sim reads "
            f"{FORMAT_VERSION}: regenerate it with drive-sim check --update {case.name}"
        )
    blob = case.gold_npz.read_bytes() if case.gold_npz.exists() else b""
    digest = hashlib.sha256(blob).hexdigest()
    if digest != record.get("npz_sha256"):
        raise DriveError(
            f"{case.gold_npz} does not match {case.gold_json.name} (missing or from another "
            f"update): regenerate both with drive-sim check --update {case.name}"
        )
    with np.load(io.BytesIO(blob)) as data:
        time_s = np.asarray(data["time_s"], dtype=float)
        signals = {
            s.name: np.asarray(data[s.name], dtype=float) for s in case.signals if s.name in data
        }
    tolerances = {
        key: CheckTolerance(
            reltol=float(t["reltol"]),
            abstol=float(t["abstol"]),
            unit=t.get("unit", ""),
            how=t.get("how", ""),
            noise=t.get("noise"),
            worst=t.get("worst", ""),
            per_perturbation=t.get("per_perturbation", {}),
        )
        for key, t in record.get("tolerances", {}).items()
    }
    sample = Sample(
        time_s,
        signals,
        dict(record.get("points", {})),
        dict(record.get("metrics", {})),
        dict(record.get("made_by", {})),
    )
    return Gold(sample, tolerances, record)


def write_gold(case: GoldenCase, gold: Gold) -> tuple[int, int]:
    """Write the gold's two files atomically; returns their sizes [bytes]."""
    arrays: dict[str, np.ndarray] = {"time_s": gold.sample.time_s.astype(np.float64)}
    dtypes = {}
    for s in case.signals:
        values = gold.sample.signals[s.name]
        smallest = min(
            (t.abstol for k, t in gold.tolerances.items() if k.endswith(f" {s.name}")),
            default=0.0,
        )
        single = values.astype(np.float32)
        rounding = float(np.max(np.abs(single.astype(np.float64) - values)))
        keep = single if rounding <= 1e-3 * smallest else values
        arrays[s.name] = keep
        dtypes[s.name] = str(keep.dtype)
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)  # type: ignore[arg-type]
    blob = buffer.getvalue()
    record = dict(gold.record)
    record.update(
        {
            "format": FORMAT_VERSION,
            "case": case.name,
            "case_spec": case_spec(case),
            "npz": case.gold_npz.name,
            "npz_sha256": hashlib.sha256(blob).hexdigest(),
            "signal_dtypes": dtypes,
            "grid": {
                "points": int(gold.sample.time_s.size),
                "step_s": gold.sample.step_s,
                "length_s": float(gold.sample.time_s[-1]),
            },
            "made_by": _jsonable(gold.sample.info),
            "points": _jsonable(gold.sample.points),
            "metrics": _jsonable({m.name: gold.sample.metrics.get(m.name) for m in case.metrics}),
            "tolerances": {k: t.as_dict() for k, t in gold.tolerances.items()},
        }
    )
    text = json.dumps(record, indent=2) + "\n"
    dio.write_bytes_atomic(case.gold_npz, blob)
    dio.write_text_atomic(case.gold_json, text)
    return len(text.encode()), len(blob)


def case_spec(case: GoldenCase) -> dict[str, Any]:
    """What of a case file shapes its gold (the scene, window, grid, the signals' and
    points' definitions), as JSON; tolerances and perturbations aside."""
    spec = dataclasses.asdict(case)
    keep = ("scene", "stress_corner", "changes", "fidelity", "preset", "window", "grid_points")
    out: dict[str, Any] = {k: spec[k] for k in keep}
    out["signals"] = {s["name"]: {"average_s": s["average_s"]} for s in spec["signals"]}
    out["points"] = {
        p["name"]: {k: p[k] for k in ("signal", "at", "time_s", "offset_s", "cycle", "average_s")}
        for p in spec["points"]
    }
    result: dict[str, Any] = _jsonable(out)
    return result


def case_changes(case: GoldenCase, gold: Gold) -> list[str]:
    """What of the case file changed since its gold was made (so the gold may no longer
    answer it: run ``--update``)."""
    old = gold.record.get("case_spec")
    if old is None:
        return []
    new = case_spec(case)
    found = []
    for key, value in new.items():
        if key in ("signals", "points"):
            for name, definition in value.items():
                if name in old.get(key, {}) and old[key][name] != definition:
                    found.append(f"{key} {name!r}: {old[key][name]} -> {definition}")
        elif old.get(key) != value:
            found.append(f"{key} {old.get(key)!r} -> {value!r}")
    return found


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.floating | np.integer):
        return _jsonable(value.item())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, Path):
        return str(value)
    return value


# Comparison of a sample with the gold ------------------------------------------------------------
def compare(case: GoldenCase, gold: Gold, new: Sample) -> list[check.Outcome]:
    """Every check of the case: the new sample against the gold, one outcome each."""
    out: list[check.Outcome] = []
    same_grid = gold.sample.time_s.size == new.time_s.size and abs(
        float(gold.sample.time_s[-1]) - float(new.time_s[-1])
    ) <= 1e-9 * max(float(gold.sample.time_s[-1]), 1e-12)
    for s in case.signals:
        for kind in s.checks:
            key = f"{kind} {s.name}"
            fixed = s.rms_abstol if kind == "rms" else s.envelope_abstol
            tol = _tolerance(gold, key, s.reltol, fixed)
            if tol is None or s.name not in gold.sample.signals:
                out.append(_missing(case, kind, s.name, "no gold for it: run --update"))
                continue
            if not same_grid:
                out.append(
                    _missing(
                        case,
                        kind,
                        s.name,
                        f"the window is {new.time_s[-1] * 1e3:.4g} ms, the gold's "
                        f"{gold.sample.time_s[-1] * 1e3:.4g} ms (the scene's period or "
                        "cycles changed)",
                    )
                )
                continue
            g, n = gold.sample.signals[s.name], new.signals[s.name]
            if kind == "rms":
                e = check.normalised_rms(n, g, tol.reltol, tol.abstol)
                detail = (
                    f"rms difference {check.format_value(check.rms(n - g), s.unit)}, "
                    f"each sample allowed {_tolerance_text(tol, s.unit)}"
                )
                out.append(check.Outcome(case.name, kind, s.name, e <= 1.0, e, 1.0, s.unit, detail))
            else:
                time_tol = signal_time_tolerance_s(s, gold.sample.info.get("scene"))
                env = check.envelope(n, g, gold.sample.step_s, time_tol, tol.reltol, tol.abstol)
                t_worst = float(gold.sample.time_s[env.worst_index])
                detail = (
                    f"band {_tolerance_text(tol, s.unit)} around the gold's range over "
                    f"±{check.format_value(time_tol, 's')}; worst at "
                    f"{check.format_value(t_worst, 's')}, {env.outside} of {n.size} samples "
                    "outside"
                )
                out.append(
                    check.Outcome(
                        case.name,
                        kind,
                        s.name,
                        env.ratio <= 1.0,
                        env.excursion,
                        env.tolerance,
                        s.unit,
                        detail,
                    )
                )
    for p in case.points:
        out.append(_value_outcome(case, "point", p, gold, gold.sample.points, new.points))
    for m in case.metrics:
        out.append(_value_outcome(case, "metric", m, gold, gold.sample.metrics, new.metrics))
    return out


def _tolerance(gold: Gold, key: str, reltol: float, fixed: float | None) -> CheckTolerance | None:
    """The tolerance of a check: the case's own where it fixes one (a change to it takes
    effect at once), else the gold's derived one."""
    tol = gold.tolerances.get(key)
    if fixed is None or tol is None:
        return tol
    return dataclasses.replace(tol, reltol=reltol, abstol=fixed, how="fixed")


def _tolerance_text(tol: CheckTolerance, unit: str) -> str:
    parts = [check.format_value(tol.abstol, unit)]
    if tol.reltol:
        parts.append(f"{tol.reltol:.3g}·|gold|")
    return " + ".join(parts)


def _missing(case: GoldenCase, kind: str, item: str, why: str) -> check.Outcome:
    return check.Outcome(case.name, kind, item, False, math.inf, 0.0, "", why)


def _value_outcome(
    case: GoldenCase,
    kind: str,
    spec: PointSpec | MetricSpec,
    gold: Gold,
    gold_values: dict[str, float | None],
    new_values: dict[str, float | None],
) -> check.Outcome:
    name, unit = spec.name, spec.unit
    key = f"{kind} {name}"
    tol = _tolerance(gold, key, spec.reltol, spec.abstol)
    if tol is None or name not in gold_values:
        return _missing(case, kind, name, "no gold for it: run --update")
    g, n = gold_values[name], new_values.get(name)
    error = check.value_error(n, g)
    allowed = check.value_tolerance(g, tol.reltol, tol.abstol)
    detail = f"gold {check.format_value(g, unit)}, new {check.format_value(n, unit)}"
    return check.Outcome(case.name, kind, name, error <= allowed, error, allowed, unit, detail)


def signal_time_tolerance_s(s: SignalSpec, scene_table: dict[str, Any] | None) -> float:
    """The envelope's time tolerance of a signal [s]: the case's, or
    :data:`DEFAULT_TIME_TOLERANCE_PWM_PERIODS` of the fastest active channel's PWM period
    in the scene that made the gold (``scene_table``, as in :attr:`Sample.info`)."""
    if s.time_tolerance_s is not None:
        return s.time_tolerance_s
    channels = (scene_table or {}).get("channels", [])
    rates = [
        c.get("charge", {}).get("pwm_frequency_Hz", 250e3)
        for c in channels
        if c.get("active", True)
    ] or [250e3]
    return DEFAULT_TIME_TOLERANCE_PWM_PERIODS / max(rates)


# Derivation of the tolerances ------------------------------------------------------------------
BUDGET_METRICS = ("charge_deficit", "v_c_peak_V", "stroke_pp_m")


def outside_budget(
    scene: Scene, nominal: Sample, perturbed: Sample, override: Sequence[tuple[str, float]] = ()
) -> list[str]:
    """How a perturbed run's charge deficit, V_C peak or stroke leaves the scene's accuracy
    budget (``[tolerance]``, with the case's ``[derive] budget`` over it) against the nominal
    run; empty when it stays inside."""
    budget = dataclasses.replace(scene.tolerance, **dict(override))
    problems = []
    for key, a in nominal.metrics.items():
        head, _, name = key.partition(".")
        if not head.startswith("ch") or name not in BUDGET_METRICS:
            continue
        b = perturbed.metrics.get(key)
        if a is None or b is None:
            continue
        if name == "charge_deficit":
            moved, allowed, shown = abs(b - a) * 100, budget.charge_deficit_pp, "pp"
        elif name == "v_c_peak_V":
            moved, allowed, shown = abs(b - a) / abs(a) * 100, budget.v_c_peak_rel * 100, "%"
        else:
            ref = nominal.metrics.get(f"{head}.reference_stroke_pp_m") or 0.0
            base = max(abs(a), 0.01 * abs(ref))
            if base <= 0:
                continue
            moved, allowed, shown = abs(b - a) / base * 100, budget.stroke_rel * 100, "%"
        if moved > allowed:
            problems.append(f"{key} moved {moved:.3g} {shown} > budget {allowed:.3g} {shown}")
    return problems


def derive(
    case: GoldenCase, nominal: Sample, perturbed: Sequence[tuple[Perturbation, Sample]]
) -> dict[str, CheckTolerance]:
    """The tolerance of every check of a case from the perturbed runs' spread about the
    nominal one (fixed ones as the case says). Perturbations outside the budget must have
    been left out by the caller (:func:`outside_budget`)."""
    f = case.factor
    tols: dict[str, CheckTolerance] = {}
    for s in case.signals:
        g = nominal.signals[s.name]
        floor = s.floor if s.floor is not None else DEFAULT_FLOOR_REL * float(np.max(np.abs(g)))
        floor = max(floor, 1e-30)
        diffs = {p.name: smp.signals[s.name] - g for p, smp in perturbed}
        if "rms" in s.checks:
            per = {k: check.rms(d) for k, d in diffs.items()}
            if s.rms_abstol is not None:
                tols[f"rms {s.name}"] = _fixed(s.reltol, s.rms_abstol, s.unit, per)
            else:
                a = check.abstol_for_rms(list(diffs.values()), g, s.reltol, f, floor)
                tols[f"rms {s.name}"] = _derived(s.reltol, a, floor, s.unit, per)
        if "envelope" in s.checks:
            time_tol = signal_time_tolerance_s(s, nominal.info.get("scene"))
            low, high = check.gold_range(g, nominal.step_s, time_tol)
            exc = {p.name: check.excursion(smp.signals[s.name], low, high) for p, smp in perturbed}
            per = {k: float(np.max(e)) for k, e in exc.items()}
            if s.envelope_abstol is not None:
                tols[f"envelope {s.name}"] = _fixed(s.reltol, s.envelope_abstol, s.unit, per)
            else:
                a = check.abstol_for_envelope(list(exc.values()), g, s.reltol, f, floor)
                tols[f"envelope {s.name}"] = _derived(s.reltol, a, floor, s.unit, per)
    for kind, specs, values in (
        ("point", case.points, lambda smp: smp.points),
        ("metric", case.metrics, lambda smp: smp.metrics),
    ):
        for spec in specs:
            g_value = values(nominal).get(spec.name)
            per = {
                p.name: check.value_error(values(smp).get(spec.name), g_value)
                for p, smp in perturbed
            }
            scale = abs(g_value) if g_value is not None and math.isfinite(g_value) else 0.0
            floor = spec.floor if spec.floor is not None else DEFAULT_FLOOR_REL * scale
            floor = max(floor, 1e-30)
            if spec.abstol is not None:
                tols[f"{kind} {spec.name}"] = _fixed(spec.reltol, spec.abstol, spec.unit, per)
            else:
                a = check.abstol_for_value(list(per.values()), g_value, spec.reltol, f, floor)
                tols[f"{kind} {spec.name}"] = _derived(spec.reltol, a, floor, spec.unit, per)
    return tols


def _fixed(reltol: float, abstol: float, unit: str, per: dict[str, float]) -> CheckTolerance:
    worst = max(per, key=lambda k: per[k]) if per else ""
    return CheckTolerance(reltol, abstol, unit, "fixed", per.get(worst), worst, per)


def _derived(
    reltol: float, abstol: float, floor: float, unit: str, per: dict[str, float]
) -> CheckTolerance:
    worst = max(per, key=lambda k: per[k]) if per else ""
    how = "floor" if abstol <= floor * (1 + 1e-12) else "derived"
    return CheckTolerance(reltol, abstol, unit, how, per.get(worst), worst, per)


def update(case: GoldenCase, progress: Progress | None = None) -> tuple[Gold, list[str]]:
    """Run the case and its perturbations, derive every tolerance and make the new gold
    (not written: :func:`write_gold`); returns it with the notes of the derivation (the
    perturbations left out and why)."""
    say = progress or (lambda _: None)
    scene = case_scene(case)
    began = time.perf_counter()
    say(f"{case.name}: the gold run")
    nominal = run_case(case, progress=progress)
    kept: list[tuple[Perturbation, Sample]] = []
    notes: list[str] = []
    record_runs = []
    for p in case.perturbations:
        if p.nudge_V and not (scene.duration.mode == "steady_state" and scene.duration.warm_start):
            notes.append(f"perturbation {p.name!r} skipped: the scene has no warm start to nudge")
            continue
        say(f"{case.name}: perturbed run {p.name!r}")
        smp = run_case(case, p, progress=progress)
        problems = outside_budget(scene, nominal, smp, case.budget)
        entry = {"perturbation": dataclasses.asdict(p), "wall_s": smp.info.get("wall_s")}
        if problems:
            notes.append(
                f"perturbation {p.name!r} left out, not noise within the "
                + ("case's [derive] budget: " if case.budget else "scene's budget: ")
                + "; ".join(problems)
            )
            entry["left_out"] = problems
        else:
            kept.append((p, smp))
        record_runs.append(entry)
    if not kept:
        notes.append("no perturbation kept: every derived tolerance is its floor")
    tolerances = derive(case, nominal, kept)
    record = {
        "description": case.description,
        "how": (
            f"each abstol is the least at which the worst of the kept perturbed runs uses "
            f"1/{case.factor:g} of its tolerance (factor {case.factor:g} above the noise), "
            "never below its floor; fixed ones as the case file says; perturbations whose "
            "charge deficit, V_C peak or stroke moved beyond the "
            + (
                "case's [derive] budget (over the scene's [tolerance]) "
                if case.budget
                else "scene's [tolerance] budget "
            )
            + "are left out"
        ),
        "factor": case.factor,
        "budget": dict(case.budget) or None,
        "perturbations": record_runs,
        "notes": notes,
        "machine": _machine(),
        "update_wall_s": time.perf_counter() - began,
    }
    return Gold(nominal, tolerances, record), notes


def _machine() -> dict[str, str]:
    """The commit, versions and machine of an update (as the bench records them)."""

    return provenance.machine("drive", "spice")


FLOAT32_ROUNDING = 2.0**-23
"""Relative rounding of a float32 gold sample [1]: a signal that moved less is unchanged."""


def _moved(a: float | None, b: float | None, unit: str) -> str:
    """``unchanged at x`` or ``x -> y (+d)``."""
    if a == b or (a is not None and b is not None and math.isclose(a, b, rel_tol=1e-12)):
        return f"unchanged at {check.format_value(b, unit)}"
    shown = "" if unit in ("", "1") else f" {unit}"
    delta = f" ({b - a:+.3g}{shown})" if a is not None and b is not None else ""
    return f"{check.format_value(a, unit)} -> {check.format_value(b, unit)}{delta}"


def changes(case: GoldenCase, old: Gold | None, new: Gold) -> list[str]:
    """What an update changed, per item: the old and new gold value (a signal: how far it
    moved) and tolerance, each ``unchanged`` where it is."""
    if old is None:
        return [f"{case.name}: new gold ({len(new.tolerances)} checks)"]
    lines = []
    for s in case.signals:
        a, b = old.sample.signals.get(s.name), new.sample.signals.get(s.name)
        if a is None or b is None or a.shape != b.shape:
            moved = "new signal" if a is None else "grid changed"
        else:
            d = np.abs(b - a)
            if np.all(d <= 2 * FLOAT32_ROUNDING * np.abs(a)):
                moved = "unchanged (within the float32 gold's rounding)"
            else:
                moved = (
                    f"moved by rms {check.format_value(check.rms(b - a), s.unit)}, "
                    f"at most {check.format_value(float(np.max(d)), s.unit)}"
                )
        tol = []
        for kind in s.checks:
            key = f"{kind} {s.name}"
            t_old, t_new = old.tolerances.get(key), new.tolerances[key]
            was = t_old.abstol if t_old else None
            tol.append(f"{kind} abstol {_moved(was, t_new.abstol, s.unit)}")
        lines.append(f"{case.name}: signal {s.name}: {moved}; " + ", ".join(tol))
    for kind, specs, get in (
        ("point", case.points, lambda g: g.sample.points),
        ("metric", case.metrics, lambda g: g.sample.metrics),
    ):
        for spec in specs:
            key = f"{kind} {spec.name}"
            t_old, t_new = old.tolerances.get(key), new.tolerances[key]
            a, b = get(old).get(spec.name), get(new).get(spec.name)
            u = spec.unit
            was = t_old.abstol if t_old else None
            lines.append(
                f"{case.name}: {kind} {spec.name}: {_moved(a, b, u)}; "
                f"abstol {_moved(was, t_new.abstol, u)}"
            )
    return lines


def scene_differences(gold: Gold, new: Sample) -> list[str]:
    """The scene fields whose values differ between the gold's run and the new one."""
    a = gold.sample.info.get("scene") or {}
    b = new.info.get("scene") or {}
    found: list[str] = []

    def walk(x: Any, y: Any, path: str) -> None:
        if isinstance(x, dict) and isinstance(y, dict):
            for k in sorted(set(x) | set(y)):
                walk(x.get(k), y.get(k), f"{path}.{k}" if path else k)
        elif isinstance(x, list) and isinstance(y, list) and len(x) == len(y):
            for k, (u, v) in enumerate(zip(x, y, strict=True)):
                walk(u, v, f"{path}.{k}")
        elif x != y:
            found.append(f"{path} {x!r} -> {y!r}")

    walk(a, b, "")
    return found


def provenance_notes(gold: Gold, new: Sample) -> list[str]:
    """What differs in how the gold and the new run were made (scene, versions, level)."""
    notes = []
    diff = scene_differences(gold, new)
    if diff:
        shown = "; ".join(diff[:6]) + ("; ..." if len(diff) > 6 else "")
        notes.append(f"the scene differs from the gold's: {shown}")
    for key in ("fidelity", "preset", "tool_version", "ngspice_version"):
        a, b = gold.sample.info.get(key), new.info.get(key)
        if a != b:
            notes.append(f"{key} {a} (gold) -> {b} (now)")
    return notes


def total_size(cases: Iterable[GoldenCase]) -> int:
    """Bytes of the cases' gold files."""
    return sum(p.stat().st_size for c in cases for p in (c.gold_json, c.gold_npz) if p.exists())
