"""Sanity guards on every result: what would make a waveform untrustworthy, said plainly.

Each check returns a :class:`Flag` when it fails; :meth:`drive.simulation.Simulation.run`
puts them on ``Result.flags``, the CLI prints them and the report lists them. A flag does
not stop the run: the figures are kept, marked. The checks:

* ``energy``: the energy the DEA capacitance gains in a cycle, ½C(V_peak² − V_start²),
  cannot exceed what the channel's flyback drew from the rail in that cycle (nor the sum
  over channels what the cell gave), beyond :data:`ENERGY_MARGIN`. A V_C above what the
  energy drawn allows is a solver artefact.
* ``ringing``: V_C, behind the electrode resistance, is smooth; its step-to-step change
  alternating in sign over :data:`RINGING_RUN` time points or more, each step above
  :data:`RINGING_STEP_REL` of the target, is the trapezoidal rule's numerical ringing.
* ``negative-charge``: V_C below −:data:`NEGATIVE_REL` of the target: the DEA cannot
  hold a negative charge in this circuit (Q2 and D1 only let it discharge towards 0 V).
* ``not-periodic``: a steady-state run that ended at its cycle limit without the cycle
  repeating within the tolerance (its figures are of the last cycle, not of the steady
  state).
* ``not-finite``: a NaN or infinite figure.
"""

from __future__ import annotations

import math

import numpy as np

from drive.analysis.result import Flag, Result

ENERGY_MARGIN = 0.02
"""Allowed excess of the DEA's energy gain over the energy drawn [1]: the issue's 2 % energy
balance; the integrals of sampled waveforms err by far less at the presets."""

RINGING_RUN = 8
"""Consecutive sign alternations of V_C's steps that make ringing [1]: physical ringing of
V_C (behind 0.41 MΩ) spans many time points per period; a period of two time points is the
integrator's."""

RINGING_STEP_REL = 1e-4
"""Least step of V_C, relative to the target, that counts in a ringing run [1] (22 mV at
220 V): round-off alternation of micro-volt steps near a flat top is not ringing."""

NEGATIVE_REL = 5e-3
"""V_C below −0.5 % of the target is a negative DEA charge [1] (−1.1 V at 220 V; a few mV
below 0 V are the discharge switch's and the solver's tolerance)."""


def longest_alternation(values: np.ndarray, min_step: float) -> int:
    """The longest run of consecutive sign changes of ``diff(values)`` whose steps both
    exceed ``min_step`` [count of alternations]."""
    d = np.diff(np.asarray(values, dtype=float))
    if d.size < 2:
        return 0
    alt = (d[:-1] * d[1:] < 0) & (np.abs(d[:-1]) > min_step) & (np.abs(d[1:]) > min_step)
    if not alt.any():
        return 0
    # lengths of runs of True
    padded = np.concatenate(([False], alt, [False]))
    edges = np.flatnonzero(padded[1:] != padded[:-1])
    return int((edges[1::2] - edges[::2]).max())


def flags_of(result: Result) -> list[Flag]:
    """The flags of a result (empty when every check passes)."""
    scene = result.scene
    target = scene.target_voltage_V
    flags: list[Flag] = []
    delivered_total = 0.0
    for ch in result.channels:
        k = ch.channel_id
        gained = ch.delivered_per_cycle_J
        drawn = ch.energy_per_cycle_J
        delivered_total += max(gained, 0.0)
        figures = [ch.final.v_c_peak_V, ch.final.v_c_min_V, gained, drawn]
        if ch.stroke_pp_m is not None:
            figures.append(ch.stroke_pp_m)
        if not all(math.isfinite(x) for x in figures):
            flags.append(Flag("not-finite", f"channel {k}: a figure is NaN or infinite"))
            continue
        if gained > drawn * (1 + ENERGY_MARGIN) + 1e-12:
            flags.append(
                Flag(
                    "energy",
                    f"channel {k}: the DEA gains {gained * 1e6:.3g} uJ a cycle (V_C "
                    f"{ch.final.v_c_start_V:.1f} -> {ch.final.v_c_peak_V:.1f} V) but the flyback "
                    f"drew only {drawn * 1e6:.3g} uJ: V_C is above what the energy allows",
                )
            )
        if ch.final.v_c_min_V < -NEGATIVE_REL * target:
            flags.append(
                Flag(
                    "negative-charge",
                    f"channel {k}: V_C falls to {ch.final.v_c_min_V:.2f} V; the DEA cannot "
                    "hold a negative charge in this circuit",
                )
            )
        wave = result.waveforms
        if wave is not None and scene.fidelity != "reduced" and wave.has(f"v(vc{k})"):
            last = ch.final
            w = wave.window(last.start_s, last.start_s + scene.period_s)
            run = longest_alternation(w[f"v(vc{k})"], RINGING_STEP_REL * target)
            if run >= RINGING_RUN:
                flags.append(
                    Flag(
                        "ringing",
                        f"channel {k}: V_C alternates step to step over {run} time points: "
                        "numerical ringing of the integrator (Gear integration damps it: "
                        "preset fast, or the recovery ladder's first rung)",
                    )
                )
    cell = result.cell_energy_per_cycle_J
    if math.isfinite(cell) and delivered_total > cell * (1 + ENERGY_MARGIN) + 1e-12:
        flags.append(
            Flag(
                "energy",
                f"the DEAs gain {delivered_total * 1e6:.3g} uJ a cycle but the cell gave only "
                f"{cell * 1e6:.3g} uJ",
            )
        )
    if scene.duration.mode == "steady_state" and not result.steady_state:
        runs = [a for a in result.attempts if not a.warm_up]
        change = runs[-1].max_change if runs else None
        shown = "" if change is None else f"last change {change:.2e} > "
        flags.append(
            Flag(
                "not-periodic",
                f"no periodic steady state within {scene.duration.max_cycles} cycles ({shown}"
                f"tolerance {scene.duration.tolerance:g}): the figures are the last cycle's",
            )
        )
    return flags
