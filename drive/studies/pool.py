"""Worker processes for the studies (bench, stress, sweeps, Monte Carlo, what-if).

One pool for all of them, so that an interrupted study ends the same way everywhere:
Ctrl-C or SIGTERM reaches the main process only (workers ignore SIGINT, which a terminal
sends to the whole foreground group); the main process cancels the points not started and
sends each worker SIGTERM, on which the worker ends its ngspice runs, removes their
temporary folders and exits (:func:`drive.engine.ngspice.abort_all`). A worker still alive
:data:`STOP_GRACE_S` later is killed. The points already finished stay with the caller
(a study's cache holds them).
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import importlib
import os
import shutil
import signal
import tempfile
import threading
import time
from collections.abc import Callable, Generator, Iterator, Sequence
from pathlib import Path
from typing import Any, TypeVar

from drive.engine import ngspice as engine

T = TypeVar("T")
R = TypeVar("R")

STOP_GRACE_S = 3.0
"""How long stopped workers get to end their ngspice runs and exit [s]."""

WORKER_TERM_EXIT = 143
"""Exit status of a worker ended by SIGTERM (128 + 15, as a shell reports it)."""


def _on_term(signum: int, frame: Any) -> None:
    engine.abort_all()
    os._exit(WORKER_TERM_EXIT)


WARM_MODULES = ("drive.simulation", "drive.levels.reduced", "drive.levels.averaged")
"""What a worker imports before its first point (the simulation and the table-based levels;
the plots load only when a report is written)."""


def warm() -> None:
    """Import what a run needs once per worker process (about half a second), so no point
    pays it and the bench's times leave it out; and ask ngspice its version (once)."""
    for name in WARM_MODULES:
        importlib.import_module(name)
    engine.ngspice_version()


def _init(warm_up: Callable[[], None] | None, temp_root: str | None = None) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _on_term)
    signal.signal(signal.SIGHUP, _on_term)
    if temp_root is not None:  # the pool's own folder: the main process removes it whole
        tempfile.tempdir = temp_root
        os.environ["TMPDIR"] = temp_root
    if warm_up is not None:
        warm_up()


@contextlib.contextmanager
def process_pool(
    jobs: int, warm_up: Callable[[], None] | None = warm
) -> Iterator[cf.ProcessPoolExecutor]:
    """A process pool of ``jobs`` workers that :func:`stop` ends on any exception (Ctrl-C
    and SIGTERM included), and that is shut down normally otherwise.

    The workers' temporary folders (their ngspice runs) live in one folder of the pool's,
    which the main process removes whole at the end, and any ngspice still working in it
    after a worker had to be killed is ended: nothing is left behind however a worker
    ends."""
    root = tempfile.mkdtemp(prefix="drive-sim-pool-")
    pool = cf.ProcessPoolExecutor(max_workers=jobs, initializer=_init, initargs=(warm_up, root))
    try:
        try:
            yield pool
        except BaseException:
            stop(pool)
            raise
        pool.shutdown(wait=True)
    finally:
        _end_runs_under(Path(root))
        shutil.rmtree(root, ignore_errors=True)


def longest_first(
    fn: Callable[[T], R],
    items: Sequence[T],
    jobs: int,
    costs: Sequence[float],
    before: Callable[[cf.ProcessPoolExecutor], None] | None = None,
) -> Generator[tuple[int, R | None, Exception | None], None, None]:
    """Run ``fn`` on every item in a :func:`process_pool` of ``jobs`` workers, the costliest
    (by ``costs``; equal costs in the order given) first, and yield ``(index, result, None)``
    as each finishes, or ``(index, None, error)`` when its worker raised or died: a crashed
    worker takes its item down, never the study. ``before``, when given, is called with the
    pool before any item is submitted: work the items need done first, on the same
    workers."""
    order = sorted(range(len(items)), key=lambda i: -costs[i])
    with process_pool(jobs) as pool:
        if before is not None:
            before(pool)
        futures = {pool.submit(fn, items[i]): i for i in order}
        for fut in cf.as_completed(futures):
            i = futures[fut]
            try:
                result = fut.result()
            except Exception as err:  # noqa: BLE001 (reported to the caller, per item)
                yield i, None, err
            else:
                yield i, result, None


def _end_runs_under(root: Path) -> None:
    """Kill every process working in a folder under ``root`` (an ngspice whose worker was
    killed before it could end it: ngspice runs in a session of its own). Linux's /proc;
    elsewhere nothing is done."""
    proc = Path("/proc")
    if not proc.is_dir():
        return
    for entry in proc.iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cwd = os.readlink(entry / "cwd")
        except OSError:
            continue
        if cwd == str(root) or cwd.startswith(f"{root}/"):
            with contextlib.suppress(OSError):
                os.kill(int(entry.name), signal.SIGKILL)


def stop(pool: cf.ProcessPoolExecutor, grace_s: float | None = None) -> None:
    """Cancel what has not started, send every worker SIGTERM, and kill those still alive
    after ``grace_s`` (default :data:`STOP_GRACE_S`). A second Ctrl-C or SIGTERM meanwhile
    is ignored: the stop is already under way and takes at most ``grace_s`` and a
    moment."""
    grace_s = STOP_GRACE_S if grace_s is None else grace_s
    procs = list((getattr(pool, "_processes", None) or {}).values())
    main = _in_main_thread()
    previous = {}
    if main:
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
            previous[sig] = signal.signal(sig, signal.SIG_IGN)
    try:
        pool.shutdown(wait=False, cancel_futures=True)
        for p in procs:
            with contextlib.suppress(Exception):
                p.terminate()
        deadline = time.monotonic() + grace_s
        for p in procs:
            with contextlib.suppress(Exception):
                p.join(timeout=max(0.0, deadline - time.monotonic()))
        for p in procs:
            with contextlib.suppress(Exception):
                if p.is_alive():
                    p.kill()
                    p.join(timeout=1.0)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _in_main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()
