"""The split solution of a multi-channel device or switch scene: one deck per channel,
the shared rail iterated to a fixed point (waveform relaxation, Gauss-Seidel).

Why: the channels share only the rail (the cell behind its 2.5 Ω and the 10 µF bus
capacitor, and the MCU supply on it), and couple weakly through it, while one deck of all
of them pays for every channel's edges and ringing at every time step of the others: on
``three-channel`` at ``accurate`` the monolithic deck took 1.31 M points and 106 s of
ngspice's time against 0.235 M and 10.5 s for one channel (5.5x the points, 10x the time,
a 324 MB raw file). One deck per channel costs about what one channel costs, each.

How (:func:`solve`):

1. Every channel's draw from the rail has a first estimate (the reduced level's primary
   current, a per-PWM-period mean, :func:`drive.levels.reduced.simulate`; or none).
2. In channel order, each channel runs alone (:func:`drive.circuit.deck.split_channel_deck`:
   its own time axis, t = 0 at its cycle start) with the rail as in every deck and a
   current sink on ``vbus`` carrying the other channels' draw: the latest one known
   (Gauss-Seidel: channel 2 sees channel 1's actual draw), each channel idle before its
   first cycle and repeating its last after its deck's end, as in the monolithic deck,
   mean over :data:`BIN_PWM_PERIODS` PWM periods (:func:`drive.circuit.rail.binned_pwl`):
   the bus capacitor's 25 µs time constant filters the rest. Its actual draw (the primary
   current and its gate pins' share of the MCU supply) replaces the estimate.
3. The check: for each channel, the rail its deck saw against the rail the others' actual
   draws would have given it (the linear response of the rail network to the difference,
   :func:`drive.circuit.rail.rail_voltage_V`). A channel more than ``tolerance_V`` off
   runs again, in order, until none is or :data:`MAX_PASSES` passes have run.
4. The waveforms are put on one time axis as the monolithic deck's are: each channel's own
   vectors from its deck, and the rail (``v(vbus)``, ``i(vcs)``, ``v(vdd)``) solved
   exactly from all channels' actual draws, ripple included.

What it leaves out: the other channels' pulse ripple on the rail a channel's deck sees
(the sink is their mean over a few PWM periods); it is back in the rail of the result.
The step control of each deck sees its own channel only, so edges that the monolithic
deck resolves more finely because another channel's edge lies next to them (the PWM
carriers of channels 120° apart at 86 Hz and 250 kHz fall within 30 ns of each other)
come out as in a one-channel run: at ``accurate`` Q1's drain-voltage peak reads 4-6 %
below the monolithic deck's, which itself reads 9 % below the ``stress`` preset's (37.0 V)
on ``three-channel``: ``accurate``'s damping of that spike, documented in
:data:`drive.circuit.deck.PRESETS`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from drive.circuit import deck as circuit
from drive.circuit import rail
from drive.engine.ngspice import RawData, RunOutput, RunStats
from drive.scene.model import Channel, Scene

Array = NDArray[np.float64]

METHODS = ("split", "monolithic")
"""How a multi-channel device or switch scene is solved: ``split`` (this module, the
default) or ``monolithic`` (one deck of every channel, :func:`drive.circuit.deck.build_deck`)."""

BIN_PWM_PERIODS = 4.0
"""Width of the bins of the other channels' mean draw, in PWM periods [1] (16 µs at
250 kHz, against the rail's 25 µs time constant). Measured on ``three-channel`` at
``accurate``: every figure within a third of its ``accurate`` budget of the monolithic
deck's (reports in the commit that chose it)."""

RAIL_TOLERANCE_V = 5e-3
"""Largest difference between the rail a channel's deck saw and the one the others' actual
draws give it [V] before the channel runs again: 0.14 % of a 3.6 V rail; the energy of a
pulse goes with the rail squared (0.3 %, against the 2 % energy budget), V_C is regulated."""

