"""The deck of the ``averaged`` level: each active channel's flyback (PWM, Q1, T1, D1) as
behavioural sources of its charge per PWM slot times the PWM frequency, into the output and
out of the rail, gated by the charge window and a smooth regulation duty; the rest of the
board (cell, MCU supply, timing, output node, DEA, Q2 and D1's reverse leakage as tables)
as at the ngspice levels. The tables come from :mod:`drive.levels.averaged`; the physics
of what they hold is described there."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

from PySpice.Spice.Netlist import Circuit

from drive import deckguard, parts
from drive.circuit import deck
from drive.scene.model import Channel, Scene

REGULATION_BAND_V = 0.01
"""Width of the duty's steps [V] (numerical: each is 0.5·(1 + tanh((level − V)/width))). At
a load of a millionth of the flyback's capacity the mean output sits 0.07 V above its
level; narrower steps stiffen the loop (the output's time constant is C_out·2·width/I_max,
20 ns at 0.1 mA)."""

RELU_SMOOTHING = 0.02
"""Width of the smoothed max(0, 2d − 1) of the follow-pulse share [1] (numerical: the share
is 0.005 instead of 0 at d = 1/2 and 1e-4 high at d = 1; it is exactly 0 at d = 0)."""

FLAT_BEYOND_V = 1e5
"""Output voltage at which the tables' end values are held [V]: ngspice's ``pwl`` extends
its end segments, so each table gets a flat point this far beyond its ends."""

DECK_SUBCKT = "averaged_channel"
"""Subcircuit name prefix of one channel at this level (``averaged_channel1`` ...)."""


@dataclass(frozen=True)
class Tables:
    """The averaged-switch tables of one channel (SI units).

    Each ``*_V`` abscissa is the mean output voltage, increasing; charges are per PWM slot
    that fires, at the rail voltage ``rail_ref_V``, with a slope in the rail voltage.

    Attributes
    ----------
    pwm_frequency_Hz : float
        The scene's PWM frequency [Hz].
    c_out_F : float
        Capacitance of the output node: C1 and the parasitics [F].
    rail_ref_V : float
        Rail voltage of the tables [V].
    follow_V, follow_C, follow_slope_C_per_V, follow_draw_C, follow_draw_slope_C_per_V
        Paired pulses: mean output [V]; charge into the output [C] and its rail slope
        [C/V]; charge drawn from the rail [C] and its rail slope [C/V]. The slopes are the
        isolated pulses' (only they were measured at three rail voltages).
    isolated_V, isolated_C, isolated_slope_C_per_V, isolated_draw_C,
    isolated_draw_slope_C_per_V
        The same for isolated pulses.
    vds_V, i_q2_on_A, i_q2_off_A, i_d1_A : tuple of float
        Q2 drain current in the discharge window and outside it, and D1's reverse current,
        against the output voltage [V], [A].
    charge_level_V : float
        Mean output held while the DEA charges [V] (:func:`charge_level_V`).
    hold_level_V : float
        V_C at which the charge ends [V] (:func:`hold_level_V`).
    dither_V : float
        δ/2, the uncertainty of the hold level [V].
    """

    pwm_frequency_Hz: float
    c_out_F: float
    rail_ref_V: float
    follow_V: tuple[float, ...]
    follow_C: tuple[float, ...]
    follow_slope_C_per_V: tuple[float, ...]
    follow_draw_C: tuple[float, ...]
    follow_draw_slope_C_per_V: tuple[float, ...]
    isolated_V: tuple[float, ...]
    isolated_C: tuple[float, ...]
    isolated_slope_C_per_V: tuple[float, ...]
    isolated_draw_C: tuple[float, ...]
    isolated_draw_slope_C_per_V: tuple[float, ...]
    vds_V: tuple[float, ...]
    i_q2_on_A: tuple[float, ...]
    i_q2_off_A: tuple[float, ...]
    i_d1_A: tuple[float, ...]
    charge_level_V: float
    hold_level_V: float
    dither_V: float


def _pwl(arg: str, x: tuple[float, ...], y: tuple[float, ...], flat: bool = True) -> str:
    """``pwl(arg, x0, y0, ...)``, flat beyond the ends when ``flat`` (else ngspice extends
    the end segments)."""
    xs, ys = list(x), list(y)
    if flat:
        xs = [xs[0] - FLAT_BEYOND_V, *xs, xs[-1] + FLAT_BEYOND_V]
        ys = [ys[0], *ys, ys[-1]]
    pairs = ", ".join(f"{a:.9g},{b:.6g}" for a, b in zip(xs, ys, strict=True))
    return f"pwl({arg}, {pairs})"


def _wrapped(head: str, expression: str, width: int = 100) -> list[str]:
    """A long element line broken at commas into ``+`` continuation lines."""
    words = expression.split(", ")
    lines = [head]
    for w in words:
        piece = w + ", "
        if len(lines[-1]) + len(piece) > width:
            lines.append("+ ")
        lines[-1] += piece
    lines[-1] = lines[-1][:-2]
    return lines


def _step(argument: str) -> str:
    """A smooth step from 0 to 1 as ``argument`` [V] rises through 0, of width
    :data:`REGULATION_BAND_V`."""
    return f"0.5 * (1 + tanh(({argument}) / {REGULATION_BAND_V:g}))"


def subcircuit_lines(scene: Scene, channel: Channel, tab: Tables) -> list[str]:
    """The ``averaged_channelK`` subcircuit of one channel (its tables written in).

    Pins: vbus gnd vdd chg dis out vc, as ``flyback_channel`` without the PWM carrier."""
    k = channel.id
    p = deck.channel_parameters(scene)
    rpin = p["rout"] + p["rgser"] + p["rgpd"]
    f = tab.pwm_frequency_Hz
    out = "V(out, gnd)"
    rail = f"(V(vbus, gnd) - {tab.rail_ref_V:.9g})"

    def charge(x: tuple[float, ...], q: tuple[float, ...], s: tuple[float, ...]) -> str:
        scaled = tuple(v * 1e9 for v in q)
        slope = tuple(v * 1e9 for v in s)
        return f"{_pwl(out, x, scaled)} + {rail} * {_pwl(out, x, slope)}"

    per_slot = {
        "qi": charge(tab.isolated_V, tab.isolated_C, tab.isolated_slope_C_per_V),
        "qf": charge(tab.follow_V, tab.follow_C, tab.follow_slope_C_per_V),
        "ri": charge(tab.isolated_V, tab.isolated_draw_C, tab.isolated_draw_slope_C_per_V),
        "rf": charge(tab.follow_V, tab.follow_draw_C, tab.follow_draw_slope_C_per_V),
    }
    eps = RELU_SMOOTHING
    # 0.5 (x + sqrt(x^2 + eps^2)) at x = 2d - 1, less its value at d = 0 times (1 - d): exactly
    # 0 with no slot fired (no source at all outside the window, nor in the operating point)
    floor = 0.5 * (math.sqrt(1.0 + eps * eps) - 1.0)
    follow_share = (
        f"0.5 * ((2 * V(d) - 1) + sqrt((2 * V(d) - 1) ^ 2 + {eps * eps:.6g})) "
        f"- {floor:.9g} * (1 - V(d))"
    )
    if channel.charge.mode == "regulate":
        duty = (
            f"V(chg, gnd) * {_step(f'{tab.charge_level_V:.9g} - {out}')} * "
            f"{_step(f'{tab.hold_level_V:.9g} - V(vc, gnd)')}"
        )
    else:
        duty = "V(chg, gnd)"
    lines = [
        f".subckt {DECK_SUBCKT}{k} vbus gnd vdd chg dis out vc",
        f"* channel {k} at the averaged level: {f:g} Hz PWM, {channel.charge.on_time_s:g} s on,",
        (
            f"* mean output held at {tab.charge_level_V:.4f} V while V_C is below the hold "
            f"level {tab.hold_level_V:.4f} V (+-{tab.dither_V:.3f} V),"
        ),
        f"* output capacitance {tab.c_out_F:.4g} F, tables at the rail {tab.rail_ref_V:.4f} V",
        "* duty: fraction of PWM slots that fire (charge window x regulation)",
        f"Bd d gnd V = {duty}",
        "* follow-pulse share of the fired slots, smoothed max(0, 2d - 1)",
        f"Bs s gnd V = {follow_share}",
        "* charge per fired slot [nC] at the mean output and the rail: into the output",
        "* (qi isolated, qf following a fired slot) and drawn from the rail (ri, rf)",
    ]
    for node, expression in per_slot.items():
        lines += _wrapped(f"B{node} {node} gnd V = ", expression)
    lines += [
        "* into the output: charge per slot x PWM frequency",
        f"Bout gnd out I = {f * 1e-9:.9g} * (V(d) * V(qi) + V(s) * (V(qf) - V(qi)))",
        "* out of the rail through the primary sense: drawn charge per slot x PWM frequency",
        "Vip vbus p1 0",
        f"Bdraw p1 gnd I = {f * 1e-9:.9g} * (V(d) * V(ri) + V(s) * (V(rf) - V(ri)))",
    ]
    duty_on = channel.charge.on_time_s * f
    lines += [
        "* MCU pins into the gate resistors (Q1: the on-time fraction of the fired slots)",
        f"Bpins vdd gnd I = V(vdd, gnd) / {rpin:.9g} * ({duty_on:.9g} * V(d) + V(dis, gnd))",
        "* output node: C1 and parasitics, Q2 (at the discharge gate drive, and off) and D1 reverse",
        f"Cout out gnd {tab.c_out_F:.9g}",
    ]
    lines += _wrapped(
        "Bq2 out gnd I = ",
        f"V(dis, gnd) * {_pwl(out, tab.vds_V, tab.i_q2_on_A, flat=False)} + "
        f"(1 - V(dis, gnd)) * {_pwl(out, tab.vds_V, tab.i_q2_off_A, flat=False)} + "
        f"{_pwl(out, tab.vds_V, tab.i_d1_A, flat=False)}",
    )
    lines += [
        f"XDEA out vc gnd dea_load r={p['r_dea']:.9g} c={p['c_dea']:.9g} rleak={p['rleak']:.9g}",
        f".ends {DECK_SUBCKT}{k}",
    ]
    return lines


def saved_vectors(scene: Scene) -> list[str]:
    """The vectors the metrics need at this level (no stress or audit vectors exist)."""
    vectors = ["v(vbus)", "i(vcs)"]
    for ch in scene.active_channels:
        k = ch.id
        vectors += [f"v(vc{k})", f"v(out{k})", f"i(v.x{k}.vip)"]
    return vectors


def analysis_lines(scene: Scene, cycles: int, preset: deck.AccuracyPreset) -> list[str]:
    """The ``.options``, ``.save`` and ``.tran`` lines of an averaged deck."""
    tstop = deck.stop_time(scene, cycles)
    tstep = scene.period_s * preset.print_step_per_period
    tmax = scene.period_s * (preset.max_step_per_period or preset.print_step_per_period)
    return [
        (
            f".options reltol={preset.reltol:g} abstol={preset.abstol_A:g} "
            f"vntol={preset.vntol_V:g} method={preset.method} acct"
        ),
        ".save " + " ".join(saved_vectors(scene)),
        f".tran {min(tstep, tmax):.6g} {tstop:.9g} 0 {tmax:.6g}",
    ]


def build_deck(
    scene: Scene,
    cycles: int,
    preset: deck.AccuracyPreset | None = None,
    initial_V: dict[str, float] | None = None,
    *,
    tables: Mapping[int, Tables],
) -> str:
    """The complete, self-contained averaged deck of a scene (runs as it is in
    ``ngspice -b``).

    ``initial_V`` as for :func:`drive.circuit.deck.build_deck`; only the ``vck`` and ``outk``
    entries apply (this level has no sense node). ``tables`` holds each active channel's
    tables by channel id (:func:`drive.levels.averaged.channel_tables`)."""
    preset = preset or deck.AVERAGED_PRESETS[scene.preset]
    c = Circuit(f"drive-sim {deckguard.comment_text(scene.name)} (averaged)")
    deck.add_supply(c, scene)
    subckts: list[str] = []
    for ch in scene.active_channels:
        k = ch.id
        subckts += subcircuit_lines(scene, ch, tables[k])
        deck.add_timing(c, scene, ch)
        nets = ("vbus", c.gnd, "vdd", f"chg{k}", f"dis{k}", f"out{k}", f"vc{k}")
        c.X(str(k), f"{DECK_SUBCKT}{k}", *nets)
    body = str(c).splitlines()
    title, elements = body[0], body[1:]
    libs = []
    for key in ("cell", "mcu", "dea"):
        name = deck.LIBRARIES[key]
        libs.append(
            f"* ---- {name} (inlined from spice/) ----\n{(parts.SPICE_DIR / name).read_text()}"
        )
    header = [
        title,
        deckguard.comment_line(f"scene {scene.name}: {scene.description}"),
        deckguard.comment_line(
            f"{cycles} cycles at {scene.actuation_frequency_Hz:g} Hz, averaged level, "
            f"preset {preset.name}"
        ),
        "* generated by drive-sim; runs as it is in: ngspice -b -r out.raw deck.cir",
    ]
    lines = header + libs + subckts + elements + analysis_lines(scene, cycles, preset)
    if initial_V:
        keep = {n: v for n, v in initial_V.items() if "." not in n}
        if keep:
            lines.append(".ic " + " ".join(f"v({n})={v:.9g}" for n, v in keep.items()))
    lines.append(".end")
    return "\n".join(lines) + "\n"
