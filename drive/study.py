"""Many scenes at once: the runner of sweeps, Monte Carlo and what-ifs, with a result cache.

:func:`run_scenes` runs a list of scenes and returns one row of metrics per scene, in input
order. Points run in a local process pool sized to the machine (``jobs``), or on an existing
Dask cluster (``scheduler="tcp://HOST:PORT"``, the optional ``dask`` extra). Every point
that succeeds is cached on disk under a content hash of what it depends on
(:func:`point_key`), so an interrupted study resumes where it stopped and a repeated one
costs nothing. Rows are deterministic: the same scene gives the same row, bit for bit,
from the pool, from Dask or from the cache (``wall_s`` and ``cached`` aside, which say how
it was obtained).

Sweeps and Monte Carlo over these rows are in :func:`sweep` and :func:`montecarlo` (the
specifications in :mod:`drive.sweepspec`).
"""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import functools
import hashlib
import json
import math
import os
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

from drive import __version__
from drive.errors import DriveError, InputError
from drive.scene import Scene

Progress = Callable[[str], None]
Runner = Callable[[Scene, float, float], dict[str, Any]]

CACHE_FORMAT = 1
"""Version of the cached rows' layout; part of every cache key [1]."""

POINT_TIME_BUDGET_S = 1800.0
"""Default wall-time budget of each ngspice run of a point [s] (as ``drive-sim run``)."""

PROGRESS_INTERVAL_S = 1.0
"""Least time between two progress lines [s] (the last point always gets one)."""

CHANNEL_METRICS = (
    "v_c_peak_V",
    "charge_deficit_pp",
    "discharge_residual_pp",
    "t95_s",
    "stroke_um",
    "reference_stroke_um",
    "stroke_ratio",
    "energy_per_cycle_J",
    "efficiency",
)
"""Figures of one channel in a row (the first active channel's under these names, the
others' as ``ch<id>_<name>``): V_C peak [V]; charge deficit 1 − V_C peak/target and
discharge residual min V_C/target of the last cycle, in percentage points of the target
[pp]; t95 [s]; stroke and the reference drive's stroke [µm]; their ratio [1]; the
flyback's input from the rail per cycle [J]; energy into the DEA over that [1]."""

METRICS = (
    "channel",
    *CHANNEL_METRICS,
    "cell_energy_per_cycle_J",
    "fidelity",
    "preset",
    "cycles",
    "steady_state",
    "recovered",
    "flags",
    "error",
)
"""The columns of a row that depend only on the scene (deterministic): the figures, the
cell's energy per cycle [J], the fidelity level and preset that ran (``--fidelity auto``
resolved), the cycles simulated, whether the last cycle was periodic, whether ngspice's
recovery ladder was needed, the guards' flags (check names, ``;``-separated) and the error
of a point that failed ("" otherwise; its figures are then None)."""

ROW_COLUMNS = (*METRICS, "wall_s", "cached")
"""Every column of a row: :data:`METRICS`, then the point's wall time when it was computed
[s] and whether this row came from the cache."""


# Cache keys ----------------------------------------------------------------------------
def default_cache_dir() -> Path:
    """Where points are cached by default: ``$DRIVE_SIM_STUDY_CACHE``, else
    ``$XDG_CACHE_HOME/drive-sim/study``, else ``~/.cache/drive-sim/study``."""
    explicit = os.environ.get("DRIVE_SIM_STUDY_CACHE")
    if explicit:
        return Path(explicit)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "drive-sim" / "study"


DEFAULT_CACHE: Any = object()
"""Marker of :func:`run_scenes`'s default ``cache_dir`` (:func:`default_cache_dir`)."""


def _tree_digest(root: Path, patterns: Sequence[str]) -> str:
    digest = hashlib.sha256()
    files = sorted({p for pattern in patterns for p in root.rglob(pattern) if p.is_file()})
    for path in files:
        if "__pycache__" in path.parts:
            continue
        digest.update(path.relative_to(root).as_posix().encode() + b"\0")
        digest.update(path.read_bytes() + b"\0")
    return digest.hexdigest()


