"""``drive-sim bench``: run time against error for every fidelity level and preset.

What runs (full grid; ``--quick`` runs a small one, see :func:`plan`):

* **grid**: on the default scene and on scene variants no level was tuned on, every
  (fidelity, preset) the tool offers, the naive baseline (ngspice defaults, every vector
  saved, a fixed 5 periods from rest), the reference (device models, preset
  ``reference``) and the reference with its step cap and tolerances halved (which shows
  that the reference has converged). Errors are taken against the scene's reference.
* **skip**: each skip of the pipeline undone, one at a time, on the default scene, with
  its time and raw-file size beside the normal run.
* **scaling**: wall time against simulated periods, active channels and PWM frequency.

Every case runs in a worker process (``--jobs`` at once), so one ngspice run cannot grow
another's memory and an error in one case is that case's row, not the bench's end (a worker
process that dies outright, e.g. out of memory, breaks the pool: the cases still pending are
then recorded as failed). Ratios are taken within
one bench run. Results: ``results.csv`` (one row per run), ``pareto.png``, ``README.md``
and ``ladder.json`` (the worst error of each rung, which ``--fidelity auto`` reads from the
package's copy, ``drive/data/ladder.json``).
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import dataclasses
import math
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from drive import provenance
from drive.circuit import deck as circuit
from drive.errors import DriveError
from drive.levels import ladder, reduced, tables
from drive.scene import model as scene_mod
from drive.scene import paths as scenepath
from drive.scene.model import Scene
from drive.simulation import Simulation
from drive.studies import pool as workers

Progress = Callable[[str], None]

BUDGETS: dict[str, dict[str, float]] = {
    "accurate": {
        "err_charge_deficit_pp": 0.2,
        "err_v_c_peak_rel": 3e-3,
        "err_stroke_floored": 5e-3,
    },
    "fastest ngspice": {
        "err_charge_deficit_pp": 1.0,
        "err_v_c_peak_rel": 1e-2,
        "err_stroke_floored": 2e-2,
    },
    "reduced": {
        "err_charge_deficit_pp": 1.0,
        "err_v_c_peak_rel": 2e-2,
        "err_stroke_floored": 2e-2,
    },
}
"""Error budgets of issue 4's targets table (deficit in pp, the others relative)."""

SPEED_TARGETS = {
    "accurate": ("naive", 5.0),
    "fastest ngspice": ("accurate", 20.0),
    "reduced": ("accurate", 500.0),
}
"""Speed targets: (what the wall time is compared with, the least ratio)."""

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

RUN_TIMEOUT_S = 1800.0
"""Wall-time budget of each ngspice run of the bench [s]; a run over it is a failed row."""

NUDGE_V = 1e-3
"""Change of the warm start's V_C for the dither probe [V]: a millionth of the target, far
below any tolerance. The reference is run three times, with the warm start's V_C as it is,
1 mV higher and 1 mV lower; the scene's reference value of each metric is the mean of the
three, and half their range is the reference's dither: the spread that the regulation's
pulse skipping (a pulse fires or not) puts on one run, which no step or tolerance removes."""

ENSEMBLE = {"reference": 0.0, "reference+1mV": NUDGE_V, "reference-1mV": -NUDGE_V}
"""The reference runs (preset label → change of the warm start's V_C [V])."""

STROKE_FULL_SCALE_FRACTION = 0.01
"""Floor of the stroke a stroke error is taken relative to, as a fraction of the scene's
full scale [1]: ``err_stroke_floored`` is |stroke − reference| / max(reference, 1 % of the
stroke the reference drive gives the same DEA (the ideal 220 V, 86 Hz square wave of the
paper's bench supply, :func:`drive.dea.dynamics.reference_stroke`: 490 µm at the paper's
DEA). "Of reading or of full scale, whichever is larger", as instruments are specified:
where the onboard driver stalls the actuator (the 3.0 V cell's scene: V_C stuck near
125 V, a residual ripple of 0.11 µm, 0.02 % of full scale, most of it the cycle's own slow
drift), a relative error of that ripple says nothing a user can act on, and it is scored
against 4.9 µm instead. ``err_stroke_rel`` (no floor) and ``err_stroke_um`` are reported
beside it; for every stroke above 1 % of full scale all three agree."""

