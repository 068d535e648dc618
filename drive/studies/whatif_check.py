"""How far the what-if sweep's level is from the device models.

The spot check runs the points of :func:`_checked_points` (per policy the paper's design, the
optima and the smallest area) again with the device models at :data:`CHECK_FIDELITY`, and
:func:`check_row` sets the sweep's figures against them (the errors :data:`CHECK_ERRORS`).
:func:`benchmarked_error` gives the worst error the fidelity bench measured for the sweep's
level (``ladder.json``), which the report quotes beside the spot check.
"""

from __future__ import annotations

import json
from importlib import resources
from typing import Any

from drive.levels import ladder
from drive.studies import whatif_plan, whatif_rows

CHECK_FIDELITY = ("device", "accurate")
"""Level and preset of the spot check: the device models at the preset the reduced tables
are measured with."""

STROKE_FLOOR_OF_REFERENCE = 0.01
"""Stroke errors of the spot check are relative to the device run's stroke or to this
fraction of the reference drive's stroke, whichever is larger [1] (the bench's scoring)."""

CHECK_ERRORS = (
    "err_charge_deficit",
    "err_discharge_residual",
    "err_v_c_peak_rel",
    "err_stroke_floored",
    "err_cell_energy_rel",
)
"""The spot check's error columns (:func:`check_row`)."""


def check_row(
    point: whatif_plan.WhatifPoint, fast: dict[str, Any], device: dict[str, Any]
) -> dict[str, Any]:
    """The spot check of one point: the sweep level's figures against the device models'.

    Errors: charge deficit and discharge residual absolute [fraction of the target]; V_C
    peak relative; stroke relative to the device stroke or :data:`STROKE_FLOOR_OF_REFERENCE`
    of the reference drive's stroke, whichever is larger (the bench's scoring); the cell's
    energy per cycle relative (not benchmarked: the bench scores the first three only).
    """
    dev = whatif_rows.row_of(point, device)
    out: dict[str, Any] = {
        "policy": point.policy,
        "area_fraction": point.fraction,
        "capacitance_F": point.derived.capacitance_F,
        "fidelity": fast.get("fidelity"),
        "device_fidelity": dev.get("fidelity"),
        "device_preset": dev.get("preset"),
        "error": dev["error"] or fast.get("error") or "",
    }
    names = (
        "charge_deficit",
        "discharge_residual",
        "v_c_peak_V",
        "stroke_pp_m",
        "cell_energy_per_cycle_J",
    )
    for name in names:
        out[f"{name}_sweep"] = fast.get(name)
        out[f"{name}_device"] = dev.get(name)
    ok = not out["error"] and all(
        out[f"{n}_{w}"] is not None for n in names for w in ("sweep", "device")
    )
    if ok:
        floor = STROKE_FLOOR_OF_REFERENCE * (dev["reference_stroke_pp_m"] or 0.0)
        out["err_charge_deficit"] = abs(out["charge_deficit_sweep"] - out["charge_deficit_device"])
        out["err_discharge_residual"] = abs(
            out["discharge_residual_sweep"] - out["discharge_residual_device"]
        )
        out["err_v_c_peak_rel"] = abs(out["v_c_peak_V_sweep"] / out["v_c_peak_V_device"] - 1.0)
        out["err_stroke_floored"] = abs(out["stroke_pp_m_sweep"] - out["stroke_pp_m_device"]) / max(
            out["stroke_pp_m_device"], floor, 1e-30
        )
        out["err_cell_energy_rel"] = abs(
            out["cell_energy_per_cycle_J_sweep"] / out["cell_energy_per_cycle_J_device"] - 1.0
        )
    else:
        for k in CHECK_ERRORS:
            out[k] = None
    out["device_wall_s"] = dev.get("wall_s")
    return out


def _checked_points(
    spec: whatif_plan.Spec, points: list[whatif_plan.WhatifPoint], rows: list[dict[str, Any]]
) -> list[int]:
    """Indices of the points the spot check runs: per policy the paper's design, the
    optimum of stroke and of stroke × frequency, and the smallest area."""
    wanted: list[int] = []
    for policy in spec.policies:
        idx = [i for i, p in enumerate(points) if p.policy == policy]
        ran = [i for i in idx if not rows[i]["error"] and rows[i]["stroke_pp_m"] is not None]
        picks = [i for i in idx if points[i].fraction == 1.0]
        for metric in ("stroke_pp_m", "stroke_x_frequency_m_per_s"):
            if ran:
                picks.append(max(ran, key=lambda i: rows[i][metric]))
        picks.append(min(idx, key=lambda i: points[i].fraction))
        for i in picks:
            if i not in wanted:
                wanted.append(i)
    return wanted


# Benchmarked error ---------------------------------------------------------------------------
def benchmarked_error(fidelity: str, preset: str) -> dict[str, Any] | None:
    """The worst error of a level and preset over the bench scenes (``ladder.json``), with
    the bench's machine: charge deficit [pp], V_C peak [1] and stroke [1] (floored), or None
    when the level was not benchmarked."""
    wanted = "-" if fidelity == "reduced" else preset
    for rung in ladder.load_rungs():
        if rung.fidelity == fidelity and rung.preset == wanted:
            data = json.loads((resources.files("drive") / "data" / "ladder.json").read_text())
            return {
                "charge_deficit_pp": rung.errors.get("err_charge_deficit_pp"),
                "v_c_peak_rel": rung.errors.get("err_v_c_peak_rel"),
                "stroke_rel": rung.errors.get("err_stroke_floored"),
                "scenes": rung.scenes,
                "commit": data.get("machine", {}).get("commit", "?"),
            }
    return None
