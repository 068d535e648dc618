"""``drive-sim stress``: the whole envelope a user may ask for, a verdict at every point.

What runs (:func:`stress_plan.plan`; ``--quick`` runs a small grid that takes every verdict path):

* **sweeps**: each axis of :data:`stress_plan.AXES` alone, around the baseline (the paper's
  demonstration, channel 1), over the issue's range: DEA capacitance 0.1-20 nF, electrode
  resistance 1 kΩ-10 MΩ, parallel leakage none to 10 MΩ, cell EMF 2.8-4.3 V and internal
  resistance 0.1-20 Ω, PWM 20 kHz-1 MHz, on-time 0.1 µs up to past the transformer's
  saturation, actuation 1 Hz-1 kHz;
* **maps**: pairs of axes on a coarser grid (:data:`stress_plan.MAPS`), one heat map each;
* **saturation**: long on-times with the gate driven from a full cell and Q1 at its low
  threshold corner, where the transformer does saturate (at a 3.3 V gate Q1 holds the
  primary near 0.37 A whatever the on-time);
* **fidelity**: every fidelity level and preset on a few corners (:data:`stress_plan.CORNERS`), each
  compared with the device models at ``reference`` on the same corner.

How each point runs: from rest, for a fixed number of cycles (:func:`stress_plan.cycles_for`), so no
point needs the reduced model's tables (35 s of ngspice for each new set of parts, drive
and cell) except those of the ``averaged`` and ``reduced`` levels, which are built before
the points run (:func:`build_tables`). Device-level points ask for the part stress and the
energy audit (one active channel): the physics checks are the audit's energy balance and
charge conservation within 2 % (:data:`drive.analysis.guards.ENERGY_TOLERANCE`,
:data:`drive.analysis.guards.CHARGE_TOLERANCE`) and the guards of :mod:`drive.analysis.guards`
(energy gained above drawn, negative DEA charge, ringing, NaN). The other levels have the
guards only (no device branches to audit).

Verdicts (:func:`stress_verdict.verdict`): ``ok``; ``recovered`` (ngspice's recovery ladder
was needed, or the physics checks failed at the point's preset and passed on a retry at
``reference``: :func:`stress_point.retry_estimate_s`); ``out-of-rating`` (a trustworthy
answer whose parts exceed their ratings, named); ``refused`` (outside what the models are
valid for: a scene the driver cannot produce, or a limit of :mod:`drive.analysis.validity`,
before or after the run); ``failed`` (ngspice's own message, the time budget, or the physics
checks that did not pass).

Where each part lives: :mod:`drive.studies.stress_plan` makes the points;
:mod:`drive.studies.stress_point` runs one point into its row of results.csv;
:mod:`drive.studies.stress_verdict` holds the physics checks and the verdict rules, those of
one point and those across the fidelity block's corners. This module runs a whole grid:
it builds the reduced model's tables, runs the points in worker processes (the longest
first, telling the time left), settles the corners, and returns the :class:`StressStudy`
that :mod:`drive.report.stress` writes.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from drive import provenance
from drive.analysis import validity
from drive.circuit import deck as circuit
from drive.engine import ngspice as engine
from drive.errors import InputError
from drive.levels import ladder, tables
from drive.studies import pool as workers
from drive.studies import stress_plan, stress_point, stress_verdict

Progress = Callable[[str], None]


# Tables and workers --------------------------------------------------------------------------
def _characterise(point: stress_plan.StressPoint) -> tuple[float, bool]:
    """The reduced model's tables of a point's scene (worker process): cost [s], cached."""
    sc = stress_plan.scene_for(point)
    made = [tables.characterise(sc, ch) for ch in sc.active_channels]
    return sum(c.cost_s for c in made), all(c.cached for c in made)


def build_tables(
    points: list[stress_plan.StressPoint], jobs: int, progress: Progress
) -> dict[str, Any]:
    """Build the reduced model's tables of every ``averaged`` and ``reduced`` point before
    the points run (two workers building the same tables at once would both pay for them).
    Returns the count built, read from the cache, failed, and the ngspice time of those
    built [s]."""
    wanted: dict[str, stress_plan.StressPoint] = {}
    for p in points:
        if p.fidelity not in ("averaged", "reduced"):
            continue
        try:
            sc = stress_plan.scene_for(p)
        except InputError:
            continue
        if validity.before_run(sc):
            continue
        wanted.setdefault(tables.cache_name(sc, sc.active_channels[0]), p)
    out: dict[str, Any] = {"built": 0, "cached": 0, "failed": 0, "cost_s": 0.0}
    if not wanted:
        return out
    progress(f"stress: reduced-model tables for {len(wanted)} sets of parts and drive")
    with workers.process_pool(jobs) as pool:
        futures = {pool.submit(_characterise, p): p for p in wanted.values()}
        for fut in cf.as_completed(futures):
            p = futures[fut]
            try:
                cost, cached = fut.result()
            except Exception as err:  # noqa: BLE001 (its points then fail with the reason)
                out["failed"] += 1
                progress(f"  tables for {p.label}: failed ({stress_point._first_line(str(err))})")
                continue
            out["cached" if cached else "built"] += 1
            if not cached:
                out["cost_s"] += cost
            how = "from the cache" if cached else f"built in {cost:.1f} s"
            progress(f"  tables for {p.label}: {how}")
    return out


SECONDS_PER_HOLD_SLOT = 0.8e-3
"""Wall time per PWM slot of a long charge window at device models, ``accurate`` [s]:
measured 0.82 ms at 1 Hz (4.09 M points for 125 k slots) and 0.96 ms at 3 Hz."""


def cost_guess_s(point: stress_plan.StressPoint) -> float:
    """A rough wall time of a point, to run the longest first and to tell the time left [s].

    Fitted by eye to device-level runs at ``accurate`` from rest (8-10 s for the baseline's
    one cycle, 41 s at 20 nF, 79 s at 1 MHz): the cost follows the pulses fired and the PWM
    rate far more than the simulated time; below about 10 Hz the PWM slots of the long
    holds take over, at :data:`SECONDS_PER_HOLD_SLOT` each (1 Hz: 102 s, 3 Hz: 40 s)."""
    try:
        sc = stress_plan.scene_for(point)
    except InputError:
        return 0.0
    if validity.before_run(sc) or ladder.outside_inputs(sc):
        return 0.0
    if stress_point.over_budget(sc, point.budget_s):
        return 0.0
    ch = sc.active_channels[0]
    simulated = circuit.stop_time(sc, sc.duration.cycles)
    base = 10.0 * max(0.1, simulated / stress_plan.MIN_SIMULATED_S) ** 0.2
    base *= (ch.charge.pwm_frequency_Hz / 250e3) ** 1.2
    base *= max(0.2, sc.load.capacitance_F / 1.69e-9) ** 0.5
    slots = sc.charge_window_s(ch) * ch.charge.pwm_frequency_Hz * sc.duration.cycles
    base = max(base, slots * SECONDS_PER_HOLD_SLOT)
    factor = {"reference": stress_point.REFERENCE_COST_FACTOR, "fast": 0.5}.get(sc.preset, 1.0)
    level = {"device": 1.0, "switch": 0.8, "averaged": 0.02, "reduced": 0.01}[sc.fidelity]
    return min(base * factor * level, point.budget_s) + 0.3


def execute(
    points: list[stress_plan.StressPoint], jobs: int, progress: Progress
) -> list[dict[str, Any]]:
    """Run the points, ``jobs`` worker processes at once, the longest first; rows in stress_plan.plan
    order. A worker that dies takes its point down as ``failed`` with the reason."""
    guesses = [cost_guess_s(p) for p in points]
    rows: list[dict[str, Any] | None] = [None] * len(points)
    left_guess = sum(guesses)
    done_guess = done_wall = 0.0
    start = time.perf_counter()
    with contextlib.closing(
        workers.longest_first(stress_point.run_point, points, jobs, guesses)
    ) as done:
        for n, (i, row, err) in enumerate(done, 1):
            p = points[i]
            if row is None:  # a crashed worker: that point's verdict
                row = {
                    "point": p.label,
                    "groups": "; ".join(p.groups),
                    "fidelity": p.fidelity,
                    "preset": p.preset,
                    **stress_point.inputs_of(p),
                    "verdict": "failed",
                    "reason": f"the worker process died: {type(err).__name__}: {err}",
                    "message": repr(err),
                }
            rows[i] = row
            elapsed = time.perf_counter() - start
            done_guess += guesses[i]
            left_guess -= guesses[i]
            done_wall += float(row.get("wall_s") or 0.0)
            rate = n / elapsed * 60.0 if elapsed > 0 else 0.0
            # the guesses scaled by how far off they were on the points done
            scale = done_wall / done_guess if done_guess > 0 else 1.0
            left = max(0.0, left_guess) * scale / jobs
            wall = row.get("wall_s")
            took = f" in {wall:.1f} s" if isinstance(wall, float) else ""
            reason = (
                f": {stress_point._first_line(str(row.get('reason') or ''))[:140]}"
                if row.get("reason")
                else ""
            )
            progress(
                f"[{n}/{len(points)}, {rate:.1f} points/min, {elapsed / 60:.1f} min, about "
                f"{left / 60:.0f} min left] {p.label} {p.fidelity}/{p.preset}: "
                f"{row['verdict']}{took}{reason}"
            )
    return [r for r in rows if r is not None]


@dataclass
class StressStudy:
    """A finished grid: its rows and how it ran."""

    rows: list[dict[str, Any]]
    quick: bool
    jobs: int
    wall_s: float
    tables: dict[str, Any] = field(default_factory=dict)
    info: dict[str, str] = field(default_factory=dict)

    @property
    def counts(self) -> dict[str, int]:
        """Points per verdict, every verdict listed."""
        c = Counter(r["verdict"] for r in self.rows)
        return {v: c.get(v, 0) for v in stress_verdict.VERDICTS}


def run_study(*, quick: bool, jobs: int, progress: Progress) -> StressStudy:
    """The whole study: stress_plan.plan, tables, points and comparison (its report:
    :func:`drive.report.stress.write`)."""
    engine.ngspice_version()  # a missing ngspice fails here, not at every point
    points = stress_plan.plan(quick)
    progress(f"stress: {len(points)} points, {jobs} at once{' (quick grid)' if quick else ''}")
    start = time.perf_counter()
    tables = build_tables(points, jobs, progress)
    rows = execute(points, jobs, progress)
    stress_verdict.resolve_corners(rows)
    info = provenance.machine("drive", "spice")  # uncommitted changes count there only
    return StressStudy(rows, quick, jobs, time.perf_counter() - start, tables, info)