ERROR_COLUMNS = ("err_charge_deficit_pp", "err_v_c_peak_rel", "err_stroke_floored")
"""The scored errors: budgets, verdicts, the ladder and the Pareto plot use these."""

COLUMNS = [
    "group",
    "scene",
    "fidelity",
    "preset",
    "variant",
    "wall_s",
    "first_run_s",
    "ngspice_s",
    "calibration_s",
    "cycles",
    "warm_start",
    "steady_state",
    "accepted_points",
    "rejected_points",
    "raw_bytes",
    "v_c_peak_V",
    "charge_deficit_pp",
    "stroke_um",
    "reference_stroke_um",
    *ERROR_COLUMNS,
    "err_stroke_rel",
    "err_stroke_um",
    "speedup_vs_accurate",
    "speedup_vs_naive",
    "error",
]


# Cases -------------------------------------------------------------------------------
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

    @property
    def scene_label(self) -> str:
        return self.label or self.scene.name


def _steady(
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
        twin = _steady(burst_twin(sc, n), cycles=TWIN_CYCLES)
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
        s = _steady(sc)
        tight = _steady(sc, tolerance=REFERENCE_TOLERANCE, max_cycles=most)
        cases.append(BenchCase("grid", tight, "device", "reference"))
        cases.append(BenchCase("grid", tight, "device", "reference/2"))
        for label, nudge in ENSEMBLE.items():
            if nudge:
                what = f"V_C of the warm start {nudge * 1e3:+g} mV"
                cases.append(BenchCase("grid", tight, "device", label, what))
        cases.append(
            BenchCase("grid", _naive(sc), "device", "naive", "defaults, save all, 5 periods")
        )
        for preset in ("accurate", "fast"):
            cases.append(BenchCase("grid", s, "device", preset))
            cases.append(BenchCase("grid", s, "switch", preset))
            cases.append(BenchCase("grid", s, "averaged", preset))
        cases.append(BenchCase("grid", s, "reduced", "-"))
    return cases


def skip_cases(base: Scene, quick: bool) -> list[BenchCase]:
    """Each skip undone, one at a time, beside the normal run (device models, accurate)."""
    s = _steady(base)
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
        cases.append(BenchCase("scaling", _steady(base, n), "device", "accurate", f"periods={n}"))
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
                _steady(sc, 1),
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
            BenchCase("scaling", _steady(sc, 1), "device", "accurate", f"pwm_kHz={f / 1e3:g}")
        )
    return cases


def plan(quick: bool) -> tuple[dict[str, Scene], list[BenchCase]]:
    """The bench's scenes and cases."""
    scenes = ladder.bench_scenes(quick)
    base = next(iter(scenes.values()))
    cases = grid_cases(scenes, quick=quick) + skip_cases(base, quick) + scaling_cases(base, quick)
    return scenes, cases


