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

from PySpice.Spice.Netlist import Circuit, SubCircuit

from drive import deckguard
from drive.circuit import deck, netlist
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


def _step(argument: str) -> str:
    """A smooth step from 0 to 1 as ``argument`` [V] rises through 0, of width
    :data:`REGULATION_BAND_V`."""
    return f"0.5 * (1 + tanh(({argument}) / {REGULATION_BAND_V:g}))"


def subcircuit(scene: Scene, channel: Channel, tab: Tables) -> SubCircuit:
    """The ``averaged_channelK`` subcircuit of one channel (its tables written in).

    Pins: vbus gnd vdd chg dis out vc, as ``flyback_channel`` without the PWM carrier. The
    comment block at its head says what each source is."""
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
    sub = SubCircuit(f"{DECK_SUBCKT}{k}", "vbus", "gnd", "vdd", "chg", "dis", "out", "vc")
    sub.raw_spice = "\n".join(
        [
            f"* channel {k} at the averaged level: {f:g} Hz PWM, {channel.charge.on_time_s:g} s on,",
            (
                f"* mean output held at {tab.charge_level_V:.4f} V while V_C is below the hold "
                f"level {tab.hold_level_V:.4f} V (+-{tab.dither_V:.3f} V),"
            ),
            f"* output capacitance {tab.c_out_F:.4g} F, tables at the rail {tab.rail_ref_V:.4f} V",
            "* Bd: duty, the fraction of PWM slots that fire (charge window x regulation)",
            "* Bs: follow-pulse share of the fired slots, smoothed max(0, 2d - 1)",
            "* Bqi, Bqf, Bri, Brf: charge per fired slot [nC] at the mean output and the rail:",
            "*   into the output (qi isolated, qf following a fired slot), drawn from the rail (ri, rf)",
            "* Bout: into the output, charge per slot x PWM frequency",
            "* Vip, Bdraw: out of the rail through the primary sense, drawn charge per slot x PWM frequency",
            "* Bpins: MCU pins into the gate resistors (Q1: the on-time fraction of the fired slots)",
            "* Cout, Bq2, XDEA: the output node (C1 and parasitics), Q2 (at the discharge gate",
            "*   drive, and off) and D1's reverse current, the DEA",
        ]
    )
    sub.B("d", "d", "gnd", v=duty)
    sub.B("s", "s", "gnd", v=follow_share)
    for node, expression in per_slot.items():
        sub.B(node, node, "gnd", v=netlist.continued(f"B{node} {node} gnd v=", expression))
    sub.B("out", "gnd", "out", i=f"{f * 1e-9:.9g} * (V(d) * V(qi) + V(s) * (V(qf) - V(qi)))")
    sub.V("ip", "vbus", "p1", 0)
    sub.B("draw", "p1", "gnd", i=f"{f * 1e-9:.9g} * (V(d) * V(ri) + V(s) * (V(rf) - V(ri)))")
    duty_on = channel.charge.on_time_s * f
    sub.B(
        "pins", "vdd", "gnd", i=f"V(vdd, gnd) / {rpin:.9g} * ({duty_on:.9g} * V(d) + V(dis, gnd))"
    )
    sub.C("out", "out", "gnd", f"{tab.c_out_F:.9g}")
    q2 = (
        f"V(dis, gnd) * {_pwl(out, tab.vds_V, tab.i_q2_on_A, flat=False)} + "
        f"(1 - V(dis, gnd)) * {_pwl(out, tab.vds_V, tab.i_q2_off_A, flat=False)} + "
        f"{_pwl(out, tab.vds_V, tab.i_d1_A, flat=False)}"
    )
    sub.B("q2", "out", "gnd", i=netlist.continued("Bq2 out gnd i=", q2))
    sub.X(
        "DEA",
        "dea_load",
        "out",
        "vc",
        "gnd",
        r=f"{p['r_dea']:.9g}",
        c=f"{p['c_dea']:.9g}",
        rleak=f"{p['rleak']:.9g}",
    )
    return sub


def saved_vectors(scene: Scene) -> list[str]:
    """The vectors the metrics need at this level (no stress or audit vectors exist)."""
    vectors = ["v(vbus)", "i(vcs)"]
    for ch in scene.active_channels:
        k = ch.id
        vectors += [f"v(vc{k})", f"v(out{k})", f"i(v.x{k}.vip)"]
    return vectors


def control(
    scene: Scene,
    cycles: int,
    preset: deck.AccuracyPreset,
    initial_V: dict[str, float] | None = None,
) -> netlist.Control:
    """The control cards of an averaged deck: the step capped at a fraction of the actuation
    period; of ``initial_V`` only the top-level nodes (this level has no sense node)."""
    tstop = deck.stop_time(scene, cycles)
    tstep = scene.period_s * preset.print_step_per_period
    tmax = scene.period_s * (preset.max_step_per_period or preset.print_step_per_period)
    ic = {n: v for n, v in (initial_V or {}).items() if "." not in n}
    tran = netlist.Tran(min(tstep, tmax), tstop, tmax)
    return netlist.Control(tran, deck.options_of(preset), ("acct",), saved_vectors(scene), ic)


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
    for ch in scene.active_channels:
        k = ch.id
        c.subcircuit(subcircuit(scene, ch, tables[k]))
        deck.add_timing(c, scene, ch)
        nets = ("vbus", c.gnd, "vdd", f"chg{k}", f"dis{k}", f"out{k}", f"vc{k}")
        c.X(str(k), f"{DECK_SUBCKT}{k}", *nets)
    comments = deck.header_comments(scene, cycles, f"averaged level, preset {preset.name}")
    libraries = netlist.library_block(deck.LIBRARIES[key] for key in ("cell", "mcu", "dea"))
    cards = control(scene, cycles, preset, initial_V)
    return netlist.render(c, cards, comments=comments, libraries=libraries)
