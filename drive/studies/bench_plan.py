"""The plan of ``drive-sim bench``: which runs it makes (:class:`BenchCase`), on which scenes.

What runs (full grid; ``--quick`` runs a small one, see :func:`plan`):

* **grid**: on the default scene and on scene variants no level was tuned on, every
  (fidelity, preset) the tool offers, the naive baseline (ngspice defaults, every vector
  saved, a fixed 5 periods from rest), the reference (device models, preset
  ``reference``) and the reference with its step cap and tolerances halved (which shows
  that the reference has converged). Errors are taken against the scene's reference.
* **skip**: each skip of the pipeline undone, one at a time, on the default scene, with
  its time and raw-file size beside the normal run.
* **scaling**: wall time against simulated periods, active channels and PWM frequency.
* **channels**: a multi-channel scene solved both ways, one deck of every channel
  (``monolithic``) and one deck per channel with the rail iterated (``split``,
  :mod:`drive.engine.relaxation`), beside one channel of it alone: the split run's error
  against the monolithic deck's, channel by channel, and each run's cost over one channel's.

Beside these, the full bench runs the reference and the halved reference on each scene's
open-loop twin (:func:`twin_cases`), where no comparator decides a pulse; they are planned
once the reduced model's tables exist, since sizing a twin runs that model.

The cases are data only: :mod:`drive.studies.bench` runs them, :mod:`drive.studies.bench_score`
scores their rows.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field

from drive.errors import DriveError
from drive.levels import ladder, reduced
from drive.scene import model as scene_mod
from drive.scene import paths as scenepath
from drive.scene.model import Scene

Progress = Callable[[str], None]

REFERENCE_TOLERANCE = 2e-4
"""Periodicity tolerance of the reference runs [1 of the target] (scenes use 2e-3): a
cycle whose V_C ends within 0.044 V of where it began at 220 V. At 2e-3 the start of the
"periodic" cycle may sit 0.44 V off, which moved a 0.4 nF scene's stroke by 0.4 %: more
than the convergence check resolves."""

REFERENCE_MAX_CYCLES = 3
"""Most cycles a regulated reference run simulates [1]. Its steady-state test compares V_C
at the starts of successive cycles to :data:`REFERENCE_TOLERANCE` (0.044 V), about the
step one pulse more or less puts on V_C: whether a cycle passes is as much the dither's
draw as the state's, and runs took 1 to 8 cycles (at 20-140 s each) on the same scenes.
Past 3 the run ends on its last cycle (``steady_state`` false in results.csv); its metrics
then sit within the dither of a periodic cycle's."""

QUICK_REFERENCE_MAX_CYCLES = 2
""":data:`REFERENCE_MAX_CYCLES` of ``--quick``, which must stay under 3 minutes: its 0.5 nF
scene's reference runs (14 s a cycle) dither the most and ran to the cap."""

NUDGE_V = 1e-3
"""Change of the warm start's V_C for the dither probe [V]: a millionth of the target, far
below any tolerance. The reference is run three times, with the warm start's V_C as it is,
1 mV higher and 1 mV lower; the scene's reference value of each metric is the mean of the
three, and half their range is the reference's dither: the spread that the regulation's
pulse skipping (a pulse fires or not) puts on one run, which no step or tolerance removes."""

ENSEMBLE = {"reference": 0.0, "reference+1mV": NUDGE_V, "reference-1mV": -NUDGE_V}
"""The reference runs (preset label → change of the warm start's V_C [V])."""


@dataclass(frozen=True)
class BenchCase:
    """One run of the bench."""

    group: str
    scene: Scene
    fidelity: str
    preset: str
    variant: str = ""
    options: dict[str, bool] = field(default_factory=dict)
    label: str = ""
    """The scene's name in the table (defaults to the scene's own)."""
    multichannel: str = "split"
    """How a multi-channel scene is solved (:data:`drive.engine.relaxation.METHODS`)."""

    @property
    def scene_label(self) -> str:
        return self.label or self.scene.name


def steady(
    scene: Scene,
    cycles: int | None = None,
    tolerance: float | None = None,
    max_cycles: int | None = None,
) -> Scene:
    """A warm, steady-state run; ``cycles`` fixes the count (cycles = max_cycles)."""
    d = scene.duration
    if tolerance is not None:
        d = dataclasses.replace(d, tolerance=tolerance)
    if max_cycles is not None:
        d = dataclasses.replace(d, max_cycles=max_cycles)
    if cycles is None:
        duration = dataclasses.replace(d, mode="steady_state", warm_start=True)
    else:
        duration = dataclasses.replace(
            d, mode="steady_state", warm_start=True, cycles=cycles, max_cycles=cycles
        )
    return dataclasses.replace(scene, duration=duration)


def _naive(scene: Scene) -> Scene:
    duration = dataclasses.replace(
        scene.duration, mode="fixed", cycles=5, max_cycles=max(5, scene.duration.max_cycles)
    )
    duration = dataclasses.replace(duration, warm_start=False)
    return dataclasses.replace(scene, duration=duration)