# Running -----------------------------------------------------------------------------
def run_case(case: BenchCase) -> dict[str, Any]:
    """Run one case (in a worker process) and return its row (errors not yet filled)."""
    row: dict[str, Any] = {
        "group": case.group,
        "scene": case.scene_label,
        "fidelity": case.fidelity,
        "preset": case.preset,
        "variant": case.variant,
    }
    preset: circuit.AccuracyPreset | None = None
    nudge = 0.0
    sc = dataclasses.replace(case.scene, fidelity=case.fidelity)  # type: ignore[arg-type]
    if case.preset == "naive":
        preset = circuit.NAIVE
        options = {"save_all": True, **case.options}
    elif case.preset == "reference/2":
        preset = circuit.PRESETS["reference"].halved()
        sc = dataclasses.replace(sc, preset="reference")
        options = dict(case.options)
    elif case.preset in ENSEMBLE:
        sc = dataclasses.replace(sc, preset="reference")
        options = dict(case.options)
        nudge = ENSEMBLE[case.preset]
    else:
        if case.preset in circuit.PRESETS:
            sc = dataclasses.replace(sc, preset=case.preset)  # type: ignore[arg-type]
        options = dict(case.options)
    first: float | None = None
    start = time.perf_counter()
    try:
        if case.fidelity == "reduced":
            # the first reduced run of a scene in a process loads its tables and builds its
            # matrices and the DEA's static table (2-5 ms, as much as a run): a sweep pays
            # that once, so the run timed is the second, the first is reported beside it
            first = Simulation(sc, timeout_s=RUN_TIMEOUT_S).run().wall_s
        start = time.perf_counter()
        sim = Simulation(
            sc, preset=preset, deck_options=options, timeout_s=RUN_TIMEOUT_S, nudge_V=nudge
        )
        result = sim.run()
    except DriveError as err:
        row["error"] = f"{type(err).__name__}: {err}"
        row["wall_s"] = time.perf_counter() - start
        return row
    ch = result.channels[0]
    final = ch.final
    real = [a for a in result.attempts if not a.warm_up]
    row.update(
        wall_s=result.wall_s,
        first_run_s=first,
        ngspice_s=sum(a.stats.wall_s for a in result.attempts if a.fidelity != "reduced"),
        cycles=result.cycles_simulated,
        warm_start=any(a.warm_up for a in result.attempts),
        steady_state=result.steady_state,
        accepted_points=sum(a.stats.accepted_points or 0 for a in real),
        rejected_points=sum(a.stats.rejected_points or 0 for a in real),
        raw_bytes=sum(a.stats.raw_bytes for a in real),
        v_c_peak_V=final.v_c_peak_V,
        charge_deficit_pp=100.0 * final.charge_deficit(ch.target_V),
        stroke_um=None if ch.stroke_pp_m is None else ch.stroke_pp_m * 1e6,
        reference_stroke_um=(
            None if ch.reference_stroke_pp_m is None else ch.reference_stroke_pp_m * 1e6
        ),
        error="",
    )
    return row


def _characterise(sc: Scene) -> tuple[float, bool]:
    """The reduced model's tables of a scene (worker process): their ngspice cost [s] and
    whether they came from the cache."""
    costs = [tables.characterise(sc, ch) for ch in sc.active_channels]
    return sum(c.cost_s for c in costs), all(c.cached for c in costs)


def calibrate(scenes: dict[str, Scene], jobs: int, progress: Progress) -> dict[str, float]:
    """Characterise every scene for the reduced model first (cached on disk, so the warm
    starts of the ngspice runs reuse it), ``jobs`` at once. Returns each scene's
    characterisation cost [s]: the ngspice time it took when it was made, cached or not."""
    times = {}
    with workers.process_pool(jobs, warm_up=None) as pool:
        futures = {pool.submit(_characterise, sc): name for name, sc in scenes.items()}
        for fut in cf.as_completed(futures):
            name = futures[fut]
            try:
                cost, cached = fut.result()
            except Exception as err:  # noqa: BLE001 (the bench reports a failed level, goes on)
                progress(f"reduced model: characterisation of {name} failed: {err!r}")
                continue
            times[name] = cost
            how = "read from the cache (made in" if cached else "made in"
            progress(f"reduced model tables for {name}: {how} {cost:.1f} s{')' if cached else ''}")
    return times


def execute(cases: list[BenchCase], jobs: int, progress: Progress) -> list[dict[str, Any]]:
    """Run the cases, ``jobs`` processes at once, longest first; rows in case order."""
    rows: list[dict[str, Any] | None] = [None] * len(cases)
    start = time.perf_counter()
    costs = [_cost_guess(c) for c in cases]
    with contextlib.closing(workers.longest_first(run_case, cases, jobs, costs)) as done:
        for n, (i, row, err) in enumerate(done, 1):
            c = cases[i]
            if row is None:  # a crashed worker takes one case down
                row = {
                    "group": c.group,
                    "scene": c.scene_label,
                    "fidelity": c.fidelity,
                    "preset": c.preset,
                    "variant": c.variant,
                    "error": f"{type(err).__name__}: {err}",
                }
            rows[i] = row
            shown = f"{row['wall_s']:.2f} s" if row.get("wall_s") is not None else "failed"
            tail = f"  ERROR {row['error']}" if row.get("error") else ""
            progress(
                f"[{n}/{len(cases)}, {time.perf_counter() - start:.0f} s] {c.group} "
                f"{c.scene_label} {c.fidelity}/{c.preset} {c.variant}: {shown}{tail}"
            )
    return [r for r in rows if r is not None]


PARALLEL_PROBE_RUNS = 4
"""Runs of the parallel-processes probe: the same case, one after another, then in two
worker processes."""


