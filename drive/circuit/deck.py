"""Assemble the ngspice deck of a scene (PySpice), with only what the scene uses.

The deck is self-contained: the device models of ``spice/`` that the scene
needs are inlined at its head, so the file written beside a report runs as it
is in plain ``ngspice -b``. PySpice builds the top level: the cell and the
shared 10 µF capacitor, the MCU supply, the timing sources of each active
channel, and one ``flyback_channel`` subcircuit per active channel. Idle
channels are left out (their switches are off and their outputs at 0 V: the
only coupling they could add is leakage from the rail, below a nA).

Top-level nets: ``vbus`` (the cell rail), ``vdd`` (MCU supply), and per channel
k: ``outk`` (C1, DEA terminal), ``vck`` (V_C), ``pwmk``, ``chgk``, ``disk``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from PySpice.Spice.Netlist import Circuit

from drive import deckguard
from drive.circuit import netlist, rail
from drive.circuit.rail import BUS_ESR_OHM
from drive.scene.model import DEAD_TIME_S, Channel, Scene

EDGE_TIME_S = 10e-9
"""Rise and fall time of the MCU's timing edges [s] (estimate: an LPC11xx pin
into a small gate switches in a few ns; 10 ns keeps the edges resolvable)."""


PWM_OFFSET_S = 3 * EDGE_TIME_S
"""Delay of each PWM carrier after its channel's cycle start [s] (30 ns: clear of the
charge window's 10 ns edge)."""


ACCURATE_XMU = 0.45
"""XMU of the ``accurate`` preset's trapezoidal rule [1] (0.5: plain trapezoidal; lower
mixes in backward Euler's damping). Chosen on the bench scenes from 0.40, 0.45 and 0.47
(reports/bench/README.md, "How accurate was chosen"): at 0.40 a 0.59 % stroke error on the
MCU-on-cell scene (too much damping), at 0.47 0.84 % on the 0.4 nF DEA (edge ringing), at
0.45 at most 0.21 % on every scene and at most 0.34 % over ±1 and ±2 mV nudged starts."""


@dataclass(frozen=True)
class AccuracyPreset:
    """ngspice settings of an accuracy preset.

    Attributes
    ----------
    reltol : float
        ngspice RELTOL [1].
    max_step_per_pwm : float
        TMAX as a fraction of the shortest PWM period [1].
    method : str
        Integration method, ``gear`` or ``trap``.
    """

    name: str
    reltol: float
    max_step_per_pwm: float | None
    """TMAX as a fraction of the shortest PWM period; None: no cap below the print step
    (ngspice's truncation-error control and the sources' breakpoints set the step)."""
    method: str
    vntol_V: float = 1e-6
    abstol_A: float = 1e-12
    print_step_per_period: float = 1 / 500
    """``.tran`` print step (TSTEP, also ngspice's default TMAX) as a fraction of the
    actuation period [1]. ngspice writes every accepted point whatever it is."""
    defaults: bool = False
    """True for the ``naive`` bench baseline: no ``.options`` but ``acct``, ``.tran 1u``."""
    max_step_per_period: float | None = None
    """TMAX as a fraction of the actuation period [1] (the ``averaged`` level, which has no
    PWM edges to resolve); None: no such cap."""
    trtol: float | None = None
    """ngspice TRTOL, the factor on the truncation-error tolerance [1]; None: ngspice's 7."""
    xmu: float | None = None
    """ngspice XMU, the trapezoidal rule's damping (0.5 none, 0 backward Euler) [1], with
    ``method = "trap"`` only; None: ngspice's 0.5."""

    def halved(self) -> AccuracyPreset:
        """The same settings with the step cap and tolerances halved (the convergence
        check of the reference)."""
        return dataclasses.replace(
            self,
            name=f"{self.name}/2",
            reltol=self.reltol / 2,
            max_step_per_pwm=None if self.max_step_per_pwm is None else self.max_step_per_pwm / 2,
            max_step_per_period=(
                None if self.max_step_per_period is None else self.max_step_per_period / 2
            ),
            vntol_V=self.vntol_V / 2,
            abstol_A=self.abstol_A / 2,
        )


