"""The what-if study's rows and the answer read from them.

:func:`row_of` makes a point's row from its run: the geometry's figures (capacitance,
electrode resistance, blocking force, natural frequency) and the run's (charge deficit,
discharge residual, stroke, energy per cycle), in SI units. :class:`WhatifStudy`, the
finished study, holds the rows and gives them per policy: the paper's design, the row that
maximises a metric, and the :class:`Optima` (the most stroke and the most stroke ×
frequency) that the report answers with.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from drive.studies import whatif_plan


@dataclass
class WhatifStudy:
    """A finished study: its points' rows, the spot check and how it ran."""

    spec: whatif_plan.Spec
    rows: list[dict[str, Any]]
    """One per point (:func:`row_of`), in plan order."""
    checks: list[dict[str, Any]]
    """The spot check: one row per point checked (:func:`drive.studies.whatif_check.check_row`)."""
    wall_s: float
    info: dict[str, str] = field(default_factory=dict)

    def of(self, policy: whatif_plan.Policy) -> list[dict[str, Any]]:
        """The rows of one policy, largest area first."""
        return [r for r in self.rows if r["policy"] == policy]

    def paper(self, policy: whatif_plan.Policy) -> dict[str, Any]:
        """The row of the paper's design (fraction 1) under ``policy``."""
        return next(r for r in self.of(policy) if r["area_fraction"] == 1.0)

    def optimum(self, policy: whatif_plan.Policy, metric: str) -> dict[str, Any] | None:
        """The row that maximises ``metric`` under ``policy`` (None if no point ran)."""
        good = [r for r in self.of(policy) if r.get(metric) is not None and not r.get("error")]
        return max(good, key=lambda r: r[metric]) if good else None

    def optima(self, policy: whatif_plan.Policy) -> Optima | None:
        """The answer's rows under ``policy``: the paper's design, the most stroke and the
        most stroke x frequency (None if no point ran or the paper's design has no stroke)."""
        paper = self.paper(policy)
        best = self.optimum(policy, "stroke_pp_m")
        speed = self.optimum(policy, "stroke_x_frequency_m_per_s")
        if best is None or speed is None or paper.get("stroke_pp_m") is None:
            return None
        return Optima(paper=paper, stroke=best, speed=speed)


@dataclass(frozen=True)
class Optima:
    """The rows that answer the study under one policy (:meth:`WhatifStudy.optima`)."""

    paper: dict[str, Any]
    """The paper's design (fraction 1)."""
    stroke: dict[str, Any]
    """The most stroke (it may be ``paper`` itself)."""
    speed: dict[str, Any]
    """The most stroke x frequency."""

    @property
    def force_lost(self) -> float:
        """The fraction of the paper's blocking force lost at the most stroke [1]."""
        return 1.0 - self.stroke["blocking_force_N"] / self.paper["blocking_force_N"]


# A point's row -------------------------------------------------------------------------------
def _si(value: Any, scale: float) -> Any:
    return None if value is None else value * scale


def row_of(point: whatif_plan.WhatifPoint, run: dict[str, Any]) -> dict[str, Any]:
    """A point's row, SI units (the unit ends each name; ``charge_deficit``,
    ``discharge_residual`` and ``stroke_ratio`` are fractions): its geometry's figures and
    its run's (``run`` is a row of :func:`drive.studies.study_point.run_point`, in pp and µm)."""
    d = point.derived
    sc = point.scene
    stroke = _si(run.get("stroke_um"), 1e-6)
    cell = run.get("cell_energy_per_cycle_J")
    f = sc.actuation_frequency_Hz
    return {
        "policy": point.policy,
        "area_fraction": point.fraction,
        "layer_count": point.geometry.layer_count,
        "active_width_m": point.geometry.active_width_m,
        "bonded_area_m2": d.bonded_area_m2,
        "total_area_m2": d.bonded_area_m2 * point.geometry.layer_count,
        "capacitance_F": d.capacitance_F,
        "electrode_resistance_ohm": d.electrode_resistance_ohm,
        "cutoff_frequency_Hz": d.cutoff_frequency_Hz,
        "natural_frequency_Hz": d.natural_frequency_Hz,
        "actuation_frequency_Hz": f,
        "blocking_force_N": d.blocking_force_N,
        "static_displacement_m": d.displacement_m,
        "moving_mass_kg": d.moving_mass_kg,
        "v_c_peak_V": run.get("v_c_peak_V"),
        "charge_deficit": _si(run.get("charge_deficit_pp"), 1e-2),
        "discharge_residual": _si(run.get("discharge_residual_pp"), 1e-2),
        "stroke_pp_m": stroke,
        "reference_stroke_pp_m": _si(run.get("reference_stroke_um"), 1e-6),
        "stroke_ratio": run.get("stroke_ratio"),
        "stroke_x_frequency_m_per_s": None if stroke is None else stroke * f,
        "cell_energy_per_cycle_J": cell,
        "flyback_energy_per_cycle_J": run.get("energy_per_cycle_J"),
        "stroke_per_cell_energy_m_per_J": None if stroke is None or not cell else stroke / cell,
        "fidelity": run.get("fidelity"),
        "preset": run.get("preset"),
        "steady_state": run.get("steady_state"),
        "flags": run.get("flags") or "",
        "error": run.get("error") or "",
        "wall_s": run.get("wall_s"),
        "cached": run.get("cached"),
    }