def parallel_probe(base: Scene, progress: Progress) -> list[dict[str, Any]]:
    """The "parallel runs are separate processes" skip, measured: the same
    :data:`PARALLEL_PROBE_RUNS` runs (device models, ``fast``, one warm cycle of the first
    scene) one after another in one worker, then in two, each total timed [s]."""
    case = BenchCase("skip", _steady(base, 1), "device", "fast")
    out = []
    for jobs in (1, 2):
        start = time.perf_counter()
        rows = execute([case] * PARALLEL_PROBE_RUNS, jobs, progress)
        ok = [r for r in rows if not r.get("error")]
        how = "one after another" if jobs == 1 else f"in {jobs} processes at once"
        out.append(
            {
                "group": "skip",
                "scene": case.scene_label,
                "fidelity": "device",
                "preset": "fast",
                "variant": f"{PARALLEL_PROBE_RUNS} runs {how} (total)",
                "wall_s": time.perf_counter() - start,
                "cycles": sum(r.get("cycles") or 0 for r in ok),
                "accepted_points": sum(r.get("accepted_points") or 0 for r in ok),
                "raw_bytes": sum(r.get("raw_bytes") or 0 for r in ok),
                "v_c_peak_V": ok[0]["v_c_peak_V"] if ok else None,
                "error": "" if len(ok) == len(rows) else "a probe run failed",
            }
        )
    return out


def _cost_guess(case: BenchCase) -> float:
    """A rough cost for scheduling the longest cases first [s]."""
    cost = {"reference/2": 300.0, **dict.fromkeys(ENSEMBLE, 120.0), "naive": 45.0}.get(
        case.preset, 5.0
    )
    if case.group == TWIN_GROUP:
        cost /= 2.0  # one cycle, where the regulated references run up to the cap
    if case.fidelity in ("reduced", "averaged"):
        cost = 0.1
    if case.options.get("mcu_clock"):
        cost = 120.0
    return cost * len(case.scene.active_channels)


def find_row(rows: list[dict[str, Any]], **match: str) -> dict[str, Any] | None:
    for row in rows:
        if all(row.get(k) == v for k, v in match.items()) and not row.get("error"):
            return row
    return None


REFERENCE_METRICS = ("charge_deficit_pp", "v_c_peak_V", "stroke_um", "reference_stroke_um")


def _members(rows: list[dict[str, Any]], scene: str) -> list[dict[str, Any]]:
    """The reference runs of a scene that succeeded."""
    found = (
        find_row(rows, group="grid", scene=scene, fidelity="device", preset=p) for p in ENSEMBLE
    )
    return [r for r in found if r is not None]


def reference_values(rows: list[dict[str, Any]], scene: str) -> dict[str, float] | None:
    """A scene's reference: the mean of each metric over its reference runs (the warm start
    as it is and nudged by ±1 mV, :data:`ENSEMBLE`), with ``members`` their count; None
    when none ran."""
    members = _members(rows, scene)
    if not members:
        return None
    out: dict[str, float] = {"members": float(len(members))}
    for key in REFERENCE_METRICS:
        values = [r[key] for r in members if r.get(key) is not None]
        if len(values) == len(members):
            out[key] = sum(values) / len(values)
    return out


def _errors(row: dict[str, Any], ref: dict[str, float]) -> dict[str, float]:
    """The error columns of a row against reference values (a dict with the metrics)."""
    out = {
        "err_charge_deficit_pp": abs(row["charge_deficit_pp"] - ref["charge_deficit_pp"]),
        "err_v_c_peak_rel": abs(row["v_c_peak_V"] / ref["v_c_peak_V"] - 1.0),
    }
    if row.get("stroke_um") is not None and ref.get("stroke_um"):
        diff = abs(row["stroke_um"] - ref["stroke_um"])
        out["err_stroke_um"] = diff
        out["err_stroke_rel"] = diff / abs(ref["stroke_um"])
        full = ref.get("reference_stroke_um") or 0.0
        floor = STROKE_FULL_SCALE_FRACTION * abs(full)
        out["err_stroke_floored"] = diff / max(abs(ref["stroke_um"]), floor)
    return out


