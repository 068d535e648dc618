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
* ``skipped-pulses``: a regulated channel's output below the comparator's lower threshold
  with no PWM pulse fired for longer than the carrier allows (:func:`skipped_pulses`): the
  solver stepped over the carrier.
* ``books``: with the energy audit on, its energy balance or charge conservation open past
  :data:`ENERGY_TOLERANCE` or :data:`CHARGE_TOLERANCE` (:func:`books`).

``drive-sim stress`` judges its points by these same checks
(:func:`drive.studies.stress_verdict.physics_problems`).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from drive.analysis.metrics import Audit
from drive.analysis.result import Flag, Result
from drive.circuit import deck as circuit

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


ENERGY_TOLERANCE = 0.02
"""Energy balance of a device-level point: the cell's energy less every element's stored and
dissipated energy, over the last cycle, within 2 % of the cell's energy [1] (the issue's
figure; a 400 Hz scene closes to 0.8-1.2 % at ``accurate``)."""

CHARGE_TOLERANCE = 0.02
"""Charge conservation on the output node: charge in through D1 against C1, Q2 and the DEA,
within 2 % of the charge in [1] (the issue's figure; 1.8 % seen at ``accurate`` on a 400 Hz
scene, 0.34 % at ``reference``: tests/integration/test_flyback_physics.py)."""

SKIP_SPAN_PWM_PERIODS = 3
"""A stretch of the charge window with the output below the comparator's lower threshold and
no PWM pulse fired counts as skipped pulses when it lasts more than this many PWM periods [1]
(plus five sense lags): the latch enables Q1 within one sense lag of the sensed output
crossing the threshold, and the carrier fires once per period."""

SKIP_MARGIN_V = 0.5
"""How far below the lower threshold (target − hysteresis) the output must be for the
regulation to be certainly enabled [V]: clear of the comparator's 0.02 V step and of the
sense lag's smoothing of a pulse's sawtooth."""

PULSE_CURRENT_A = 0.01
"""Primary current that marks a fired pulse [A]: the shortest on-time of the grid, 0.1 µs,
raises it to about 40-55 mA at 2.8-3.7 V (V·t/L_p with 7 µH)."""


def skipped_pulses(result: Result) -> list[str]:
    """Where the solver stepped over the PWM carrier, one message per channel (empty when it
    did not): in a charge window of a regulated channel, the output below the lower threshold
    for longer than :data:`SKIP_SPAN_PWM_PERIODS` PWM periods with no primary pulse. The
    circuit fires a pulse every period then; a time step longer than the carrier's period
    passes over them, so V_C sags where the driver would hold it (device and switch levels,
    whose decks have the carrier). A stretch that ends before the window's first fired pulse
    is not counted: a driver that never fires is not skipping, and its charge deficit says
    so."""
    sc = result.scene
    wave = result.waveforms
    if sc.fidelity not in ("device", "switch") or wave is None:
        return []
    found = []
    for channel, ch in zip(sc.active_channels, result.channels, strict=False):
        k = channel.id
        if channel.charge.mode != "regulate":
            continue
        if not (wave.has(f"v(out{k})") and wave.has(f"i(v.x{k}.vip)")):
            continue
        timing = circuit.channel_timing(sc, channel)
        low = sc.target_voltage_V - channel.charge.hysteresis_V - SKIP_MARGIN_V
        longest = (0.0, 0.0, 0.0)  # duration, start, lowest V(out)
        for cycle in ch.cycles:
            w = wave.window(cycle.start_s, cycle.start_s + timing.charge_window_s)
            below = w[f"v(out{k})"] < low
            fired = w[f"i(v.x{k}.vip)"] > PULSE_CURRENT_A
            edges = np.flatnonzero(np.diff(np.concatenate(([0], below.astype(np.int8), [0]))))
            first = int(np.argmax(fired)) if fired.any() else below.size
            for a, b in zip(edges[::2], edges[1::2], strict=True):
                if b <= first or fired[a:b].any():
                    continue
                span = float(w.time_s[b - 1] - w.time_s[a])
                if span > longest[0]:
                    longest = (span, float(w.time_s[a]), float(w[f"v(out{k})"][a:b].min()))
        allowed = SKIP_SPAN_PWM_PERIODS * timing.pwm_period_s + 5 * channel.charge.sense_delay_s
        span, at, lowest = longest
        if span <= allowed:
            continue
        who = f"channel {k}: " if len(result.channels) > 1 else ""
        found.append(
            f"{who}regulation: V(out) stayed below the comparator's lower threshold "
            f"({low + SKIP_MARGIN_V:g} V) for {span * 1e3:.3g} ms from t = {at * 1e3:.4g} ms, "
            f"down to {lowest:.1f} V, with no PWM pulse fired: the solver's time steps passed "
            f"over the carrier's pulses (allowed: {allowed * 1e6:.3g} us)"
        )
    return found


def books(audit: Audit) -> list[str]:
    """The energy audit's books that do not close, in words (empty when both do): the energy
    balance within :data:`ENERGY_TOLERANCE` and the charge conservation on the output node
    within :data:`CHARGE_TOLERANCE` (:func:`drive.analysis.metrics.energy_audit`)."""
    energy = fraction(lambda: audit.energy_error)
    charge = fraction(lambda: audit.charge_error)
    out = []
    if not abs(energy) <= ENERGY_TOLERANCE:
        out.append(
            f"energy balance: {energy * 100:+.2f} % of the cell's energy is not accounted "
            f"for (limit {ENERGY_TOLERANCE * 100:g} %)"
        )
    if not abs(charge) <= CHARGE_TOLERANCE:
        out.append(
            f"charge conservation: {charge * 100:+.2f} % of the charge through D1 is not "
            f"accounted for on the output node (limit {CHARGE_TOLERANCE * 100:g} %)"
        )
    return out


def fraction(get: Callable[[], float]) -> float:
    """``get()``, or NaN where it divides by zero (an audit with no charge or energy in)."""
    try:
        return float(get())
    except ZeroDivisionError:
        return math.nan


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
    for message in skipped_pulses(result):
        flags.append(Flag("skipped-pulses", message))
    for ch in result.channels:
        if ch.audit is not None:
            who = f"channel {ch.channel_id}: " if len(result.channels) > 1 else ""
            flags += [Flag("books", who + m) for m in books(ch.audit)]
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
