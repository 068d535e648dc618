"""``drive-sim bench``: run time against error for every fidelity level and preset.

This module runs it: the cases of :mod:`drive.studies.bench_plan`, with the reduced model's
tables made first (:func:`calibrate`), then the rows scored by :mod:`drive.studies.bench_score`
into a :class:`BenchRun`, the start-up times (:mod:`drive.studies.startup`) beside them.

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
import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from drive import parts, provenance
from drive.analysis.result import ChannelResult
from drive.circuit import deck as circuit
from drive.errors import DriveError
from drive.levels import tables
from drive.scene.model import Scene
from drive.simulation import Simulation
from drive.studies import pool as workers
from drive.studies.bench_plan import (
    CHANNELS_GROUP,
    ENSEMBLE,
    TWIN_GROUP,
    BenchCase,
    plan,
    steady,
    twin_cases,
)
from drive.studies.bench_score import (
    ERROR_COLUMNS,
    STRESS_COLUMNS,
    STRESS_LEVELS,
    convergence,
    fill_errors,
    rungs,
    targets,
    twin_convergence,
)
from drive.studies.startup import startup_times

Progress = Callable[[str], None]

RUN_TIMEOUT_S = 1800.0
"""Wall-time budget of each ngspice run of the bench [s]; a run over it is a failed row."""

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
    "energy_per_cycle_J",
    "primary_peak_A",
    "d1_reverse_peak_V",
    "q1_vds_peak_V",
    *ERROR_COLUMNS,
    "err_stroke_rel",
    "err_stroke_um",
    *STRESS_COLUMNS,
    "speedup_vs_accurate",
    "speedup_vs_naive",
    "per_channel",
    "error",
]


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
    if case.fidelity in STRESS_LEVELS:
        # the stress lines' nodes (saved vectors only: the solution is the same)
        sc = dataclasses.replace(sc, outputs=dataclasses.replace(sc.outputs, stress=True))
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
            sc,
            preset=preset,
            deck_options=options,
            timeout_s=RUN_TIMEOUT_S,
            nudge_V=nudge,
            multichannel=case.multichannel,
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
        energy_per_cycle_J=ch.energy_per_cycle_J,
        **stress_peaks(ch),
        error="",
    )
    if case.group == CHANNELS_GROUP:
        row["per_channel"] = json.dumps([channel_figures(c) for c in result.channels])
    return row


def channel_figures(ch: ChannelResult) -> dict[str, float | None]:
    """One channel's scored figures, as a bench row holds the first channel's (SI units but
    the deficit [pp] and the stroke [µm], as in results.csv)."""
    final = ch.final
    return {
        "channel": ch.channel_id,
        "v_c_peak_V": final.v_c_peak_V,
        "charge_deficit_pp": 100.0 * final.charge_deficit(ch.target_V),
        "stroke_um": None if ch.stroke_pp_m is None else ch.stroke_pp_m * 1e6,
        "reference_stroke_um": (
            None if ch.reference_stroke_pp_m is None else ch.reference_stroke_pp_m * 1e6
        ),
        "energy_per_cycle_J": ch.energy_per_cycle_J,
        **stress_peaks(ch),
    }


STRESS_PEAKS = {
    "primary_peak_A": parts.Q1_ID_PULSED,
    "d1_reverse_peak_V": parts.D1_VRRM,
    "q1_vds_peak_V": parts.Q1_VDS_MAX,
}
"""The stress peaks a bench row carries, by the rating whose stress line holds them."""


def stress_peaks(ch: ChannelResult) -> dict[str, float | None]:
    """Q1's peak current, D1's peak reverse voltage and Q1's peak drain voltage of the
    channel's last cycle, from its stress lines [A], [V]; None where the level has no such
    node (the table levels) or the scene asked for no stress."""
    found = {c.name: c.value for c in ch.stress}
    return {key: found.get(rating.name) for key, rating in STRESS_PEAKS.items()}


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
    case = BenchCase("skip", steady(base, 1), "device", "fast")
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
