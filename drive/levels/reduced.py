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
Only from the device-level models: :func:`characterise` builds two decks from the same
``spice/*.lib`` files the full run inlines (a transient deck of single pulses and pulse
pairs from precharged outputs, an operating-point deck of Q2, off and on, and D1 reverse
leakage) and runs them with :func:`drive.engine.ngspice.run_deck`. Nothing is fitted to a full
run of the scene under test. The tables are cached on disk, keyed by a hash of the deck
text (``$XDG_CACHE_HOME/drive-sim/reduced`` or ``~/.cache/drive-sim/reduced``), written
atomically; their cost is reported apart from a run's (:attr:`Characterisation.cost_s`).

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

import bisect
import dataclasses
import hashlib
import itertools
import json
import math
import os
import re
import struct
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import scipy.linalg

from drive import deckguard, io, parts
from drive import io as dio
from drive.analysis import metrics as analysis
from drive.analysis import result as result_mod
from drive.analysis import stroke
from drive.analysis.metrics import CycleMetrics, Waveforms
from drive.circuit import board
from drive.circuit import deck as circuit
from drive.dea import dynamics
from drive.engine import ngspice as engine
from drive.scene import model as scene_mod
from drive.scene.model import Channel, Scene

Progress = Callable[[str], None]

FORMAT_VERSION = 3
"""Version of the cached characterisation's layout and of how it is run (3: the pulse
instances split over :data:`PULSE_DECK_PARTS` decks); part of the cache key [1]."""

# Characterisation grid ------------------------------------------------------------------
GRID_TOP_FRACTION = 1.25
"""Highest output voltage of the pulse tables, as a fraction of the target [1]. Pulses fire
at V_out up to the target plus one pulse's jump (a few to ~25 V) and the sense lag; above
about 240 V D1's avalanche during the on-time makes the pulse's charge negative, which the
tables show. Beyond the top the last value is held."""

GRID_POINTS = 23
"""Output voltages of the pulse tables, uniform from 0 V to the top [1]: steps of 12.5 V at
a 220 V target. Linear interpolation on it errs by up to ~2 % of a pulse's charge where
the curve bends most (at 0-25 V and near the avalanche onset)."""

ON_TIME_FRACTIONS = (0.25, 0.5, 0.75)
"""Shortened on-times measured besides the full one, as fractions of it [1]: the comparator
can cut a pulse or start it inside its on-time. Measured for isolated pulses at the middle
rail voltage; linear interpolation in the on-time between them (and 0 at zero on-time)."""

RAIL_SPAN_CURRENT_A = 0.04
"""Flyback draw that sets the span of the rail voltages of the tables [A] (estimate: an
upper bound of the average primary current under continuous pulsing, V·t_on²/(2 L_p T)
= 42 mA at 3.7 V, 0.8 µs, 4 µs; the 2N7002K's current limit keeps it lower). The tables
are measured at V_idle and V_idle − {0.5, 1} × R_int × this current; outside, the rail
correction is extrapolated linearly."""

CHAR_MAX_STEP_PER_PWM = 1 / 100
"""TMAX of the pulse deck as a fraction of the PWM period [1]."""

CHAR_PRESET = circuit.AccuracyPreset(
    "characterisation", reltol=1e-3, max_step_per_pwm=CHAR_MAX_STEP_PER_PWM, method="gear"
)
"""ngspice settings of the characterisation decks, whatever the scene's preset: one table
per set of parts and drive (a reference run's warm start reuses it). Gear at reltol 1e-3
under a step cap of a 100th of the PWM period: a tighter reltol moves single pulses by a
few percent, which the bench's errors of the reduced model against the reference include;
changing these settings moves every table and every level calibrated from them."""

SHIPPED_DIR = Path(__file__).resolve().parents[1] / "data" / "reduced"
"""Characterisations shipped with the package for the built-in scenes (written by
``python -m drive.levels.reduced``; a test fails when one is stale), read when the user's cache
has no entry, so a fresh install's first warm start costs no ngspice run."""

Q2_VDS_GRID_V = (
    0.0,
    1e-4,
    3e-4,
    1e-3,
    3e-3,
    0.01,
    0.03,
    0.1,
    0.3,
    1.0,
    2.0,
    5.0,
    10.0,
    20.0,
    40.0,
    60.0,
    80.0,
    100.0,
    125.0,
    150.0,
    175.0,
    200.0,
    225.0,
    250.0,
    275.0,
    300.0,
    350.0,
)
"""Drain voltages of the Q2 and D1 DC tables [V]: dense near 0, where the subthreshold
current of the BSS127S-7 model collapses within the first 10 mV, then every 20-25 V."""

# Modelling estimates ----------------------------------------------------------------------
DISCHARGE_SAMPLES = 240
"""Samples of the discharge window in the waveforms [1]."""

CURRENT_STEP_S = 1e-9
"""Width of the step between two PWM periods' average primary currents in the sampled
waveform [s]: the integral of the piecewise-constant current errs by this over the PWM
period (2.5e-4 at 250 kHz)."""

MAX_SKIP_POWER = 12
"""Quiet stretches (no pulse while the comparator holds) are stepped in jumps of up to
2**this PWM periods [1]."""

PRUNE_MARGIN_V = 1e-6
"""How far below the comparator's lower threshold (vlow) the whole state must lie after a
quiet jump for the longer jumps to be passed over untried [V].

Why they would fail: between pulses the state follows x' = A x with A Metzler (its
off-diagonal entries, the conductances between the nodes over their capacitances, are
≥ 0) and with row sums ≤ 0 (the only paths to ground are leaks), so every transition
matrix is ≥ 0 with row sums ≤ 1: the sense node after any longer jump is a weighted mean of
the state's three voltages, with weights summing to ≤ 1, and cannot exceed the largest of
them (nor 0). A bound, not an estimate: the rounding of the matrices and of a three-term
product of ~300 V is ~1e-11 V, so a margin well above that leaves every decision as trying
the jump would make it (a test checks the samples bit for bit); a larger one prunes less."""


# Characterisation ----------------------------------------------------------------------------
class BadCache(ValueError):
    """A cached characterisation failed its check (it is made again)."""


@dataclass(frozen=True)
class Characterisation:
    """Device-level tables of one channel of a scene (SI units).

    Pulse tables are on a uniform grid of the output voltage at the pulse's start,
    ``v0_step_V * k`` for k = 0..n-1.

    Attributes
    ----------
    key : str
        Hash of the characterisation decks (the cache key).
    on_time_s, pwm_period_s : float
        The scene's PWM on-time and period [s].
    v0_step_V : float
        Step of the output-voltage grid [V].
    rails_V : tuple of float
        Rail voltages of the isolated-pulse tables, increasing [V]; the middle one is the
        reference of the other tables.
    q_iso_C, qr_iso_C : tuple of tuple of float
        Per rail: charge through D1 into ``out`` and charge drawn from the rail by an
        isolated pulse [C].
    q_follow_C, qr_follow_C : tuple of float
        The same for a pulse one PWM period after another, at the middle rail [C].
    q_partial_C, qr_partial_C : tuple of tuple of float
        Per :data:`ON_TIME_FRACTIONS`: isolated pulses of a shortened on-time, middle rail [C].
    t_inject_s : float
        Median charge centroid of a pulse after its start [s].
    vds_V, i_q2_on_A, i_q2_off_A, i_d1_A : tuple of float
        Q2 drain current at the scene's discharge gate drive and with the gate low, and D1's
        reverse current, against the voltage of ``out`` [V], [A].
    q2_gate_V : float
        Q2's gate voltage in the discharge window (after the pin and gate resistors) [V].
    cost_s : float
        Wall time of the ngspice runs that made it [s].
    """

    key: str
    on_time_s: float
    pwm_period_s: float
    v0_step_V: float
    rails_V: tuple[float, ...]
    q_iso_C: tuple[tuple[float, ...], ...]
    qr_iso_C: tuple[tuple[float, ...], ...]
    q_follow_C: tuple[float, ...]
    qr_follow_C: tuple[float, ...]
    q_partial_C: tuple[tuple[float, ...], ...]
    qr_partial_C: tuple[tuple[float, ...], ...]
    t_inject_s: float
    vds_V: tuple[float, ...]
    i_q2_on_A: tuple[float, ...]
    i_q2_off_A: tuple[float, ...]
    i_d1_A: tuple[float, ...]
    q2_gate_V: float
    cost_s: float = 0.0
    cached: bool = False

    @property
    def points(self) -> int:
        """Points of the output-voltage grid [1]."""
        return len(self.q_follow_C)

    def as_json(self) -> str:
        """JSON text of the tables (the cache file's content), with the SHA-256 of its
        content, so that an entry changed by hand or cut short is not used."""
        data: dict[str, Any] = dataclasses.asdict(self)
        data.pop("cached")
        data["format"] = FORMAT_VERSION
        data["sha256"] = _content_digest(data)
        return json.dumps(data)

    @classmethod
    def from_json(
        cls,
        text: str,
        key: str | None = None,
        channel: Channel | None = None,
        grid_points: int | None = None,
    ) -> Characterisation:
        """Read :meth:`as_json` back, checked: the format, every field and no other, the
        content's SHA-256, ``key`` (the digest of the decks that should have made it), the
        channel's on-time and PWM period, the shapes of the tables (``grid_points`` of
        the output-voltage grid, three rails, one partial table per on-time fraction, the
        Q2 grid) and finite numbers throughout.

        Raises
        ------
        BadCache
            Naming what failed.
        """
        try:
            data = json.loads(text, parse_constant=_no_constant)
        except RecursionError:
            raise BadCache("nested too deeply") from None
        if not isinstance(data, dict):
            raise BadCache("not a JSON object")
        if data.pop("format", None) != FORMAT_VERSION:
            raise BadCache("characterisation cache of another format")
        stored_digest = data.pop("sha256", None)
        if stored_digest != _content_digest({**data, "format": FORMAT_VERSION}):
            raise BadCache("its content does not match its SHA-256 (changed or cut short)")
        names = {f.name for f in dataclasses.fields(cls)} - {"cached"}
        if set(data) != names:
            missing, extra = sorted(names - set(data)), sorted(set(data) - names)
            raise BadCache(f"fields missing {missing} or unknown {extra}")
        if key is not None and data["key"] != key:
            raise BadCache("its key is not the digest of the decks it stands for")

        def tup(v: Any) -> Any:
            return tuple(tup(x) for x in v) if isinstance(v, list) else v

        tables = cls(**{k: tup(v) for k, v in data.items()}, cached=True)
        tables.check(channel, grid_points)
        return tables

    def check(self, channel: Channel | None = None, grid_points: int | None = None) -> None:
        """Raise :class:`BadCache` unless the tables have their shapes and finite values."""
        n = self.points if grid_points is None else grid_points
        shapes: dict[str, tuple[int, ...]] = {
            "rails_V": (3,),
            "q_iso_C": (3, n),
            "qr_iso_C": (3, n),
            "q_follow_C": (n,),
            "qr_follow_C": (n,),
            "q_partial_C": (len(ON_TIME_FRACTIONS), n),
            "qr_partial_C": (len(ON_TIME_FRACTIONS), n),
            "vds_V": (len(Q2_VDS_GRID_V),),
            "i_q2_on_A": (len(Q2_VDS_GRID_V),),
            "i_q2_off_A": (len(Q2_VDS_GRID_V),),
            "i_d1_A": (len(Q2_VDS_GRID_V),),
        }
        for name, shape in shapes.items():
            try:
                values = np.asarray(getattr(self, name), dtype=float)
            except (TypeError, ValueError):
                raise BadCache(f"{name} is not a table of numbers") from None
            if values.shape != shape:
                raise BadCache(f"{name} has shape {values.shape}, not {shape}")
            if not np.all(np.isfinite(values)):
                raise BadCache(f"{name} holds a value that is not finite")
        for name in ("on_time_s", "pwm_period_s", "v0_step_V", "t_inject_s", "q2_gate_V"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise BadCache(f"{name} is not a number")
            if not math.isfinite(value) or (name != "q2_gate_V" and value <= 0):
                raise BadCache(f"{name} = {value!r} is not a positive finite number")
        if not isinstance(self.key, str):
            raise BadCache("key is not a string")
        if channel is not None:
            for name, want in (
                ("on_time_s", channel.charge.on_time_s),
                ("pwm_period_s", 1.0 / channel.charge.pwm_frequency_Hz),
            ):
                if not math.isclose(getattr(self, name), want, rel_tol=1e-9):
                    raise BadCache(f"{name} is {getattr(self, name)!r}, the scene's {want!r}")


def _no_constant(name: str) -> Any:
    raise BadCache(f"{name} is not a number a cache may hold")


def _content_digest(data: dict[str, Any]) -> str:
    """SHA-256 of a cache entry's fields (its own ``sha256`` left out), keys sorted."""
    body = {k: v for k, v in data.items() if k != "sha256"}
    return hashlib.sha256(json.dumps(body, sort_keys=True).encode()).hexdigest()


def cache_dir() -> Path:
    """Folder of the cached characterisations: ``$XDG_CACHE_HOME/drive-sim/reduced``, or
    ``~/.cache/drive-sim/reduced``."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "drive-sim" / "reduced"


def _rails(scene: Scene) -> tuple[float, float, float]:
    top = board.rail_idle_V(scene, discharging=False)
    span = scene.cell.internal_resistance_ohm * RAIL_SPAN_CURRENT_A
    return (top - span, top - 0.5 * span, top)


def _libraries(*keys: str) -> str:
    return "\n".join(
        f"* ---- {circuit.LIBRARIES[k]} ----\n{(parts.SPICE_DIR / circuit.LIBRARIES[k]).read_text()}"
        for k in keys
    )


def _grid(scene: Scene) -> tuple[float, int]:
    top = GRID_TOP_FRACTION * scene.target_voltage_V
    return top / (GRID_POINTS - 1), GRID_POINTS


@dataclass(frozen=True)
class _PulseInstance:
    name: str
    v0_V: float
    pwm: str
    pulses: int
    rail: int
    fraction: float


PULSE_DECK_PARTS = 2
"""Decks the pulse instances are split over, run at once [1]: the instances do not
interact, but in one deck every instance's switching edges hold the shared time step down for
all; two decks of half the instances each, on two cores, take about a third of the wall time
of one (the DC deck runs beside them). The split moves the tables by the solver's noise
(about 0.1 % of a pulse's charge), so a change of it goes with a new :data:`FORMAT_VERSION`
(the cache key holds the version, not this number)."""


def _pulse_deck(
    scene: Scene, channel: Channel, part: int = 0, parts: int = 1
) -> tuple[str, list[_PulseInstance], float]:
    """The transient deck of isolated pulses and pulse pairs from precharged outputs: every
    instance (``parts`` 1, the deck the cache key is the digest of), or every ``parts``-th
    from the ``part``-th (the decks that run)."""
    ch = channel.charge
    period = 1.0 / ch.pwm_frequency_Hz
    step, n = _grid(scene)
    rails = _rails(scene)
    edge = circuit.EDGE_TIME_S
    offset = circuit.PWM_OFFSET_S
    params = board.channel_params(scene)
    keep: tuple[str, ...] = ("rout", "rgser", "rgpd", "r_dea", "c_dea", "rleak", "q1_vto")
    keep += ("q2_vto", "q2_ksub", "lp", "llk", "cw", "c1", "rp", "rs")
    plist = " ".join(f"{k}={params[k]:.9g}" for k in keep)
    lines = [
        # no scene or channel name: scenes with the same parts and drive share the entry
        "* drive-sim reduced model: pulse characterisation of one flyback channel",
        _libraries("q1", "q2", "t1", "d1", "mcu", "dea", "channel"),
        "Vone one 0 1",
        "Vzero zero 0 0",
    ]
    for r, v in enumerate(rails):
        lines.append(f"Vbus{r} vbus{r} 0 {v:.9g}")
        lines.append(f"Vdd{r} vdd{r} 0 {board.gate_supply_V(scene, v):.9g}")
    fractions = (*ON_TIME_FRACTIONS, 1.0)
    for f in fractions:
        width = max(f * ch.on_time_s - edge, edge)
        tag = f"{round(f * 1000)}"
        lines.append(
            f"Vpw1_{tag} pw1_{tag} 0 PULSE(0 1 {offset:.9g} {edge:g} {edge:g} {width:.9g} "
            f"{period:.9g} 1)"
        )
    width = max(ch.on_time_s - edge, edge)
    lines.append(f"Vpw2 pw2 0 PULSE(0 1 {offset:.9g} {edge:g} {edge:g} {width:.9g} {period:.9g} 2)")
    instances: list[_PulseInstance] = []
    for k in range(n):
        v0 = k * step
        instances.append(_PulseInstance(f"p{k}", v0, "pw2", 2, 1, 1.0))
        for r in (0, 2):
            instances.append(_PulseInstance(f"r{r}_{k}", v0, "pw1_1000", 1, r, 1.0))
        for f in ON_TIME_FRACTIONS:
            tag = f"{round(f * 1000)}"
            instances.append(_PulseInstance(f"f{tag}_{k}", v0, f"pw1_{tag}", 1, 1, f))
    instances = instances[part::parts]
    saves = []
    ics = []
    for inst in instances:
        i = inst.name
        lines.append(
            f"X{i} vbus{inst.rail} 0 vdd{inst.rail} {inst.pwm} one zero o{i} c{i} "
            f"flyback_channel regulate=0 {plist}"
        )
        ics.append(f"v(o{i})={inst.v0_V:.9g} v(c{i})={inst.v0_V:.9g}")
        saves += [f"v(o{i})", f"i(v.x{i}.vid)", f"i(v.x{i}.vip)", f"v(x{i}.s2)"]
    preset = CHAR_PRESET
    assert preset.max_step_per_pwm is not None
    tmax = period * preset.max_step_per_pwm
    stop = 2 * period + offset
    lines += [
        (
            f".options reltol={preset.reltol:g} abstol={preset.abstol_A:g} "
            f"vntol={preset.vntol_V:g} method={preset.method}"
        ),
        ".save " + " ".join(saves),
        f".tran {tmax:.6g} {stop:.9g} 0 {tmax:.6g}",
        ".ic " + " ".join(ics),
        ".end",
    ]
    return "\n".join(lines) + "\n", instances, stop


def _dc_deck(scene: Scene) -> tuple[str, float]:
    """The operating-point deck of Q2 (on at the discharge gate drive, and off) and of D1's
    reverse leakage, one instance per drain voltage."""
    p = board.channel_params(scene)
    vdd = board.gate_supply_V(scene, board.rail_idle_V(scene, discharging=True))
    lines = [
        "* drive-sim reduced model: Q2 and D1 DC characterisation",
        _libraries("q2", "d1", "mcu"),
        f"Vdd vdd 0 {vdd:.9g}",
        "Vhi hi 0 1",
        "Vlo lo 0 0",
    ]
    for j, v in enumerate(Q2_VDS_GRID_V):
        for state, logic in (("on", "hi"), ("off", "lo")):
            i = f"{state}{j}"
            lines += [
                f"Vq{i} q{i} 0 {v:.9g}",
                f"Xpin{i} {logic} vdd pin{i} 0 lpc1102_pin rout={p['rout']:.9g}",
                f"Rgs{i} pin{i} g{i} {p['rgser']:.9g}",
                f"Rgp{i} g{i} 0 {p['rgpd']:.9g}",
                f"XQ{i} q{i} g{i} 0 bss127s vto={p['q2_vto']:.9g} ksub={p['q2_ksub']:.9g}",
            ]
        lines += [f"Vd{j} d{j} 0 {v:.9g}", f"XD{j} 0 d{j} cmsd2004s"]
    saves = ["v(gon0)"]
    for j in range(len(Q2_VDS_GRID_V)):
        saves += [f"i(vqon{j})", f"i(vqoff{j})", f"i(vd{j})"]
    lines += [".save " + " ".join(saves), ".op", ".end"]
    return "\n".join(lines) + "\n", vdd


def d1_junction() -> dict[str, float]:
    """D1's junction-capacitance parameters (CJO [F], VJ [V], M [1], FC [1]) as the
    ``cmsd2004s.lib`` card gives them."""
    text = (parts.SPICE_DIR / circuit.LIBRARIES["d1"]).read_text()
    card = " ".join(
        ln.lstrip("+") for ln in text.splitlines() if ln.startswith((".model", "+"))
    ).lower()
    out = {}
    for name in ("cjo", "vj", "m", "fc"):
        match = re.search(rf"\b{name}=([0-9.e+-]+[a-z]*)", card)
        if match is None:
            raise ValueError(f"no {name.upper()} in the D1 card")
        out[name] = parts.spice_number(match.group(1))
    return out


def junction_charge_C(v_ak: float, card: dict[str, float]) -> float:
    """Depletion charge of a SPICE junction at a voltage (anode to cathode) [C], the
    integral of CJO/(1 - V/VJ)^M (linearised above FC·VJ, as SPICE does)."""
    cjo, vj, m, fc = card["cjo"], card["vj"], card["m"], card["fc"]
    if v_ak < fc * vj:
        return cjo * vj / (1 - m) * (1 - (1 - v_ak / vj) ** (1 - m))
    f1 = vj / (1 - m) * (1 - (1 - fc) ** (1 - m))
    f2 = (1 - fc) ** (1 + m)
    f3 = 1 - fc * (1 + m)
    dv = v_ak - fc * vj
    return cjo * (f1 + (f3 * dv + m / (2 * vj) * (v_ak**2 - (fc * vj) ** 2)) / f2)


def _integral(t: np.ndarray, y: np.ndarray, a: float, b: float) -> float:
    inner = (t > a) & (t < b)
    tt = np.concatenate([[a], t[inner], [b]])
    yy = np.concatenate([[np.interp(a, t, y)], y[inner], [np.interp(b, t, y)]])
    return float(np.sum(0.5 * (yy[1:] + yy[:-1]) * np.diff(tt)))


def _measure(
    scene: Scene,
    channel: Channel,
    pulse: engine.RunOutput | Sequence[engine.RunOutput],
    instances: list[_PulseInstance],
    dc: engine.RunOutput,
    key: str,
    cost: float,
) -> Characterisation:
    ch = channel.charge
    period = 1.0 / ch.pwm_frequency_Hz
    offset = circuit.PWM_OFFSET_S
    step, n = _grid(scene)
    runs = [pulse] if isinstance(pulse, engine.RunOutput) else list(pulse)
    data_of = {
        f"i(v.x{inst.name}.vid)": run.raw.data
        for run in runs
        for inst in instances
        if f"i(v.x{inst.name}.vid)" in run.raw.data
    }
    by_name = {inst.name: inst for inst in instances}

    card = d1_junction()

    def pulse_of(name: str, k: int) -> tuple[float, float, float, float]:
        d = data_of[f"i(v.x{name}.vid)"]  # the deck that held the instance
        t = d["time"]
        a, b = offset + k * period, offset + (k + 1) * period
        i_d = d[f"i(v.x{name}.vid)"]
        v_ak = d[f"v(x{name}.s2)"] - d[f"v(o{name})"]
        # D1's current includes the displacement current of its junction: the secondary
        # still rings at the window's end, so take out the change of the junction's charge
        # (it flows back as the ring decays) and keep the conducted charge
        displaced = junction_charge_C(float(np.interp(b, t, v_ak)), card) - junction_charge_C(
            float(np.interp(a, t, v_ak)), card
        )
        q = _integral(t, i_d, a, b) - displaced
        qr = _integral(t, d[f"i(v.x{name}.vip)"], a, b)
        tc = _integral(t, i_d * (t - a), a, b) / q if q > 0 else math.nan
        return float(np.interp(a, t, d[f"v(o{name})"])), q, qr, tc

    q_iso: list[list[float]] = [[0.0] * n for _ in range(3)]
    qr_iso: list[list[float]] = [[0.0] * n for _ in range(3)]
    q_part: list[list[float]] = [[0.0] * n for _ in ON_TIME_FRACTIONS]
    qr_part: list[list[float]] = [[0.0] * n for _ in ON_TIME_FRACTIONS]
    follow_v, follow_q, follow_qr, centroids = [], [], [], []
    for k in range(n):
        _, q, qr, tc = pulse_of(f"p{k}", 0)
        q_iso[1][k], qr_iso[1][k] = q, qr
        if math.isfinite(tc) and q > 0:
            centroids.append(tc)
        v, q, qr, _ = pulse_of(f"p{k}", 1)
        follow_v.append(v)
        follow_q.append(q)
        follow_qr.append(qr)
        for r in (0, 2):
            _, q_iso[r][k], qr_iso[r][k], _ = pulse_of(f"r{r}_{k}", 0)
        for m, f in enumerate(ON_TIME_FRACTIONS):
            name = f"f{round(f * 1000)}_{k}"
            assert by_name[name].fraction == f
            _, q_part[m][k], qr_part[m][k], _ = pulse_of(name, 0)
    # the follow-on pulses start where the first one left the output: resample them onto
    # the grid, and below the lowest (0 V cannot follow a pulse) take the isolated pulse
    # scaled by the ratio at the lowest follow-on point
    order = np.argsort(follow_v)
    fv = np.asarray(follow_v)[order]
    grid = np.arange(n) * step
    fq = np.interp(grid, fv, np.asarray(follow_q)[order])
    fqr = np.interp(grid, fv, np.asarray(follow_qr)[order])
    below = grid < fv[0]
    if below.any():
        iso_at = float(np.interp(fv[0], grid, q_iso[1]))
        isor_at = float(np.interp(fv[0], grid, qr_iso[1]))
        first_q = float(np.asarray(follow_q)[order][0])
        first_qr = float(np.asarray(follow_qr)[order][0])
        ratio = first_q / iso_at if iso_at > 0 else 1.0
        ratio_r = first_qr / isor_at if isor_at > 0 else 1.0
        fq[below] = np.asarray(q_iso[1])[below] * ratio
        fqr[below] = np.asarray(qr_iso[1])[below] * ratio_r

    dd = dc.raw.data
    m = len(Q2_VDS_GRID_V)
    # ngspice's source current flows into the + terminal: the device current is its negative
    i_on = tuple(max(-float(dd[f"i(vqon{j})"][0]), 0.0) for j in range(m))
    i_off = tuple(max(-float(dd[f"i(vqoff{j})"][0]), 0.0) for j in range(m))
    i_d1 = tuple(max(-float(dd[f"i(vd{j})"][0]), 0.0) for j in range(m))
    i_on = (0.0, *i_on[1:])
    i_off = (0.0, *i_off[1:])
    i_d1 = (0.0, *i_d1[1:])
    return Characterisation(
        key=key,
        on_time_s=ch.on_time_s,
        pwm_period_s=period,
        v0_step_V=step,
        rails_V=_rails(scene),
        q_iso_C=tuple(tuple(row) for row in q_iso),
        qr_iso_C=tuple(tuple(row) for row in qr_iso),
        q_follow_C=tuple(float(x) for x in fq),
        qr_follow_C=tuple(float(x) for x in fqr),
        q_partial_C=tuple(tuple(row) for row in q_part),
        qr_partial_C=tuple(tuple(row) for row in qr_part),
        t_inject_s=float(np.median(centroids)) if centroids else 1e-6,
        vds_V=tuple(float(v) for v in Q2_VDS_GRID_V),
        i_q2_on_A=i_on,
        i_q2_off_A=i_off,
        i_d1_A=i_d1,
        q2_gate_V=float(dd["v(gon0)"][0]),
        cost_s=cost,
    )


_LOCK = threading.Lock()
_MEMO: dict[tuple[Any, Channel], Characterisation] = {}
"""Tables this process has read, by (:func:`_model_key` of the scene, channel): building
the decks to hash them and reading the file costs ~1 ms, a quarter of a reduced run."""

_NOT_IN_MODEL = ("name", "description", "duration", "outputs", "tolerance", "preset", "fidelity")
"""Scene fields that neither the characterisation decks nor a reduced cycle read: what to
simulate and report, for how long, and at which level (the decks run at
:data:`CHAR_PRESET` whatever the scene's preset)."""

_MODEL_FIELDS = tuple(f.name for f in dataclasses.fields(Scene) if f.name not in _NOT_IN_MODEL)


def _model_key(scene: Scene) -> tuple[Any, ...]:
    """The scene's fields that the reduced model depends on (all but :data:`_NOT_IN_MODEL`):
    a warm start of a device-level run and a reduced run of the same scene share the tables
    and the per-channel set-up."""
    return tuple(getattr(scene, name) for name in _MODEL_FIELDS)


def _digest(pulse_deck: str, dc_deck: str) -> str:
    return hashlib.sha256(
        f"format {FORMAT_VERSION}\n{pulse_deck}\n----\n{dc_deck}".encode()
    ).hexdigest()


def cache_name(scene: Scene, channel: Channel) -> str:
    """File name of a channel's characterisation in the cache (a hash of its decks)."""
    return f"{_digest(_pulse_deck(scene, channel)[0], _dc_deck(scene)[0])[:32]}.json"


def ship_builtin(progress: Progress | None = None) -> list[Path]:
    """Characterise every channel of every built-in scene and write the tables into
    :data:`SHIPPED_DIR` (what ``python -m drive.levels.reduced`` does; the files are committed)."""
    written = []
    for name in scene_mod.builtin_names():
        sc = scene_mod.resolve(name)
        for ch in sc.active_channels:
            result = characterise(sc, ch, progress=progress)
            target = SHIPPED_DIR / cache_name(sc, ch)
            dio.write_text_atomic(target, result.as_json())
            written.append(target)
    return sorted(set(written))


def characterise(
    scene: Scene, channel: Channel, *, progress: Progress | None = None, timeout_s: float = 900.0
) -> Characterisation:
    """The device-level tables of one channel, from the cache or from ngspice (cached).

    Two decks run in parallel: the pulse deck (one pulse or a pair from each precharged
    output voltage, three rail voltages, three shortened on-times) and the DC deck (Q2 on
    and off, D1 reverse). The cache key is a hash of both deck texts, so a change in a
    model file, in the scene's part values or in the tables' grid makes a new entry.
    """
    memo_key = (_model_key(scene), channel)
    known = _MEMO.get(memo_key)
    if known is not None:  # this process has read or made it already
        return known
    pulse_deck, instances, _ = _pulse_deck(scene, channel)
    dc_deck, _ = _dc_deck(scene)
    digest = _digest(pulse_deck, dc_deck)
    path = cache_dir() / f"{digest[:32]}.json"
    with _LOCK:
        for stored in (path, SHIPPED_DIR / path.name):
            if not (stored.exists() or stored.is_symlink()):
                continue
            try:
                tables = Characterisation.from_json(
                    stored.read_text(encoding="utf-8"), digest, channel, _grid(scene)[1]
                )
            except (OSError, ValueError, TypeError, KeyError, OverflowError, RecursionError) as err:
                if progress:  # never trusted blindly: made again
                    why = err.strerror if isinstance(err, OSError) else err
                    progress(f"reduced model: cached tables {stored} fail their check ({why})")
                continue
            _MEMO[memo_key] = tables
            return tables
        if progress:
            progress(
                f"reduced model: characterising channel {channel.id} with ngspice "
                f"({len(instances)} pulse instances, {3 * len(Q2_VDS_GRID_V)} DC points)"
            )
        start = time.perf_counter()
        results: dict[str, engine.RunOutput] = {}
        errors: list[BaseException] = []

        def run(name: str, deck: str) -> None:
            try:
                results[name] = engine.run_deck(deck, timeout_s=timeout_s)
            except BaseException as err:  # noqa: BLE001 - re-raised below
                errors.append(err)

        decks = {"dc": dc_deck}
        for part in range(PULSE_DECK_PARTS):
            decks[f"pulse{part}"] = _pulse_deck(scene, channel, part, PULSE_DECK_PARTS)[0]
        workers = [threading.Thread(target=run, args=(name, deck)) for name, deck in decks.items()]
        for worker in workers:
            worker.start()
        deadline = time.monotonic() + timeout_s + engine.KILL_WAIT_S  # run_deck ends by then
        for worker in workers:
            worker.join(timeout=max(deadline - time.monotonic(), 0.0))
        if any(worker.is_alive() for worker in workers):
            raise engine.NgspiceTimeout(
                f"a characterisation deck did not end within {timeout_s:g} s"
            )
        if errors:
            raise errors[0]
        cost = time.perf_counter() - start
        pulses = [results[f"pulse{part}"] for part in range(PULSE_DECK_PARTS)]
        result = _measure(scene, channel, pulses, instances, results["dc"], digest, cost)
        try:
            io.write_text_atomic(path, result.as_json())
            where = f"cached in {path}"
        except OSError as err:  # a folder in the way, a full or read-only cache: run on
            where = f"not cached ({path}: {err.strerror or err})"
        if progress:
            progress(f"  characterised in {cost:.1f} s, {where}")
        return result


# The reduced run ----------------------------------------------------------------------------
@dataclass
class _State:
    v_out: float
    v_c: float
    v_sn: float
    v_bus: float
    enabled: bool


class _Linear:
    """Exact stepping of (V_out, V_C, V_sn) with no pulse and Q2 off, and of the rail."""

    def __init__(self, scene: Scene, chz: Characterisation, c_out: float) -> None:
        p = board.channel_params(scene)
        r = p["r_dea"]
        c = p["c_dea"]
        g_off = self.off_conductance(scene, chz)
        tau_s = p.get("tsense", 1e-06)
        self.a = np.array(
            [
                [-(1 / r + g_off) / c_out, 1 / (r * c_out), 0.0],
                [1 / (r * c), -(1 / r + 1 / p["rleak"]) / c, 0.0],
                [1 / tau_s, 0.0, -1 / tau_s],
            ]
        )
        self.tau_rail = scene.cell.internal_resistance_ohm * scene.cell.bus_capacitance_F
        self._cache: dict[float, tuple[float, ...]] = {}

    @staticmethod
    def off_conductance(scene: Scene, chz: Characterisation) -> float:
        """Q2 off plus D1 reverse, linearised at the target voltage [S]."""
        v = scene.target_voltage_V
        i = float(np.interp(v, chz.vds_V, chz.i_q2_off_A)) + float(
            np.interp(v, chz.vds_V, chz.i_d1_A)
        )
        return i / v

    def phi(self, h: float) -> tuple[float, ...]:
        """The 3×3 transition matrix over ``h`` (row-major) and the rail's decay factor."""
        got = self._cache.get(h)
        if got is None:
            m = scipy.linalg.expm(self.a * h)
            got = (*(float(x) for x in m.ravel()), math.exp(-h / self.tau_rail))
            self._cache[h] = got
        return got


def _grid_at(x: float, top: int) -> tuple[int, float]:
    """Interval and fraction of a point on a uniform table's grid (in steps), held at the
    ends: with the table's (value, slope) rows, ``value[i] + f * slope[i]`` is the linear
    interpolation, and exactly the end value outside."""
    if x <= 0.0:
        return 0, 0.0
    i = int(x)
    if i >= top:
        return top, 0.0
    return i, x - i


SAMPLE_FIELDS = ("t", "out", "vc", "sn", "vbus", "ip")
"""What a sample of a reduced run holds, in order: time [s], V_out, V_C, V_sn, V_bus [V] and
the primary current [A]. A run appends its samples to one flat list of floats, six per
sample (one ``list +=`` per sample), and turns it into arrays once per cycle."""

_WIDTH = len(SAMPLE_FIELDS)


def _rows(rec: list[float]) -> np.ndarray:
    """Flat samples (:data:`SAMPLE_FIELDS` per sample) as an array of one row per sample."""
    # struct packs the floats about twice as fast as numpy converts a list
    return np.frombuffer(struct.pack(f"{len(rec)}d", *rec), dtype=float).reshape(-1, _WIDTH)


def _slopes(table: tuple[float, ...]) -> list[float]:
    """Per interval of a uniform table, the difference to the next value (0 past the last,
    so that the end value is held: :func:`_grid_at`)."""
    return [table[i + 1] - table[i] for i in range(len(table) - 1)] + [0.0]


_SETUPS: dict[tuple[Any, ...], dict[str, Any]] = {}
"""Per-channel set-ups this process has built (matrix exponentials, tables, the discharge
path; ~1 ms), by (:func:`_model_key`, channel, characterisation): the state of a run is
not in them. At most :data:`_SETUPS_KEPT`, the oldest dropped first."""

_SETUPS_KEPT = 32


class _Channel:
    """One channel's reduced run: cycles of charge pulses, hold and discharge."""

    def __init__(self, scene: Scene, ch: Channel, chz: Characterisation) -> None:
        key = (_model_key(scene), ch, chz)
        setup = _SETUPS.get(key)
        if setup is None:
            self._set_up(scene, ch, chz)
            with _LOCK:
                _SETUPS[key] = dict(self.__dict__)
                while len(_SETUPS) > _SETUPS_KEPT:
                    del _SETUPS[next(iter(_SETUPS))]
        else:
            # read-only from here on (the matrices' cache only grows)
            self.__dict__.update(setup)
        self.scene = scene
        self.ch = ch
        self.chz = chz
        self.steps = 0

    def _set_up(self, scene: Scene, ch: Channel, chz: Characterisation) -> None:
        self.scene = scene
        self.ch = ch
        self.chz = chz
        p = board.channel_params(scene)
        p["tsense"] = ch.charge.sense_delay_s
        self.params = p
        self.c_out = p["c1"] + board.OUT_PARASITIC_F
        self.lin = _Linear(scene, chz, self.c_out)
        self.lin.a[2, 0] = 1 / ch.charge.sense_delay_s
        self.lin.a[2, 2] = -1 / ch.charge.sense_delay_s
        self.timing = circuit.channel_timing(scene, ch)
        self.slots = circuit.pwm_pulses_per_window(scene, ch)
        cell = scene.cell
        self.v_emf = cell.open_circuit_voltage_V
        self.r_int = cell.internal_resistance_ohm
        self.c_bus = cell.bus_capacitance_F
        self.v_idle_charge = board.rail_idle_V(scene, discharging=False)
        self.v_idle_dis = board.rail_idle_V(scene, discharging=True)
        self._discharge_table()
        self._slot_maps()

    def _slot_maps(self) -> None:
        """What every cycle reuses: the transition matrices of a PWM slot's three stretches
        and of the quiet jumps, the pulse tables as (value, slope) rows per grid interval,
        and the discharge window's sample times and rail decay."""
        chz = self.chz
        lin = self.lin
        period = chz.pwm_period_s
        t_on = self.ch.charge.on_time_s
        self.t_inj = min(max(chz.t_inject_s, t_on), period - 2 * CURRENT_STEP_S)
        self.p_offset = lin.phi(circuit.PWM_OFFSET_S)
        # the on-time, on to the charge centroid, on to the end of the slot
        self.pa = lin.phi(t_on)
        self.pb = lin.phi(self.t_inj - t_on)
        self.pc = lin.phi(period - self.t_inj)
        self.skips = [lin.phi(period * 2**k) for k in range(MAX_SKIP_POWER + 1)]
        self.sense_rows = [(m[6], m[7], m[8]) for m in self.skips]
        self.spans = [2**k for k in range(MAX_SKIP_POWER + 1)]
        iso, iso_r = chz.q_iso_C, chz.qr_iso_C
        # per grid interval: (low rail, middle rail) and (middle, high) pairs of the isolated
        # pulse's charge and rail charge, then the follow-on pulse's (middle rail), each a
        # value and a slope
        tables = {
            "q0": iso[0],
            "q1": iso[1],
            "q2": iso[2],
            "r0": iso_r[0],
            "r1": iso_r[1],
            "r2": iso_r[2],
            "qf": chz.q_follow_C,
            "rf": chz.qr_follow_C,
        }
        vals = {k: list(v) for k, v in tables.items()}
        slopes = {k: _slopes(v) for k, v in tables.items()}

        def rows(names: tuple[str, ...]) -> list[tuple[float, ...]]:
            return [
                tuple(x for name in names for x in (vals[name][i], slopes[name][i]))
                for i in range(chz.points)
            ]

        self.rows_low = rows(("q0", "q1", "r0", "r1", "qf", "rf"))
        self.rows_high = rows(("q1", "q2", "r1", "r2", "qf", "rf"))
        # shortened pulses: per interval between two on-time fractions (0, the measured
        # ones, 1), the pulse's charge and rail charge at both ends (none at no on-time)
        self.partial_points = (0.0, *ON_TIME_FRACTIONS, 1.0)
        none = tuple(0.0 for _ in range(chz.points))
        by_fraction = [(none, none), *zip(chz.q_partial_C, chz.qr_partial_C), (iso[1], iso_r[1])]
        self.rows_partial = []
        for (q_a, r_a), (q_b, r_b) in itertools.pairwise(by_fraction):
            cols = [(list(v), _slopes(v)) for v in (q_a, q_b, r_a, r_b)]
            self.rows_partial.append(
                [tuple(x for vals, sl in cols for x in (vals[i], sl[i])) for i in range(chz.points)]
            )
        on = self.timing.discharge_on_s
        self.dis_tt = np.linspace(0.0, on, DISCHARGE_SAMPLES + 1)[1:]
        self.dis_decay = np.exp(-self.dis_tt / lin.tau_rail)
        self.dis_zero = np.zeros(self.dis_tt.size)

    # discharge --------------------------------------------------------------------------
    def _discharge_table(self) -> None:
        """t(V_C) = ∫ C_eff dV / I over the quasi-static discharge path, tabulated."""
        chz = self.chz
        p = self.params
        r = p["r_dea"]
        c = p["c_dea"]
        top = min(1.5 * self.scene.target_voltage_V, chz.vds_V[-1])
        u = np.geomspace(1e-5, top, 3000)
        i_dis = np.interp(u, chz.vds_V, chz.i_q2_on_A) + np.interp(u, chz.vds_V, chz.i_d1_A)
        vc = u + r * i_dis
        i_tot = i_dis + vc / p["rleak"]
        dudv = np.gradient(u, vc)
        integrand = (c + self.c_out * dudv) / np.maximum(i_tot, 1e-30)
        # F(V_C) = ∫_{vc[0]}^{V_C} integrand dV, from the smallest point (10 µV at the drain)
        f = np.concatenate([[0.0], np.cumsum(0.5 * (integrand[1:] + integrand[:-1]) * np.diff(vc))])
        self.dis_vc = vc
        self.dis_u = u
        self.dis_f = f
        self.dis_g = np.gradient(i_dis, u)

    def _quasi_static(self, v_out: float, v_c: float) -> float:
        """V_C once the output node has settled on the quasi-static path after Q2 turns on.

        The output's excess over the path, V_out - u(V_C), drains from C1 in a few µs
        through the electrode resistance (into the DEA) and through Q2 (to ground), in the
        ratio of their conductances (Q2's is its incremental dI/dV at u): a weak Q2 leaves
        C1's excess charge to the DEA, a strong one takes it.
        """
        p = self.params
        u = float(np.interp(v_c, self.dis_vc, self.dis_u))
        g = float(np.interp(u, self.dis_u, self.dis_g))
        share = (1.0 / p["r_dea"]) / (1.0 / p["r_dea"] + max(g, 0.0))
        return v_c + share * self.c_out * (v_out - u) / p["c_dea"]

    # one cycle ----------------------------------------------------------------------------
    def run_cycle(self, st: _State, t0: float, rec: list[float]) -> tuple[_State, float]:
        """Advance ``st`` from the cycle start ``t0`` to the next one, appending samples to
        ``rec`` (flat, :data:`SAMPLE_FIELDS` per sample; a sample at or before the last one
        replaces it). Returns the state and the rail's lowest value in the charge window.

        The hot loop: one pass per PWM slot, everything it reads held in locals, the matrices
        unpacked into scalars and each sample one ``list +=``.
        """
        scene = self.scene
        chz = self.chz
        ch = self.ch
        tm = self.timing
        lin = self.lin
        period = chz.pwm_period_s
        t_inj = self.t_inj
        delta = CURRENT_STEP_S
        x0, x1, x2, vb = st.v_out, st.v_c, st.v_sn, st.v_bus
        en = st.enabled
        last_t = rec[-_WIDTH] if rec else -math.inf
        last_ip = rec[-1] if rec else 0.0
        if not rec or last_t < t0:
            rec += (t0, x0, x1, x2, vb, 0.0)
            last_t, last_ip = t0, 0.0
        rail_min = vb
        # to the first slot
        m = self.p_offset
        vinf = self.v_idle_charge
        x0, x1, x2 = (
            m[0] * x0 + m[1] * x1 + m[2] * x2,
            m[3] * x0 + m[4] * x1 + m[5] * x2,
            m[6] * x0 + m[7] * x1 + m[8] * x2,
        )
        vb = vinf + (vb - vinf) * m[9]
        a0, a1, a2, a3, a4, a5, a6, a7, a8, a9 = self.pa
        b0, b1, b2, b3, b4, b5, b6, b7, b8, b9 = self.pb
        c0, c1, c2, c3, c4, c5, c6, c7, c8, c9 = self.pc
        p3, p4, p5 = self.skips[0][3:6]
        skips = self.skips
        sense_rows = self.sense_rows
        spans = self.spans
        vt = scene.target_voltage_V
        vlow = vt - ch.charge.hysteresis_V
        # (the bound needs vlow > 0: a weighted mean may reach 0)
        vlow_sure = vlow - PRUNE_MARGIN_V if vlow > PRUNE_MARGIN_V else -math.inf
        regulate = ch.charge.mode == "regulate"
        n_slots = self.slots if regulate else min(self.slots, ch.charge.burst_pulses or 0)
        if not regulate:
            en = True
        step = chz.v0_step_V
        top = chz.points - 1
        rails = chz.rails_V
        rail0 = rails[0]
        rail_step = rails[1] - rails[0]
        rows_low, rows_high = self.rows_low, self.rows_high
        c_out = self.c_out
        c_bus = self.c_bus
        s0 = t0 + circuit.PWM_OFFSET_S
        follow = False  # the last slot fired
        j = 0
        skipped = 0  # slots passed in jumps, and the jumps' passes of the loop
        skip_passes = 0
        total_slots = self.slots
        while j < total_slots:
            s = s0 + j * period
            # the comparator, from what the sense node did over the last gap
            if regulate:
                if en and x2 > vt:
                    en = False
                elif not en and x2 < vlow:
                    en = True
            # a quiet stretch: no pulse can fire until the sense node falls below vlow
            if (regulate and not en and x2 >= x0) or j >= n_slots:
                # jumps of 2**k slots, the largest that fits first, each kept if the sense
                # node stays at or above vlow (any jump once the pulse count is spent)
                forced = j >= n_slots
                room = total_slots - j
                k = min(room.bit_length() - 1, MAX_SKIP_POWER)
                if not forced and p3 * x0 + p4 * x1 + p5 * x2 < vlow_sure:
                    # V_C ends even one slot below vlow, so the longest jumps must fail: the
                    # shortest whose whole end state lies below vlow is a bound for all the
                    # longer ones (PRUNE_MARGIN_V), which the search then starts below
                    n = 0
                    while n <= k:
                        r = skips[n]
                        if (
                            r[0] * x0 + r[1] * x1 + r[2] * x2 < vlow_sure
                            and r[3] * x0 + r[4] * x1 + r[5] * x2 < vlow_sure
                            and r[6] * x0 + r[7] * x1 + r[8] * x2 < vlow_sure
                        ):
                            k = n - 1
                            break
                        n += 1
                jumped = 0
                while k >= 0:
                    r6, r7, r8 = sense_rows[k]
                    y2 = r6 * x0 + r7 * x1 + r8 * x2
                    if forced or y2 >= vlow:
                        if not jumped and last_ip != 0.0:
                            if s <= last_t:
                                del rec[-_WIDTH:]
                            rec += (s, x0, x1, x2, vb, 0.0)
                            last_t, last_ip = s, 0.0
                        m = skips[k]
                        x0, x1 = (
                            m[0] * x0 + m[1] * x1 + m[2] * x2,
                            m[3] * x0 + m[4] * x1 + m[5] * x2,
                        )
                        x2 = y2
                        vb = vinf + (vb - vinf) * m[9]
                        span = spans[k]
                        jumped += span
                        room -= span
                        t = s + jumped * period
                        if t <= last_t:
                            del rec[-_WIDTH:]
                        rec += (t, x0, x1, x2, vb, 0.0)
                        last_t, last_ip = t, 0.0
                        if span > room:  # the same span again only if it still fits
                            k = room.bit_length() - 1
                        continue
                    k -= 1
                if jumped:
                    j += jumped
                    skipped += jumped
                    skip_passes += 1
                    follow = False
                    continue
            # the on-time: where does the sense node go?
            y0 = a0 * x0 + a1 * x1 + a2 * x2
            y1 = a3 * x0 + a4 * x1 + a5 * x2
            y2 = a6 * x0 + a7 * x1 + a8 * x2
            if not en:  # (regulation only: a burst keeps en) does it fall below vlow?
                fraction = 0.0
                if y2 < vlow and y2 < x2:
                    fraction = max(0.0, min(1.0, 1.0 - (x2 - vlow) / (x2 - y2)))
                    en = True
            elif regulate and y2 > vt and y2 > x2:  # cut where it crosses the target
                fraction = max(0.0, min(1.0, (vt - x2) / (y2 - x2)))
                en = False
            else:
                fraction = 1.0
            if fraction >= 1.0:
                # the pulse tables at V_out: uniform grid, linear in V_out and the rail
                # (_grid_at, inline)
                xg = x0 / step
                if xg <= 0.0:
                    i, f = 0, 0.0
                else:
                    i = int(xg)
                    if i >= top:
                        i, f = top, 0.0
                    else:
                        f = xg - i
                w = (vb - rail0) / rail_step
                if w < 1.0:
                    lo, lo_s, hi, hi_s, lor, lor_s, hir, hir_s, fo, fo_s, fr, fr_s = rows_low[i]
                    if w < -1.0:  # noqa: PLR1730 (no call in the hot loop)
                        w = -1.0
                    a_lo = lo + f * lo_s
                    ar_lo = lor + f * lor_s
                    mid = a_hi = hi + f * hi_s
                    mid_r = ar_hi = hir + f * hir_s
                else:
                    lo, lo_s, hi, hi_s, lor, lor_s, hir, hir_s, fo, fo_s, fr, fr_s = rows_high[i]
                    w -= 1.0
                    if w > 2.0:  # noqa: PLR1730 (no call in the hot loop)
                        w = 2.0
                    mid = a_lo = lo + f * lo_s
                    mid_r = ar_lo = lor + f * lor_s
                    a_hi = hi + f * hi_s
                    ar_hi = hir + f * hir_s
                q = a_lo + w * (a_hi - a_lo)
                qr = ar_lo + w * (ar_hi - ar_lo)
                if follow:
                    # after a pulse in the last slot: the follow-on table's excess over the
                    # isolated pulse at the middle rail (``mid``)
                    q += (fo + f * fo_s) - mid
                    qr += (fr + f * fr_s) - mid_r
            elif fraction > 0.0:
                q, qr = self._partial(x0 / step, fraction)
            else:
                if last_ip != 0.0:
                    if s <= last_t:
                        del rec[-_WIDTH:]
                    rec += (s, x0, x1, x2, vb, 0.0)
                    last_t, last_ip = s, 0.0
                x0, x1, x2 = (
                    b0 * y0 + b1 * y1 + b2 * y2,
                    b3 * y0 + b4 * y1 + b5 * y2,
                    b6 * y0 + b7 * y1 + b8 * y2,
                )
                vb = vinf + (vb - vinf) * a9 * b9
                x0, x1, x2 = (
                    c0 * x0 + c1 * x1 + c2 * x2,
                    c3 * x0 + c4 * x1 + c5 * x2,
                    c6 * x0 + c7 * x1 + c8 * x2,
                )
                vb = vinf + (vb - vinf) * c9
                follow = False
                j += 1
                continue
            follow = True
            i_avg = qr / period
            if last_ip == 0.0:
                # the current steps up: a sample just before it (it replaces a skip's last)
                t = s - delta
                if t <= last_t:
                    del rec[-_WIDTH:]
                rec += (t, x0, x1, x2, vb, 0.0)
            # Otherwise the last sample is the previous slot's end, s - delta. The slot's
            # three samples (its start, the jump at the charge centroid, its end) are later
            # than the last one, replace none and go in at once: the rail gives the pulse's
            # charge during the on-time, V_out jumps at the centroid
            u0 = b0 * y0 + b1 * y1 + b2 * y2 + q / c_out
            u1 = b3 * y0 + b4 * y1 + b5 * y2
            u2 = b6 * y0 + b7 * y1 + b8 * y2
            ub = vinf + (vb - qr / c_bus - vinf) * a9 * b9
            if ub < rail_min:  # noqa: PLR1730 (no call in the hot loop)
                rail_min = ub
            last_t = s + period - delta
            rec += (
                s,
                x0,
                x1,
                x2,
                vb,
                i_avg,
                s + t_inj,
                u0,
                u1,
                u2,
                ub,
                i_avg,
                last_t,
                c0 * u0 + c1 * u1 + c2 * u2,
                c3 * u0 + c4 * u1 + c5 * u2,
                c6 * u0 + c7 * u1 + c8 * u2,
                vinf + (ub - vinf) * c9,
                i_avg,
            )
            x0, x1, x2, vb = rec[-5:-1]
            last_ip = i_avg
            j += 1
        # one pass per slot stepped, one per quiet stretch jumped
        self.steps += total_slots - skipped + skip_passes
        # end of the window: the last slot ended at s0 + slots * period
        t = s0 + total_slots * period
        if last_ip != 0.0:
            if t <= last_t:
                del rec[-_WIDTH:]
            rec += (t, x0, x1, x2, vb, 0.0)
            last_t, last_ip = t, 0.0
        t_q2 = tm.discharge_start_s - tm.start_s + t0
        if t_q2 > t:
            m = lin.phi(t_q2 - t)
            x0, x1, x2 = (
                m[0] * x0 + m[1] * x1 + m[2] * x2,
                m[3] * x0 + m[4] * x1 + m[5] * x2,
                m[6] * x0 + m[7] * x1 + m[8] * x2,
            )
            vinf_d = self.v_idle_charge
            vb = vinf_d + (vb - vinf_d) * m[9]
        if regulate and en and x2 > vt:
            en = False
        if t_q2 <= last_t:
            del rec[-_WIDTH:]
        rec += (t_q2, x0, x1, x2, vb, 0.0)
        # discharge: quasi-static V_out, V_C from the tabulated t(V_C)
        on = tm.discharge_on_s
        vq = self._quasi_static(x0, x1)
        f_start = float(np.interp(vq, self.dis_vc, self.dis_f))
        tt = self.dis_tt
        vcs = np.interp(f_start - tt, self.dis_f, self.dis_vc)
        us = np.interp(vcs, self.dis_vc, self.dis_u)
        vinf_d = self.v_idle_dis
        buses = vinf_d + (vb - vinf_d) * self.dis_decay
        block = np.stack((t_q2 + tt, us, vcs, us, buses, self.dis_zero), axis=1)
        rec += block.ravel().tolist()
        last_t = rec[-_WIDTH]
        x1 = float(vcs[-1])
        x0 = float(us[-1])
        x2 = x0
        vb = float(buses[-1])
        if regulate and x2 < vlow:
            en = True
        # Q2 off to the next cycle's start
        t_next = t0 + scene.period_s
        t_off = t_q2 + on
        if t_next > t_off:
            m = lin.phi(t_next - t_off)
            x0, x1, x2 = (
                m[0] * x0 + m[1] * x1 + m[2] * x2,
                m[3] * x0 + m[4] * x1 + m[5] * x2,
                m[6] * x0 + m[7] * x1 + m[8] * x2,
            )
            vb = self.v_idle_charge + (vb - self.v_idle_charge) * m[9]
        if t_next <= last_t:
            del rec[-_WIDTH:]
        rec += (t_next, x0, x1, x2, vb, 0.0)
        return _State(x0, x1, x2, vb, en), rail_min

    def _partial(self, xg: float, fraction: float) -> tuple[float, float]:
        """An isolated pulse of a shortened on-time (middle rail) [C]: linear in the on-time
        between the measured fractions (and 0 at none), each table linear in V_out."""
        pts = self.partial_points
        k = max(1, min(bisect.bisect_left(pts, fraction), len(pts) - 1))
        lo, hi = pts[k - 1], pts[k]
        w = (fraction - lo) / (hi - lo)
        i, f = _grid_at(xg, self.chz.points - 1)
        q0, q0_s, q1, q1_s, r0, r0_s, r1, r1_s = self.rows_partial[k - 1][i]
        q_lo = q0 + f * q0_s
        qr_lo = r0 + f * r0_s
        q_hi = q1 + f * q1_s
        qr_hi = r1 + f * r1_s
        return q_lo + w * (q_hi - q_lo), qr_lo + w * (qr_hi - qr_lo)


# Public entry points ---------------------------------------------------------------------
@dataclass
class _Run:
    """What the cycle loop of :func:`_run` produces."""

    channels: dict[int, _Channel]
    samples: dict[int, dict[str, np.ndarray]]
    metrics: dict[int, list[CycleMetrics]]
    states: dict[int, _State]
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


def _rest_state(model: _Channel) -> _State:
    return _State(0.0, 0.0, 0.0, model.v_idle_charge, True)


FLOOR_REACH = 0.95
"""Fraction of the target V_C must reach in the first cycle from :func:`_floor_state`
for the guess to stand [1]. A regulated V_C peak lies within a pulse or two and the sense
lag of the target (219 V for 220 V on the paper's scene); a flyback that stops well short
of it (125 V on a 3.0 V cell) has a periodic cycle of its own, far from the guess."""


def _floor_state(model: _Channel, target_V: float) -> _State:
    """A guess of the periodic cycle's start of a regulated channel: V_C where the
    tabulated quasi-static discharge leaves it after the discharge window when it starts at
    the target (a regulated charge phase ends there), the output on the discharge path, the
    comparator enabled.

    It is the state at Q2's turn-off taken as the state at the next cycle's start: the
    stretch with Q2 off before it, the leakage there, the charge C1 shares with the DEA as
    Q2 turns on (:meth:`_Channel._quasi_static`) and the regulated peak's overshoot of the
    target are left out. A guess only: the cycles run from it decide.

    From rest a run spends its first cycles climbing to the periodic state; from this guess
    the steady-state test holds after two or three cycles on the bench's scenes.
    Where the flyback cannot lift V_C back to the target (a 3.0 V cell: V_C stalls near
    125 V) the guess is far off: :func:`_run` sees it after one cycle and starts again from
    rest (:func:`_guess_failed`).
    """
    f_top = float(np.interp(target_V, model.dis_vc, model.dis_f))
    f_end = max(f_top - model.timing.discharge_on_s, 0.0)
    v_c = float(np.interp(f_end, model.dis_f, model.dis_vc))
    v_out = float(np.interp(v_c, model.dis_vc, model.dis_u))
    return _State(v_out, v_c, v_out, model.v_idle_charge, True)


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
    return {name: whole[r] for r, name in enumerate(SAMPLE_FIELDS)}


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
    models: dict[int, _Channel] = {}
    for ch in scene.active_channels:
        chz = characterise(scene, ch, progress=progress)
        if not chz.cached:
            chz_cost += chz.cost_s
            fresh = True
        models[ch.id] = _Channel(scene, ch, chz)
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
                first = len(rec) // _WIDTH
                if first and rec[-_WIDTH] >= t0:
                    first -= 1
                states[k], _ = model.run_cycle(states[k], t0, rec)
                rows = _rows(rec[first * _WIDTH :])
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
            if j >= 1:
                change = max(
                    analysis.cycle_change(m[-1], m[-2], scene.target_voltage_V)
                    for m in metrics.values()
                )
                if duration.mode == "steady_state" and change <= duration.tolerance:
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
    models: dict[int, _Channel],
    initial: dict[str, float] | None,
    guess: bool,
) -> dict[int, _State]:
    """Each channel's state at the run's start: ``initial`` when given (``vcK``, ``outK``,
    ``xK.sn`` [V]), else the floor guess, else rest."""
    states: dict[int, _State] = {}
    for k, model in models.items():
        st = _floor_state(model, scene.target_voltage_V) if guess else _rest_state(model)
        if initial is not None:
            v_c = initial.get(f"vc{k}", 0.0)
            v_out = initial.get(f"out{k}", v_c)
            st = _State(v_out, v_c, initial.get(f"x{k}.sn", v_out), st.v_bus, True)
            vt = scene.target_voltage_V
            st.enabled = st.v_sn < vt - model.ch.charge.hysteresis_V
        states[k] = st
    return states


def _guess_failed(
    scene: Scene,
    models: dict[int, _Channel],
    metrics: dict[int, list[CycleMetrics]],
    states: dict[int, _State],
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
        chz = characterise(scene, ch)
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


if __name__ == "__main__":  # pragma: no cover (a maintenance command)
    for shipped in ship_builtin(progress=print):
        print(f"wrote {shipped}")
