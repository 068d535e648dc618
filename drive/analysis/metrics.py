"""Pure functions from waveforms to per-cycle metrics (SI units).

Definitions (shared with the design notes):

* ``V_C`` is the voltage across the DEA capacitance, inside the electrode
  resistance. Force and charge follow it.
* charge deficit of a cycle: ``1 − max(V_C)/U_target``; discharge residual:
  ``min(V_C)/U_target`` over the cycle.
* ``t95``: time from the start of the cycle's charge window until V_C first
  reaches 95 % of the target (None if it never does in that cycle).
* energy per cycle of a channel: ``∫ V(vbus)·I_primary dt``, what the channel's
  flyback draws from the shared rail; the cell's own energy per cycle,
  ``∫ V_oc·I_cell dt``, is reported at the top level (it includes the MCU and
  the cell's internal loss).
* efficiency of a channel: energy put into the DEA capacitance during the cycle,
  ``½C(max V_C² − V_C(start)²)``, over the channel's energy per cycle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from drive import parts
from drive.numeric import trapezoid
from drive.scene.model import Scene

if TYPE_CHECKING:
    from drive.parts import Rating

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Waveforms:
    """Time axis [s] and named signals [V] or [A], as ngspice saved them."""

    time_s: Array
    signals: dict[str, Array]

    def __getitem__(self, name: str) -> Array:
        try:
            return self.signals[name]
        except KeyError:
            raise KeyError(
                f"signal {name!r} was not saved; saved: {sorted(self.signals)}"
            ) from None

    def has(self, name: str) -> bool:
        """True when the signal was saved."""
        return name in self.signals

    def window(self, start_s: float, stop_s: float) -> Waveforms:
        """The samples in [start, stop], with both ends interpolated in."""
        t = self.time_s
        inner = (t > start_s) & (t < stop_s)
        tt = np.concatenate([[start_s], t[inner], [stop_s]])
        sig = {
            k: np.concatenate([[np.interp(start_s, t, v)], v[inner], [np.interp(stop_s, t, v)]])
            for k, v in self.signals.items()
        }
        return Waveforms(tt, sig)


def integrate(time_s: Array, values: Array) -> float:
    """Trapezoidal integral [unit·s]."""
    return float(trapezoid(values, time_s))


@dataclass(frozen=True)
class CycleMetrics:
    """Metrics of one channel over one actuation cycle."""

    index: int
    start_s: float
    v_c_start_V: float
    v_c_peak_V: float
    v_c_min_V: float
    t95_s: float | None
    energy_J: float
    delivered_J: float
    rail_min_V: float
    """Lowest shared-rail voltage during this cycle's charge window [V]."""

    def charge_deficit(self, target_V: float) -> float:
        """1 − max(V_C)/U_target [1]."""
        return 1.0 - self.v_c_peak_V / target_V

    def discharge_residual(self, target_V: float) -> float:
        """min(V_C)/U_target [1]."""
        return self.v_c_min_V / target_V

    @property
    def efficiency(self) -> float | None:
        """Energy into the DEA capacitance over the channel's energy [1]."""
        return self.delivered_J / self.energy_J if self.energy_J > 0 else None


def cycle_metrics(
    wave: Waveforms,
    channel_id: int,
    start_s: float,
    period_s: float,
    index: int,
    target_V: float,
    capacitance_F: float,
    charge_window_s: float | None = None,
) -> CycleMetrics:
    """Metrics of channel ``channel_id`` over [start, start + period].

    ``charge_window_s`` bounds the search for the rail's minimum (default: the
    whole cycle)."""
    w = wave.window(start_s, start_s + period_s)
    window = period_s if charge_window_s is None else charge_window_s
    rail = w["v(vbus)"][w.time_s <= start_s + window]
    vc = w[f"v(vc{channel_id})"]
    reached = np.nonzero(vc >= 0.95 * target_V)[0]
    t95 = float(w.time_s[reached[0]] - start_s) if reached.size else None
    power = w["v(vbus)"] * w[f"i(v.x{channel_id}.vip)"]
    peak = float(vc.max())
    return CycleMetrics(
        index=index,
        start_s=start_s,
        v_c_start_V=float(vc[0]),
        v_c_peak_V=peak,
        v_c_min_V=float(vc.min()),
        t95_s=t95,
        energy_J=integrate(w.time_s, power),
        delivered_J=0.5 * capacitance_F * (peak**2 - float(vc[0]) ** 2),
        rail_min_V=float(rail.min()),
    )


