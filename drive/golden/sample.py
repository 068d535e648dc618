"""A golden case's runs: the scene a case runs (its scene file or stress corner, with its
changes, perturbed or not), and the :class:`Sample` of a run that is checked: its signals on
the case's grid, its points and metrics."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from drive.circuit import deck as circuit
from drive.errors import DriveError, InputError, unknown_name_error
from drive.golden.case import (
    CHANNEL_METRICS,
    RUN_METRICS,
    Array,
    GoldenCase,
    Perturbation,
    Progress,
)
from drive.scene import model as scene_mod
from drive.scene import paths as scenepath
from drive.scene.model import Scene
from drive.simulation import Simulation
from drive.studies import stress_plan


def case_scene(case: GoldenCase) -> Scene:
    """The scene the case runs: its scene file or stress corner, its changes, its
    fidelity and preset."""
    if case.stress_corner is not None:
        corners = {c.name: c for c in stress_plan.CORNERS}
        if case.stress_corner not in corners:
            raise unknown_name_error("stress_corner", case.stress_corner, corners)
        corner = corners[case.stress_corner]
        sc = stress_plan.scene_for(
            stress_plan.StressPoint(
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
        "scene": jsonable(scenepath.scene_table(result.scene)),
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


def jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [jsonable(v) for v in value]
    if isinstance(value, np.floating | np.integer):
        return jsonable(value.item())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, Path):
        return str(value)
    return value
