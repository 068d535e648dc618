"""Many scenes at once: :func:`run_scenes`, the runner of sweeps, Monte Carlo, what-ifs and
the findings, with a result cache and progress lines.

:func:`run_scenes` runs a list of scenes and returns one row of metrics per scene, in input
order. Points run in a local process pool sized to the machine (``jobs``), or on an existing
Dask cluster (``scheduler="tcp://HOST:PORT"``, the optional ``dask`` extra): the back-ends
of :mod:`drive.studies.study_backends`. Every point that succeeds is cached on disk under a
content hash of what it depends on (:func:`drive.studies.cache.point_key`), so an
interrupted study resumes where it stopped and a repeated one costs nothing. Rows are
deterministic: the same scene gives the same row, bit for bit, from the pool, from Dask or
from the cache (``wall_s`` and ``cached`` aside, which say how it was obtained).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from drive.dea import dynamics
from drive.errors import InputError
from drive.scene.model import Scene
from drive.studies import cache as study_cache
from drive.studies import study_backends, study_point
from drive.studies.study_point import POINT_TIME_BUDGET_S, Runner

Progress = Callable[[str], None]

PROGRESS_INTERVAL_S = 1.0
"""Least time between two progress lines [s] (the last point always gets one)."""


# Progress ---------------------------------------------------------------------------------
class Meter:
    """Progress of a study as lines: points done of the total, cache hits, the rate of the
    points computed and the time left at that rate."""

    def __init__(
        self, total: int, cached: int, progress: Progress | None, label: str = "study"
    ) -> None:
        self.total = total
        self.cached = cached
        self.done = cached
        self.failed = 0
        self.label = label
        self.progress = progress
        self.start = time.perf_counter()
        self._last = -math.inf

    def line(self, now: float | None = None) -> str:
        """The progress line as it stands."""
        now = time.perf_counter() if now is None else now
        elapsed = max(now - self.start, 1e-9)
        computed = self.done - self.cached
        width = 20
        filled = round(width * self.done / self.total) if self.total else width
        bar = "#" * filled + "-" * (width - filled)
        parts = [f"{self.label} [{bar}] {self.done}/{self.total} points"]
        parts.append(f"{self.cached} from the cache")
        if self.failed:
            parts.append(f"{self.failed} failed")
        if computed:
            rate = computed / elapsed
            left = (self.total - self.done) / rate
            parts.append(f"{rate:.3g} points/s")
            parts.append(f"about {_duration(left)} left" if self.done < self.total else "done")
        elif self.done < self.total:
            parts.append("rate: first point running")
        parts.append(f"{_duration(elapsed)} so far")
        return ", ".join(parts)

    def step(self, row: dict[str, Any]) -> None:
        """One more point finished; a line when the interval has passed or at the end."""
        self.done += 1
        if row.get("error"):
            self.failed += 1
        now = time.perf_counter()
        if self.progress is not None and (
            now - self._last >= PROGRESS_INTERVAL_S or self.done == self.total
        ):
            self._last = now
            self.progress(self.line(now))


def _duration(seconds: float) -> str:
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.1f} min"
    return f"{seconds / 3600:.1f} h"


# The runner -------------------------------------------------------------------------------
def run_scenes(
    scenes: Sequence[Scene],
    *,
    jobs: int | None = None,
    scheduler: str | None = None,
    cache_dir: Path | None = study_cache.DEFAULT_CACHE,
    progress: Progress | None = None,
    quality_factor: float | None = None,
    timeout_s: float = POINT_TIME_BUDGET_S,
    keep_preset: bool = False,
    runner: Runner | None = None,
    label: str = "study",
) -> list[dict[str, Any]]:
    """Run many scenes; one row of metrics per scene, in input order.

    Each scene's ``fidelity = "auto"`` is resolved first
    (:func:`drive.studies.study_point.resolve`), then its cache key taken
    (:func:`drive.studies.cache.point_key`); points found in the cache are not run, the
    others run in a local process pool or on a Dask cluster
    (:mod:`drive.studies.study_backends`) and are cached as they finish (successful ones only;
    writes are atomic, so an interrupted study leaves no half entry and a rerun resumes with
    the points not yet cached). Identical scenes in the list run once.

    Parameters
    ----------
    scenes : sequence of Scene
        Validated scenes (:func:`drive.scene.model.from_dict`, :func:`drive.scene.paths.with_changes`).
    jobs : int, optional
        Local worker processes; default :func:`drive.studies.study_backends.machine_jobs` (the
        cores). 1 runs the points in this process, one after another.
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://HOST:PORT``); the points then run on
        its workers instead of the local pool (``pip install 'drive-sim[dask]'``). The
        workers need drive-sim and ngspice installed; the cache stays on this machine.
    cache_dir : Path or None
        Folder of the cache; default :func:`drive.studies.cache.default_cache_dir`. None: no cache (every point
        runs, nothing is stored).
    progress : callable, optional
        Receives progress lines: points done of the total, cache hits, rate, time left.
    quality_factor : float, optional
        Q of the TS-DEA's first mode for the stroke [1]; default
        :data:`drive.dea.dynamics.QUALITY_FACTOR`.
    timeout_s : float
        Wall-time budget of each ngspice run of a point [s]; a point over it has an error.
    keep_preset : bool
        ``fidelity = "auto"`` keeps the scene's preset (as ``drive-sim run --preset``).
    runner : callable, optional
        What runs one point, ``runner(scene, quality_factor, timeout_s) -> row``; default
        :func:`drive.studies.study_point.run_point`. Must be picklable (a module-level function)
        for a pool or Dask.
    label : str
        The first word of the progress lines.

    Returns
    -------
    list of dict
        One row per scene (:data:`drive.studies.row.ROW_COLUMNS`, and ``ch<id>_<metric>`` for the channels
        after the first of a multi-channel scene). The metrics are the same, bit for bit,
        whether a row was computed in the pool, on Dask or read from the cache.

    Raises
    ------
    InputError
        A bad ``jobs``, ``scheduler`` or ``quality_factor`` (before any point runs).
    DriveError
        The Dask scheduler cannot be reached or Dask is not installed.
    """
    q = dynamics.QUALITY_FACTOR if quality_factor is None else float(quality_factor)
    dynamics.check_quality_factor(q, "quality_factor")
    if jobs is None:
        jobs = study_backends.machine_jobs()
    if isinstance(jobs, bool) or not isinstance(jobs, int) or not 1 <= jobs <= 256:
        raise InputError("--jobs", jobs, "a whole number of processes in [1, 256]")
    if scheduler is not None:
        study_backends.check_scheduler(scheduler)
    if not (math.isfinite(timeout_s) and 0.0 < timeout_s <= 86400.0):
        raise InputError("--time-budget", timeout_s, "must lie in (0, 86400] s")
    run = runner or study_point.run_point
    folder = (
        study_cache.default_cache_dir() if cache_dir is study_cache.DEFAULT_CACHE else cache_dir
    )
    cache = None if folder is None else study_cache.Cache(Path(folder))
    resolved = [study_point.resolve(sc, keep_preset=keep_preset) for sc in scenes]
    keys = [study_cache.point_key(sc, q) for sc in resolved]
    rows: list[dict[str, Any] | None] = [None] * len(resolved)
    first_of: dict[str, int] = {}
    todo: list[tuple[int, Scene]] = []
    hits = 0
    for i, (sc, key) in enumerate(zip(resolved, keys, strict=True)):
        if key in first_of:
            continue
        first_of[key] = i
        found = cache.get(key) if cache is not None else None
        if found is not None:
            rows[i] = {**found, "cached": True}
            hits += 1
        else:
            todo.append((i, sc))
    meter = Meter(len(first_of), hits, progress, label)
    where = f"Dask at {scheduler}" if scheduler else f"{min(jobs, max(len(todo), 1))} process(es)"
    if progress is not None:
        dup = len(resolved) - len(first_of)
        same = f" ({dup} duplicate(s) run once)" if dup else ""
        progress(
            f"{label}: {len(first_of)} points{same}, {hits} from the cache, {len(todo)} to run "
            f"on {where}" + ("" if cache is None else f"; cache {cache.folder}")
        )
    if todo:
        done = (
            study_backends.run_dask(todo, scheduler, run, q, timeout_s)
            if scheduler
            else study_backends.run_local(todo, jobs, run, q, timeout_s, progress)
        )
        for i, row in done:
            row = {**row, "cached": False}
            rows[i] = row
            if cache is not None:
                cache.put(keys[i], row)
            meter.step(row)
    elif progress is not None and first_of:
        progress(meter.line())
    out = []
    for i, key in enumerate(keys):
        got = rows[i] if rows[i] is not None else rows[first_of[key]]
        assert got is not None
        out.append(dict(got))
    return out
