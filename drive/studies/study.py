"""Many scenes at once: the runner of sweeps, Monte Carlo and what-ifs, with a result cache.

:func:`run_scenes` runs a list of scenes and returns one row of metrics per scene, in input
order. Points run in a local process pool sized to the machine (``jobs``), or on an existing
Dask cluster (``scheduler="tcp://HOST:PORT"``, the optional ``dask`` extra). Every point
that succeeds is cached on disk under a content hash of what it depends on
(:func:`drive.studies.cache.point_key`), so an interrupted study resumes where it stopped and a repeated one
costs nothing. Rows are deterministic: the same scene gives the same row, bit for bit,
from the pool, from Dask or from the cache (``wall_s`` and ``cached`` aside, which say how
it was obtained).

Sweeps and Monte Carlo over these rows are in :func:`sweep` and :func:`montecarlo` (the
specifications in :mod:`drive.studies.sweep`).
"""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import math
import os
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from drive import io as dio
from drive import provenance
from drive.dea import dynamics
from drive.engine import ngspice as engine
from drive.errors import DriveError, InputError, unknown_name_error
from drive.levels import ladder, tables
from drive.scene import paths as scenepath
from drive.scene.model import Scene
from drive.simulation import Simulation
from drive.studies import cache as study_cache
from drive.studies import pool as workers
from drive.studies import sweep as sweepspec
from drive.studies import tolerances as tol_mod
from drive.studies.row import CHANNEL_METRICS, ROW_COLUMNS

Progress = Callable[[str], None]
Runner = Callable[[Scene, float, float], dict[str, Any]]


POINT_TIME_BUDGET_S = 1800.0
"""Default wall-time budget of each ngspice run of a point [s] (as ``drive-sim run``)."""

DASK_CONNECT_TIMEOUT_S = 30.0
"""How long to try to reach a Dask scheduler before giving up [s]."""

PROGRESS_INTERVAL_S = 1.0
"""Least time between two progress lines [s] (the last point always gets one)."""


# study_cache.Cache keys ----------------------------------------------------------------------------


def resolve(scene: Scene, *, keep_preset: bool = False) -> Scene:
    """The scene with ``fidelity = "auto"`` resolved to the level and preset that will run
    (:func:`drive.levels.ladder.choose`); other scenes as they are."""
    choice = ladder.choose(scene, keep_preset=keep_preset)
    return dataclasses.replace(
        scene,
        fidelity=choice.fidelity,  # type: ignore[arg-type]
        preset=choice.preset,  # type: ignore[arg-type]
    )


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
        Wall-time budget of the point [s]: its reduced-model tables, warm start and every
        ngspice run (:func:`drive.engine.ngspice.time_budget`).

    Returns
    -------
    dict
        The row: :data:`drive.studies.row.METRICS`, ``wall_s`` [s] and ``cached`` (False).
    """
    start = time.perf_counter()
    try:
        with engine.time_budget(timeout_s):  # its tables and warm start included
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


def _local(
    todo: list[tuple[int, Scene]],
    jobs: int,
    runner: Runner,
    q: float,
    timeout_s: float,
    progress: Progress | None = None,
) -> Iterator[tuple[int, dict[str, Any]]]:
    if jobs == 1 or len(todo) == 1:  # in this process: no pool to start
        for i, sc in todo:
            yield i, runner(sc, q, timeout_s)
        return
    with workers.process_pool(min(jobs, len(todo))) as pool:
        if runner is run_point:
            _prebuild(pool, todo, progress)
        futures = {pool.submit(runner, sc, q, timeout_s): (i, sc) for i, sc in todo}
        for fut in cf.as_completed(futures):
            i, sc = futures[fut]
            try:
                row = fut.result()
            except Exception as err:  # noqa: BLE001 (a crashed worker takes one point down)
                row = empty_row(sc, f"worker failed: {type(err).__name__}: {err}")
            yield i, row


def _dask(
    todo: list[tuple[int, Scene]], scheduler: str, runner: Runner, q: float, timeout_s: float
) -> Iterator[tuple[int, dict[str, Any]]]:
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
    cache_dir: Path | None = study_cache.DEFAULT_CACHE,
    progress: Progress | None = None,
    quality_factor: float | None = None,
    timeout_s: float = POINT_TIME_BUDGET_S,
    keep_preset: bool = False,
    runner: Runner | None = None,
    label: str = "study",
) -> list[dict[str, Any]]:
    """Run many scenes; one row of metrics per scene, in input order.

    Each scene's ``fidelity = "auto"`` is resolved first (:func:`resolve`), then its cache
    key taken (:func:`drive.studies.cache.point_key`); points found in the cache are not run, the others run
    in a local process pool or on a Dask cluster and are cached as they finish (successful
    ones only; writes are atomic, so an interrupted study leaves no half entry and a rerun
    resumes with the points not yet cached). Identical scenes in the list run once.

    Parameters
    ----------
    scenes : sequence of Scene
        Validated scenes (:func:`drive.scene.model.from_dict`, :func:`drive.scene.paths.with_changes`).
    jobs : int, optional
        Local worker processes; default :func:`machine_jobs` (the cores). 1 runs the points
        in this process, one after another.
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
        :func:`run_point`. Must be picklable (a module-level function) for a pool or Dask.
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
        jobs = machine_jobs()
    if isinstance(jobs, bool) or not isinstance(jobs, int) or not 1 <= jobs <= 256:
        raise InputError("--jobs", jobs, "a whole number of processes in [1, 256]")
    if scheduler is not None:
        check_scheduler(scheduler)
    if not (math.isfinite(timeout_s) and 0.0 < timeout_s <= 86400.0):
        raise InputError("--time-budget", timeout_s, "must lie in (0, 86400] s")
    run = runner or run_point
    folder = (
        study_cache.default_cache_dir() if cache_dir is study_cache.DEFAULT_CACHE else cache_dir
    )
    cache = None if folder is None else study_cache.Cache(Path(folder))
    resolved = [resolve(sc, keep_preset=keep_preset) for sc in scenes]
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
            _dask(todo, scheduler, run, q, timeout_s)
            if scheduler
            else _local(todo, jobs, run, q, timeout_s, progress)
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