PRESETS: dict[str, AccuracyPreset] = {
    "reference": AccuracyPreset(
        "reference", reltol=5e-5, max_step_per_pwm=1 / 800, method="trap", xmu=0.5
    ),
    "stress": AccuracyPreset("stress", reltol=1e-4, max_step_per_pwm=None, method="trap", xmu=0.5),
    "accurate": AccuracyPreset(
        "accurate", reltol=1e-3, max_step_per_pwm=None, method="trap", xmu=ACCURATE_XMU
    ),
    "fast": AccuracyPreset("fast", reltol=3e-3, max_step_per_pwm=None, method="gear"),
}
"""The settings of each preset; what each costs and errs is measured by ``drive-sim bench``
(``reports/bench/README.md``).

Why the trapezoidal rule for ``reference`` (plain) and ``accurate`` (slightly damped,
:data:`ACCURATE_XMU`), and Gear for ``fast``: the charge a pulse delivers depends on where
in the drain's ring (the magnetizing inductance with the secondary's capacitance reflected
to the primary, about 2 MHz, lightly damped) the next turn-on falls, many ring periods
after the last. Gear damps that ring numerically and shifts its phase, so at a loose
reltol it turns pulses on at the wrong phase; the damped trapezoidal rule keeps the phase
and takes fewer points, and undamped it rings on the switching edges.

Why ``stress``: the part-stress peaks are edges a few ns wide (Q1's drain overshoot at
turn-off, the primary current's peak), and the damping that makes ``accurate`` cheap flattens
them: on the quick bench's scenes ``accurate`` gives Q1's peak drain voltage 14 % and its peak
current 7 % below the reference's, while the plain trapezoidal rule at reltol 1e-4 is within
2.1 % of both, and of the energy per cycle, at 4.6-5x accurate's wall time (a step cap does
not do it: at 1/800 of the PWM period with ``accurate``'s damping the peak current is still
3.5 % low). ``drive-sim bench`` scores every preset on these figures
(:mod:`drive.studies.bench_score`).

Why no step cap tied to the PWM period below ``reference``: the PULSE sources put
breakpoints on every edge and the truncation-error control resolves the switching, while
such a cap costs points in the quiet discharge half of every cycle. ``reference`` has one
(1/800 of the PWM period) and a tight reltol: halving the cap, not reltol, is what moved an
open-loop burst's V_C, whose per-pulse charge shows convergence that regulated scenes hide
by firing a pulse more or less (the bench's "Has the reference converged?")."""

ACCURATE_BOOKS = AccuracyPreset("accurate", reltol=1e-3, max_step_per_pwm=None, method="gear")
"""What ``accurate`` runs as when a scene asks for the energy audit (``outputs.energy_audit``,
the charge and energy books; the stress study asks for it at every point): Gear at reltol
1e-3. The books' sums are validated with these settings
(``tests/integration/test_flyback_physics.py``: energy within 2 %); the damped trapezoidal
rule's damping takes energy the sums do not see, so the books would not close with it."""


def preset_of(scene: Scene) -> AccuracyPreset:
    """The ngspice settings a scene's own preset runs with: :data:`PRESETS`, but
    :data:`ACCURATE_BOOKS` for ``accurate`` when the scene asks for the energy audit."""
    if scene.preset == "accurate" and scene.outputs.energy_audit:
        return ACCURATE_BOOKS
    return PRESETS[scene.preset]


_AVERAGED_ACCURATE = AccuracyPreset(
    "accurate", reltol=1e-3, max_step_per_pwm=None, method="gear", max_step_per_period=1 / 500
)

AVERAGED_PRESETS: dict[str, AccuracyPreset] = {
    "reference": AccuracyPreset(
        "reference", reltol=1e-4, max_step_per_pwm=None, method="gear", max_step_per_period=1 / 2000
    ),
    "stress": _AVERAGED_ACCURATE,
    "accurate": _AVERAGED_ACCURATE,
    "fast": AccuracyPreset(
        "fast", reltol=3e-3, max_step_per_pwm=None, method="gear", max_step_per_period=1 / 200
    ),
}
"""The presets of the ``averaged`` level (:mod:`drive.levels.averaged`): no PWM edge is left to
resolve, so the step is capped at a fraction of the actuation period instead, and the
tolerances are the device level's. The level has no node a stress line reads, so ``stress``
runs as ``accurate`` here."""

NAIVE = AccuracyPreset("naive", reltol=1e-3, max_step_per_pwm=None, method="trap", defaults=True)
"""What a user would run by hand: ngspice defaults (trapezoidal, reltol 1e-3, TMAX = TSTEP
= 1 µs), every vector saved, a fixed number of periods from rest. The bench's baseline."""