TWIN_GROUP = "convergence"
"""``group`` of the open-loop twins' rows (:func:`twin_cases`)."""


def _reduced_peak(scene: Scene) -> float:
    """V_C peak of the reduced model's periodic cycle of a scene [V]."""
    quiet = dataclasses.replace(
        scene,
        fidelity="reduced",
        outputs=dataclasses.replace(scene.outputs, stroke=False, stress=False, plots=False),
    )
    return float(reduced.simulate(quiet).channels[0].final.v_c_peak_V)


def _most_pulses(scene: Scene) -> int:
    """The longest burst the scene's charge window holds (its validation: burst_pulses x
    PWM period <= window) [1]."""
    ch = scene.active_channels[0]
    return max(1, math.floor(scene.charge_window_s(ch) * ch.charge.pwm_frequency_Hz * (1 + 1e-9)))


def twin_pulses(scene: Scene) -> int:
    """The pulses per cycle of the scene's open-loop twin [1]: the fewest whose burst, in the
    reduced model's periodic cycle, brings V_C to the regulated scene's V_C peak (so the
    twin delivers the charge the regulation does, back to back, by the reduced model's
    count: the device models' bursts have delivered less, so their twins peak below the
    regulated V_C, 180-220 V against 219 V on the bench scenes); every pulse that fits the window where no burst reaches it (a scene whose
    regulation never cuts a pulse). A bisection of reduced runs, ~0.5 s."""
    goal = _reduced_peak(scene)
    high = _most_pulses(scene)
    if _reduced_peak(burst_twin(scene, high)) < goal:
        return high
    low = 0  # (no burst of 0 pulses: the bound is never run)
    while high - low > 1:
        mid = (low + high) // 2
        if _reduced_peak(burst_twin(scene, mid)) >= goal:
            high = mid
        else:
            low = mid
    return high


def burst_twin(scene: Scene, pulses: int) -> Scene:
    """The scene's open-loop twin: the same parts, load and drive, but each cycle's charge a
    burst of ``pulses`` PWM pulses (:func:`twin_pulses`) instead of the regulation. No
    comparator decides a pulse, so its metrics are smooth functions of the numerics: where
    halving the reference's step and tolerances moves a regulated scene's metrics by the
    dither of pulse skipping, on the twin it moves them only by the step's own error."""
    data = scenepath.scene_table(scene)
    for c in data["channels"]:
        c["charge"]["mode"] = "burst"
        c["charge"]["burst_pulses"] = pulses
    data["description"] = f"{scene.description}; open loop, bursts of {pulses} pulses"
    return scene_mod.from_dict(data)


TWIN_CYCLES = 1
"""Cycles each run of a twin simulates, from the twin's reduced periodic state [1]: the
reference and the halved reference start from the same state and run the same time, so
what differs is the numerics alone (no steady-state loop to stop at another cycle)."""


def twin_cases(
    scenes: dict[str, Scene], progress: Progress, *, quick: bool = False
) -> list[BenchCase]:
    """The reference and the halved reference of each scene's open-loop twin (the
    convergence check without pulse-skipping dither); none for a scene whose regulation
    never cuts a pulse (every pulse of the window fires: the scene is its own twin, and
    its regulated reference runs are the check). None with ``quick``: the quick bench keeps
    under 3 minutes (the twins' code runs in tests/unit/test_bench.py on shipped tables, and
    tests/integration/test_ladder_ordering.py halves the reference on an open-loop burst).
    Needs the reduced model's tables."""
    cases: list[BenchCase] = []
    if quick:
        return cases
    for name, sc in scenes.items():
        try:
            n = twin_pulses(sc)
        except DriveError as err:  # the reduced model cannot size it: no twin, said why
            progress(f"convergence twin of {name}: none, the reduced model failed: {err}")
            continue
        if n >= _most_pulses(sc):
            progress(f"convergence twin of {name}: none, the regulation cuts no pulse")
            continue
        twin = steady(burst_twin(sc, n), cycles=TWIN_CYCLES)
        what = f"open loop, bursts of {n} pulses"
        progress(f"convergence twin of {name}: {what}")
        for preset in ("reference", "reference/2"):
            cases.append(BenchCase(TWIN_GROUP, twin, "device", preset, what, label=name))
    return cases