# Sweeps and Monte Carlo -----------------------------------------------------------------
PERCENTILES = (5, 25, 50, 75, 95)
"""Percentiles of the summary [%] (numpy's linear interpolation between order statistics)."""

SUMMARY_METRICS = (
    *CHANNEL_METRICS,
    "cell_energy_per_cycle_J",
    "cycles",
    "wall_s",
)
"""The numeric columns summarised and allowed in requirements (besides ``ch<id>_...``)."""

WILSON_Z = 1.959963984540054
"""z of a two-sided 95 % interval, for the Wilson interval of a yield [1]."""


def numeric_metrics(scene: Scene) -> list[str]:
    """The numeric columns a study of ``scene`` has: :data:`SUMMARY_METRICS` and, for the
    active channels after the first, ``ch<id>_<metric>``."""
    extra = [f"ch{ch.id}_{m}" for ch in scene.active_channels[1:] for m in CHANNEL_METRICS]
    return [*SUMMARY_METRICS, *extra]


def statistics(values: Sequence[float]) -> dict[str, float | int | None]:
    """Count, mean, standard deviation (n − 1), min, the :data:`PERCENTILES` and max of
    ``values`` (None for the figures of an empty list)."""
    data = np.asarray([float(v) for v in values], dtype=float)
    out: dict[str, float | int | None] = {"n": int(data.size)}
    if data.size == 0:
        out.update(dict.fromkeys(["mean", "std", "min", *(f"p{p}" for p in PERCENTILES), "max"]))
        return out
    out["mean"] = float(data.mean())
    out["std"] = float(data.std(ddof=1)) if data.size > 1 else 0.0
    out["min"] = float(data.min())
    for p in PERCENTILES:
        out[f"p{p}"] = float(np.percentile(data, p))
    out["max"] = float(data.max())
    return out


def wilson_interval(successes: int, n: int, z: float = WILSON_Z) -> tuple[float, float]:
    """Wilson score interval of a proportion (95 % by default) [1]."""
    if n <= 0:
        return 0.0, 1.0
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


@dataclasses.dataclass
class Yield:
    """How many points meet a requirement (or all of them)."""

    requirement: str
    met: int
    n: int

    @property
    def fraction(self) -> float:
        """The yield [1] (failed points count as not meeting it)."""
        return self.met / self.n if self.n else 0.0

    @property
    def interval(self) -> tuple[float, float]:
        """95 % Wilson interval of the yield [1]."""
        return wilson_interval(self.met, self.n)