SWITCH_LIBRARIES = {
    "q1": "switch/2n7002k.lib",
    "q2": "switch/bss127s.lib",
    "t1": "switch/atb322515.lib",
    "d1": "switch/cmsd2004s.lib",
}
"""The ``switch`` fidelity level: simplified switch and diode models with the same
subcircuit names and pins, calibrated from the device models (see spice/switch/)."""

LIBRARIES = {
    "q1": "2n7002k.lib",
    "q2": "bss127s.lib",
    "t1": "atb322515.lib",
    "d1": "cmsd2004s.lib",
    "cell": "lp311013.lib",
    "mcu": "lpc1102.lib",
    "dea": "dea.lib",
    "channel": "channel.lib",
}


@dataclass(frozen=True)
class ChannelTiming:
    """Absolute timing of one channel's sources [s]."""

    channel: Channel
    start_s: float
    pwm_period_s: float
    charge_window_s: float
    discharge_start_s: float
    discharge_on_s: float


def channel_timing(scene: Scene, channel: Channel) -> ChannelTiming:
    """When each of a channel's phases starts and how long it lasts."""
    period = scene.period_s
    start = channel.phase_deg / 360.0 * period
    pwm_period = 1.0 / channel.charge.pwm_frequency_Hz
    window = scene.charge_window_s(channel)
    if channel.charge.mode == "burst":
        assert channel.charge.burst_pulses is not None
        # close the window half-way through the gap after the last pulse
        n = channel.charge.burst_pulses
        last_gap = 0.5 * (pwm_period + channel.charge.on_time_s)
        window = min(window, PWM_OFFSET_S + (n - 1) * pwm_period + last_gap)
    return ChannelTiming(
        channel=channel,
        start_s=start,
        pwm_period_s=pwm_period,
        charge_window_s=window,
        discharge_start_s=(
            start + scene.charge_window_s(channel) + channel.discharge.delay_s + DEAD_TIME_S
        ),
        discharge_on_s=scene.discharge_on_time_s(channel),
    )


def stop_time(scene: Scene, cycles: int) -> float:
    """Simulated time for ``cycles`` full cycles of every channel [s]."""
    latest = max(channel_timing(scene, c).start_s for c in scene.active_channels)
    return latest + cycles * scene.period_s


POINTS_PER_PWM_SLOT = {
    "reference": 2000.0,
    "stress": 2000.0,
    "accurate": 400.0,
    "fast": 200.0,
    "naive": 400.0,
}
"""Accepted time points per PWM slot of the charge windows, by preset (an upper estimate
from the bench's device-level runs at 86 Hz and 250 kHz, reports/bench/results.csv: the
reference takes about 1,900 a slot, accurate 82 on a regulated scene and 380 on the 3.0 V
cell that fires every slot, fast 61-190; stress took 4.1-4.6x accurate's points on the quick
bench's scenes, so it is given the reference's figure, an upper bound, until a full bench
measures it). The averaged level has no slots."""


def estimated_size(
    scene: Scene, cycles: int, preset: AccuracyPreset | None = None
) -> tuple[float, float]:
    """The simulated span [s] and an upper estimate of the raw file [bytes] of a run of
    ``cycles`` cycles: points from the step cap over the span plus
    :data:`POINTS_PER_PWM_SLOT` per PWM slot of every charge window (none at the averaged
    level), 8 bytes per saved vector and the time axis per point."""
    preset = preset or preset_of(scene)
    span = stop_time(scene, cycles)
    caps = [scene.period_s * preset.print_step_per_period]
    if preset.max_step_per_period is not None:
        caps.append(scene.period_s * preset.max_step_per_period)
    pwm = min(1.0 / c.charge.pwm_frequency_Hz for c in scene.active_channels)
    if preset.max_step_per_pwm is not None:
        caps.append(pwm * preset.max_step_per_pwm)
    points = span / min(caps)
    if scene.fidelity != "averaged":
        per_slot = POINTS_PER_PWM_SLOT.get(preset.name.split("/")[0], 2000.0)
        if preset.name.endswith("/2"):
            per_slot *= 2
        for ch in scene.active_channels:
            slots = scene.charge_window_s(ch) * ch.charge.pwm_frequency_Hz * cycles
            points += slots * per_slot
    vectors = len(saved_vectors(scene)) + 1
    return span, points * 8.0 * vectors