def cycle_change(a: CycleMetrics, b: CycleMetrics, target_V: float) -> float:
    """Largest cycle-to-cycle change between two cycles, relative [1].

    Voltages (start, peak, minimum of V_C) count relative to the target; the
    energy counts relative to itself, divided by 10 (regulation by pulse skipping
    dithers the energy by 1-2 % from cycle to cycle while the voltages move by a
    few tenths of a volt: at a tolerance of 2e-3, voltages must settle within
    0.44 V of 220 V and the energy within 2 %).
    """
    dv = (
        max(
            abs(a.v_c_start_V - b.v_c_start_V),
            abs(a.v_c_peak_V - b.v_c_peak_V),
            abs(a.v_c_min_V - b.v_c_min_V),
        )
        / target_V
    )
    de = abs(a.energy_J - b.energy_J) / max(abs(b.energy_J), 1e-30) / 10.0
    return max(dv, de)


@dataclass(frozen=True)
class StressCheck:
    """One part-stress figure against its rating (:class:`drive.parts.Rating`)."""

    name: str
    value: float
    limit: float
    unit: str
    source: str
    kind: str = "absolute maximum"
    """The rating's kind (:data:`drive.parts.RatingKind`)."""
    meaning: str = ""
    """One plain line of what a reading past the rating means."""

    @classmethod
    def of(cls, rating: Rating, value: float) -> StressCheck:
        """The check of ``value`` [``rating.unit``] against ``rating``."""
        return cls(
            rating.name, value, rating.limit, rating.unit, rating.source, rating.kind,
            rating.meaning,
        )  # fmt: skip

    @property
    def judged(self) -> bool:
        """False for a test condition: a datasheet test point is shown, never a limit."""
        return self.kind != "test condition"

    @property
    def ok(self) -> bool:
        """True when the value stays within the rating, or the line is not judged (NaN, not
        measured, is not ok)."""
        return (not self.judged) or bool(self.value <= self.limit)

    @property
    def measured(self) -> bool:
        """False when the value is NaN (its vector was not saved or the window was empty)."""
        return not math.isnan(self.value)

    @property
    def margin(self) -> float | None:
        """Headroom to the rating, ``(limit − value) / limit`` [1]: negative past it; None
        for a test condition or a value not measured."""
        if not self.judged or self.limit == 0 or not self.measured:
            return None
        return (self.limit - self.value) / self.limit

    @property
    def status(self) -> str:
        """``ok``, ``OVER``, ``info`` (a test condition) or ``n/a`` (not measured)."""
        if not self.judged:
            return "info"
        if not self.measured:
            return "n/a"
        return "ok" if self.ok else "OVER"

    def describe(self) -> str:
        """One line: status, name, value, rating with its kind, margin."""
        rating = f"{self.limit:.4g} {self.unit} {self.kind}"
        if not self.measured:
            tail = f"(rating {rating}: not measured)"
        elif self.margin is None:
            tail = f"({rating}, not a limit)"
        else:
            tail = f"(rating {rating}, margin {self.margin * 100:+.1f} %)"
        return f"{self.status:4s} {self.name:34s} {self.value:9.4g} {self.unit} {tail}"

    def as_dict(self) -> dict[str, object]:
        """JSON form (``pass`` is null for a test condition)."""
        return {
            "name": self.name,
            "value": self.value,
            "limit": self.limit,
            "unit": self.unit,
            "kind": self.kind,
            "margin": self.margin,
            "pass": self.ok if self.judged else None,
            "meaning": self.meaning,
            "source": self.source,
        }


