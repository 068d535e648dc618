"""What a run gives: its ngspice attempts, each channel's cycle metrics, stroke, stress and
books (:class:`ChannelResult`) and the run as a whole (:class:`Result`), the same at every
fidelity level."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from drive.analysis.metrics import Audit, CycleMetrics, StressCheck, Waveforms
from drive.dea import dynamics
from drive.engine import ngspice as engine
from drive.engine import recovery
from drive.provenance import __version__
from drive.scene.model import Scene


@dataclass(frozen=True)
class Flag:
    """One failed sanity check."""

    check: str
    message: str

    def as_dict(self) -> dict[str, str]:
        return {"check": self.check, "message": self.message}


@dataclass(frozen=True)
class Verdict:
    """The answer of one channel."""

    answer: str
    """``yes``, ``yes, out of rating``, ``partly`` or ``no``."""
    sentence: str
    """One sentence: the answer, what limits it, the change that would lift it."""
    limited_by: list[str] = field(default_factory=list)
    """Words of :data:`drive.analysis.verdict.LIMITS`; empty when the swing is full within every rating."""
    conditions: list[str] = field(default_factory=list)
    """What the answer depends on, each a sentence."""

    def as_dict(self) -> dict[str, Any]:
        """JSON form."""
        return {
            "answer": self.answer,
            "verdict": self.sentence,
            "limited_by": list(self.limited_by),
            "conditions": list(self.conditions),
        }

    def lines(self) -> list[str]:
        """Text lines: the sentence, then each condition."""
        return [self.sentence, *(f"  condition: {c}" for c in self.conditions)]


@dataclass(frozen=True)
class Attempt:
    """One ngspice run of a scene."""

    cycles: int
    stats: engine.RunStats
    max_change: float | None
    preset: str = ""
    warm_up: bool = False
    """True for the cheap run whose end state starts the others."""
    fidelity: str = "device"
    recovery: recovery.Recovered | None = None
    """How ngspice got its answer (None for runs not in ngspice): the tries of the
    recovery ladder when the deck as built did not converge."""
    start: str = ""
    """Where a reduced-model run began (``"rest"``, ``"floor"``: the discharge floor of the
    target, ``"given"``: a state passed in, ``"rest after floor"``: the floor guess failed
    its first cycle, whose time and steps are counted here but not its cycle); empty for
    ngspice runs, whose start the warm-up attempts say (the reduced warm-up of an ngspice
    run is a run from rest)."""

    @property
    def recovered(self) -> bool:
        """True when the deck as built failed and a rung of the recovery ladder worked."""
        return self.recovery is not None and self.recovery.recovered


@dataclass
class ChannelResult:
    """Everything drive-sim reports for one channel."""

    channel_id: int
    cycles: list[CycleMetrics]
    target_V: float
    stroke_pp_m: float | None = None
    reference_stroke_pp_m: float | None = None
    stress: list[StressCheck] = field(default_factory=list)
    audit: Audit | None = None
    warm: bool = False
    """True when the run started from a warm state, not from rest."""
    verdict: Verdict | None = None
    """The answer in words (:func:`drive.analysis.verdict.judge`; set by
    :class:`drive.simulation.Simulation`)."""

    @property
    def final(self) -> CycleMetrics:
        """The last simulated cycle (the steady-state one when steady)."""
        return self.cycles[-1]

    @property
    def steady_cycles(self) -> list[CycleMetrics]:
        """The cycles energy figures are averaged over: the last two, once a start-up
        cycle from rest is left out (the last one alone for shorter runs)."""
        enough = 2 if self.warm else 3
        return self.cycles[-2:] if len(self.cycles) >= enough else self.cycles[-1:]

    @property
    def energy_per_cycle_J(self) -> float:
        """Mean flyback input from the rail per cycle over :attr:`steady_cycles` [J]."""
        return float(np.mean([c.energy_J for c in self.steady_cycles]))

    @property
    def delivered_per_cycle_J(self) -> float:
        """Mean energy put into the DEA capacitance per cycle over :attr:`steady_cycles` [J]."""
        return float(np.mean([c.delivered_J for c in self.steady_cycles]))

    @property
    def efficiency(self) -> float | None:
        """Energy into the DEA capacitance over the flyback's input, per cycle [1]."""
        energy = self.energy_per_cycle_J
        return self.delivered_per_cycle_J / energy if energy > 0 else None

    @property
    def stroke_ratio(self) -> float | None:
        """Stroke over the reference drive's stroke [1]."""
        if self.stroke_pp_m is None or not self.reference_stroke_pp_m:
            return None
        return self.stroke_pp_m / self.reference_stroke_pp_m

    def as_dict(self) -> dict[str, Any]:
        """JSON form (SI units)."""
        f = self.final
        return {
            "channel": self.channel_id,
            "v_c_peak_V": f.v_c_peak_V,
            "charge_deficit": f.charge_deficit(self.target_V),
            "discharge_residual": f.discharge_residual(self.target_V),
            "v_c_start_V": f.v_c_start_V,
            "rail_min_during_charge_V": f.rail_min_V,
            "t95_s": f.t95_s,
            "energy_per_cycle_J": self.energy_per_cycle_J,
            "delivered_per_cycle_J": self.delivered_per_cycle_J,
            "efficiency": self.efficiency,
            "stroke_pp_m": self.stroke_pp_m,
            "reference_stroke_pp_m": self.reference_stroke_pp_m,
            "stroke_ratio": self.stroke_ratio,
            "stress": [s.as_dict() for s in self.stress],
            "energy_audit": None
            if self.audit is None
            else {
                "cell_J": self.audit.cell_J,
                "terms_J": self.audit.terms_J,
                "energy_error": self.audit.energy_error,
                "charge_error": self.audit.charge_error,
            },
            "per_cycle": [
                {
                    "cycle": c.index,
                    "v_c_start_V": c.v_c_start_V,
                    "v_c_peak_V": c.v_c_peak_V,
                    "v_c_min_V": c.v_c_min_V,
                    "t95_s": c.t95_s,
                    "energy_J": c.energy_J,
                    "rail_min_V": c.rail_min_V,
                }
                for c in self.cycles
            ],
        }