@dataclasses.dataclass
class SweepStudy:
    """The inputs and rows of a sweep or a Monte Carlo, with its summary (its files:
    :func:`drive.report.study.write`)."""

    kind: str
    """``sweep`` or ``montecarlo``."""
    base: Scene
    input_paths: list[str]
    inputs: list[dict[str, Any]]
    """Each point's changed fields (path → value [SI])."""
    rows: list[dict[str, Any]]
    """Each point's row (:func:`run_scenes`)."""
    requirements: list[Any]
    """The :class:`drive.studies.sweep.Requirement` s of the yield."""
    settings: dict[str, Any]
    wall_s: float
    info: dict[str, str] = dataclasses.field(default_factory=dict)
    """Where it ran (commit, versions, CPU: :func:`drive.provenance.machine`)."""

    @property
    def cache_hits(self) -> int:
        """Points read from the cache."""
        return sum(1 for r in self.rows if r.get("cached"))

    @property
    def failed(self) -> list[int]:
        """Indices of the points with an error."""
        return [k for k, r in enumerate(self.rows) if r.get("error")]

    def table(self) -> list[dict[str, Any]]:
        """One dict per point: ``point`` (from 1), the inputs, then the row."""
        return [
            {"point": k, **inp, **row}
            for k, (inp, row) in enumerate(zip(self.inputs, self.rows, strict=True), 1)
        ]

    def metrics(self) -> list[str]:
        """The numeric columns summarised."""
        return numeric_metrics(self.base)

    def summary(self) -> dict[str, dict[str, float | int | None]]:
        """:func:`statistics` of every numeric column over the points without an error."""
        ok = [r for r in self.rows if not r.get("error")]
        return {
            m: statistics([r[m] for r in ok if isinstance(r.get(m), int | float)])
            for m in self.metrics()
        }

    def yields(self) -> list[Yield]:
        """Each requirement's yield, then all of them together (when more than one)."""
        n = len(self.rows)
        out = [Yield(req.text, sum(req.met(r) for r in self.rows), n) for req in self.requirements]
        if len(self.requirements) > 1:
            every = sum(all(req.met(r) for req in self.requirements) for r in self.rows)
            out.append(Yield("all of them", every, n))
        return out

    def columns(self) -> list[str]:
        """Columns of ``results.csv``."""
        extra = sorted({k for r in self.rows for k in r if k not in ROW_COLUMNS})
        return ["point", *self.input_paths, *ROW_COLUMNS, *extra]

    def results_csv(self) -> str:
        """``results.csv``: inputs and row of every point; numbers as Python writes them
        (shortest text that reads back to the same float), empty cells for none."""
        return dio.csv_text(self.table(), self.columns(), exact=True)


def with_level(scene: Scene, fidelity: str | None, preset: str | None) -> Scene:
    """The scene with its fidelity and preset replaced where given (validated)."""
    changes = {}
    if fidelity is not None:
        changes["fidelity"] = fidelity
    if preset is not None:
        changes["preset"] = preset
    return scenepath.with_changes(scene, changes) if changes else scene


def _requirements(base: Scene, require: Sequence[Any]) -> list[Any]:
    metrics = numeric_metrics(base)
    out = []
    for req in require:
        if isinstance(req, sweepspec.Requirement):
            if req.metric not in metrics:
                raise unknown_name_error("--require metric", req.metric, metrics)
            out.append(req)
        else:
            out.append(sweepspec.parse_requirement(str(req), metrics))
    return out


def _execution(jobs: int | None, scheduler: str | None, cache_dir: Any) -> dict[str, Any]:
    folder = (
        study_cache.default_cache_dir() if cache_dir is study_cache.DEFAULT_CACHE else cache_dir
    )
    return {
        "where": f"Dask scheduler {scheduler}"
        if scheduler
        else f"{jobs or machine_jobs()} local process(es)",
        "cache": "none" if folder is None else str(folder),
    }


def sweep(
    scene: Scene,
    params: Any,
    *,
    combine: str = "grid",
    fidelity: str | None = None,
    preset: str | None = None,
    require: Sequence[Any] = (),
    jobs: int | None = None,
    scheduler: str | None = None,
    cache_dir: Path | None = study_cache.DEFAULT_CACHE,
    progress: Progress | None = None,
    quality_factor: float | None = None,
    timeout_s: float = POINT_TIME_BUDGET_S,
) -> SweepStudy:
    """Run ``scene`` at every point of a sweep.

    Parameters
    ----------
    scene : Scene
        The base scene.
    params : mapping or SweepSpec
        Dotted path → values: a list, a range string (``"0.5n:2n:5"``, ``"1:100:3:log"``)
        or a range table (``{"start": ..., "stop": ..., "num": ..., "scale": "log"}``); or
        a :class:`drive.studies.sweep.SweepSpec`.
    combine : {"grid", "zip"}
        Cartesian product of the parameters, or their i-th values together.
    fidelity, preset : str, optional
        Set on the base scene before the sweep (as ``drive-sim run --fidelity/--preset``).
    require : sequence of str or Requirement
        Requirements for the yield, e.g. ``"charge_deficit_pp<=5"``.
    jobs, scheduler, cache_dir, progress, quality_factor, timeout_s
        As :func:`run_scenes`.

    Returns
    -------
    SweepStudy
        Inputs and rows per point; ``.summary()``, ``.yields()``, ``.write(folder)``.

    Raises
    ------
    InputError
        Before any point runs: an unknown parameter (the closest valid one named), an empty
        or malformed range, a value a scene refuses (the field, the value, the allowed range
        and the point), a bad requirement.
    """
    start = time.perf_counter()
    if scheduler is not None:
        check_scheduler(scheduler)
    base = with_level(scene, fidelity, preset)
    spec = (
        params
        if isinstance(params, sweepspec.SweepSpec)
        else sweepspec.build_spec(base, params, combine)
    )
    reqs = _requirements(base, require)
    points = spec.points()
    scenes = sweepspec.scenes_for(base, points)
    own = {"params": {p: list(v) for p, v in spec.params}, "combine": spec.combine}
    return _run_study(
        "sweep",
        base,
        list(spec.paths),
        points,
        scenes,
        reqs,
        own,
        start,
        jobs=jobs,
        scheduler=scheduler,
        cache_dir=cache_dir,
        progress=progress,
        quality_factor=quality_factor,
        timeout_s=timeout_s,
        keep_preset=preset is not None,
    )