CHECK_PWM_PERIODS = 100.0
"""Width of the bins the rail check compares the draws over, in PWM periods [1] (0.4 ms at
250 kHz): pulse skipping fires a pulse or not wherever the regulation's threshold falls,
so two runs of one channel differ by single pulses (about 10 mV on the rail for a bin of
a few PWM periods, measured on ``three-channel``, pass after pass) while its figures
move by a tenth of their budgets; a systematic error, a wrong draw, shows over long bins."""

MAX_PASSES = 3
"""Passes over the channels at most [1]."""

RAIL_VECTORS = ("v(vbus)", "i(vcs)", "v(vdd)", *circuit.SPLIT_VECTORS)
"""Vectors of a channel's deck that stand for the shared rail, left out of the merged
result: ``v(vbus)``, ``i(vcs)`` and ``v(vdd)`` are solved again from all channels' draws
(:func:`drive.circuit.rail.rail_voltage_V`); ``i(v.xsup.vdd)``, the MCU supply's current
in one channel's deck, has no counterpart in the result (the energy audit, its one reader,
runs on single-channel scenes only)."""

RunDeck = Callable[[str], tuple[str, RunOutput]]
"""Runs a deck: returns the deck that ran (a recovery may amend it) and its output."""


@dataclass
class _Draw:
    """One channel's draw from the rail on its own time axis (t = 0 at its cycle start):
    samples over [0, ``span_s``], idle before, its last period repeated after."""

    time_s: Array
    draw_A: Array
    span_s: float
    period_s: float

    def _folded(self, rel: Array) -> tuple[Array, Array]:
        """Times folded into the samples' span, and the whole periods taken off."""
        over = np.maximum(np.ceil((rel - self.span_s) / self.period_s - 1e-12), 0.0)
        return rel - over * self.period_s, over

    def charge_C(self, rel: Array) -> Array:
        """The charge drawn from t = 0 to ``rel`` [C] (0 before t = 0)."""
        cum = np.concatenate(
            [[0.0], np.cumsum(np.diff(self.time_s) * 0.5 * (self.draw_A[1:] + self.draw_A[:-1]))]
        )
        folded, over = self._folded(np.asarray(rel, dtype=float))
        inside = np.interp(np.clip(folded, 0.0, self.span_s), self.time_s, cum)
        last = cum[-1] - np.interp(self.span_s - self.period_s, self.time_s, cum)
        return np.where(np.asarray(rel) < 0, 0.0, inside + over * last)

    def at(self, rel: Array) -> Array:
        """The draw at ``rel`` [A] (0 before t = 0)."""
        folded, _ = self._folded(np.asarray(rel, dtype=float))
        return np.where(np.asarray(rel) < 0, 0.0, np.interp(folded, self.time_s, self.draw_A))


@dataclass
class Solution:
    """What :func:`solve` gives: the merged output as one run's, and what each deck cost."""

    output: RunOutput
    decks: dict[int, str]
    runs: list[tuple[int, RunStats]] = field(default_factory=list)
    """(channel, its deck's statistics), in the order the decks ran."""
    rail_change_V: dict[int, float] = field(default_factory=dict)
    """Per channel, the last check's difference between the rail its deck saw and the one
    the others' actual draws give [V]."""
    passes: int = 0


def _starts(scene: Scene) -> dict[int, float]:
    return {ch.id: circuit.channel_timing(scene, ch).start_s for ch in scene.active_channels}


def _others_pwl(
    scene: Scene,
    k: int,
    draws: dict[int, _Draw],
    span_s: float,
    starts: dict[int, float],
    bin_pwm_periods: float = BIN_PWM_PERIODS,
) -> tuple[Array, Array]:
    """The PWL sink of channel ``k``'s deck: the others' draw binned, on k's time axis."""
    ch = next(c for c in scene.active_channels if c.id == k)
    bin_s = bin_pwm_periods / ch.charge.pwm_frequency_Hz
    n = max(1, math.ceil(span_s / bin_s))
    edges = np.linspace(0.0, span_s, n + 1)
    charge = np.zeros_like(edges)
    for j, d in draws.items():
        if j != k:
            charge += d.charge_C(edges + starts[k] - starts[j])
    return rail.binned_pwl(edges, charge)


