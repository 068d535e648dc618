"""Where the points of a study run: a local process pool (:func:`run_local`, or this process
alone with one job; the reduced-model tables several points share built first, so no two
workers build the same set) or an existing Dask cluster (:func:`run_dask`, the optional
``dask`` extra). Both yield ``(index, row)`` as each point finishes; a worker that crashes
or is lost takes its point down as a row with an error, never the study. Also here: the
pool's default size (:func:`machine_jobs`) and the check of a scheduler's address
(:func:`check_scheduler`).
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import functools
import os
import time
from collections.abc import Callable, Iterator, Sequence
from typing import Any, cast

from drive.errors import DriveError, InputError
from drive.levels import tables
from drive.scene.model import Scene
from drive.studies import pool as workers
from drive.studies import study_point
from drive.studies.study_point import Runner

Progress = Callable[[str], None]

DASK_CONNECT_TIMEOUT_S = 30.0
"""How long to try to reach a Dask scheduler before giving up [s]."""


def machine_jobs() -> int:
    """Processes the local pool runs by default: the cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover (not Linux)
        return max(1, os.cpu_count() or 1)


def _uses_tables(scene: Scene) -> bool:
    """True when a run of the scene reads the reduced model's tables: at the reduced and
    averaged levels, and for the warm start of a steady-state run at the others."""
    if scene.fidelity in ("reduced", "averaged"):
        return True
    return scene.duration.mode == "steady_state" and scene.duration.warm_start


def shared_tables(scenes: Sequence[Scene]) -> list[tuple[Scene, Any]]:
    """The reduced-model tables (one per set of parts, drive, cell and load) that more than
    one of ``scenes`` needs and that are not on disk yet: (a scene, its channel) per set."""
    users: dict[str, list[tuple[Scene, Any]]] = {}
    for sc in scenes:
        if not _uses_tables(sc):
            continue
        for ch in sc.active_channels:
            try:
                name = tables.cache_name(sc, ch)
            except Exception:  # noqa: BLE001, S112 (the point itself will say what is wrong)
                continue
            users.setdefault(name, []).append((sc, ch))
    return [
        found[0]
        for name, found in users.items()
        if len(found) > 1
        and not (tables.cache_dir() / name).exists()
        and not (tables.SHIPPED_DIR / name).exists()
    ]


def _characterise(scene: Scene, channel: Any) -> float:
    """Build one set of tables (in a worker process); its ngspice time [s]."""
    return tables.characterise(scene, channel).cost_s


def _prebuild(
    pool: cf.ProcessPoolExecutor, todo: list[tuple[int, Scene]], progress: Progress | None
) -> None:
    """Build the tables that several points share before the points run, so that two
    workers never build the same set at once (each would pay for it)."""
    wanted = shared_tables([sc for _, sc in todo])
    if not wanted:
        return
    if progress is not None:
        progress(
            f"reduced-model tables: {len(wanted)} set(s) shared by several points, built "
            "first (about 35 s of ngspice each, then cached)"
        )
    start = time.perf_counter()
    futures = [pool.submit(_characterise, sc, ch) for sc, ch in wanted]
    failed = 0
    for fut in cf.as_completed(futures):
        try:
            fut.result()
        except Exception:  # noqa: BLE001 (the points that need the set report the error)
            failed += 1
    if progress is not None:
        how = f", {failed} failed (their points will say why)" if failed else ""
        progress(f"  tables built in {time.perf_counter() - start:.1f} s{how}")


def _run_one(runner: Runner, q: float, timeout_s: float, scene: Scene) -> dict[str, Any]:
    """``runner`` on one scene (in a worker process): the one-argument call of the pool."""
    return runner(scene, q, timeout_s)


def run_local(
    todo: list[tuple[int, Scene]],
    jobs: int,
    runner: Runner,
    q: float,
    timeout_s: float,
    progress: Progress | None = None,
) -> Iterator[tuple[int, dict[str, Any]]]:
    """Run ``todo`` ((index, scene) pairs) in a :func:`drive.studies.pool.longest_first` pool
    of up to ``jobs`` workers, in the order given (no cost guesses), and yield ``(index, row)``
    as each finishes; with one job or one point, in this process, one after another. Before
    :func:`drive.studies.study_point.run_point`'s points, the tables several of them share
    are built on the same workers (:func:`shared_tables`)."""
    if jobs == 1 or len(todo) == 1:  # in this process: no pool to start
        for i, sc in todo:
            yield i, runner(sc, q, timeout_s)
        return
    prebuild = (
        functools.partial(_prebuild, todo=todo, progress=progress)
        if runner is study_point.run_point
        else None
    )
    task = functools.partial(_run_one, runner, q, timeout_s)
    scenes = [sc for _, sc in todo]
    costs = [0.0] * len(todo)  # all equal: submitted in the order given
    runs = workers.longest_first(task, scenes, min(jobs, len(todo)), costs, before=prebuild)
    with contextlib.closing(runs) as done:
        for k, row, err in done:
            i, sc = todo[k]
            if err is not None:  # a crashed worker takes one point down
                row = study_point.empty_row(sc, f"worker failed: {type(err).__name__}: {err}")
            yield i, cast("dict[str, Any]", row)


def run_dask(
    todo: list[tuple[int, Scene]], scheduler: str, runner: Runner, q: float, timeout_s: float
) -> Iterator[tuple[int, dict[str, Any]]]:
    """Run ``todo`` ((index, scene) pairs) on the Dask cluster at ``scheduler`` and yield
    ``(index, row)`` as each finishes. Raises :class:`drive.errors.DriveError` when Dask is
    not installed or the scheduler cannot be reached."""
    try:
        # heavy: optional, the dask extra
        from distributed import Client, as_completed
    except ImportError:
        raise DriveError(
            f"--scheduler {scheduler} needs Dask's distributed scheduler, which is not "
            "installed: pip install 'drive-sim[dask]'"
        ) from None
    try:
        client = Client(scheduler, set_as_default=False, timeout=DASK_CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError) as err:
        raise DriveError(f"cannot reach the Dask scheduler at {scheduler}: {err}") from None
    try:
        futures = {}
        for i, sc in todo:
            fut = client.submit(runner, sc, q, timeout_s, pure=False, retries=0)
            futures[fut] = (i, sc)
        for fut in as_completed(list(futures), loop=client.loop):
            i, sc = futures[fut]
            try:
                row = fut.result()
            except Exception as err:  # noqa: BLE001 (a lost worker takes one point down)
                row = study_point.empty_row(sc, f"dask worker failed: {type(err).__name__}: {err}")
            yield i, row
    finally:
        client.close()


def check_scheduler(scheduler: str) -> None:
    """Refuse a scheduler address that is not ``PROTOCOL://HOST:PORT`` (before any run)."""
    if "://" not in scheduler or not scheduler.split("://", 1)[1]:
        raise InputError(
            "--scheduler", scheduler, "a Dask scheduler address, e.g. tcp://10.0.0.5:8786"
        )