def sustained_peak(time_s: Array, values: Array, span_s: float, keep: NDArray[np.bool_]) -> float:
    """Highest mean of ``values`` over any ``span_s`` window ending in ``keep`` [unit of
    ``values``]: a sustained reading for a continuous rating (the trapezoid integral over
    a non-uniform time grid, differenced at ``t − span_s``)."""
    if len(time_s) < 2 or not keep.any():
        return math.nan
    area = np.concatenate(([0.0], np.cumsum(np.diff(time_s) * 0.5 * (values[1:] + values[:-1]))))
    t_end = time_s[keep]
    t0 = np.maximum(t_end - span_s, time_s[0])
    span = t_end - t0
    usable = span >= 0.5 * span_s
    if not usable.any():
        return math.nan
    mean = (area[keep][usable] - np.interp(t0[usable], time_s, area)) / span[usable]
    return float(np.max(mean))


def d1_avalanche_current(wave: Waveforms, channel_id: int, keep: NDArray[np.bool_]) -> float:
    """Peak reverse current of D1 while its reverse voltage is at or past the model's
    300 V breakdown [A]: the avalanche current, which tells how hard the clamp works
    (below 300 V the reverse current is mostly junction charge). Needs the rectifier
    current ``i(v.xk.vid)``; NaN when it was not saved.
    """
    k = channel_id
    name = f"i(v.x{k}.vid)"
    if not wave.has(name):
        return math.nan
    reverse = wave[f"v(out{k})"] - wave[f"v(x{k}.s2)"]
    near = keep & (reverse >= 300.0)
    if not near.any():
        return 0.0
    return float(np.max(-wave[name][near]))


def stress_checks(wave: Waveforms, channel_id: int, skip_s: float = 0.0) -> list[StressCheck]:
    """Peak stress of one channel's parts against their ratings (after ``skip_s``)."""
    t = wave.time_s
    keep = t >= skip_s
    k = channel_id

    def peak(values: Array) -> float:
        return float(np.max(values[keep]))

    reverse = wave[f"v(out{k})"] - wave[f"v(x{k}.s2)"]
    checks = [
        (parts.Q1_VDS_MAX, peak(wave[f"v(x{k}.drain)"])),
        (parts.D1_VRRM, peak(reverse)),
        (parts.D1_VRWM, sustained_peak(t, reverse, parts.D1_WORKING_S, keep)),
        (parts.D1_VR, sustained_peak(t, reverse, parts.D1_SUSTAIN_S, keep)),
        (parts.D1_AVALANCHE, d1_avalanche_current(wave, k, keep)),
        (parts.Q1_ID_PULSED, peak(wave[f"i(v.x{k}.vip)"])),
        (parts.T1_KNEE, peak(wave[f"i(v.x{k}.vip)"])),
        (parts.Q2_ID_PULSED, peak(np.abs(wave[f"i(v.x{k}.vq2)"]))),
        (parts.Q2_VDS_MAX, peak(wave[f"v(out{k})"])),
    ]
    return [StressCheck.of(r, v) for r, v in checks]


# Conservation audits -----------------------------------------------------------
@dataclass(frozen=True)
class Audit:
    """Charge and energy books of one channel over a window [C], [J]."""

    terms_J: dict[str, float]
    cell_J: float
    charge_in_C: float
    charge_out_C: float

    @property
    def accounted_J(self) -> float:
        """Stored plus dissipated energy [J]."""
        return sum(self.terms_J.values())

    @property
    def energy_error(self) -> float:
        """(cell − accounted)/cell [1]."""
        return (self.cell_J - self.accounted_J) / self.cell_J

    @property
    def charge_error(self) -> float:
        """Output node: (charge in through D1 − charge out)/charge in [1]."""
        return (self.charge_in_C - self.charge_out_C) / self.charge_in_C