@functools.lru_cache(maxsize=1)
def model_digest() -> str:
    """Hash of every file under ``spice/`` (the device models and the channel): a change of
    a model invalidates every cached point."""
    from drive.parts import SPICE_DIR

    return _tree_digest(SPICE_DIR, ["*"])


@functools.lru_cache(maxsize=1)
def code_digest() -> str:
    """Hash of the tool: its version and the content of the package's Python files and
    data (the ladder, the shipped reduced-model tables). A version number alone would not
    change when the code does; this does, for every change that could move a number."""
    package = Path(__file__).resolve().parent
    return hashlib.sha256(
        f"{__version__}\n{_tree_digest(package, ['*.py', '*.json', '*.toml'])}".encode()
    ).hexdigest()


def resolve(scene: Scene, *, keep_preset: bool = False) -> Scene:
    """The scene with ``fidelity = "auto"`` resolved to the level and preset that will run
    (:func:`drive.ladder.choose`); other scenes as they are."""
    from drive import ladder

    choice = ladder.choose(scene, keep_preset=keep_preset)
    return dataclasses.replace(
        scene,
        fidelity=choice.fidelity,  # type: ignore[arg-type]
        preset=choice.preset,  # type: ignore[arg-type]
    )


def point_key(scene: Scene, quality_factor: float) -> str:
    """The cache key of a point [hex]: a SHA-256 of the resolved scene (every field but its
    ``name`` and ``description``, which no figure depends on), the fidelity and preset that
    run, the stroke's quality factor, the cache format, the tool (:func:`code_digest`) and
    the device models (:func:`model_digest`).

    ``scene`` must be resolved already (:func:`resolve`)."""
    data = dataclasses.asdict(scene)
    data.pop("name", None)
    data.pop("description", None)
    text = json.dumps(
        {
            "format": CACHE_FORMAT,
            "scene": data,
            "quality_factor": quality_factor,
            "tool": code_digest(),
            "models": model_digest(),
        },
        sort_keys=True,
        allow_nan=True,
    )
    return hashlib.sha256(text.encode()).hexdigest()


