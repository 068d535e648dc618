"""The runner chain: scene → deck → ngspice → waveforms → metrics → DEA model → result.

Library use::

    from drive.report.run import write_report
    from drive.scene.model import resolve
    from drive.simulation import Simulation

    result = Simulation(resolve("paper-demo")).run()
    write_report(result, "build/paper-demo")
"""

from __future__ import annotations

import dataclasses
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from drive import parts
from drive.analysis import guards, stroke
from drive.analysis import metrics as analysis
from drive.analysis import verdict as verdict_mod
from drive.analysis.metrics import CycleMetrics, StressCheck, Waveforms
from drive.analysis.result import Attempt, ChannelResult, Flag, Result
from drive.circuit import deck as circuit
from drive.dea import dynamics
from drive.engine import ngspice as engine
from drive.engine import recovery, relaxation
from drive.errors import InputError
from drive.levels import averaged, ladder, reduced, tables
from drive.scene.model import Scene

Progress = Callable[[str], None]


MAX_SPAN_S = 600.0
"""Default longest simulated span of one ngspice run [s] (``--max-span``): 60 cycles at
0.1 Hz, the slowest actuation a scene takes."""

MAX_RAW_BYTES = 16e9
"""Default largest estimated raw file of one ngspice run [bytes] (``--max-raw-mb``): the
run reads it into memory whole, and this machine class has 24 GiB."""


def _quiet(_: str) -> None:
    pass