def audit_vectors(channel_id: int) -> list[str]:
    """The extra vectors the energy audit (:func:`drive.analysis.metrics.energy_audit`)
    needs for one channel."""
    k = channel_id
    return [
        f"v(x{k}.drain)",
        f"v(x{k}.s2)",
        f"i(v.x{k}.vid)",
        f"i(v.x{k}.vq2)",
        f"i(v.x{k}.vdea)",
        f"i(v.x{k}.xt1.vsns)",
        f"v(x{k}.xt1.phi)",
        "i(v.xsup.vdd)",
    ]


DERIVED_VECTORS = ("i(vcs)", "v(vdd)")
"""Vectors no device or switch deck saves, as they follow exactly from ``v(vbus)``
(:func:`with_derived`): the cell's current, its EMF less the rail over its internal
resistance (``spice/lp311013.lib``: an EMF behind ``rint``, and ``Vcs`` is 0 V), and the
MCU's supply, the rail itself or the regulator's ``min(vreg, max(vbus - dropout, 0))``
(``spice/lpc1102.lib``). Two columns fewer in every raw file (of 13 with part stress and
plots)."""


def with_derived(
    scene: Scene, data: dict[str, NDArray[np.float64]]
) -> dict[str, NDArray[np.float64]]:
    """``data`` (a device or switch run's vectors by name) with :data:`DERIVED_VECTORS`
    added from its ``v(vbus)`` where it lacks them."""
    if "v(vbus)" not in data:
        return data
    vbus = data["v(vbus)"]
    out = dict(data)
    out.setdefault("i(vcs)", rail.cell_current_A(scene, vbus))
    out.setdefault("v(vdd)", rail.vdd_V(scene, vbus))
    return out


def saved_vectors(scene: Scene) -> list[str]:
    """The vectors the scene's outputs need, and no others (:data:`DERIVED_VECTORS` are
    computed from ``v(vbus)`` instead)."""
    vectors = ["v(vbus)"]
    for ch in scene.active_channels:
        k = ch.id
        vectors += [f"v(vc{k})", f"v(out{k})", f"i(v.x{k}.vip)"]
        if scene.outputs.stress:
            vectors += [f"v(x{k}.drain)", f"v(x{k}.s2)", f"i(v.x{k}.vq2)", f"i(v.x{k}.vid)"]
        if scene.outputs.plots:
            vectors.append(f"v(x{k}.g1)")  # Q1's gate, in the switching plot
    if scene.outputs.energy_audit:
        for ch in scene.active_channels:
            vectors += audit_vectors(ch.id)
    return list(dict.fromkeys(vectors))


def _pulse(
    circuit: Circuit, name: str, node: str, delay: float, width: float, period: float
) -> None:
    circuit.PulseVoltageSource(
        name,
        node,
        circuit.gnd,
        initial_value=0,
        pulsed_value=1,
        delay_time=delay,
        rise_time=EDGE_TIME_S,
        fall_time=EDGE_TIME_S,
        pulse_width=max(width - EDGE_TIME_S, EDGE_TIME_S),
        period=period,
    )


def pwm_pulses_per_window(scene: Scene, channel: Channel) -> int:
    """PWM pulses a channel fires per charge window at most [1]: a burst's count, or
    every pulse whose on-time ends inside the window."""
    tm = channel_timing(scene, channel)
    if channel.charge.mode == "burst":
        assert channel.charge.burst_pulses is not None
        return channel.charge.burst_pulses
    room = tm.charge_window_s - PWM_OFFSET_S - channel.charge.on_time_s
    return max(1, math.floor(room / tm.pwm_period_s + 1e-9) + 1)


def add_carrier(c: Circuit, scene: Scene, channel: Channel, cycles: int) -> None:
    """The PWM carrier of a channel on ``pwmk``: one PULSE source per cycle, in series.

    Each source fires only the pulses of its own charge window (PULSE's pulse
    count), so ngspice gets no breakpoints from the carrier outside the windows,
    and the carrier restarts at every window (the firmware starts its PWM timer
    when the charge phase opens).
    """
    k = channel.id
    tm = channel_timing(scene, channel)
    count = pwm_pulses_per_window(scene, channel)
    width = max(channel.charge.on_time_s - EDGE_TIME_S, EDGE_TIME_S)
    # a channel that starts early runs past its own `cycles` while the later ones
    # finish theirs: give it the windows up to the end of the run
    windows = math.ceil((stop_time(scene, cycles) - tm.start_s) / scene.period_s - 1e-9)
    below = c.gnd
    for j in range(windows):
        node = f"pwm{k}" if j == windows - 1 else f"pwm{k}_{j}"
        delay = tm.start_s + j * scene.period_s + PWM_OFFSET_S
        wave = netlist.pulse(
            0,
            1,
            delay,
            EDGE_TIME_S,
            EDGE_TIME_S,
            width,
            tm.pwm_period_s,
            count,
            grid_s=netlist.BREAKPOINT_GRID_S,
        )
        c.V(f"pwm{k}_{j}", node, below, wave)
        below = node


