"""Where the models are valid, and ratings the stress checks of a run do not cover.

:mod:`drive.studies.stress` gives each point of its grid a verdict. Two kinds of figure decide
between a trustworthy answer and none, and they live here, each with its source:

* **Validity limits** (:data:`LIMITS`): inputs, or quantities a run reaches, outside what a
  model was built from. A point outside one is *refused* with the reason: before ngspice
  runs when the input alone says so (:func:`before_run`), after the run when only the run
  can tell, e.g. how far the transformer's current went (:func:`after_run`).
* **Mean-power ratings** (:data:`POWER_RATINGS`) of the parts, from the energy audit's
  dissipation terms, and the transformer's rms current rating: beside the peak figures of
  :func:`drive.analysis.metrics.stress_checks`, what a part's package can shed
  (:func:`power_checks`).

The scene's own validation (:mod:`drive.scene.model`) refuses what the driver cannot produce (an
on-time longer than the PWM period, windows longer than the cycle); those refusals name the
field and count as refused too.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from drive import parts
from drive.analysis.metrics import StressCheck
from drive.analysis.result import Result
from drive.circuit import deck as circuit
from drive.dea import statics
from drive.dea.params import PAPER
from drive.errors import DriveError
from drive.numeric import trapezoid
from drive.scene.model import Scene


@dataclass(frozen=True)
class Limit:
    """One validity limit of a model."""

    name: str
    value: float
    unit: str
    applies_to: str
    """Which levels or outputs it bounds, in words."""
    checked: str
    """``before the run`` or ``after the run``."""
    source: str
    uncertainty: str


ON_TIME_MIN_S = 2 * circuit.EDGE_TIME_S
"""Shortest PWM on-time the timing sources reproduce [s] (20 ns). A pulse is a PULSE source
with 10 ns edges (:data:`drive.circuit.deck.EDGE_TIME_S`) and a plateau of the on-time less one
edge, at least one edge long; its area equals the on-time only while the plateau is not
clipped, i.e. from two edge times up. Below, the pulse the deck drives is longer than the
one asked for (and the reduced model's tables are measured with the same pulse shape)."""

T1_DATA_MAX_A = 1.0
"""Highest primary current the transformer model is built from [A]: the ATB322515's L(I)
curve is digitised from TDK's DC-bias plot up to 1.0 A (ATB3225 catalogue, e6813_atb3225), where L
has fallen to 42 % of L0; the fit meets it within 0.045 µH there. Beyond, the fit's hard
saturation term is an extrapolation, and past 1.8 A the incremental inductance is the
0.1 µH air-core floor, an estimate (0.05-0.3 µH): a current that goes there is set by that
estimate, within a factor of about 3."""

STROKE_TABLE_FACTOR = 1.5
"""The stroke's oscillator tabulates the DEA's statics from 0 V to this times the target
(:meth:`drive.simulation.Simulation._channel_result`) [1]."""


@functools.lru_cache(maxsize=8)
def force_balance_limit_V() -> float:
    """Highest voltage at which the paper's TS-DEA (Gent layers, J_1 = 97, against the
    tensioner) has a static force balance [V], by bisection on
    :func:`drive.dea.statics.actuated_length` (about 797 V for the paper's parameters)."""
    low, high = 0.0, 10_000.0
    for _ in range(40):  # 10 kV / 2**40: far below a millivolt
        middle = 0.5 * (low + high)
        try:
            statics.actuated_length(PAPER, middle)
        except DriveError:
            high = middle
        else:
            low = middle
    return low


LIMITS: tuple[Limit, ...] = (
    Limit(
        "PWM on-time",
        ON_TIME_MIN_S,
        "s",
        "every level (the decks' and the reduced model's pulses)",
        "before the run",
        "drive/circuit/deck.py: 10 ns edges, plateau = on-time - one edge, at least one edge",
        "exact (a property of the deck, not an estimate)",
    ),
    Limit(
        "T1 primary current",
        T1_DATA_MAX_A,
        "A",
        "device and switch levels (peak of i(v.x1.vip) over the run)",
        "after the run",
        "ATB322515 L(I) digitised to 1.0 A from the TDK ATB3225 catalogue (e6813_atb3225)",
        "fit within 0.045 uH up to 1.0 A; beyond it an extrapolation, past 1.8 A the "
        "0.1 uH air-core floor (estimate 0.05-0.3 uH)",
    ),
    Limit(
        "target voltage for the stroke",
        math.nan,  # filled in by limits_table (computed from the DEA statics)
        "V",
        "the stroke (every level)",
        "before the run",
        "drive/dea/statics.py: no force balance of the Gent layers against the tensioner "
        f"above the limit; the stroke tabulates the statics up to {STROKE_TABLE_FACTOR:g} x "
        "the target",
        "as the DEA model's calibration (three fitted factors; paper section 4)",
    ),
)
"""The validity limits :func:`before_run` and :func:`after_run` apply."""


def limits_table() -> list[Limit]:
    """:data:`LIMITS` with the computed values filled in."""
    out = []
    for lim in LIMITS:
        if lim.name == "target voltage for the stroke":
            lim = Limit(
                lim.name,
                force_balance_limit_V() / STROKE_TABLE_FACTOR,
                lim.unit,
                lim.applies_to,
                lim.checked,
                lim.source,
                lim.uncertainty,
            )
        out.append(lim)
    return out


def before_run(scene: Scene) -> str:
    """Why the models are not valid for a scene's inputs ("" when they are)."""
    for k, ch in enumerate(scene.active_channels):
        if ch.charge.on_time_s < ON_TIME_MIN_S:
            return (
                f"channels[{k}].charge.on_time_s = {ch.charge.on_time_s:g} s is below "
                f"{ON_TIME_MIN_S:g} s, two edge times of the timing sources: the pulse the "
                "deck drives would be longer than the one asked for"
            )
    if scene.outputs.stroke:
        limit = force_balance_limit_V()
        table_top = STROKE_TABLE_FACTOR * scene.target_voltage_V
        if table_top > limit:
            return (
                f"target_voltage_V = {scene.target_voltage_V:g} V: the stroke needs the DEA's "
                f"force balance up to {table_top:g} V, and the Gent layers have none above "
                f"{limit:.0f} V"
            )
    return ""


def primary_peak_A(result: Result) -> float | None:
    """Peak primary current of the first channel over the run [A] (device and switch levels;
    None where the level has no switching waveform)."""
    wave = result.waveforms
    if wave is None or result.scene.fidelity not in ("device", "switch"):
        return None
    name = f"i(v.x{result.channels[0].channel_id}.vip)"
    if not wave.has(name):
        return None
    return float(np.max(wave[name]))


def after_run(result: Result) -> str:
    """Why a finished run left the models' validity ("" when it did not)."""
    peak = primary_peak_A(result)
    if peak is not None and peak > T1_DATA_MAX_A:
        return (
            f"the primary current peaked at {peak:.2f} A, past the {T1_DATA_MAX_A:g} A to which "
            "the ATB322515's L(I) is known (hard saturation): the figures rest on the fit's "
            "extrapolation and the 0.1 uH air-core floor, an estimate"
        )
    return ""


# Mean-power ratings ------------------------------------------------------------------
@dataclass(frozen=True)
class PowerRating:
    """A mean-power rating and the energy-audit term it bounds."""

    rating: parts.Rating
    term: str
    """Key of :attr:`drive.analysis.metrics.Audit.terms_J` [J per cycle]."""


POWER_RATINGS: tuple[PowerRating, ...] = (
    PowerRating(
        parts.Rating(
            "Q1 mean dissipation",
            0.35,
            "W",
            "2N7002K PD 0.35 W at 25 C ambient, RthJA 350 C/W (Vishay doc 71333)",
            "continuous",
            "Q1's package heats past its rating at 25 C ambient",
        ),
        "Q1",
    ),
    PowerRating(
        parts.Rating(
            "D1 mean dissipation",
            0.35,
            "W",
            "2004 family PD 350 mW (Comchip ACDST-2004S; no CMSD2004S sheet found)",
            "continuous",
            "D1's package heats past its rating",
        ),
        "D1",
    ),
    PowerRating(
        parts.Rating(
            "Q2 mean dissipation",
            0.61,
            "W",
            "BSS127 PD 0.61 W, minimum pad (Diodes DS35476)",
            "continuous",
            "Q2's package heats past its rating on a minimum pad",
        ),
        "Q2",
    ),
)
"""Package dissipation ratings against the audit's mean power over the last cycle. A cycle's
mean stands for the package's: a SOT-23 junction's thermal time constant is of the order of
seconds (estimate), longer than every cycle of the stress grid but the 1 Hz one."""

T1_RMS = parts.Rating(
    "T1 primary current rms",
    0.6,
    "A",
    "ATB322515 rated current 0.6 A rms (TDK ATB3225 catalog)",
    "continuous",
    "the winding heats past its rated current",
)
"""The transformer's rms rating, against the rms primary current over the last cycle."""


def power_checks(result: Result) -> list[StressCheck]:
    """Mean-power and rms checks of the first channel (empty where the level has neither an
    energy audit nor a switching waveform)."""
    ch = result.channels[0]
    scene = result.scene
    checks: list[StressCheck] = []
    if ch.audit is not None:
        for pr in POWER_RATINGS:
            watts = ch.audit.terms_J[pr.term] * scene.actuation_frequency_Hz
            r = pr.rating
            checks.append(StressCheck.of(r, watts))
    wave = result.waveforms
    name = f"i(v.x{ch.channel_id}.vip)"
    if wave is not None and scene.fidelity in ("device", "switch") and wave.has(name):
        last = ch.final
        w = wave.window(last.start_s, last.start_s + scene.period_s)
        span = float(w.time_s[-1] - w.time_s[0])
        mean_square = float(trapezoid(w[name] ** 2, w.time_s)) / span if span > 0 else 0.0
        r = T1_RMS
        checks.append(StressCheck.of(r, math.sqrt(max(mean_square, 0.0))))
    return checks
