"""The lowest level of the fidelity ladder: a per-PWM-pulse map of the flyback into the RC load.

What it is
----------
Each channel is reduced to five state variables: the output node ``out`` (C1 plus the
parasitic capacitance of D1 and Q2), the voltage V_C across the DEA capacitance, the
regulation sense node ``sn`` (the first-order lag of ``channel.lib``), the shared rail
``vbus`` (the cell's EMF behind its internal resistance, into the 10 µF capacitor) and the
comparator latch. Between pulses everything is linear and is stepped exactly with
precomputed matrix exponentials. A PWM pulse is a jump: the charge it puts through D1
into ``out`` and the charge it draws from the rail are looked up in tables measured on the
device-level models (``spice/``) with small ngspice decks, as functions of the output
voltage at the pulse, the rail voltage, the pulse's on-time (the comparator may cut or
start it inside the on-time) and whether the previous PWM slot fired (the transformer's
residual ring after a pulse changes the next one by up to ±30 %). The discharge window
is solved semi-analytically: with C1 ≪ C_DEA the output node follows V_C quasi-statically
(``(V_C - V_out)/R = I_Q2(V_out)``), and V_C(t) is the inverse of a tabulated integral
``t(V_C) = ∫ C_eff dV / I(V)`` of the Q2 drain current measured at the scene's actual gate
drive (pin resistance and gate resistors included).

Calibration
-----------
Only from the device-level models: :func:`drive.levels.tables.characterise` builds two decks from the same
``spice/*.lib`` files the full run inlines (a transient deck of single pulses and pulse
pairs from precharged outputs, an operating-point deck of Q2, off and on, and D1 reverse
leakage) and runs them with :func:`drive.engine.ngspice.run_deck`. Nothing is fitted to a full
run of the scene under test. The tables are cached on disk, keyed by a hash of the deck
text (``$XDG_CACHE_HOME/drive-sim/reduced`` or ``~/.cache/drive-sim/reduced``), written
atomically; their cost is reported apart from a run's (:attr:`drive.levels.tables.Characterisation.cost_s`).

What is approximate (each a named constant below, with its uncertainty): the pulse is a
charge jump at a fixed instant after the pulse starts; the ring's memory is kept for one
PWM period only (a pulse after a gap of two or more periods is taken as isolated); the
on-time dependence and the rail dependence are measured for isolated pulses and applied
as corrections; the comparator is checked at the slot boundaries and inside the on-time
(the sense node moves monotonically over a slot); channels share the rail only through
their own draw (a multi-channel scene sees each channel's own sag, not the sum); the
primary current is a per-PWM-period average; no part-stress figures at this level.

Where it does not hold: a scene that stalls below its target at the flyback's output
ceiling (the secondary's ring no longer lifts D1 into conduction, as with the cell at
3.0 V). There the pulse charge falls from tens of pC to nothing within a few volts of
V_out and a few tens of mV of rail, and the tables interpolate linearly across that kink,
so V_C settles a few volts off and the stroke comes out low (the bench's ``cell-3.0V``
scene measures by how much). The device models do not settle this corner well either:
the stall is set by a leak far smaller than the tabulated charges' own numerical spread.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from drive import deckguard
from drive.analysis import metrics as analysis
from drive.analysis import result as result_mod
from drive.analysis import stroke
from drive.analysis.metrics import CycleMetrics, Waveforms
from drive.circuit import board
from drive.circuit import deck as circuit
from drive.dea import dynamics
from drive.engine import ngspice as engine
from drive.levels import network, pulse_map, tables
from drive.scene.model import Scene

Progress = Callable[[str], None]


# Characterisation grid ------------------------------------------------------------------


# Modelling estimates ----------------------------------------------------------------------


# Characterisation ----------------------------------------------------------------------------


# The reduced run ----------------------------------------------------------------------------


# Public entry points ---------------------------------------------------------------------
@dataclass
class _Run:
    """What the cycle loop of :func:`_run` produces."""

    channels: dict[int, pulse_map.ChannelModel]
    samples: dict[int, dict[str, np.ndarray]]
    metrics: dict[int, list[CycleMetrics]]
    states: dict[int, network.State]
    steady: bool
    change: float | None
    wall_s: float
    characterisation_s: float
    characterised_now: bool
    start: str = "rest"
    """Where the cycle loop began: ``"rest"``, ``"given"`` (an initial state passed in),
    ``"floor"`` (:func:`_floor_state`, the guess of a warm steady-state scene) or
    ``"rest after floor"`` (the guess's first cycle was thrown away; its time is in
    ``wall_s`` and its PWM slots in the channels' ``steps``, it is not in ``metrics``)."""


def _rest_state(model: pulse_map.ChannelModel) -> network.State:
    return network.State(0.0, 0.0, 0.0, model.v_idle_charge, True)


FLOOR_REACH = 0.95
"""Fraction of the target V_C must reach in the first cycle from :func:`_floor_state`
for the guess to stand [1]. A regulated V_C peak lies within a pulse or two and the sense
lag of the target (219 V for 220 V on the paper's scene); a flyback that stops well short
of it (125 V on a 3.0 V cell) has a periodic cycle of its own, far from the guess."""


def _change(
    scene: Scene,
    metrics: dict[int, list[CycleMetrics]],
    states: dict[int, network.State],
) -> float:
    """How far the run is from periodic [1]: with two cycles or more, the last two cycles'
    largest change (:func:`drive.analysis.metrics.cycle_change`), which the steady-state test
    reads; after one cycle, the change of V_C over it (end against start) relative to the
    target. (The ngspice levels take the larger of the two,
    :meth:`drive.simulation.Simulation._max_change`; here the second would stop no run
    the first lets through on the built-in scenes.)"""
    target = scene.target_voltage_V
    if all(len(m) >= 2 for m in metrics.values()):
        return max(analysis.cycle_change(m[-1], m[-2], target) for m in metrics.values())
    return max(abs(states[k].v_c - m[-1].v_c_start_V) / target for k, m in metrics.items())


def _floor_state(model: pulse_map.ChannelModel, target_V: float) -> network.State:
    """A guess of the periodic cycle's start of a regulated channel: V_C where the
    tabulated quasi-static discharge leaves it after the discharge window when it starts at
    the target (a regulated charge phase ends there), the output on the discharge path, the
    comparator enabled.

    It is the state at Q2's turn-off taken as the state at the next cycle's start: the
    stretch with Q2 off before it, the leakage there, the charge C1 shares with the DEA as
    Q2 turns on (:meth:`drive.levels.discharge.DischargePath.settle`) and the regulated
    peak's overshoot of the target are left out. A guess only: the cycles run from it
    decide.

    From rest a run spends its first cycles climbing to the periodic state; from this guess
    the steady-state test holds after two or three cycles on the bench's scenes.
    Where the flyback cannot lift V_C back to the target (a 3.0 V cell: V_C stalls near
    125 V) the guess is far off: :func:`_run` sees it after one cycle and starts again from
    rest (:func:`_guess_failed`).
    """
    f_top = float(np.interp(target_V, model.discharge.vc, model.discharge.f))
    f_end = max(f_top - model.timing.discharge_on_s, 0.0)
    v_c = float(np.interp(f_end, model.discharge.f, model.discharge.vc))
    v_out = float(np.interp(v_c, model.discharge.vc, model.discharge.u))
    return network.State(v_out, v_c, v_out, model.v_idle_charge, True)


def _join(blocks: list[tuple[int, np.ndarray]]) -> dict[str, np.ndarray]:
    """One channel's samples over the whole run from its per-cycle blocks, each field a
    contiguous array.

    Each block is (index of its first sample in the run's flat record, its rows); a cycle's
    block begins with the previous cycle's last sample when that one lies at or after the
    cycle's start. A sample replaces only the last one before it (the row count never falls),
    so every row of a block before the next block's first is final: take those, and the last
    block whole.
    """
    pieces = [rows[: nxt - first] for (first, rows), (nxt, _) in itertools.pairwise(blocks)]
    pieces.append(blocks[-1][1])
    whole = np.concatenate(pieces).T.copy()
    return {name: whole[r] for r, name in enumerate(network.SAMPLE_FIELDS)}


def _run(
    scene: Scene,
    progress: Progress | None,
    initial: dict[str, float] | None = None,
    *,
    from_floor: bool = True,
) -> _Run:
    """The cycle loop of every channel of ``scene``.

    Starts from ``initial`` when given, else from :func:`_floor_state` for a warm
    steady-state scene whose channels all regulate (``from_floor``; a burst's charge does
    not end at the target), else from rest.
    """
    chz_cost = 0.0
    fresh = False
    models: dict[int, pulse_map.ChannelModel] = {}
    for ch in scene.active_channels:
        chz = tables.characterise(scene, ch, progress=progress)
        if not chz.cached:
            chz_cost += chz.cost_s
            fresh = True
        models[ch.id] = pulse_map.ChannelModel(scene, ch, chz)
    start = time.perf_counter()
    duration = scene.duration
    given = initial is not None
    guess = (
        from_floor
        and not given
        and duration.mode == "steady_state"
        and duration.warm_start
        and all(ch.charge.mode == "regulate" for ch in scene.active_channels)
    )
    begun = "given" if given else "floor" if guess else "rest"
    if duration.mode == "fixed":
        limit = duration.cycles
    else:
        # from rest the first cycle is the start-up (the full run's warm-up cycle); the
        # floor guess's first cycle is a guess too
        limit = duration.max_cycles + (0 if given else 1)
    period = scene.period_s
    while True:
        states = _start_states(scene, models, initial, guess)
        records: dict[int, list[float]] = {k: [] for k in models}
        blocks: dict[int, list[tuple[int, np.ndarray]]] = {k: [] for k in models}
        metrics: dict[int, list[CycleMetrics]] = {k: [] for k in models}
        steady = False
        change: float | None = None
        retry = False
        for j in range(limit):
            for k, model in models.items():
                rec = records[k]
                t0 = model.timing.start_s + j * period
                first = len(rec) // network.SAMPLE_WIDTH
                if first and rec[-network.SAMPLE_WIDTH] >= t0:
                    first -= 1
                states[k], _ = model.run_cycle(states[k], t0, rec)
                rows = network.sample_rows(rec[first * network.SAMPLE_WIDTH :])
                blocks[k].append((first, rows))
                # strided columns: cycle_metrics copies what it keeps (window), so its
                # figures are those of contiguous arrays
                wave = Waveforms(
                    rows[:, 0],
                    {
                        f"v(vc{k})": rows[:, 2],
                        "v(vbus)": rows[:, 4],
                        f"i(v.x{k}.vip)": rows[:, 5],
                    },
                )
                metrics[k].append(
                    analysis.cycle_metrics(
                        wave,
                        k,
                        t0,
                        period,
                        j,
                        scene.target_voltage_V,
                        scene.load.capacitance_F,
                        model.timing.charge_window_s,
                    )
                )
            if guess and j == 0 and _guess_failed(scene, models, metrics, states):
                retry = True
                break
            # one cycle: its end against its start; two or more: the last two cycles'
            # change, which the steady-state test reads (a steady-state scene's first attempt
            # is `cycles` long, as at the ngspice levels)
            change = _change(scene, metrics, states)
            enough = j >= 1 and j + 1 >= duration.cycles
            if duration.mode == "steady_state" and enough and change <= duration.tolerance:
                steady = True
                break
        if not retry:
            break
        # start again from rest; the thrown-away cycle's time and PWM slots stay counted
        guess = False
        begun = "rest after floor"
    samples = {k: _join(b) for k, b in blocks.items()}
    wall = time.perf_counter() - start
    return _Run(
        models,
        samples,
        metrics,
        states,
        steady,
        change,
        wall,
        chz_cost,
        fresh,
        begun,
    )


def _start_states(
    scene: Scene,
    models: dict[int, pulse_map.ChannelModel],
    initial: dict[str, float] | None,
    guess: bool,
) -> dict[int, network.State]:
    """Each channel's state at the run's start: ``initial`` when given (``vcK``, ``outK``,
    ``xK.sn`` [V]), else the floor guess, else rest."""
    states: dict[int, network.State] = {}
    for k, model in models.items():
        st = _floor_state(model, scene.target_voltage_V) if guess else _rest_state(model)
        if initial is not None:
            v_c = initial.get(f"vc{k}", 0.0)
            v_out = initial.get(f"out{k}", v_c)
            st = network.State(v_out, v_c, initial.get(f"x{k}.sn", v_out), st.v_bus, True)
            vt = scene.target_voltage_V
            st.enabled = st.v_sn < vt - model.ch.charge.hysteresis_V
        states[k] = st
    return states


def _guess_failed(
    scene: Scene,
    models: dict[int, pulse_map.ChannelModel],
    metrics: dict[int, list[CycleMetrics]],
    states: dict[int, network.State],
) -> bool:
    """True when the first cycle from :func:`_floor_state` shows the guess does not hold
    for some channel.

    The guess assumed the charge lifts V_C back to the target. It fails where the first
    cycle's V_C peak stays short of :data:`FLOOR_REACH` of the target (the flyback's ceiling
    is below the target: the periodic cycle is not the regulated one), or where the charge
    lifts V_C by less than the hysteresis while V_C sinks over the cycle by more than the
    periodicity tolerance (a ceiling below the floor).
    """
    sink = scene.duration.tolerance * scene.target_voltage_V
    for k, model in models.items():
        first_cycle = metrics[k][0]
        lift = first_cycle.v_c_peak_V - first_cycle.v_c_start_V
        if first_cycle.v_c_peak_V < FLOOR_REACH * scene.target_voltage_V:
            return True
        if lift < model.ch.charge.hysteresis_V and states[k].v_c < first_cycle.v_c_start_V - sink:
            return True
    return False


def _waveforms(scene: Scene, run: _Run) -> Waveforms:
    """All channels on one time axis; the rail sags of the channels add."""
    cell = scene.cell
    ids = list(run.samples)
    if len(ids) == 1:
        k = ids[0]
        out = run.samples[k]
        t = np.asarray(out["t"])
        vbus = np.asarray(out["vbus"])
        signals = {
            f"v(vc{k})": np.asarray(out["vc"]),
            f"v(out{k})": np.asarray(out["out"]),
            f"i(v.x{k}.vip)": np.asarray(out["ip"]),
            f"v(x{k}.sn)": np.asarray(out["sn"]),
        }
    else:
        t = np.unique(np.concatenate([np.asarray(run.samples[k]["t"]) for k in ids]))
        idle = board.rail_idle_V(scene, discharging=False)
        vbus = np.full(t.shape, idle)
        signals = {}
        for k in ids:
            out = run.samples[k]
            tk = np.asarray(out["t"])
            signals[f"v(vc{k})"] = np.interp(t, tk, np.asarray(out["vc"]))
            signals[f"v(out{k})"] = np.interp(t, tk, np.asarray(out["out"]))
            signals[f"i(v.x{k}.vip)"] = np.interp(t, tk, np.asarray(out["ip"]))
            signals[f"v(x{k}.sn)"] = np.interp(t, tk, np.asarray(out["sn"]))
            vbus -= idle - np.interp(t, tk, np.asarray(out["vbus"]))
    signals["v(vbus)"] = vbus
    signals["i(vcs)"] = (cell.open_circuit_voltage_V - vbus) / cell.internal_resistance_ohm
    return Waveforms(t, signals)


def describe(scene: Scene) -> str:
    """The short text that stands for the deck of a reduced run."""
    lines = [
        deckguard.comment_line(
            f"drive-sim reduced model of scene {scene.name} (no ngspice deck at this level)"
        ),
        "* per-PWM-pulse map: exact linear stepping of C1 + DEA + sense lag + rail between",
        "* pulses, pulse charge tables from device-level ngspice characterisation decks,",
        "* quasi-static Q2 discharge from its DC I(Vds) at the scene's gate drive.",
    ]
    for ch in scene.active_channels:
        chz = tables.characterise(scene, ch)
        lines.append(
            f"* channel {ch.id}: characterisation {chz.key[:16]}, Q2 gate "
            f"{chz.q2_gate_V:.4f} V, rails {', '.join(f'{v:.4f}' for v in chz.rails_V)} V"
        )
    return "\n".join(lines) + "\n"


def simulate(
    scene: Scene,
    *,
    quality_factor: float = dynamics.QUALITY_FACTOR,
    progress: Progress | None = None,
    initial_V: dict[str, float] | None = None,
) -> Any:
    """Run a scene with the reduced model until its duration is met; a
    :class:`drive.analysis.result.Result` comparable with the full run's.

    Parameters
    ----------
    scene : Scene
        A validated scene.
    quality_factor : float
        Q of the TS-DEA's first mode for the stroke [1].
    progress : callable, optional
        Receives one-line progress messages.
    initial_V : dict, optional
        Start state in the form of :func:`periodic_state` (default: a warm steady-state
        scene starts from the discharge floor of the target, :func:`_floor_state`, others
        from rest; ``attempts[-1].start`` says which).

    Returns
    -------
    drive.analysis.result.Result
        ``attempts[-1]`` is the reduced run (``wall_s`` its Python time, ``accepted_points``
        its PWM slots and jumps, ``ngspice_version`` ``"reduced model"``); when the
        characterisation ran in this call (not from the cache), an attempt of 0 cycles,
        preset ``"characterisation"``, ``warm_up`` true, carries its ngspice cost before it.
        ``wall_s`` of the result is the reduced run's alone. No stress checks.
    """
    dynamics.check_quality_factor(quality_factor)
    run = _run(scene, progress, initial_V)
    post = time.perf_counter()
    wave = _waveforms(scene, run)
    channels = []
    for ch in scene.active_channels:
        metrics = run.metrics[ch.id]
        result = result_mod.ChannelResult(ch.id, metrics, scene.target_voltage_V)
        result.warm = initial_V is not None
        if scene.outputs.stroke:
            result.stroke_pp_m, result.reference_stroke_pp_m = stroke.strokes(
                scene, quality_factor, wave.time_s, wave[f"v(vc{ch.id})"], metrics[-1].start_s
            )
        channels.append(result)
    n_cycles = len(next(iter(run.metrics.values())))
    stop = circuit.stop_time(scene, n_cycles)
    w = Waveforms(wave.time_s, {"i": wave["i(vcs)"]}).window(stop - scene.period_s, stop)
    cell_energy = scene.cell.open_circuit_voltage_V * analysis.integrate(w.time_s, w["i"])
    wall = run.wall_s + (time.perf_counter() - post)
    attempts = []
    if run.characterised_now:
        attempts.append(
            result_mod.Attempt(
                0,
                engine.RunStats(wall_s=run.characterisation_s, ngspice_version="characterisation"),
                None,
                "characterisation",
                warm_up=True,
                fidelity="device",  # device-model ngspice decks
            )
        )
    steps = sum(m.steps for m in run.channels.values())
    attempts.append(
        result_mod.Attempt(
            n_cycles,
            engine.RunStats(wall_s=wall, accepted_points=steps, ngspice_version="reduced model"),
            run.change,
            "reduced",
            fidelity="reduced",
            start=run.start,
        )
    )
    vbus = wave["v(vbus)"]
    return result_mod.Result(
        scene=scene,
        channels=channels,
        attempts=attempts,
        steady_state=run.steady,
        cell_energy_per_cycle_J=cell_energy,
        vbus_min_V=float(vbus.min()),
        vbus_max_V=float(vbus.max()),
        wall_s=wall,
        deck=describe(scene),
        waveforms=wave,
        quality_factor=quality_factor,
    )


def periodic_state(scene: Scene, *, progress: Progress | None = None) -> dict[str, float]:
    """Node voltages at the start of a periodic cycle, from a reduced run to steady state,
    in the form of ``Simulation._end_state`` (``vcK``, ``outK``, ``xK.sn`` [V]): the
    initial condition of a warm-started ngspice run.

    The run starts from rest, not from :func:`_floor_state`: it costs milliseconds against
    the seconds of the ngspice run it starts, and the device-level results (and the golden
    cases' gold) keep the warm start they were made with. From the floor the state differs
    within the periodicity tolerance, which moved the golden discharge residual of the
    three-channel case (a fraction of V_C, 0.8674) by 1.5e-4, 1.7e-4 of it (tolerance 1e-4
    of it).
    """
    run = _run(scene, progress, from_floor=False)
    state: dict[str, float] = {}
    for k, st in run.states.items():
        state[f"vc{k}"] = st.v_c
        state[f"out{k}"] = st.v_out
        state[f"x{k}.sn"] = st.v_sn
    return state