def _channel_instance(c: Circuit, k: int, **params: float) -> None:
    """One ``flyback_channel`` on the top-level nets of channel ``k``."""
    nets = ("vbus", c.gnd, "vdd", f"pwm{k}", f"chg{k}", f"dis{k}", f"out{k}", f"vc{k}")
    c.X(str(k), "flyback_channel", *nets, **params)


RUNS_AS_IT_IS = "* generated by drive-sim; runs as it is in: ngspice -b -r out.raw deck.cir"
"""The comment line that says how to run a deck of a scene by hand."""


def header_comments(scene: Scene, cycles: int, settings: str) -> list[str]:
    """The comment lines at the head of a scene's deck: the scene and its description (one
    guarded line each, :func:`drive.deckguard.comment_line`), the span and ``settings`` (the
    level and preset, in words), and how to run the deck by hand."""
    return [
        deckguard.comment_line(f"scene {scene.name}: {scene.description}"),
        deckguard.comment_line(
            f"{cycles} cycles at {scene.actuation_frequency_Hz:g} Hz, {settings}"
        ),
        RUNS_AS_IT_IS,
    ]


MCU_CLOCK_HZ = 50e6
"""The LPC1102's core clock [Hz] (datasheet: up to 50 MHz), for the benchmark's
"MCU as a device" comparison only."""


def add_supply(c: Circuit, scene: Scene) -> None:
    """The shared rail of a scene on ``c``: the cell (``XB``, EMF behind its internal
    resistance), the sense source ``Vcs`` (the cell current, ``i(vcs)``), the 10 µF
    capacitor with its ESR on ``vbus``, and the MCU supply ``Xsup`` onto ``vdd``."""
    cell = scene.cell
    c.X(
        "B",
        "lp311013",
        "cellp",
        c.gnd,
        voc=cell.open_circuit_voltage_V,
        rint=cell.internal_resistance_ohm,
    )
    c.V("cs", "cellp", "vbus", 0)
    c.C("bus", "vbus", "vbesr", cell.bus_capacitance_F)
    c.R("besr", "vbesr", c.gnd, BUS_ESR_OHM)
    mcu = scene.mcu
    if mcu.supply == "regulator":
        c.X(
            "sup",
            "mcu_supply_regulated",
            "vbus",
            "vdd",
            c.gnd,
            vreg=mcu.regulator_voltage_V,
            imcu=mcu.supply_current_A,
        )
    else:
        c.X("sup", "mcu_supply_cell", "vbus", "vdd", c.gnd, imcu=mcu.supply_current_A)


def add_timing(c: Circuit, scene: Scene, channel: Channel) -> None:
    """A channel's charge window ``chgk`` and discharge window ``disk`` (0/1 PULSE
    sources, one period each)."""
    k = channel.id
    tm = channel_timing(scene, channel)
    _pulse(c, f"chg{k}", f"chg{k}", tm.start_s, tm.charge_window_s, scene.period_s)
    _pulse(c, f"dis{k}", f"dis{k}", tm.discharge_start_s, tm.discharge_on_s, scene.period_s)