def _rail_change_V(
    scene: Scene,
    k: int,
    assumed: tuple[Array, Array],
    draws: dict[int, _Draw],
    span_s: float,
    starts: dict[int, float],
) -> float:
    """How far the rail channel ``k``'s deck saw is from the one the others' draws in
    ``draws`` give it [V]: the rail's linear response to the difference of the sinks, both
    binned over :data:`CHECK_PWM_PERIODS`."""
    actual_t, actual_i = _others_pwl(scene, k, draws, span_s, starts, CHECK_PWM_PERIODS)
    ch = next(c for c in scene.active_channels if c.id == k)
    bin_s = CHECK_PWM_PERIODS / ch.charge.pwm_frequency_Hz
    edges = np.linspace(0.0, span_s, max(1, math.ceil(span_s / bin_s)) + 1)
    fine = np.union1d(edges, assumed[0])
    charge = np.concatenate(
        [
            [0.0],
            np.cumsum(
                np.diff(fine) * 0.5 * np.convolve(np.interp(fine, *assumed), [1, 1], "valid")
            ),
        ]
    )
    assumed_t, assumed_i = rail.binned_pwl(edges, np.interp(edges, fine, charge), 0.0)
    t = np.union1d(actual_t, assumed_t)
    diff = np.interp(t, actual_t, actual_i) - np.interp(t, assumed_t, assumed_i)
    return float(np.max(np.abs(rail.rail_voltage_V(scene, t, diff, emf_V=0.0))))


def estimate_from(
    scene: Scene, time_s: Array, signals: dict[str, Array]
) -> dict[int, tuple[Array, Array]]:
    """Each channel's draw over its last whole cycle in ``time_s`` from waveforms with
    ``i(v.xK.vip)`` (a reduced run's), on the channel's own time axis: a first estimate."""
    starts = _starts(scene)
    period = scene.period_s
    out = {}
    for k, s in starts.items():
        cycles = math.floor((time_s[-1] - s) / period + 1e-9)
        t0 = s + max(cycles - 1, 0) * period
        keep = (time_s >= t0) & (time_s <= t0 + period)
        out[k] = (time_s[keep] - t0, signals[f"i(v.x{k}.vip)"][keep])
    return out


