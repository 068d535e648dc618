"""The ``averaged`` fidelity level: ngspice with a cycle-averaged flyback.

What it is
----------
The classic averaged-switch model. Each active channel's PWM carrier, Q1, T1 and D1 are
replaced by two behavioural current sources that carry what the PWM pulses carry *on
average over a PWM period*: into the output node, the charge one pulse puts through D1
times the PWM frequency; out of the rail (through the primary sense source ``Vip``), the
charge one pulse draws times the PWM frequency. Both are gated by the charge window and by
the regulation. Nothing else in the deck switches at the PWM rate, so ngspice takes about
600 time points per actuation period at preset ``accurate`` (its step cap, a 500th of the
period) where the device models take 100-900 thousand.

The rest of the deck is as at the ngspice levels above: the cell, its 10 µF capacitor and
the MCU supply (the same elements, :func:`drive.deck.deck.add_supply`), the charge and
discharge windows of the scene's timing (:func:`drive.deck.deck.add_timing`), the output node
with C1 and its parasitic capacitance, the DEA load of ``spice/dea.lib``, and Q2 with D1's
reverse leakage as a current from the output, tabulated against the output voltage at the
scene's discharge gate drive. Node and vector names are the analysis' (``v(vck)``,
``v(outk)``, ``v(vbus)``, ``i(vcs)``, ``i(v.xk.vip)``), so the metrics code runs unchanged.

Calibration
-----------
Only from the level above: the per-pulse tables that :func:`drive.levels.reduced.characterise`
measures on device-level ngspice decks (isolated pulses at three rail voltages, pulses one
PWM period after another, Q2 on and off and D1 reverse DC sweeps; cached, shipped for the
built-in scenes). Nothing is fitted to a run of the scene under test.

* **Continuous pulsing** (every slot fires, the output below the target): each pulse
  follows a fired one, so the charge per slot is the paired-pulse ("follow") table, with
  the rail correction of the isolated-pulse tables (their slope in the rail voltage).
* **Mean output.** The node ``outk`` carries the mean of the output over a PWM period. The
  real output is a sawtooth: it jumps by Δ = q/C_out when the pulse's charge arrives, a
  time ``t_inject`` (the tables' charge centroid) after the pulse starts, and decays into
  the DEA in between. With the decay close to linear (under continuous pulsing Δ is T/τ_out
  of the voltage across the electrode resistance, τ_out = R·C_out·C_DEA/(C_out + C_DEA):
  0.1-0.2 here) the output at the pulse's start, which indexes the
  tables, sits Δ·(1/2 − t_inject/T) below the mean (:func:`mean_output_V`). The tables are
  re-indexed by that mean.
* **Regulation** (pulse skipping by a comparator with hysteresis on the sensed output,
  ``channel.lib``) is averaged into a duty ``d``, the fraction of PWM slots that fire: the
  product of the charge window and two smooth, steep steps (width
  :data:`drive.circuit.averaged.REGULATION_BAND_V`), so there is no latch to toggle.

  - *While the DEA charges*, the mean output is held at the charge level
    (:func:`charge_level_V`): the comparator stops the pulses once the sensed output
    exceeds the target and resumes them below target − hysteresis, so the output rides
    that band, its mean at the band's middle. A band narrower than one pulse's jump
    Δ = q_iso/C_out is overshot by every pulse: the sawtooth then spans Δ from about the
    lower threshold and its mean sits (Δ − band)/2 higher, up to the target (the output
    falls on below the lower threshold through the sense lag and the wait for the next
    slot, which takes the rest back).
  - *The hold*: between the sparse pulses near the end of the charge the output decays onto
    V_C, so the comparator fires again only while V_C is below the lower threshold; each
    pulse then raises the DEA by δ = q_iso/(C_out + C_DEA), and the last one fires just
    below the threshold, so V_C ends between the threshold and δ above it. The charge ends
    once V_C reaches the hold level, the threshold plus δ/2 (:func:`hold_level_V`),
    uncertain by ±δ/2 (0.10 V at 1.69 nF, 0.35 V at 0.4 nF: the device level's
    pulse-skipping dither).

  Pulses of a duty below 1/2 are taken as isolated; above it a share (2d − 1)/d of them
  follows a fired slot, as in the most regular pattern (:func:`slot_charge_C`).

What is approximate
-------------------
The sparse pulses of the regulated charge and of the hold are a duty-cycled average. The
mean output while the DEA charges is one level where the device level's wanders by about
±0.5 V around it (:data:`CHARGE_LEVEL_UNCERTAINTY_V`); the hold's end is a smooth cut at the hold level where the
device level's pulses thin out over the last volt. The sense lag is not in the deck (its
effect is in the two levels). In long trains of back-to-back pulses each pulse is taken as
the second of a pair, while the transformer's residual ring builds up over more than one
period (a long train's pulses carried about 8 % more charge than the pair's second one at
170 V on a scene outside the bench): continuous pulsing charges that much slower. Partial
pulses (the comparator flipping inside an on-time) are not distinguished; the charge
window's first pulse is taken as following another; the Q1 gate's charge is left out of
the MCU's draw (only the pin's DC current into the gate resistors, times the on-time
fraction). No part-stress figures (no drain, no diode current) and no energy audit at
this level; the flyback's energy per cycle is the tables' (3-6 % above the device level's
at preset accurate on the regulated scenes checked, 22 % below it on the stalled cell at
3.0 V, where pairs of pulses draw less than long trains).
"""