@dataclass
class Result:
    """One run of a scene (written whole by :func:`drive.report.run.write_report`)."""

    scene: Scene
    channels: list[ChannelResult]
    attempts: list[Attempt]
    steady_state: bool
    cell_energy_per_cycle_J: float
    vbus_min_V: float
    vbus_max_V: float
    wall_s: float
    deck: str
    waveforms: Waveforms | None = field(default=None, repr=False)
    quality_factor: float = dynamics.QUALITY_FACTOR
    fidelity_reason: str = ""
    """Why this fidelity level ran (``--fidelity auto`` says what it weighed)."""
    flags: list[Flag] = field(default_factory=list)
    """The sanity checks the result failed (:mod:`drive.analysis.guards`); empty when all passed."""

    def verdict(self, ch: ChannelResult) -> Verdict | None:
        """The answer for channel ``ch`` in words: ``ch.verdict``, which
        :class:`drive.simulation.Simulation` sets (:func:`drive.analysis.verdict.judge`)."""
        return ch.verdict

    @property
    def recovered(self) -> bool:
        """True when any ngspice run of the result needed the recovery ladder."""
        return any(a.recovered for a in self.attempts)

    @property
    def recovery_rungs(self) -> list[str]:
        """The recovery rungs that worked, one per recovered run, in run order."""
        return [a.recovery.rung for a in self.attempts if a.recovery and a.recovery.recovered]

    @property
    def cycles_simulated(self) -> int:
        """Cycles simulated at the scene's preset, over all runs (a warm start's cheap
        run from rest is counted apart, in :attr:`warm_up_cycles`)."""
        return sum(a.cycles for a in self.attempts if not a.warm_up)

    @property
    def warm_up_cycles(self) -> int:
        """Cycles simulated from rest at the ``fast`` preset to start the others warm."""
        return sum(a.cycles for a in self.attempts if a.warm_up)

    @property
    def last_cycle_change(self) -> float | None:
        """How far the last cycle is from periodic [1]: the last run's largest change of
        V_C over its last cycle (end against start, relative to the target) and, with two
        cycles or more, of its last two cycles' metrics; the scene's ``[duration]
        tolerance`` is what steady state is judged against. None without a run at the
        scene's settings."""
        runs = [a for a in self.attempts if not a.warm_up]
        return runs[-1].max_change if runs else None

    @property
    def system_efficiency(self) -> float | None:
        """Energy into all DEA capacitances over the cell's energy, per cycle [1]."""
        delivered = sum(ch.delivered_per_cycle_J for ch in self.channels)
        if self.cell_energy_per_cycle_J <= 0:
            return None
        return delivered / self.cell_energy_per_cycle_J

    def as_dict(self) -> dict[str, Any]:
        """JSON form (SI units); ``None`` where a figure does not exist."""
        last = self.attempts[-1].stats
        return _clean(
            {
                "scene": self.scene.name,
                "tool_version": __version__,
                "ngspice_version": last.ngspice_version,
                "preset": self.scene.preset,
                "fidelity": self.scene.fidelity,
                "fidelity_reason": self.fidelity_reason,
                "wall_s": self.wall_s,
                "cycles_simulated": self.cycles_simulated,
                "warm_up_cycles": self.warm_up_cycles,
                "steady_state": self.steady_state,
                "last_cycle_change": self.last_cycle_change,
                "recovered": self.recovered,
                "recovery_rungs": self.recovery_rungs,
                "flags": [f.as_dict() for f in self.flags],
                "target_V": self.scene.target_voltage_V,
                "actuation_frequency_Hz": self.scene.actuation_frequency_Hz,
                "quality_factor": self.quality_factor,
                "cell_energy_per_cycle_J": self.cell_energy_per_cycle_J,
                "system_efficiency": self.system_efficiency,
                "vbus_min_V": self.vbus_min_V,
                "vbus_max_V": self.vbus_max_V,
                "channels": [
                    {**ch.as_dict(), **(ch.verdict.as_dict() if ch.verdict else {})}
                    for ch in self.channels
                ],
                "runs": [
                    {
                        "cycles": a.cycles,
                        "fidelity": a.fidelity,
                        "preset": a.preset,
                        "warm_up": a.warm_up,
                        "wall_s": a.stats.wall_s,
                        "accepted_points": a.stats.accepted_points,
                        "rejected_points": a.stats.rejected_points,
                        "raw_bytes": a.stats.raw_bytes,
                        "max_cycle_change": a.max_change,
                        "recovery": None if a.recovery is None else a.recovery.describe(),
                        "start": a.start or None,
                    }
                    for a in self.attempts
                ],
            }
        )


def _clean(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_clean(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, np.floating):
        return _clean(float(value))
    if isinstance(value, np.bool_):
        return bool(value)
    return value