def dither(rows: list[dict[str, Any]], scene: str) -> dict[str, float] | None:
    """Half the range of the error columns over a scene's reference runs: how far one run
    of the reference may sit from the ensemble's mean by the regulation's pulse skipping
    alone; None with fewer than two members."""
    ref = reference_values(rows, scene)
    members = _members(rows, scene)
    if ref is None or len(members) < 2 or not all(k in ref for k in REFERENCE_METRICS[:2]):
        return None
    half = {
        k: ref[k] + (max(r[k] for r in members) - min(r[k] for r in members)) / 2
        for k in REFERENCE_METRICS
        if k in ref
    }
    return _errors(half, ref)


def fill_errors(rows: list[dict[str, Any]]) -> None:
    """Errors against each scene's reference (the ensemble's mean), and the speed ratios,
    in place."""
    refs = {r["scene"]: reference_values(rows, r["scene"]) for r in rows if r["group"] == "grid"}
    for row in rows:
        if row["group"] != "grid" or row.get("error"):
            continue
        match = {"group": "grid", "scene": row["scene"], "fidelity": "device"}
        ref = refs.get(row["scene"])
        acc = find_row(rows, **match, preset="accurate")
        naive = find_row(rows, **match, preset="naive")
        if ref is not None and "v_c_peak_V" in ref:
            row.update(_errors(row, ref))
        if acc is not None and row.get("wall_s"):
            row["speedup_vs_accurate"] = acc["wall_s"] / row["wall_s"]
        if naive is not None and row.get("wall_s"):
            row["speedup_vs_naive"] = naive["wall_s"] / row["wall_s"]


