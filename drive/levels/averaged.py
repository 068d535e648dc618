"""The ``averaged`` level's tables: what one PWM slot of each channel carries, on average,
into the output and out of the rail, from the device-level characterisation of
:func:`drive.levels.tables.characterise` (nothing is fitted to a run of the scene), and
the levels the regulation holds: the mean output while the DEA charges
(:func:`charge_level_V`) and the V_C at which the charge ends (:func:`hold_level_V`).
The deck written from them is :mod:`drive.circuit.averaged`'s. The model, its calibration
and what it leaves out are described in ``docs/levels.md`` (the averaged level).
"""

from __future__ import annotations

import math

import numpy as np

from drive import parts
from drive.circuit import averaged as deck_averaged
from drive.circuit import board, deck
from drive.levels import tables as char_tables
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
    :data:`drive.circuit.board.OUT_PARASITIC_F`)."""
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


def _rail_slope(
    chz: char_tables.Characterisation, rows: tuple[tuple[float, ...], ...]
) -> np.ndarray:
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
    scene: Scene, channel: Channel, chz: char_tables.Characterisation, c_out_F: float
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
    scene: Scene, channel: Channel, chz: char_tables.Characterisation, c_out_F: float
) -> float:
    """The mean output held while a regulated DEA charges [V]: the middle of the comparator's
    band, raised by half the amount (Δ − band) by which one isolated pulse's jump at the
    lower threshold, Δ = q_iso/C_out at the idle rail, overshoots the band, and at most the
    target (docs/levels.md; uncertainty :data:`CHARGE_LEVEL_UNCERTAINTY_V`)."""
    band = channel.charge.hysteresis_V
    low = scene.target_voltage_V - band
    grid = np.arange(chz.points) * chz.v0_step_V
    jump = max(float(np.interp(low, grid, chz.q_iso_C[-1])), 0.0) / c_out_F
    return min(scene.target_voltage_V, low + 0.5 * band + 0.5 * max(jump - band, 0.0))


def tables(
    scene: Scene, channel: Channel, chz: char_tables.Characterisation
) -> deck_averaged.Tables:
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
    (:func:`drive.levels.tables.characterise`: cached, or made once in ngspice)."""
    return {
        ch.id: tables(scene, ch, char_tables.characterise(scene, ch))
        for ch in scene.active_channels
    }


def build_deck(
    scene: Scene,
    cycles: int,
    preset: deck.AccuracyPreset | None = None,
    initial_V: dict[str, float] | None = None,
) -> str:
    """The averaged deck of a scene (:func:`drive.circuit.averaged.build_deck`) with its
    channels' tables."""
    return deck_averaged.build_deck(scene, cycles, preset, initial_V, tables=channel_tables(scene))