def build_circuit(
    scene: Scene, cycles: int = 1, *, idle_channels: bool = False, mcu_clock: bool = False
) -> Circuit:
    """The PySpice top level of a scene (without the inlined libraries), for ``cycles``
    actuation cycles (the PWM carrier has one source per cycle). See :func:`build_deck`
    for the keyword switches."""
    c = Circuit(f"drive-sim {deckguard.comment_text(scene.name)}")
    if mcu_clock:
        half = 0.5 / MCU_CLOCK_HZ
        c.V("clk", "mclk", c.gnd, netlist.pulse(0, 1, 0, 1e-9, 1e-9, half - 1e-9, 2 * half))
        c.R("clk", "mclk", c.gnd, "1meg")
    for ch in scene.active_channels:
        # the carrier starts PWM_OFFSET_S after the window opens, so its edges never
        # coincide with the window's
        add_carrier(c, scene, ch, cycles)
    add_supply(c, scene)
    for ch in scene.channels:
        if ch.active or not idle_channels:
            continue
        k = ch.id
        c.V(f"pwm{k}", f"pwm{k}", c.gnd, 0)
        c.V(f"chg{k}", f"chg{k}", c.gnd, 0)
        c.V(f"dis{k}", f"dis{k}", c.gnd, 0)
        _channel_instance(c, k, **scene.parts.channel_params())
    for ch in scene.active_channels:
        k = ch.id
        add_timing(c, scene, ch)
        _channel_instance(
            c,
            k,
            regulate=1 if ch.charge.mode == "regulate" else 0,
            vtarget=scene.target_voltage_V,
            tsense=ch.charge.sense_delay_s,
            vhyst=ch.charge.hysteresis_V,
            **channel_parameters(scene),
        )
    return c


def channel_parameters(scene: Scene) -> dict[str, float]:
    """The ``flyback_channel`` parameters a scene sets besides its regulation: the MCU pin,
    the gate-resistor topology, the DEA load and the parts overrides (the reduced model's
    characterisation decks use the same)."""
    mcu, load = scene.mcu, scene.load
    if mcu.gate_resistor_topology == "pulldown":
        gates = {"rgser": 1e-3, "rgpd": 10e3}
    else:
        gates = {"rgser": 10e3, "rgpd": 1e12}
    return {
        "rout": mcu.output_resistance_ohm,
        "r_dea": load.resistance_ohm,
        "c_dea": load.capacitance_F,
        "rleak": load.leakage_ohm if load.leakage_ohm is not None else 1e15,
        **gates,
        **scene.parts.channel_params(),
    }


def libraries_for(fidelity: str) -> dict[str, str]:
    """The model file of each part at a fidelity level (``device`` or ``switch``)."""
    if fidelity == "switch":
        return {**LIBRARIES, **SWITCH_LIBRARIES}
    if fidelity == "device":
        return dict(LIBRARIES)
    raise ValueError(f"no ngspice libraries for fidelity {fidelity!r}")


def library_files(scene: Scene) -> list[str]:
    """Every model file a device or switch deck inlines: the channel subcircuit uses all of
    them, whatever the scene."""
    libs = libraries_for("device" if scene.fidelity == "auto" else scene.fidelity)
    return [libs[key] for key in ("q1", "q2", "t1", "d1", "cell", "mcu", "dea", "channel")]


def options_of(preset: AccuracyPreset) -> dict[str, float | str]:
    """The ``.options`` values of a preset (its tolerances and integration method; TRTOL and
    XMU only where it sets them)."""
    options: dict[str, float | str] = {
        "reltol": preset.reltol,
        "abstol": preset.abstol_A,
        "vntol": preset.vntol_V,
        "method": preset.method,
    }
    if preset.trtol is not None:
        options["trtol"] = preset.trtol
    if preset.xmu is not None:
        options["xmu"] = preset.xmu
    return options


def control(
    scene: Scene,
    cycles: int,
    preset: AccuracyPreset | None = None,
    initial_V: dict[str, float] | None = None,
    *,
    save_all: bool = False,
) -> netlist.Control:
    """The control cards of a device or switch deck (``save_all``: no ``.save``, so ngspice
    keeps every node and branch). The print step is a fraction of the actuation period;
    TMAX is capped at a fraction of the PWM period only where the preset says so."""
    preset = preset or preset_of(scene)
    tstop = stop_time(scene, cycles)
    ic = dict(initial_V or {})
    if preset.defaults:
        return netlist.Control(netlist.Tran(1e-6, tstop), flags=("acct",), ic=ic)
    tstep = scene.period_s * preset.print_step_per_period
    if preset.max_step_per_pwm is None:
        tran = netlist.Tran(tstep, tstop)
    else:
        pwm = min(1.0 / c.charge.pwm_frequency_Hz for c in scene.active_channels)
        tmax = pwm * preset.max_step_per_pwm
        tran = netlist.Tran(min(tmax, tstep), tstop, tmax)
    save = None if save_all else saved_vectors(scene)
    return netlist.Control(tran, options_of(preset), ("acct",), save, ic)


