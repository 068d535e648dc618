"""One point of a study: a scene run through the pipeline and made into a row of metrics
(:data:`drive.studies.row.ROW_COLUMNS`), a failure being the row's ``error``.

:func:`run_point` is what a worker process or a Dask worker runs for each point
(:mod:`drive.studies.study_backends`); :func:`resolve` gives the scene as it will run, which the
cache keys are taken of (:mod:`drive.studies.study_run`).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from typing import Any

from drive.engine import ngspice as engine
from drive.errors import DriveError
from drive.levels import ladder
from drive.scene.model import Scene
from drive.simulation import Simulation
from drive.studies.row import ROW_COLUMNS

Runner = Callable[[Scene, float, float], dict[str, Any]]
"""What runs one point: ``runner(scene, quality_factor, timeout_s) -> row`` (:func:`run_point`
or a stand-in); a module-level function, so a pool or Dask can pickle it."""

POINT_TIME_BUDGET_S = 1800.0
"""Default wall-time budget of each ngspice run of a point [s] (as ``drive-sim run``)."""


def resolve(scene: Scene, *, keep_preset: bool = False) -> Scene:
    """The scene with ``fidelity = "auto"`` resolved to the level and preset that will run
    (:func:`drive.levels.ladder.choose`); other scenes as they are."""
    choice = ladder.choose(scene, keep_preset=keep_preset)
    return dataclasses.replace(
        scene,
        fidelity=choice.fidelity,  # type: ignore[arg-type]
        preset=choice.preset,  # type: ignore[arg-type]
    )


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
