"""Sweeps and Monte Carlo: :func:`sweep` and :func:`montecarlo` turn a base scene and what
varies into scenes, run them (:func:`drive.studies.study_run.run_scenes`) and return a
:class:`SweepStudy`: the inputs and rows of every point with their statistics (count, mean,
standard deviation, percentiles) and the yield of each requirement with its Wilson interval.

The specifications of what varies are in :mod:`drive.studies.sweep` and
:mod:`drive.studies.tolerances`; the files of a study are written by
:func:`drive.report.study.write`.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from drive import io as dio
from drive import provenance
from drive.errors import unknown_name_error
from drive.scene import paths as scenepath
from drive.scene.model import Scene
from drive.studies import cache as study_cache
from drive.studies import sweep as sweepspec
from drive.studies import tolerances as tol_mod
from drive.studies.row import CHANNEL_METRICS, ROW_COLUMNS
from drive.studies.study_backends import check_scheduler, machine_jobs
from drive.studies.study_point import POINT_TIME_BUDGET_S
from drive.studies.study_run import run_scenes

Progress = Callable[[str], None]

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