from __future__ import annotations

import math

import numpy as np

from drive import parts
from drive.circuit import averaged as deck_averaged
from drive.circuit import board, deck
from drive.levels import reduced
from drive.scene.model import Channel, Scene

CHARGE_LEVEL_UNCERTAINTY_V = 0.5
"""Uncertainty of :func:`charge_level_V`, the mean output held while the DEA charges [V]
(estimate): the device level's mean output over 10-25 PWM periods through the regulated
charge of four scenes outside the bench (paper-demo's parts; 2.5 nF at 80 Hz and 1 nF at
100 Hz with the 1 V band: 219.2-220.4 V against the level's 220 V; 86 Hz with 4 V and 10 V
bands: 217.9-218.7 V and 214.7-216.5 V against 218.0 and 215.0 V). Moving the level by
0.5 V moved the bench scenes' stroke by up to 0.9 % (dea-3nF) and V_C peak by up to
0.03 %."""


def output_capacitance_F(scene: Scene) -> float:
    """C1 plus the output node's parasitic capacitance [F] (the reduced model's estimate,
    :data:`drive.levels.board.OUT_PARASITIC_F`)."""
    c1 = deck.channel_parameters(scene).get("c1")
    if c1 is None:
        c1 = parts.subckt_defaults("channel.lib", "flyback_channel")["c1"]
    return float(c1) + board.OUT_PARASITIC_F


def mean_output_V(
    start_V: np.ndarray, charge_C: np.ndarray, c_out_F: float, inject_s: float, period_s: float
) -> np.ndarray:
    """Mean output over a PWM period under continuous pulsing, from the output at the
    pulses' start [V]: V_start + Δ·(1/2 − t_inject/T), Δ = q/C_out (a sawtooth that jumps by
    Δ at t_inject and falls linearly by Δ over the period)."""
    where = min(max(inject_s / period_s, 0.0), 1.0)
    return np.asarray(start_V) + np.asarray(charge_C) / c_out_F * (0.5 - where)


def _rail_slope(chz: reduced.Characterisation, rows: tuple[tuple[float, ...], ...]) -> np.ndarray:
    """Slope of a three-rail table in the rail voltage, central difference [C/V]."""
    lo, hi = np.asarray(rows[0]), np.asarray(rows[-1])
    return (hi - lo) / (chz.rails_V[-1] - chz.rails_V[0])


def _increasing(x: np.ndarray, *ys: np.ndarray) -> tuple[np.ndarray, ...]:
    """Drop the points where ``x`` does not increase (the re-indexing by the mean output
    folds over where a table falls faster than C_out/(1/2 − t_inject/T) per volt)."""
    keep = [0]
    for i in range(1, x.size):
        if x[i] > x[keep[-1]]:
            keep.append(i)
    idx = np.asarray(keep)
    return (x[idx], *(y[idx] for y in ys))


def hold_level_V(
    scene: Scene, channel: Channel, chz: reduced.Characterisation, c_out_F: float
) -> tuple[float, float]:
    """V_C at which a regulated charge ends, and its uncertainty δ/2 [V]: the lower threshold
    (target − hysteresis) plus half the DEA's rise per isolated pulse fired there at the
    idle rail, δ = q_iso/(C_out + C_DEA)."""
    low = scene.target_voltage_V - channel.charge.hysteresis_V
    grid = np.arange(chz.points) * chz.v0_step_V
    q = float(np.interp(low, grid, chz.q_iso_C[-1]))
    delta = max(q, 0.0) / (c_out_F + scene.load.capacitance_F)
    return low + 0.5 * delta, 0.5 * delta