def solve(
    scene: Scene,
    cycles: int,
    run: RunDeck,
    *,
    preset: circuit.AccuracyPreset | None = None,
    initial_V: dict[str, float] | None = None,
    estimate: dict[int, tuple[Array, Array]] | None = None,
    tolerance_V: float = RAIL_TOLERANCE_V,
    progress: Callable[[str], None] | None = None,
) -> Solution:
    """Solve ``scene`` (two or more active channels) for ``cycles`` cycles channel by
    channel (the module's steps 1-4).

    ``estimate``: each channel's draw on its own time axis over one period (time [s],
    current [A]), as :func:`estimate_from` gives; None: no draw known at first.
    """
    say = progress or (lambda _: None)
    starts = _starts(scene)
    period = scene.period_s
    span = cycles * period
    imcu = scene.mcu.supply_current_A
    draws: dict[int, _Draw] = {}
    for k in starts:
        if estimate is not None and k in estimate and estimate[k][0].size >= 2:
            t, i = estimate[k]
            draws[k] = _Draw(np.asarray(t), np.asarray(i), float(t[-1]), period)
        else:
            draws[k] = _Draw(np.array([0.0, period]), np.zeros(2), period, period)
    solution = Solution(output=None, decks={})  # type: ignore[arg-type]
    assumed: dict[int, tuple[Array, Array]] = {}
    data: dict[int, dict[str, Array]] = {}
    stale = list(starts)
    for p in range(MAX_PASSES):
        for k in stale:
            ch: Channel = next(c for c in scene.active_channels if c.id == k)
            sink = _others_pwl(scene, k, draws, span, starts)
            ic = None
            if initial_V is not None:
                ic = {n: v for n, v in initial_V.items() if n in (f"vc{k}", f"out{k}", f"x{k}.sn")}
            text = circuit.split_channel_deck(scene, ch, cycles, *sink, preset, ic)
            say(f"split pass {p + 1}: channel {k} alone, the others' draw as {sink[0].size} points")
            ran, out = run(text)
            d = out.raw.data
            pins = d[circuit.SPLIT_VECTORS[0]] - imcu
            draws[k] = _Draw(d["time"], d[f"i(v.x{k}.vip)"] + pins, span, period)
            assumed[k] = sink
            data[k] = d
            solution.decks[k] = ran
            solution.runs.append((k, out.stats))
        solution.passes = p + 1
        solution.rail_change_V = {
            k: _rail_change_V(scene, k, assumed[k], draws, span, starts) for k in starts
        }
        worst = max(solution.rail_change_V.values())
        say(
            f"split pass {p + 1}: rail off by at most {worst * 1e3:.2f} mV (tolerance {tolerance_V * 1e3:g} mV)"
        )
        stale = [k for k, v in solution.rail_change_V.items() if v > tolerance_V]
        if not stale:
            break
    solution.output = _merged(scene, cycles, data, draws, starts, solution.runs)
    return solution


def _merged(
    scene: Scene,
    cycles: int,
    data: dict[int, dict[str, Array]],
    draws: dict[int, _Draw],
    starts: dict[int, float],
    runs: list[tuple[int, RunStats]],
) -> RunOutput:
    """Every channel's vectors on one time axis over the monolithic deck's span, the rail
    solved from all draws (each channel holds its start state before its first cycle and
    repeats its last cycle after its deck's end)."""
    period = scene.period_s
    stop = circuit.stop_time(scene, cycles)
    span = cycles * period
    pieces = [np.array([0.0, stop])]
    for k, d in data.items():
        t = d["time"] + starts[k]
        pieces.append(t[t <= stop])
        later = t + period
        pieces.append(later[(later > starts[k] + span) & (later <= stop)])
    grid = np.unique(np.concatenate(pieces))
    signals: dict[str, Array] = {}
    total = np.full(grid.shape, scene.mcu.supply_current_A)
    for k, d in data.items():
        rel = grid - starts[k]
        folded = rel - np.maximum(np.ceil((rel - span) / period - 1e-12), 0.0) * period
        folded = np.clip(folded, 0.0, span)
        for name, values in d.items():
            if name != "time" and name not in RAIL_VECTORS:
                signals[name] = np.interp(folded, d["time"], values)
        total += draws[k].at(rel)
    vbus = rail.rail_voltage_V(scene, grid, total)
    signals["v(vbus)"] = vbus
    signals["i(vcs)"] = rail.cell_current_A(scene, vbus)
    signals["v(vdd)"] = rail.vdd_V(scene, vbus)
    stats = [s for _, s in runs]
    summed = RunStats(
        wall_s=sum(s.wall_s for s in stats),
        accepted_points=sum(s.accepted_points or 0 for s in stats),
        rejected_points=sum(s.rejected_points or 0 for s in stats),
        analysis_s=sum(s.analysis_s or 0.0 for s in stats),
        raw_bytes=max(s.raw_bytes for s in stats),
        ngspice_version=stats[-1].ngspice_version,
    )
    raw = RawData(
        title=f"split solution of {scene.name}",
        plotname="Transient Analysis",
        names=("time", *signals),
        units=(),
        data={"time": grid, **signals},
    )
    return RunOutput(raw=raw, stats=summed, log="")