class Simulation:
    """Run a scene end to end.

    Parameters
    ----------
    scene : Scene
        A validated scene.
    quality_factor : float
        Q of the TS-DEA's first mode for the stroke [1].
    progress : callable, optional
        Receives one-line progress messages (the CLI prints them to stderr).
    timeout_s : float
        Wall-time budget of each ngspice run [s].
    max_span_s : float
        Longest simulated span of one ngspice run [s]; a longer one is refused before it
        starts (:class:`~drive.errors.InputError`, with the estimate).
    max_raw_bytes : float
        Largest raw file of one ngspice run [bytes], as
        :func:`drive.circuit.deck.estimated_size` estimates it; a larger one is refused so.
    multichannel : str
        How a scene of two or more active channels is solved at the device and switch
        levels (:data:`drive.engine.relaxation.METHODS`): ``split`` (the default), one deck
        per channel with the shared rail iterated to a fixed point
        (:mod:`drive.engine.relaxation`), or ``monolithic``, one deck of all of them.
    """

    def __init__(
        self,
        scene: Scene,
        *,
        quality_factor: float = dynamics.QUALITY_FACTOR,
        progress: Progress | None = None,
        timeout_s: float = 1800.0,
        preset: circuit.AccuracyPreset | None = None,
        deck_options: dict[str, bool] | None = None,
        keep_preset: bool = False,
        nudge_V: float = 0.0,
        max_span_s: float = MAX_SPAN_S,
        max_raw_bytes: float = MAX_RAW_BYTES,
        multichannel: str = "split",
    ) -> None:
        if multichannel not in relaxation.METHODS:
            raise InputError("--multichannel", multichannel, " or ".join(relaxation.METHODS))
        self.multichannel = multichannel
        self.scene = scene
        self.max_span_s = max_span_s
        self.max_raw_bytes = max_raw_bytes
        self.quality_factor = quality_factor
        self.progress = progress or _quiet
        self.timeout_s = timeout_s
        self.preset = preset
        """Settings that replace the scene's preset (the bench's ``naive`` baseline and the
        halved reference); None: ``circuit.preset_of(scene)``."""
        self.nudge_V = nudge_V
        """Added to each V_C of the warm-start state [V]: the bench's probe of how much a
        run's metrics move for a change far below any tolerance (pulse-skipping dither)."""
        self.keep_preset = keep_preset
        """``fidelity = "auto"`` keeps ``scene.preset`` (the user named it) instead of
        choosing one."""
        self.deck_options = deck_options or {}
        """Keyword switches of :func:`drive.circuit.deck.build_deck` (the bench undoes skips)."""
        self._recovery: recovery.Recovered | None = None
        """How the last ngspice run got its answer (set by :meth:`_run_once`)."""

    def _run_once(
        self,
        cycles: int,
        scene: Scene | None = None,
        initial_V: dict[str, float] | None = None,
        what: str = "",
    ) -> tuple[str, engine.RunOutput]:
        main = scene is None
        scene = scene or self.scene
        preset = self.preset if main and self.preset is not None else None
        options = self.deck_options if main else {}
        split = self._splits(scene) and not options
        self.check_size(scene, cycles, preset, split=split)
        if split:
            return self._run_split(scene, cycles, preset, initial_V, what)
        if scene.fidelity == "averaged":
            if options:
                raise ValueError("the averaged level has no skips to undo")
            deck = averaged.build_deck(scene, cycles, preset, initial_V)
        else:
            deck = circuit.build_deck(scene, cycles, preset, initial_V=initial_V, **options)
        shown = preset.name if preset is not None else scene.preset
        simulated = circuit.stop_time(scene, cycles)
        start_from = "from a warm state" if initial_V else "from rest"
        self.progress(
            f"ngspice{what}: {len(scene.active_channels)} channel(s), {cycles} cycle(s), "
            f"{simulated * 1e3:.1f} ms simulated {start_from}, {scene.fidelity} models, preset {shown}"
        )
        done = threading.Event()
        start = time.perf_counter()

        def heartbeat() -> None:
            while not done.wait(15.0):
                self.progress(f"  ... still running, {time.perf_counter() - start:.0f} s")

        beat = threading.Thread(target=heartbeat, daemon=True)
        beat.start()
        try:
            out, how = recovery.run(deck, timeout_s=self.timeout_s, progress=self.progress)
        finally:
            done.set()
        self._recovery = how
        if how.recovered:
            self.progress(f"  {how.describe()}")
            deck = how.deck
        st = out.stats
        self.progress(
            f"  done in {st.wall_s:.1f} s: {st.accepted_points or 0:,} accepted and "
            f"{st.rejected_points or 0:,} rejected time points, raw {st.raw_bytes / 1e6:.1f} MB"
        )
        return deck, out

    def _splits(self, scene: Scene) -> bool:
        """True when ``scene`` runs as the split solution: two or more active channels at
        the device or switch level, and :attr:`multichannel` ``split``."""
        return (
            self.multichannel == "split"
            and scene.fidelity in ("device", "switch")
            and len(scene.active_channels) >= 2
        )

    def _run_split(
        self,
        scene: Scene,
        cycles: int,
        preset: circuit.AccuracyPreset | None,
        initial_V: dict[str, float] | None,
        what: str,
    ) -> tuple[str, engine.RunOutput]:
        """:meth:`_run_once` as the split solution (:func:`drive.engine.relaxation.solve`),
        the first estimate of each channel's draw from the reduced level (milliseconds);
        the decks' statistics are summed into one run's (the raw size is the largest
        deck's: one is on disk at a time)."""
        shown = preset.name if preset is not None else scene.preset
        self.progress(
            f"ngspice{what}: {len(scene.active_channels)} channel(s) split, one deck each, "
            f"{cycles} cycle(s), {scene.fidelity} models, preset {shown}"
        )
        estimate = None
        try:
            first = reduced.simulate(scene, initial_V=initial_V)
        except Exception as why:  # noqa: BLE001 (only a first estimate: start from none)
            self.progress(f"  split: no first estimate from the reduced model ({why!r})")
        else:
            assert first.waveforms is not None
            estimate = relaxation.estimate_from(
                scene, first.waveforms.time_s, first.waveforms.signals
            )
        recovered: list[recovery.Recovered] = []

        def run(deck: str) -> tuple[str, engine.RunOutput]:
            out, how = recovery.run(deck, timeout_s=self.timeout_s, progress=self.progress)
            recovered.append(how)
            st = out.stats
            self.progress(
                f"  done in {st.wall_s:.1f} s: {st.accepted_points or 0:,} accepted and "
                f"{st.rejected_points or 0:,} rejected time points, raw {st.raw_bytes / 1e6:.1f} MB"
            )
            return (how.deck if how.recovered else deck), out

        solution = relaxation.solve(
            scene,
            cycles,
            run,
            preset=preset,
            initial_V=initial_V,
            estimate=estimate,
            progress=self.progress,
        )
        worse = [h for h in recovered if h.recovered]
        self._recovery = worse[-1] if worse else recovered[-1]
        deck = "\n".join(solution.decks[k] for k in sorted(solution.decks))
        return deck, solution.output

    def check_size(
        self,
        scene: Scene,
        cycles: int,
        preset: circuit.AccuracyPreset | None = None,
        *,
        split: bool = False,
    ) -> None:
        """Refuse a run whose span or raw file would pass the limits, before it starts
        (:class:`InputError` naming the option; ``split``: the largest one-channel deck of
        the split solution's)."""
        span, raw = circuit.estimated_size(scene, cycles, preset)
        if split:
            raw = circuit.split_estimated_size(scene, cycles, preset)[1]
        if span > self.max_span_s:
            raise InputError(
                "--max-span",
                f"{span:.4g} s ({cycles} cycle(s) at {scene.actuation_frequency_Hz:g} Hz)",
                f"a run of at most {self.max_span_s:g} s simulated; raise --max-span or "
                "run fewer cycles",
            )
        if raw > self.max_raw_bytes:
            raise InputError(
                "--max-raw-mb",
                f"an estimated {raw / 1e6:,.0f} MB raw file ({cycles} cycle(s), preset "
                f"{(preset or circuit.preset_of(scene)).name})",
                f"at most {self.max_raw_bytes / 1e6:,.0f} MB; raise --max-raw-mb, run fewer "
                "cycles, or a faster preset or fidelity",
            )

    def run(self) -> Result:
        """Simulate until the scene's duration is met and analyse the waveforms.

        ``fidelity = "auto"`` is resolved first (:func:`drive.levels.ladder.choose`); the
        ``reduced`` level runs in Python (:mod:`drive.levels.reduced`), the others in ngspice.
        """
        start = time.perf_counter()
        choice = ladder.choose(self.scene, keep_preset=self.keep_preset)
        if choice.fidelity != self.scene.fidelity or choice.preset != self.scene.preset:
            self.progress(f"fidelity auto: {choice.reason}")
        self.scene = dataclasses.replace(
            self.scene,
            fidelity=choice.fidelity,  # type: ignore[arg-type]
            preset=choice.preset,  # type: ignore[arg-type]
        )
        if self.scene.outputs.stress and choice.fidelity != "device":
            self.progress(
                "note: part stress needs device models; "
                + {
                    "reduced": "the reduced model reports none",
                    "averaged": "the averaged level (no switching) reports none",
                }.get(
                    choice.fidelity,
                    "at the switch level the Q1 drain spike and D1's reverse current "
                    "read low (damped leakage ring, linear capacitances)",
                )
            )
        if self.scene.outputs.energy_audit and choice.fidelity == "averaged":
            self.progress("note: the averaged level has no energy audit (no device branches)")
        if choice.fidelity == "reduced":
            result = reduced.simulate(
                self.scene, quality_factor=self.quality_factor, progress=self.progress
            )
        else:
            result = self._run_ngspice()
        result.fidelity_reason = choice.reason
        result.flags = guards.flags_of(result)
        outside = ladder.outside_envelope(self.scene)
        if outside:
            result.flags.append(Flag("outside-envelope", outside))
        for ch in result.channels:
            ch.verdict = verdict_mod.judge(result, ch)
        for flag in result.flags:
            self.progress(f"WARNING ({flag.check}): {flag.message}")
        result.wall_s = time.perf_counter() - start
        return result

    def _run_ngspice(self) -> Result:
        scene = self.scene
        cycles = scene.duration.cycles
        attempts: list[Attempt] = []
        initial: dict[str, float] | None = None
        warm = scene.duration.mode == "steady_state" and scene.duration.warm_start
        if warm:
            initial = self._warm_up(attempts)
            if self.nudge_V:
                initial = {
                    k: v + (self.nudge_V if k.startswith("vc") else 0.0) for k, v in initial.items()
                }
        if scene.fidelity == "averaged":  # its deck is written from these tables
            for ch in scene.active_channels:
                tables.characterise(scene, ch, progress=self.progress)
        done_cycles = 0
        while True:
            deck, out = self._run_once(cycles, initial_V=initial)
            wave = Waveforms(out.raw.data["time"], self._signals(scene, out.raw.data))
            per_channel = {ch.id: self._cycles(wave, ch, cycles) for ch in scene.active_channels}
            change = self._max_change(wave, per_channel, cycles)
            preset = self.preset.name if self.preset is not None else scene.preset
            attempts.append(
                Attempt(
                    cycles,
                    out.stats,
                    change,
                    preset,
                    fidelity=scene.fidelity,
                    recovery=self._recovery,
                )
            )
            done_cycles += cycles
            steady = change <= scene.duration.tolerance
            limit = done_cycles >= scene.duration.max_cycles
            if scene.duration.mode == "fixed" or steady or limit:
                break
            if warm:
                # continue from where this run ended
                initial = self._end_state(wave, cycles)
                cycles = min(cycles, scene.duration.max_cycles - done_cycles)
                how = "continuing from its end"
            else:
                cycles = min(2 * cycles, scene.duration.max_cycles)
                how = "rerunning longer from rest"
            self.progress(
                f"  not yet periodic (change over the last cycle {change:.2e} > "
                f"{scene.duration.tolerance:g}); {how}"
            )
        channels = [
            self._channel_result(wave, ch, per_channel[ch.id]) for ch in scene.active_channels
        ]
        for ch_result in channels:
            ch_result.warm = warm
        cell_energy = self._cell_energy(wave, cycles)
        vbus = wave["v(vbus)"]
        return Result(
            scene=scene,
            channels=channels,
            attempts=attempts,
            steady_state=bool(steady),
            cell_energy_per_cycle_J=cell_energy,
            vbus_min_V=float(vbus.min()),
            vbus_max_V=float(vbus.max()),
            wall_s=0.0,
            deck=deck,
            waveforms=wave,
            quality_factor=self.quality_factor,
        )

    # helpers -------------------------------------------------------------------
    @staticmethod
    def _signals(scene: Scene, data: dict[str, Any]) -> dict[str, Any]:
        """A run's vectors but time, with those computed from the rail where a device or
        switch deck does not save them (:func:`drive.circuit.deck.with_derived`)."""
        signals = {k: v for k, v in data.items() if k != "time"}
        if scene.fidelity in ("device", "switch"):
            signals = circuit.with_derived(scene, signals)
        return signals

    def _warm_up(self, attempts: list[Attempt]) -> dict[str, float]:
        """The state a warm start begins from: the reduced model's periodic state, or (where
        the reduced model cannot run the scene) the end of one ``fast`` cycle from rest."""
        began = time.perf_counter()
        try:
            state = reduced.periodic_state(self.scene, progress=self.progress)
        except Exception as why:  # noqa: BLE001 (a warm start is only a shortcut: fall back)
            self.progress(f"warm start: the reduced model cannot run this scene ({why!r})")
        else:
            wall = time.perf_counter() - began
            attempts.append(
                Attempt(
                    0,
                    engine.RunStats(wall_s=wall, ngspice_version="reduced model"),
                    None,
                    "",
                    warm_up=True,
                    fidelity="reduced",
                    start="rest",
                )
            )
            self.progress(f"warm start: periodic state of the reduced model ({wall:.2f} s)")
            return state
        cheap = dataclasses.replace(
            self.scene,
            preset="fast",
            outputs=dataclasses.replace(
                self.scene.outputs, stress=False, plots=False, energy_audit=False
            ),
        )
        _, out = self._run_once(1, scene=cheap, what=" warm-up")
        wave = Waveforms(
            out.raw.data["time"], {k: v for k, v in out.raw.data.items() if k != "time"}
        )
        attempts.append(
            Attempt(
                1,
                out.stats,
                None,
                "fast",
                warm_up=True,
                fidelity=self.scene.fidelity,
                recovery=self._recovery,
            )
        )
        return self._end_state(wave, 1)

    def _end_state(self, wave: Waveforms, cycles: int) -> dict[str, float]:
        """Each channel's V_C, output and sense voltages at the end of its last cycle [V]:
        the initial condition of a run that continues it (the flyback is quiet then)."""
        state: dict[str, float] = {}
        for ch in self.scene.active_channels:
            k = ch.id
            t_end = circuit.channel_timing(self.scene, ch).start_s + cycles * self.scene.period_s
            t_end = min(t_end, float(wave.time_s[-1]))
            out = float(np.interp(t_end, wave.time_s, wave[f"v(out{k})"]))
            state[f"vc{k}"] = float(np.interp(t_end, wave.time_s, wave[f"v(vc{k})"]))
            state[f"out{k}"] = out
            state[f"x{k}.sn"] = out
        return state

    def _cycles(self, wave: Waveforms, ch: Any, cycles: int) -> list[CycleMetrics]:
        scene = self.scene
        timing = circuit.channel_timing(scene, ch)
        t0 = timing.start_s
        return [
            analysis.cycle_metrics(
                wave,
                ch.id,
                t0 + j * scene.period_s,
                scene.period_s,
                j,
                scene.target_voltage_V,
                scene.load.capacitance_F,
                timing.charge_window_s,
            )
            for j in range(cycles)
        ]

    def _max_change(
        self, wave: Waveforms, per_channel: dict[int, list[CycleMetrics]], cycles: int
    ) -> float:
        """How far the run is from periodic [1]: the largest change of V_C over the last
        cycle (end against start), relative to the target, and, with two cycles or more,
        of the last two cycles' metrics (:func:`drive.analysis.metrics.cycle_change`)."""
        target = self.scene.target_voltage_V
        end = self._end_state(wave, cycles)
        changes = []
        for k, metrics in per_channel.items():
            changes.append(abs(end[f"vc{k}"] - metrics[-1].v_c_start_V) / target)
            if len(metrics) >= 2:
                changes.append(analysis.cycle_change(metrics[-1], metrics[-2], target))
        return max(changes)

    def _channel_result(
        self, wave: Waveforms, ch: Any, metrics: list[CycleMetrics]
    ) -> ChannelResult:
        scene = self.scene
        result = ChannelResult(ch.id, metrics, scene.target_voltage_V)
        if scene.outputs.stroke:
            result.stroke_pp_m, result.reference_stroke_pp_m = stroke.strokes(
                scene, self.quality_factor, wave.time_s, wave[f"v(vc{ch.id})"], metrics[-1].start_s
            )
        switching = scene.fidelity != "averaged"  # the averaged level has no Q1, T1, D1
        if scene.outputs.stress and switching:
            result.stress = analysis.stress_checks(wave, ch.id)

            vdd = float(wave["v(vdd)"].max())
            result.stress += [
                StressCheck.of(parts.MCU_VDD_OPERATING, vdd),
                StressCheck.of(parts.MCU_VDD_ABSOLUTE, vdd),
            ]
        if scene.outputs.energy_audit and switching:
            last = metrics[-1]
            result.audit = analysis.energy_audit(
                wave, scene, ch.id, last.start_s, last.start_s + scene.period_s
            )
        return result

    def _cell_energy(self, wave: Waveforms, cycles: int) -> float:
        """The cell's EMF energy over the last full period [J]."""
        scene = self.scene
        stop = circuit.stop_time(scene, cycles)
        w = wave.window(stop - scene.period_s, stop)
        return scene.cell.open_circuit_voltage_V * analysis.integrate(w.time_s, w["i(vcs)"])