def charge_level_V(
    scene: Scene, channel: Channel, chz: reduced.Characterisation, c_out_F: float
) -> float:
    """The mean output held while a regulated DEA charges [V]: the middle of the comparator's
    band, raised by half the amount (Δ − band) by which one isolated pulse's jump at the
    lower threshold, Δ = q_iso/C_out at the idle rail, overshoots the band, and at most the
    target (see the module notes; uncertainty :data:`CHARGE_LEVEL_UNCERTAINTY_V`)."""
    band = channel.charge.hysteresis_V
    low = scene.target_voltage_V - band
    grid = np.arange(chz.points) * chz.v0_step_V
    jump = max(float(np.interp(low, grid, chz.q_iso_C[-1])), 0.0) / c_out_F
    return min(scene.target_voltage_V, low + 0.5 * band + 0.5 * max(jump - band, 0.0))


def tables(scene: Scene, channel: Channel, chz: reduced.Characterisation) -> deck_averaged.Tables:
    """The averaged tables of one channel from its device-level characterisation."""
    if not math.isclose(chz.pwm_period_s, 1.0 / channel.charge.pwm_frequency_Hz, rel_tol=1e-9):
        raise ValueError(
            f"characterisation of a {1 / chz.pwm_period_s:g} Hz PWM for a channel at "
            f"{channel.charge.pwm_frequency_Hz:g} Hz"
        )
    c_out = output_capacitance_F(scene)
    grid = np.arange(chz.points) * chz.v0_step_V
    period = chz.pwm_period_s
    mid = len(chz.rails_V) // 2
    q_slope = _rail_slope(chz, chz.q_iso_C)
    qr_slope = _rail_slope(chz, chz.qr_iso_C)

    def reindexed(q: np.ndarray, qr: np.ndarray) -> tuple[np.ndarray, ...]:
        x = mean_output_V(grid, q, c_out, chz.t_inject_s, period)
        return _increasing(x, q, q_slope, qr, qr_slope)

    fx, fq, fs, fqr, fsr = reindexed(np.asarray(chz.q_follow_C), np.asarray(chz.qr_follow_C))
    ix, iq, is_, iqr, isr = reindexed(np.asarray(chz.q_iso_C[mid]), np.asarray(chz.qr_iso_C[mid]))
    hold, dither = hold_level_V(scene, channel, chz, c_out)

    def tup(a: np.ndarray) -> tuple[float, ...]:
        return tuple(float(v) for v in a)

    return deck_averaged.Tables(
        pwm_frequency_Hz=1.0 / period,
        c_out_F=c_out,
        rail_ref_V=float(chz.rails_V[mid]),
        follow_V=tup(fx),
        follow_C=tup(fq),
        follow_slope_C_per_V=tup(fs),
        follow_draw_C=tup(fqr),
        follow_draw_slope_C_per_V=tup(fsr),
        isolated_V=tup(ix),
        isolated_C=tup(iq),
        isolated_slope_C_per_V=tup(is_),
        isolated_draw_C=tup(iqr),
        isolated_draw_slope_C_per_V=tup(isr),
        vds_V=tuple(chz.vds_V),
        i_q2_on_A=tuple(chz.i_q2_on_A),
        i_q2_off_A=tuple(chz.i_q2_off_A),
        i_d1_A=tuple(chz.i_d1_A),
        charge_level_V=charge_level_V(scene, channel, chz, c_out),
        hold_level_V=hold,
        dither_V=dither,
    )


def slot_charge_C(duty: float, isolated_C: float, follow_C: float) -> float:
    """Charge per PWM slot at a duty (fraction of slots fired) [C], with the duty's pulses
    in their most regular pattern: isolated below 1/2, and above it a share (2d − 1)/d of
    them one slot after another (the deck smooths the max at 1/2)."""
    return duty * isolated_C + max(0.0, 2.0 * duty - 1.0) * (follow_C - isolated_C)


def channel_tables(scene: Scene) -> dict[int, deck_averaged.Tables]:
    """Each active channel's tables by channel id, from its characterisation
    (:func:`drive.levels.reduced.characterise`: cached, or made once in ngspice)."""
    return {
        ch.id: tables(scene, ch, reduced.characterise(scene, ch)) for ch in scene.active_channels
    }


def build_deck(
    scene: Scene,
    cycles: int,
    preset: deck.AccuracyPreset | None = None,
    initial_V: dict[str, float] | None = None,
) -> str:
    """The averaged deck of a scene (:func:`drive.deck.averaged.build_deck`) with its
    channels' tables."""
    return deck_averaged.build_deck(scene, cycles, preset, initial_V, tables=channel_tables(scene))