def energy_audit(
    wave: Waveforms, scene: object, channel_id: int, start_s: float, stop_s: float
) -> Audit:
    """Energy from the cell against stored energy plus each element's dissipation.

    Elements: the cell's internal resistance, the 10 µF capacitor, the MCU supply
    (MCU, regulator and gate drive together), Q1 (V_ds·I_d), the transformer's two
    DCRs, its leakage, magnetizing and winding-capacitance stored energy, D1, C1,
    Q2, the electrode resistance, the DEA capacitance and its leakage. Only one
    channel may be active (the rail terms are not split between channels).
    """
    assert isinstance(scene, Scene)
    w = wave.window(start_s, stop_s)
    t = w.time_s
    k = channel_id
    ch = parts.subckt_defaults("channel.lib", "flyback_channel")
    ch.update(scene.parts.channel_params())
    cell = scene.cell
    load = scene.load

    def delta(values: Array, weight: float) -> float:
        return 0.5 * weight * float(values[-1] ** 2 - values[0] ** 2)

    i_cell = w["i(vcs)"]
    vbus = w["v(vbus)"]
    i_p = w[f"i(v.x{k}.vip)"]
    i_d = w[f"i(v.x{k}.vid)"]
    i_s = w[f"i(v.x{k}.xt1.vsns)"]
    vout = w[f"v(out{k})"]
    vc = w[f"v(vc{k})"]
    s2 = w[f"v(x{k}.s2)"]
    i_dea = w[f"i(v.x{k}.vdea)"]
    i_q2 = w[f"i(v.x{k}.vq2)"]
    lam_table, cur_table = parts.ATB322515.flux_table()
    lam_table = lam_table * ch["lp"] / parts.ATB322515.l0_H
    lam = w[f"v(x{k}.xt1.phi)"] * 1e-6  # V*us -> V*s

    def magnetizing(l_vs: float) -> float:
        grid = np.linspace(0.0, l_vs, 2001)
        return float(trapezoid(np.interp(grid, lam_table, cur_table), grid))

    leak = load.leakage_ohm
    terms = {
        "cell internal resistance": integrate(t, i_cell**2 * cell.internal_resistance_ohm),
        "10 uF capacitor (stored)": delta(vbus, cell.bus_capacitance_F),
        "MCU supply and gate drive": integrate(t, vbus * w["i(v.xsup.vdd)"]),
        "Q1": integrate(t, w[f"v(x{k}.drain)"] * i_p),
        "T1 copper": integrate(t, i_p**2 * ch["rp"] + i_s**2 * ch["rs"]),
        "T1 stored (leakage, core, winding C)": (
            delta(i_p, ch["llk"])
            + magnetizing(float(lam[-1]))
            - magnetizing(float(lam[0]))
            + delta(s2, ch["cw"])
        ),
        "D1": integrate(t, (s2 - vout) * i_d),
        "C1 (stored)": delta(vout, load_c1 := ch["c1"]),
        "Q2": integrate(t, vout * i_q2),
        "electrode resistance": integrate(t, (vout - vc) ** 2 / load.resistance_ohm),
        "DEA capacitance (stored)": delta(vc, load.capacitance_F),
        "DEA leakage": integrate(t, vc**2 / leak) if leak else 0.0,
    }
    cell_j = cell.open_circuit_voltage_V * integrate(t, i_cell)
    charge_in = integrate(t, i_d)
    charge_out = load_c1 * float(vout[-1] - vout[0]) + integrate(t, i_q2) + integrate(t, i_dea)
    return Audit(terms_J=terms, cell_J=cell_j, charge_in_C=charge_in, charge_out_C=charge_out)