def rungs(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Worst error and median speed-up of each (fidelity, preset) over the grid's scenes."""
    out = []
    keys = sorted({(r["fidelity"], r["preset"]) for r in rows if r["group"] == "grid"})
    scenes = {r["scene"] for r in rows if r["group"] == "grid"}
    for fidelity, preset in keys:
        if preset in ("reference/2", "naive", *ENSEMBLE):
            continue
        mine = [
            r
            for r in rows
            if r["group"] == "grid" and r["fidelity"] == fidelity and r["preset"] == preset
        ]
        ok = [r for r in mine if not r.get("error")]
        errors = {}
        for col in ERROR_COLUMNS:
            values = [r.get(col) for r in ok]
            errors[col] = (
                max(v for v in values if v is not None)
                if ok and all(v is not None for v in values) and len(ok) == len(scenes)
                else math.inf
            )
        speed = sorted(r["speedup_vs_accurate"] for r in ok if r.get("speedup_vs_accurate"))
        out.append(
            {
                "fidelity": fidelity,
                "preset": preset,
                "errors": errors,
                "speedup_vs_accurate": speed[len(speed) // 2] if speed else 0.0,
                "min_speedup_vs_accurate": speed[0] if speed else 0.0,
                "scenes": len(ok),
                "failed": len(mine) - len(ok),
            }
        )
    return out


def targets(rows: list[dict[str, Any]], rung_list: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The issue's targets table against what this bench measured."""
    ngspice = [r for r in rung_list if r["fidelity"] != "reduced" and r["scenes"]]
    fastest = max(ngspice, key=lambda r: r["speedup_vs_accurate"], default=None)
    chosen = {
        "accurate": next(
            (r for r in rung_list if (r["fidelity"], r["preset"]) == ("device", "accurate")), None
        ),
        "fastest ngspice": fastest,
        "reduced": next((r for r in rung_list if r["fidelity"] == "reduced"), None),
    }
    out = []
    for name, rung in chosen.items():
        if rung is None:
            continue
        versus, least = SPEED_TARGETS[name]
        mine = [
            r
            for r in rows
            if r["group"] == "grid"
            and (r["fidelity"], r["preset"]) == (rung["fidelity"], rung["preset"])
            and not r.get("error")
        ]
        col = "speedup_vs_naive" if versus == "naive" else "speedup_vs_accurate"
        speeds = [r[col] for r in mine if r.get(col)]
        worst_speed = min(speeds) if speeds else 0.0
        budget = BUDGETS[name]
        err_ok = {c: rung["errors"][c] <= budget[c] for c in ERROR_COLUMNS}
        out.append(
            {
                "target": name,
                "rung": f"{rung['fidelity']}/{rung['preset']}",
                "errors": rung["errors"],
                "budget": budget,
                "errors_ok": err_ok,
                "speed_versus": versus,
                "speed_least": least,
                "speed_worst": worst_speed,
                "speed_median": sorted(speeds)[len(speeds) // 2] if speeds else 0.0,
                "speed_ok": worst_speed >= least,
            }
        )
    return out


def convergence(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The halved reference against the reference from the same warm start, per scene,
    against a tenth of the accurate budgets (the issue's convergence criterion), and against
    the reference's dither (:func:`dither`).

    ``verdict`` is ``yes`` when every change is within a tenth of the budget, ``within
    dither`` when each is within the larger of that and the full range of the reference's
    three runs (twice the dither: halving the step moves the result no more than a 1 mV
    change of the start does, so the step's error is below what the regulation lets any
    run resolve), else ``NO``."""
    out = []
    for row in rows:
        if row["group"] != "grid" or row["preset"] != "reference/2" or row.get("error"):
            continue
        same = find_row(rows, group="grid", scene=row["scene"], preset="reference")
        if same is None:
            continue
        tenth = {c: BUDGETS["accurate"][c] / 10 for c in ERROR_COLUMNS}
        changes = _errors(row, same)
        values = {c: changes.get(c) for c in ERROR_COLUMNS}
        spread = dither(rows, row["scene"]) or {}
        floor = {c: spread.get(c) for c in ERROR_COLUMNS}
        ok = all(v is not None and v <= tenth[c] for c, v in values.items())
        loose = all(
            v is not None and v <= max(tenth[c], 2.0 * (floor[c] or 0.0)) for c, v in values.items()
        )
        out.append(
            {
                "scene": row["scene"],
                "values": values,
                "limits": tenth,
                "floor": floor,
                "ok": ok,
                "verdict": "yes" if ok else "within dither" if loose else "NO",
            }
        )
    return out


def twin_convergence(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The halved reference against the reference on each scene's open-loop twin (same
    start, same cycle), against a tenth of the accurate budgets: the issue's convergence
    criterion where no comparator decides a pulse. ``ok`` None when a run failed."""
    out = []
    for row in rows:
        if row["group"] != TWIN_GROUP or row["preset"] != "reference":
            continue
        half = next(
            (
                r
                for r in rows
                if r["group"] == TWIN_GROUP
                and r["scene"] == row["scene"]
                and r["preset"] == "reference/2"
            ),
            None,
        )
        tenth = {c: BUDGETS["accurate"][c] / 10 for c in ERROR_COLUMNS}
        entry: dict[str, Any] = {
            "scene": row["scene"],
            "variant": row.get("variant", ""),
            "limits": tenth,
            "reference": row,
            "halved": half,
            "values": dict.fromkeys(ERROR_COLUMNS),
            "ok": None,
        }
        if half is not None and not row.get("error") and not half.get("error"):
            changes = _errors(half, row)
            entry["values"] = {c: changes.get(c) for c in ERROR_COLUMNS}
            entry["ok"] = all(v is not None and v <= tenth[c] for c, v in entry["values"].items())
        out.append(entry)
    return out


# Outputs -----------------------------------------------------------------------------


STARTUP_COMMANDS: dict[str, tuple[str, ...]] = {
    "drive-sim --help": ("--help",),
    "drive-sim run --fidelity reduced --no-report": ("run", "--fidelity", "reduced", "--no-report"),
}
"""The commands whose whole-process time the bench measures (the default scene)."""

STARTUP_TARGETS_S = {
    "drive-sim --help": 0.3,
    "drive-sim run --fidelity reduced --no-report": 1.0,
}
"""Targets of those commands on an idle machine, the minimum wall time over the runs [s]."""

STARTUP_RUNS = 5
"""Runs of each start-up command [1]; the minimum is the figure (the least disturbed)."""

STARTUP_TIMEOUT_S = 120.0
"""Longest a start-up command may take before its row records it as hung [s]."""

_CLI = "import sys; from drive.cli import main; sys.argv[0] = 'drive-sim'; main()"
"""What the ``drive-sim`` console script runs."""


def startup_times(
    runs: int = STARTUP_RUNS, progress: Progress | None = None
) -> list[dict[str, Any]]:
    """Each of :data:`STARTUP_COMMANDS` run ``runs`` times as a whole process, one at a time,
    in an empty folder: its wall time and CPU time (user + system of the process and its
    children) [s], with the minimum, median and maximum, and whether the minimum meets
    :data:`STARTUP_TARGETS_S`. A command that fails or hangs gives a row with its ``error``
    (a measurement never stops the bench)."""
    out = []
    with tempfile.TemporaryDirectory(prefix="drive-sim-startup-") as here:
        for label, args in STARTUP_COMMANDS.items():
            walls, cpus, error = [], [], ""
            for _ in range(runs):
                before = resource.getrusage(resource.RUSAGE_CHILDREN)
                start = time.perf_counter()
                try:
                    done = subprocess.run(
                        [sys.executable, "-c", _CLI, *args],
                        capture_output=True,
                        text=True,
                        timeout=STARTUP_TIMEOUT_S,
                        check=False,
                        cwd=here,
                    )
                except subprocess.TimeoutExpired:
                    error = f"did not end within {STARTUP_TIMEOUT_S:g} s"
                    break
                walls.append(time.perf_counter() - start)
                after = resource.getrusage(resource.RUSAGE_CHILDREN)
                cpus.append((after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime))
                if done.returncode != 0:
                    error = f"exit {done.returncode}: {done.stderr.strip()[-200:]}"
                    break
            row: dict[str, Any] = {"command": label, "runs": len(walls), "error": error}
            row["target_s"] = STARTUP_TARGETS_S[label]
            if walls and not error:
                row.update(
                    wall_min_s=min(walls),
                    wall_median_s=statistics.median(walls),
                    wall_max_s=max(walls),
                    cpu_min_s=min(cpus),
                    met=min(walls) <= STARTUP_TARGETS_S[label],
                )
            else:
                row["met"] = False
            out.append(row)
            if progress is not None:
                shown = f"{row['wall_min_s']:.3f} s (min of {runs})" if not error else error
                progress(f"start-up: {label}: {shown}")
    return out


@dataclass
class BenchRun:
    """A finished bench: every run's row and what is scored from them."""

    rows: list[dict[str, Any]]
    rungs: list[dict[str, Any]]
    """Each (level, preset)'s worst error and speed (:func:`rungs`)."""
    targets: list[dict[str, Any]]
    """The targets table (:func:`targets`)."""
    convergence: list[dict[str, Any]]
    twin_convergence: list[dict[str, Any]]
    info: dict[str, str]
    """Where and when it ran (:func:`drive.provenance.machine`), and its wall time."""
    quick: bool
    jobs: int
    startup: list[dict[str, Any]] = field(default_factory=list)
    """Whole-process times of the start-up commands (:func:`startup_times`)."""


def run_bench(*, quick: bool, jobs: int, progress: Progress) -> BenchRun:
    """The whole bench: plan, characterise, run and score (its report:
    :func:`drive.report.bench.write`)."""
    scenes, cases = plan(quick)
    progress(f"bench: {len(cases)} runs on {len(scenes)} scenes, {jobs} at once")
    start = time.perf_counter()
    info = provenance.machine()  # the commit the runs are made of, taken before they start
    startup = startup_times(progress=progress)  # first, alone: nothing else on the cores
    calibration = calibrate(scenes, jobs, progress)
    # the skip and scaling cases' scenes too (another PWM frequency is another table), so no
    # timed run builds tables in its warm start; their cost is not reported
    extra = {f"{c.scene_label} {c.variant}": c.scene for c in cases if c.group != "grid"}
    calibrate(extra, jobs, lambda _: None)
    cases += twin_cases(scenes, progress, quick=quick)
    rows = execute(cases, jobs, progress)
    rows += parallel_probe(next(iter(scenes.values())), progress)
    for row in rows:
        if row["fidelity"] == "reduced" and row["group"] == "grid":
            row["calibration_s"] = calibration.get(row["scene"])
    fill_errors(rows)
    rung_list = rungs(rows)
    target_rows = targets(rows, rung_list)
    info["bench_wall_s"] = f"{time.perf_counter() - start:.0f}"
    return BenchRun(
        rows,
        rung_list,
        target_rows,
        convergence(rows),
        twin_convergence(rows),
        info,
        quick,
        jobs,
        startup,
    )
