"""The stress grid's plan: the axes a user may push (each with its range and why), the maps of
two axes, the corners, and the points they make (:func:`plan`), each a scene
(:func:`scene_for`) with its fidelity, preset and time budget. Running them is
:mod:`drive.studies.stress`'s and :mod:`drive.studies.stress_point`'s, judging them
:mod:`drive.studies.stress_verdict`'s."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from drive.scene import model as scene_mod
from drive.scene import paths as scenepath
from drive.scene.model import Scene

MIN_SIMULATED_S = 1.0 / 86.0
"""Least simulated time of a point [s]: one period of the baseline's 86 Hz. A point runs
``max(1, ceil(MIN_SIMULATED_S × f))`` cycles from rest, so a 1 kHz point runs 12 cycles
(the DEA ratchets up over several cycles there) and an 86 Hz or slower one runs one. The
figures are those of the last cycle; ``cycle_change`` says how far it is from periodic."""


POINT_BUDGET_S = 600.0
"""Wall-time budget of each ngspice run of a point [s] (its recovery retries included); a
run over it is ``failed`` with the reason "time budget"."""


SLOW_RAW_BYTES = 80e9
"""Raw-file limit of a sweep point below 1 Hz [bytes], against the estimate of
:func:`drive.circuit.deck.estimated_size`, an upper bound that takes every PWM slot to fire
(60 GB at 0.1 Hz; the 0.1 Hz point took 30 points a slot, not 400: 38.1 M points, some
4-5 GB): the run's own limit (:data:`drive.simulation.MAX_RAW_BYTES`, 16 GB) would refuse
it."""

SLOW_BUDGET_S = 2400.0
"""Wall-time budget of a sweep point below 1 Hz [s]: one cycle at 0.1 Hz is a 5 s charge
window of 1.25 M PWM slots; measured at device/accurate with the audit, 38.1 M time points
and 756 s (the other core busy)."""


RETRY_BUDGET_S = 300.0
"""Budget of the retry at preset ``reference`` when a device-level point fails its physics
checks at a coarser preset [s]; the retry runs only when
:func:`drive.studies.stress_point.retry_estimate_s` fits."""


STRESS_RETRY_BUDGET_S = 600.0
"""Budget of the retry at preset ``stress``, taken where the reference's estimate is over
:data:`RETRY_BUDGET_S` [s]: a point's own budget, as that rung has no step-cap floor (about
5x its first run, :data:`drive.studies.stress_point.STRESS_COST_FACTOR`)."""


LEVELS = ("device", "switch", "averaged", "reduced")


PRESETS = ("reference", "accurate", "fast")
"""The presets on the grid's axis; ``stress`` is not on it yet (it joins once a full bench
has measured it, with the regenerated grid)."""


@dataclass(frozen=True)
class Axis:
    """One input of the envelope."""

    key: str
    """Its column in results.csv (SI unit in the name)."""
    path: str
    """Its field in a scene, dotted (``load.capacitance_F``)."""
    label: str
    unit: str
    scale: float
    """Factor from SI to the unit shown."""
    sweep: tuple[float | None, ...]
    """Values of the one-at-a-time sweep (None: the field absent, e.g. no leakage)."""
    coarse: tuple[float | None, ...]
    """Values on the maps: the ends of the range and a few between, fewer where a point
    costs more (the full grid's target is 40 minutes with two jobs on two cores)."""


AXES: dict[str, Axis] = {
    a.key: a
    for a in (
        Axis(
            "capacitance_F",
            "load.capacitance_F",
            "DEA capacitance",
            "nF",
            1e9,
            (0.1e-9, 0.3e-9, 1e-9, 1.69e-9, 5e-9, 10e-9, 20e-9),
            (0.1e-9, 0.4e-9, 1.69e-9, 5e-9, 20e-9),
        ),
        Axis(
            "resistance_ohm",
            "load.resistance_ohm",
            "electrode resistance",
            "kohm",
            1e-3,
            (1e3, 1e4, 1e5, 0.41e6, 1e6, 3e6, 1e7),
            (1e3, 3e4, 0.41e6, 3e6, 1e7),
        ),
        Axis(
            "leakage_ohm",
            "load.leakage_ohm",
            "parallel leakage",
            "Mohm",
            1e-6,
            (None, 1e9, 1e8, 3e7, 1e7),
            (None, 1e9, 1e8, 1e7),
        ),
        Axis(
            "cell_voltage_V",
            "cell.open_circuit_voltage_V",
            "cell EMF",
            "V",
            1.0,
            (2.8, 3.0, 3.4, 3.7, 4.0, 4.2, 4.3),
            (2.8, 3.2, 3.7, 4.3),
        ),
        Axis(
            "cell_resistance_ohm",
            "cell.internal_resistance_ohm",
            "cell internal resistance",
            "ohm",
            1.0,
            (0.1, 0.5, 1.0, 2.5, 5.0, 10.0, 20.0),
            (0.1, 2.5, 8.0, 20.0),
        ),
        Axis(
            "pwm_frequency_Hz",
            "channels.0.charge.pwm_frequency_Hz",
            "PWM frequency",
            "kHz",
            1e-3,
            (20e3, 50e3, 100e3, 150e3, 250e3, 500e3, 1e6),
            (20e3, 50e3, 150e3, 400e3, 1e6),
        ),
        Axis(
            "on_time_s",
            "channels.0.charge.on_time_s",
            "PWM on-time",
            "us",
            1e6,
            (0.1e-6, 0.2e-6, 0.4e-6, 0.8e-6, 1.2e-6, 1.6e-6, 2.4e-6, 3.2e-6, 3.9e-6),
            (0.1e-6, 0.3e-6, 0.8e-6, 3.2e-6, 8e-6),
        ),
        Axis(
            "actuation_frequency_Hz",
            "actuation_frequency_Hz",
            "actuation frequency",
            "Hz",
            1.0,
            (0.1, 0.3, 1.0, 3.0, 10.0, 30.0, 86.0, 300.0, 1000.0),
            (1.0, 10.0, 86.0, 300.0, 1000.0),
        ),
    )
}
"""The envelope's axes. The actuation sweep reaches 0.1 Hz, the maps 1 Hz: device models take
some 38 time points per PWM slot of a hold (the carrier's edges are breakpoints whether the
comparator lets the pulse through or not; 1.57 M points at 3 Hz), so one 0.1 Hz cycle is
38.1 M points and 13 min (measured), too many for the maps' 30 points (:data:`SLOW_BUDGET_S`). The
on-time sweep runs at the baseline's 250 kHz (4 µs period, so
it stops at 3.9 µs); the maps' PWM × on-time pair reaches 8 µs at 20-50 kHz and refuses
on-times at or past the PWM period. At a 3.7 V cell the ATB322515 reaches its 0.6 A knee
after 3.7 V·µs (1 µs) and 1 A after 5.5 V·µs (1.5 µs), if Q1 lets the current through."""


OTHER_COLUMNS = {"mcu_supply": "mcu.supply", "q1_vto_V": "parts.q1_vto_V"}
"""Inputs besides the axes that some points set (results.csv columns → scene fields)."""


MAPS: tuple[tuple[str, str], ...] = (
    ("capacitance_F", "resistance_ohm"),
    ("capacitance_F", "leakage_ohm"),
    ("cell_voltage_V", "cell_resistance_ohm"),
    ("pwm_frequency_Hz", "on_time_s"),
    ("actuation_frequency_Hz", "capacitance_F"),
)
"""The pairs of axes with a heat map (x, y)."""


SATURATION_GATE: tuple[tuple[str, Any], ...] = (
    ("mcu.supply", "cell"),
    ("cell.open_circuit_voltage_V", 4.2),
)
"""The gate driven from a full cell (4.2 V): Q1 passes ~1 A at its nominal threshold."""


Q1_LOW_THRESHOLD_VTO_V = 1.06
"""VDMOS Vto of Q1 at the 2N7002K's lowest threshold, VGS(th) 1.0 V (scene.Parts: Vto about
1.06-2.56 V for VGS(th) 1.0-2.5 V, Vishay doc 71333)."""


SATURATION_ON_TIMES_S = (0.8e-6, 1.6e-6, 3.2e-6)
"""On-times of the saturation group [s] (at 4.2 V: 3.4, 6.7 and 13 V·µs; 1 A takes 5.5)."""


@dataclass(frozen=True)
class Corner:
    """A corner of the fidelity × preset block."""

    name: str
    changes: tuple[tuple[str, Any], ...]
    cycles: int | None = None
    budget_s: float = POINT_BUDGET_S


CORNERS: tuple[Corner, ...] = (
    Corner("baseline", ()),
    Corner("tiny DEA", (("load.capacitance_F", 0.1e-9),)),
    Corner(
        "flat cell",
        (("cell.open_circuit_voltage_V", 2.8), ("cell.internal_resistance_ohm", 20.0)),
    ),
    Corner(
        "short pulses, 1 kHz",
        (("channels.0.charge.on_time_s", 0.1e-6), ("actuation_frequency_Hz", 1000.0)),
        cycles=2,
    ),
    Corner(
        "1 MHz PWM, 1 kHz",
        (
            ("channels.0.charge.pwm_frequency_Hz", 1e6),
            ("channels.0.charge.on_time_s", 0.5e-6),
            ("actuation_frequency_Hz", 1000.0),
        ),
        cycles=2,
    ),
    Corner(
        "huge DEA, 1 kHz",
        (("load.capacitance_F", 20e-9), ("actuation_frequency_Hz", 1000.0)),
        cycles=2,
    ),
    Corner("1 Hz", (("actuation_frequency_Hz", 1.0),)),
)
"""Corners of the fidelity block. The 1 kHz ones run two cycles (the reference's cost); at
1 Hz the ``reference`` preset's step cap (1/800 of the PWM period, 5 ns) makes one cycle
some 400 M time points, so that point is refused before it runs
(:func:`drive.studies.stress_point.over_budget`), and the lower levels, outside the bench's
envelope there, are refused too (:func:`drive.levels.ladder.outside_inputs`)."""


@dataclass(frozen=True)
class StressPoint:
    """One run of the grid."""

    changes: tuple[tuple[str, Any], ...]
    """Scene fields set on the baseline (dotted path, value; None removes the field)."""
    fidelity: str = "device"
    preset: str = "accurate"
    cycles: int | None = None
    """Fixed cycles from rest; None: :func:`cycles_for`."""
    groups: tuple[str, ...] = ()
    """Where the point belongs: ``sweep:<axis>``, ``map:<x>×<y>``, ``saturation``,
    ``fidelity:<corner>``, ``quick:<what>``."""
    budget_s: float = POINT_BUDGET_S
    retry_budget_s: float = RETRY_BUDGET_S
    stress_retry_budget_s: float = STRESS_RETRY_BUDGET_S
    max_raw_bytes: float | None = None
    """The run's raw-file limit [bytes]; None: :data:`drive.simulation.MAX_RAW_BYTES`."""
    defer_retry: bool = False
    """A fidelity-block point at ``accurate`` or ``fast`` leaves its physics retry to its
    corner's device/reference point, the same scene at ``reference`` (the same deck: ngspice
    is deterministic, tests/integration/test_determinism.py), instead of running it twice
    (:func:`drive.studies.stress_verdict.resolve_corners`)."""

    @property
    def key(self) -> tuple[Any, ...]:
        """What makes two points the same run (:attr:`defer_retry` aside)."""
        return (
            tuple(sorted(self.changes, key=lambda c: c[0])),
            self.fidelity,
            self.preset,
            self.cycles,
            self.budget_s,
            self.retry_budget_s,
            self.stress_retry_budget_s,
            self.max_raw_bytes,
        )

    @property
    def label(self) -> str:
        """The inputs that differ from the baseline, in words."""
        if not self.changes:
            return "baseline"
        return ", ".join(f"{_short(path)}={_value_text(path, v)}" for path, v in self.changes)


def _short(path: str) -> str:
    for axis in AXES.values():
        if axis.path == path:
            return axis.key
    for key, p in OTHER_COLUMNS.items():
        if p == path:
            return key
    return path


def _value_text(path: str, value: Any) -> str:
    if value is None:
        return "none"
    return f"{value:g}" if isinstance(value, float) else str(value)


def baseline_data() -> dict[str, Any]:
    """The baseline scene as a table: paper-demo's channel 1 alone, from rest, for a fixed
    number of cycles, stroke asked for, no plots or waveform files."""
    base = scene_mod.resolve("paper-demo")
    data = scenepath.scene_table(base)
    data["channels"] = [c for c in data["channels"] if c["active"]]
    data["name"] = "stress"
    data["description"] = "drive-sim stress: paper-demo's channel 1 from rest"
    data["duration"] = {"mode": "fixed", "cycles": 1, "max_cycles": 1, "warm_start": False}
    data["outputs"] = {
        "stroke": True,
        "stress": True,
        "plots": False,
        "waveforms": False,
        "energy_audit": True,
    }
    return data


def cycles_for(actuation_frequency_Hz: float) -> int:
    """Cycles a point runs from rest: at least one, and at least :data:`MIN_SIMULATED_S`."""
    return max(1, math.ceil(MIN_SIMULATED_S * actuation_frequency_Hz - 1e-9))


def scene_for(point: StressPoint) -> Scene:
    """The validated scene of a point (raises :class:`InputError` naming the field)."""
    data = baseline_data()
    for path, value in point.changes:
        scenepath.set_path(data, path, value)
    cycles = point.cycles or cycles_for(float(data["actuation_frequency_Hz"]))
    data["duration"].update(cycles=cycles, max_cycles=cycles)
    data["fidelity"] = point.fidelity
    data["preset"] = point.preset if point.preset in PRESETS else "accurate"
    device = point.fidelity == "device"
    data["outputs"].update(stress=device, energy_audit=device)
    return scene_mod.from_dict(data)


def _merge(points: Iterable[StressPoint]) -> list[StressPoint]:
    """One point per distinct run, with the groups of its duplicates."""
    merged: dict[tuple[Any, ...], StressPoint] = {}
    for p in points:
        known = merged.get(p.key)
        if known is None:
            merged[p.key] = p
        else:
            groups = known.groups + tuple(g for g in p.groups if g not in known.groups)
            defer = known.defer_retry and p.defer_retry  # a sweep's point runs its own retry
            merged[p.key] = dataclasses.replace(known, groups=groups, defer_retry=defer)
    return list(merged.values())


def _baseline_value(axis: Axis) -> Any:
    return scenepath.get_path(baseline_data(), axis.path)


def full_plan() -> list[StressPoint]:
    """Sweeps, maps, the saturation group and the fidelity block."""
    points: list[StressPoint] = []
    for axis in AXES.values():
        base = _baseline_value(axis)
        for value in axis.sweep:
            changes: tuple[tuple[str, Any], ...] = () if value == base else ((axis.path, value),)
            slow = axis.key == "actuation_frequency_Hz" and value is not None and value < 1.0
            budget = SLOW_BUDGET_S if slow else POINT_BUDGET_S
            points.append(
                StressPoint(
                    changes,
                    groups=(f"sweep:{axis.key}",),
                    budget_s=budget,
                    max_raw_bytes=SLOW_RAW_BYTES if slow else None,
                )
            )
    for x, y in MAPS:
        ax, ay = AXES[x], AXES[y]
        bx, by = _baseline_value(ax), _baseline_value(ay)
        for vx in ax.coarse:
            for vy in ay.coarse:
                changes = tuple((a.path, v) for a, v, b in ((ax, vx, bx), (ay, vy, by)) if v != b)
                points.append(StressPoint(changes, groups=(f"map:{x}×{y}",)))
    on_path = AXES["on_time_s"].path
    for on in SATURATION_ON_TIMES_S:
        points.append(StressPoint((*SATURATION_GATE, (on_path, on)), groups=("saturation",)))
        low = (*SATURATION_GATE, ("parts.q1_vto_V", Q1_LOW_THRESHOLD_VTO_V), (on_path, on))
        points.append(StressPoint(low, groups=("saturation",)))
    for corner in CORNERS:
        for level in LEVELS:
            for preset in ("-",) if level == "reduced" else PRESETS:
                points.append(
                    StressPoint(
                        corner.changes,
                        level,
                        preset,
                        corner.cycles,
                        (f"fidelity:{corner.name}",),
                        corner.budget_s,
                        defer_retry=level == "device" and preset != "reference",
                    )
                )
    return _merge(points)


QUICK_TIME_BUDGET_S = 1.0
"""Budget of the quick grid's time-budget probe [s]: a one-cycle baseline run takes ~8 s."""


def quick_plan() -> list[StressPoint]:
    """A small grid that takes every verdict path in about a minute, on parts whose reduced
    tables ship with the package (so a fresh machine builds none)."""
    kilohertz = (("actuation_frequency_Hz", 1000.0),)
    on_path = AXES["on_time_s"].path
    points = [
        # ok: a huge DEA that the flyback charges only part way in one 1 kHz cycle
        StressPoint((("load.capacitance_F", 20e-9), *kilohertz), cycles=1, groups=("quick:ok",)),
        # out-of-rating: a tiny DEA; D1 avalanches at the peaks of V(out)
        StressPoint((("load.capacitance_F", 0.1e-9),), groups=("quick:out-of-rating",)),
        # recovered: 0.1 us pulses; the energy books close only at preset reference
        StressPoint(((on_path, 0.1e-6), *kilohertz), cycles=1, groups=("quick:recovered",)),
        # refused by the scene: an on-time longer than the 1 MHz PWM period
        StressPoint(
            (("channels.0.charge.pwm_frequency_Hz", 1e6), (on_path, 1.6e-6)),
            groups=("quick:refused (scene)",),
        ),
        # refused by a validity limit before the run: a pulse shorter than two edges
        StressPoint(((on_path, 15e-9),), groups=("quick:refused (before the run)",)),
        # refused after the run: hard saturation of the transformer
        StressPoint(
            (*SATURATION_GATE, ("parts.q1_vto_V", Q1_LOW_THRESHOLD_VTO_V), (on_path, 3.2e-6)),
            groups=("quick:refused (after the run)",),
        ),
        # failed: the time budget
        StressPoint((), budget_s=QUICK_TIME_BUDGET_S, groups=("quick:failed (time budget)",)),
        # failed: the charge books at preset fast, no retry allowed
        StressPoint(
            (("load.capacitance_F", 0.1e-9),),
            preset="fast",
            retry_budget_s=0.0,
            stress_retry_budget_s=0.0,
            groups=("quick:failed (physics)",),
        ),
    ]
    for x, y in (("capacitance_F", "resistance_ohm"),):
        for vx in (0.1e-9, 20e-9):
            for vy in (1e3, 1e7):
                changes = ((AXES[x].path, vx), (AXES[y].path, vy), *kilohertz)
                points.append(StressPoint(changes, cycles=1, groups=(f"map:{x}×{y}",)))
    for level, preset in (
        ("device", "reference"),
        ("device", "accurate"),
        ("switch", "fast"),
        ("averaged", "accurate"),
        ("reduced", "-"),
    ):
        points.append(StressPoint(kilohertz, level, preset, 2, ("fidelity:1 kHz",)))
    return _merge(points)


def plan(quick: bool) -> list[StressPoint]:
    """The points of the grid."""
    return quick_plan() if quick else full_plan()