def grid_cases(scenes: dict[str, Scene], *, quick: bool = False) -> list[BenchCase]:
    """Every (fidelity, preset) on every scene, the naive baseline and the reference."""
    cases = []
    most = QUICK_REFERENCE_MAX_CYCLES if quick else REFERENCE_MAX_CYCLES
    for sc in scenes.values():
        s = steady(sc)
        tight = steady(sc, tolerance=REFERENCE_TOLERANCE, max_cycles=most)
        cases.append(BenchCase("grid", tight, "device", "reference"))
        cases.append(BenchCase("grid", tight, "device", "reference/2"))
        for label, nudge in ENSEMBLE.items():
            if nudge:
                what = f"V_C of the warm start {nudge * 1e3:+g} mV"
                cases.append(BenchCase("grid", tight, "device", label, what))
        cases.append(
            BenchCase("grid", _naive(sc), "device", "naive", "defaults, save all, 5 periods")
        )
        # the part-stress preset: device models only (the other levels have no stress node)
        cases.append(BenchCase("grid", s, "device", "stress"))
        for preset in ("accurate", "fast"):
            cases.append(BenchCase("grid", s, "device", preset))
            cases.append(BenchCase("grid", s, "switch", preset))
            cases.append(BenchCase("grid", s, "averaged", preset))
        cases.append(BenchCase("grid", s, "reduced", "-"))
    return cases


def skip_cases(base: Scene, quick: bool) -> list[BenchCase]:
    """Each skip undone, one at a time, beside the normal run (device models, accurate)."""
    s = steady(base)
    cases = [
        BenchCase("skip", s, "device", "accurate", "normal (every skip)"),
        BenchCase(
            "skip", s, "device", "accurate", "idle channels in the deck", {"idle_channels": True}
        ),
        BenchCase("skip", s, "device", "accurate", "save all vectors", {"save_all": True}),
        BenchCase("skip", _naive(base), "device", "accurate", "fixed 5 periods from rest"),
    ]
    if not quick:
        cases.append(
            BenchCase(
                "skip", s, "device", "accurate", "MCU 50 MHz clock simulated", {"mcu_clock": True}
            )
        )
    return cases


def scaling_cases(base: Scene, quick: bool) -> list[BenchCase]:
    """Wall time against simulated periods, active channels and PWM frequency."""
    cases = []
    for n in (1, 2) if quick else (1, 2, 4):
        cases.append(BenchCase("scaling", steady(base, n), "device", "accurate", f"periods={n}"))
    if quick:
        return cases
    three = scene_mod.resolve("three-channel")
    for n in (1, 2, 3):
        chans = tuple(dataclasses.replace(c, active=c.id <= n) for c in three.channels)
        sc = dataclasses.replace(
            three,
            channels=chans,
            outputs=dataclasses.replace(three.outputs, **ladder.BENCH_OUTPUTS),
        )
        cases.append(
            BenchCase(
                "scaling",
                steady(sc, 1),
                "device",
                "accurate",
                f"channels={n}",
                label="three-channel",
            )
        )
    for f in (150e3, 250e3, 400e3):
        ch = base.channels[0]
        chans = (
            dataclasses.replace(ch, charge=dataclasses.replace(ch.charge, pwm_frequency_Hz=f)),
        )
        sc = dataclasses.replace(base, channels=chans)
        cases.append(
            BenchCase("scaling", steady(sc, 1), "device", "accurate", f"pwm_kHz={f / 1e3:g}")
        )
    return cases


CHANNELS_GROUP = "channels"
"""``group`` of the split-against-monolithic rows (:func:`channel_cases`)."""


def channel_cases(base: Scene, quick: bool) -> list[BenchCase]:
    """The multi-channel scene solved monolithic and split, and its first channel alone
    (device models at ``accurate``, warm start, one cycle). Full: ``three-channel`` (three
    channels 120 degrees apart, the paper's DEA at 86 Hz). Quick: two channels of the quick
    scene half a period apart, whose reduced tables ship with the package."""
    if quick:
        data = scenepath.scene_table(base)
        first = dict(data["channels"][0], phase_deg=0.0)
        data["channels"] = [first, dict(first, id=2, phase_deg=180.0)]
        data["name"] = "two-channel-250Hz"
        data["description"] = "the quick scene's channel twice, half a period apart"
        many = scene_mod.from_dict(data)
    else:
        three = scene_mod.resolve("three-channel")
        many = dataclasses.replace(
            three, outputs=dataclasses.replace(three.outputs, **ladder.BENCH_OUTPUTS)
        )
    many = steady(many, 1)
    alone = dataclasses.replace(
        many,
        channels=tuple(dataclasses.replace(c, active=c.id == 1) for c in many.channels),
    )
    label = many.name
    return [
        BenchCase(CHANNELS_GROUP, alone, "device", "accurate", "channel 1 alone", label=label),
        BenchCase(
            CHANNELS_GROUP,
            many,
            "device",
            "accurate",
            "monolithic",
            label=label,
            multichannel="monolithic",
        ),
        BenchCase(CHANNELS_GROUP, many, "device", "accurate", "split", label=label),
    ]


def plan(quick: bool) -> tuple[dict[str, Scene], list[BenchCase]]:
    """The bench's scenes and cases."""
    scenes = ladder.bench_scenes(quick)
    base = next(iter(scenes.values()))
    cases = grid_cases(scenes, quick=quick) + skip_cases(base, quick) + scaling_cases(base, quick)
    return scenes, cases + channel_cases(base, quick)