def build_deck(
    scene: Scene,
    cycles: int,
    preset: AccuracyPreset | None = None,
    initial_V: dict[str, float] | None = None,
    *,
    save_all: bool = False,
    idle_channels: bool = False,
    mcu_clock: bool = False,
) -> str:
    """The complete, self-contained deck text of a scene.

    ``initial_V`` maps node names (``vc1``, ``out1``, ``x1.sn``) to voltages [V]
    written as ``.ic``: the operating point is solved with them held, then the
    transient starts from there (a warm start).

    The three keyword switches undo a skip, for the benchmark to measure what it saves:
    ``save_all`` saves every vector, ``idle_channels`` puts the idle channels in the deck
    (switches held off), ``mcu_clock`` adds the MCU's 50 MHz core clock as a source (what
    simulating the MCU as a clocked device would cost at the least: its breakpoints).

    Not for ``fidelity = "averaged"``, whose deck is :func:`drive.circuit.averaged.build_deck`'s
    (:func:`drive.levels.averaged.build_deck` writes it with its tables)."""
    if scene.fidelity == "averaged":
        raise ValueError("the averaged level's deck is drive.circuit.averaged.build_deck's")
    circuit = build_circuit(scene, cycles, idle_channels=idle_channels, mcu_clock=mcu_clock)
    preset = preset or preset_of(scene)
    comments = header_comments(scene, cycles, f"preset {preset.name}")
    cards = control(scene, cycles, preset, initial_V, save_all=save_all)
    libraries = netlist.library_block(library_files(scene))
    return netlist.render(circuit, cards, comments=comments, libraries=libraries)


SPLIT_VECTORS = ("i(v.xsup.vdd)",)
"""What a one-channel deck of the split solution saves besides :func:`saved_vectors`: the
MCU supply's current, whose excess over the MCU's own draw is the channel's gate pins',
part of what the channel draws from the rail."""


def channel_alone(scene: Scene, channel: Channel) -> Scene:
    """``scene`` with ``channel`` the only active one and its cycle starting at t = 0: the
    scene of that channel's deck in the split solution (:mod:`drive.engine.relaxation`)."""
    channels = tuple(
        dataclasses.replace(c, phase_deg=0.0)
        if c.id == channel.id
        else dataclasses.replace(c, active=False)
        for c in scene.channels
    )
    return dataclasses.replace(scene, channels=channels)


def split_channel_deck(
    scene: Scene,
    channel: Channel,
    cycles: int,
    others_s: Sequence[float] | NDArray[np.float64],
    others_A: Sequence[float] | NDArray[np.float64],
    preset: AccuracyPreset | None = None,
    initial_V: dict[str, float] | None = None,
) -> str:
    """The deck of one channel of a multi-channel scene in the split solution: the deck of
    :func:`channel_alone` (its own time axis: t = 0 at the channel's cycle start) with the
    other channels' draw from the rail as the PWL current sink ``Iothers`` on ``vbus``
    (``others_s``, ``others_A``: its points [s], [A]), saving :data:`SPLIT_VECTORS` too."""
    alone = channel_alone(scene, channel)
    circuit = build_circuit(alone, cycles)
    circuit.I("others", "vbus", circuit.gnd, netlist.pwl(others_s, others_A))
    preset = preset or preset_of(alone)
    comments = header_comments(
        alone, cycles, f"preset {preset.name}; channel {channel.id} of a split solution"
    )
    cards = control(alone, cycles, preset, initial_V)
    cards = dataclasses.replace(cards, save=[*(cards.save or []), *SPLIT_VECTORS])
    libraries = netlist.library_block(library_files(alone))
    return netlist.render(circuit, cards, comments=comments, libraries=libraries)


def split_estimated_size(
    scene: Scene, cycles: int, preset: AccuracyPreset | None = None
) -> tuple[float, float]:
    """:func:`estimated_size` of the largest one-channel deck of the split solution (one at
    a time is on disk): the span of ``cycles`` cycles and the raw bytes, with
    :data:`SPLIT_VECTORS` counted."""
    sizes = []
    for ch in scene.active_channels:
        alone = channel_alone(scene, ch)
        span, raw = estimated_size(alone, cycles, preset)
        vectors = len(saved_vectors(alone)) + 1
        sizes.append((span, raw * (vectors + len(SPLIT_VECTORS)) / vectors))
    return max(sizes, key=lambda x: x[1])
