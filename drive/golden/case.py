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
:data:`drive.studies.stress_plan.CORNERS` as the stress study builds it (from rest, fixed cycles).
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

import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from drive.deckguard import check_label
from drive.errors import InputError, unknown_name_error
from drive.io import read_input_toml
from drive.scene.model import PRESET_NAMES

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
        ("preset", PRESET_NAMES),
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
            if "preset" in p and p["preset"] not in PRESET_NAMES:
                raise InputError(
                    f"derive.perturbations[{k}].preset", p["preset"], ", ".join(PRESET_NAMES)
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


# Gold files -----------------------------------------------------------------------------------


# Comparison of a sample with the gold ------------------------------------------------------------


# Derivation of the tolerances ------------------------------------------------------------------