class Cache:
    """Rows of finished points on disk, one JSON file per key, written atomically
    (:mod:`drive.io`); only points without an error are stored."""

    def __init__(self, folder: Path) -> None:
        self.folder = Path(folder)

    def path(self, key: str) -> Path:
        """The file of a key."""
        return self.folder / key[:2] / f"{key}.json"

    def get(self, key: str) -> dict[str, Any] | None:
        """The cached row of a key, or None (absent, unreadable or of another format)."""
        try:
            data = json.loads(self.path(key).read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return None
        if not isinstance(data, dict) or data.get("format") != CACHE_FORMAT:
            return None
        if data.get("key") != key or not isinstance(data.get("row"), dict):
            return None
        row: dict[str, Any] = data["row"]
        return row

    def put(self, key: str, row: dict[str, Any]) -> None:
        """Store a successful point's row (a row with an error is not stored)."""
        from drive import io as dio

        if row.get("error"):
            return
        stored = {k: v for k, v in row.items() if k != "cached"}
        text = json.dumps({"format": CACHE_FORMAT, "key": key, "row": stored}, allow_nan=False)
        dio.write_text_atomic(self.path(key), text + "\n")


# One point ----------------------------------------------------------------------------
def _finite(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _pp(fraction: float | None) -> float | None:
    return None if fraction is None else 100.0 * fraction


def _um(metres: float | None) -> float | None:
    return None if metres is None else metres * 1e6


def _channel_figures(ch: Any) -> dict[str, Any]:
    final = ch.final
    target = ch.target_V
    return {
        "v_c_peak_V": final.v_c_peak_V,
        "charge_deficit_pp": _pp(final.charge_deficit(target)),
        "discharge_residual_pp": _pp(final.discharge_residual(target)),
        "t95_s": final.t95_s,
        "stroke_um": _um(ch.stroke_pp_m),
        "reference_stroke_um": _um(ch.reference_stroke_pp_m),
        "stroke_ratio": ch.stroke_ratio,
        "energy_per_cycle_J": ch.energy_per_cycle_J,
        "efficiency": ch.efficiency,
    }


def empty_row(scene: Scene, error: str = "") -> dict[str, Any]:
    """A row with no figures (a point that failed, with its error)."""
    row: dict[str, Any] = dict.fromkeys(ROW_COLUMNS)
    first = scene.active_channels[0] if scene.active_channels else None
    row.update(
        channel=None if first is None else first.id,
        fidelity=scene.fidelity,
        preset="-" if scene.fidelity == "reduced" else scene.preset,
        flags="",
        error=error,
        cached=False,
    )
    return row


def run_point(
    scene: Scene,
    quality_factor: float,
    timeout_s: float = POINT_TIME_BUDGET_S,
) -> dict[str, Any]:
    """Run one scene and return its row (:data:`ROW_COLUMNS`); a failure is the row's
    ``error``, never an exception (Ctrl-C aside). Runs in a worker process or on a Dask
    worker.

    Parameters
    ----------
    scene : Scene
        A validated scene; ``fidelity = "auto"`` is resolved here if it was not already.
    quality_factor : float
        Q of the TS-DEA's first mode for the stroke [1].
    timeout_s : float
        Wall-time budget of each ngspice run of the point [s].

    Returns
    -------
    dict
        The row: :data:`METRICS`, ``wall_s`` [s] and ``cached`` (False).
    """
    from drive.pipeline import Simulation

    start = time.perf_counter()
    try:
        result = Simulation(scene, quality_factor=quality_factor, timeout_s=timeout_s).run()
    except DriveError as err:
        row = empty_row(scene, f"{type(err).__name__}: {err}")
        row["wall_s"] = time.perf_counter() - start
        return row
    except Exception as err:  # noqa: BLE001 (one point's crash is that point's row)
        row = empty_row(scene, f"internal error {type(err).__name__}: {err}")
        row["wall_s"] = time.perf_counter() - start
        return row
    ran = result.scene
    row = empty_row(ran)
    first, *others = result.channels
    row["channel"] = first.channel_id
    row.update(_channel_figures(first))
    for ch in others:
        row.update({f"ch{ch.channel_id}_{k}": v for k, v in _channel_figures(ch).items()})
    row.update(
        cell_energy_per_cycle_J=result.cell_energy_per_cycle_J,
        cycles=result.cycles_simulated,
        steady_state=bool(result.steady_state),
        recovered=bool(result.recovered),
        flags=";".join(f.check for f in result.flags),
        error="",
        wall_s=result.wall_s,
    )
    return {k: _finite(v) for k, v in row.items()}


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


# Executors --------------------------------------------------------------------------------
def machine_jobs() -> int:
    """Processes the local pool runs by default: the cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover (not Linux)
        return max(1, os.cpu_count() or 1)


def _warm_worker() -> None:
    from drive import bench

    bench._warm_worker()


def _local(
    todo: list[tuple[int, Scene]], jobs: int, runner: Runner, q: float, timeout_s: float
) -> Iterator[tuple[int, dict[str, Any]]]:
    if jobs == 1 or len(todo) == 1:  # in this process: no pool to start
        for i, sc in todo:
            yield i, runner(sc, q, timeout_s)
        return
    pool = cf.ProcessPoolExecutor(max_workers=min(jobs, len(todo)), initializer=_warm_worker)
    try:
        futures = {pool.submit(runner, sc, q, timeout_s): (i, sc) for i, sc in todo}
        for fut in cf.as_completed(futures):
            i, sc = futures[fut]
            try:
                row = fut.result()
            except Exception as err:  # noqa: BLE001 (a crashed worker takes one point down)
                row = empty_row(sc, f"worker failed: {type(err).__name__}: {err}")
            yield i, row
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _dask(
    todo: list[tuple[int, Scene]], scheduler: str, runner: Runner, q: float, timeout_s: float
) -> Iterator[tuple[int, dict[str, Any]]]:
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise DriveError(
            f"--scheduler {scheduler} needs Dask's distributed scheduler, which is not "
            "installed: pip install 'drive-sim[dask]'"
        ) from None
    try:
        client = Client(scheduler, set_as_default=False, timeout=30)
    except (OSError, TimeoutError) as err:
        raise DriveError(f"cannot reach the Dask scheduler at {scheduler}: {err}") from None
    try:
        futures = {}
        for i, sc in todo:
            fut = client.submit(runner, sc, q, timeout_s, pure=False, retries=0)
            futures[fut] = (i, sc)
        for fut in as_completed(list(futures)):
            i, sc = futures[fut]
            try:
                row = fut.result()
            except Exception as err:  # noqa: BLE001 (a lost worker takes one point down)
                row = empty_row(sc, f"dask worker failed: {type(err).__name__}: {err}")
            yield i, row
    finally:
        client.close()


def check_scheduler(scheduler: str) -> None:
    """Refuse a scheduler address that is not ``PROTOCOL://HOST:PORT`` (before any run)."""
    if "://" not in scheduler or not scheduler.split("://", 1)[1]:
        raise InputError(
            "--scheduler", scheduler, "a Dask scheduler address, e.g. tcp://10.0.0.5:8786"
        )


# The runner -------------------------------------------------------------------------------
def run_scenes(
    scenes: Sequence[Scene],
    *,
    jobs: int | None = None,
    scheduler: str | None = None,
    cache_dir: Path | None = DEFAULT_CACHE,
    progress: Progress | None = None,
    quality_factor: float | None = None,
    timeout_s: float = POINT_TIME_BUDGET_S,
    keep_preset: bool = False,
    runner: Runner | None = None,
    label: str = "study",
) -> list[dict[str, Any]]:
    """Run many scenes; one row of metrics per scene, in input order.

    Each scene's ``fidelity = "auto"`` is resolved first (:func:`resolve`), then its cache
    key taken (:func:`point_key`); points found in the cache are not run, the others run
    in a local process pool or on a Dask cluster and are cached as they finish (successful
    ones only; writes are atomic, so an interrupted study leaves no half entry and a rerun
    resumes with the points not yet cached). Identical scenes in the list run once.

    Parameters
    ----------
    scenes : sequence of Scene
        Validated scenes (:func:`drive.scene.from_dict`, :func:`drive.scenepath.with_changes`).
    jobs : int, optional
        Local worker processes; default :func:`machine_jobs` (the cores). 1 runs the points
        in this process, one after another.
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://HOST:PORT``); the points then run on
        its workers instead of the local pool (``pip install 'drive-sim[dask]'``). The
        workers need drive-sim and ngspice installed; the cache stays on this machine.
    cache_dir : Path or None
        Folder of the cache; default :func:`default_cache_dir`. None: no cache (every point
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
        :func:`run_point`. Must be picklable (a module-level function) for a pool or Dask.
    label : str
        The first word of the progress lines.

    Returns
    -------
    list of dict
        One row per scene (:data:`ROW_COLUMNS`, and ``ch<id>_<metric>`` for the channels
        after the first of a multi-channel scene). :data:`METRICS` are the same, bit for bit,
        whether a row was computed in the pool, on Dask or read from the cache.

    Raises
    ------
    InputError
        A bad ``jobs``, ``scheduler`` or ``quality_factor`` (before any point runs).
    DriveError
        The Dask scheduler cannot be reached or Dask is not installed.
    """
    from drive.dea import dynamics

    q = dynamics.QUALITY_FACTOR if quality_factor is None else float(quality_factor)
    dynamics.check_quality_factor(q, "quality_factor")
    if jobs is None:
        jobs = machine_jobs()
    if isinstance(jobs, bool) or not isinstance(jobs, int) or not 1 <= jobs <= 256:
        raise InputError("--jobs", jobs, "a whole number of processes in [1, 256]")
    if scheduler is not None:
        check_scheduler(scheduler)
    if not (math.isfinite(timeout_s) and 0.0 < timeout_s <= 86400.0):
        raise InputError("--time-budget", timeout_s, "must lie in (0, 86400] s")
    run = runner or run_point
    folder = default_cache_dir() if cache_dir is DEFAULT_CACHE else cache_dir
    cache = None if folder is None else Cache(Path(folder))
    resolved = [resolve(sc, keep_preset=keep_preset) for sc in scenes]
    keys = [point_key(sc, q) for sc in resolved]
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
            _dask(todo, scheduler, run, q, timeout_s)
            if scheduler
            else _local(todo, jobs, run, q, timeout_s)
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