def _run_study(
    kind: str,
    base: Scene,
    paths: list[str],
    points: list[dict[str, Any]],
    scenes: Sequence[Scene],
    reqs: list[Any],
    own_settings: dict[str, Any],
    start: float,
    *,
    jobs: int | None,
    scheduler: str | None,
    cache_dir: Path | None,
    progress: Progress | None,
    quality_factor: float | None,
    timeout_s: float,
    keep_preset: bool,
) -> SweepStudy:
    """Run a sweep's or a Monte Carlo's scenes and make its :class:`SweepStudy`: the machine
    taken before the points run, the settings the kind's own (``own_settings``) then those
    every study records; ``start`` the study's :func:`time.perf_counter` at its start."""

    info = provenance.machine("drive", "spice")
    rows = run_scenes(
        scenes,
        jobs=jobs,
        scheduler=scheduler,
        cache_dir=cache_dir,
        progress=progress,
        quality_factor=quality_factor,
        timeout_s=timeout_s,
        keep_preset=keep_preset,
        label=kind,
    )
    settings = {
        **own_settings,
        "fidelity": base.fidelity,
        "preset": base.preset,
        "quality_factor": quality_factor,
        **_execution(jobs, scheduler, cache_dir),
    }
    return SweepStudy(
        kind, base, paths, points, rows, reqs, settings, time.perf_counter() - start, info
    )


def montecarlo(
    scene: Scene,
    *,
    samples: int,
    seed: int,
    tolerances: Sequence[Any] | None = None,
    distribution: str = "truncnormal",
    fidelity: str | None = None,
    preset: str | None = None,
    require: Sequence[Any] = (),
    jobs: int | None = None,
    scheduler: str | None = None,
    cache_dir: Path | None = study_cache.DEFAULT_CACHE,
    progress: Progress | None = None,
    quality_factor: float | None = None,
    timeout_s: float = POINT_TIME_BUDGET_S,
) -> SweepStudy:
    """Run ``scene`` on ``samples`` boards drawn from the tolerances.

    Parameters
    ----------
    scene : Scene
        The base scene (relative tolerances scale its values).
    samples : int
        Number of samples [1].
    seed : int
        Seed of the draws: the same seed gives the same inputs and, the runs being
        deterministic, the same rows.
    tolerances : sequence of str or PartTolerance, optional
        Names of :data:`drive.studies.tolerances.TOLERANCES` (all by default) or
        :class:`drive.studies.tolerances.PartTolerance` objects.
    distribution : {"truncnormal", "uniform"}
        How datasheet limits are read (:mod:`drive.studies.tolerances`).
    fidelity, preset, require, jobs, scheduler, cache_dir, progress, quality_factor, timeout_s
        As :func:`sweep`.

    Returns
    -------
    SweepStudy
        Inputs (the drawn values) and rows per sample.
    """
    start = time.perf_counter()
    if scheduler is not None:
        check_scheduler(scheduler)
    base = with_level(scene, fidelity, preset)
    chosen = [
        t if isinstance(t, tol_mod.PartTolerance) else tol_mod.named([str(t)])[0]
        for t in (tolerances or tol_mod.TOLERANCES)
    ]
    reqs = _requirements(base, require)
    points = tol_mod.sample(base, chosen, samples, seed, distribution)
    scenes = sweepspec.scenes_for(base, points, "sample")
    own = {
        "samples": samples,
        "seed": seed,
        "distribution": distribution,
        "tolerances": {
            t.name: {
                "path": t.path,
                "limits": t.limits(base),
                "uniform": t.always_uniform or distribution == "uniform",
                "source": t.source,
            }
            for t in chosen
        },
    }
    return _run_study(
        "montecarlo",
        base,
        list(dict.fromkeys(t.path for t in chosen)),
        points,
        scenes,
        reqs,
        own,
        start,
        jobs=jobs,
        scheduler=scheduler,
        cache_dir=cache_dir,
        progress=progress,
        quality_factor=quality_factor,
        timeout_s=timeout_s,
        keep_preset=preset is not None,
    )
