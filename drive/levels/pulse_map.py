"""The reduced model's core: one channel as a per-PWM-pulse map into the linear RC network.

Between pulses the state (output node, V_C, sense node, rail) is linear and is stepped
exactly with precomputed matrix exponentials; a pulse is a jump of the charge its tables
give (:mod:`drive.levels.tables`); the discharge follows the tabulated quasi-static
discharge through Q2. :meth:`ChannelModel.run_cycle` runs one actuation cycle; the loop to
periodic steady state and the result are :mod:`drive.levels.reduced`'s.
"""

from __future__ import annotations

import bisect
import itertools
import math
import struct
import threading
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg

from drive.circuit import board
from drive.circuit import characterisation as chardecks
from drive.circuit import deck as circuit
from drive.levels import tables
from drive.scene.model import Channel, Scene

_LOCK = threading.Lock()
"""Guards the memo of channel set-ups."""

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


@dataclass
class State:
    v_out: float
    v_c: float
    v_sn: float
    v_bus: float
    enabled: bool


class Linear:
    """Exact stepping of (V_out, V_C, V_sn) with no pulse and Q2 off, and of the rail."""

    def __init__(self, scene: Scene, chz: tables.Characterisation, c_out: float) -> None:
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
    def off_conductance(scene: Scene, chz: tables.Characterisation) -> float:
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


SAMPLE_WIDTH = len(SAMPLE_FIELDS)


def sample_rows(rec: list[float]) -> np.ndarray:
    """Flat samples (:data:`SAMPLE_FIELDS` per sample) as an array of one row per sample."""
    # struct packs the floats about twice as fast as numpy converts a list
    return np.frombuffer(struct.pack(f"{len(rec)}d", *rec), dtype=float).reshape(-1, SAMPLE_WIDTH)


def _slopes(table: tuple[float, ...]) -> list[float]:
    """Per interval of a uniform table, the difference to the next value (0 past the last,
    so that the end value is held: :func:`_grid_at`)."""
    return [table[i + 1] - table[i] for i in range(len(table) - 1)] + [0.0]


_SETUPS: dict[tuple[Any, ...], dict[str, Any]] = {}
"""Per-channel set-ups this process has built (matrix exponentials, tables, the discharge
path; ~1 ms), by (:func:`drive.levels.tables.model_key`, channel, characterisation): the state of a run is
not in them. At most :data:`_SETUPS_KEPT`, the oldest dropped first."""


_SETUPS_KEPT = 32


class ChannelModel:
    """One channel's reduced run: cycles of charge pulses, hold and discharge."""

    def __init__(self, scene: Scene, ch: Channel, chz: tables.Characterisation) -> None:
        key = (tables.model_key(scene), ch, chz)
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

    def _set_up(self, scene: Scene, ch: Channel, chz: tables.Characterisation) -> None:
        self.scene = scene
        self.ch = ch
        self.chz = chz
        p = board.channel_params(scene)
        p["tsense"] = ch.charge.sense_delay_s
        self.params = p
        self.c_out = p["c1"] + board.OUT_PARASITIC_F
        self.lin = Linear(scene, chz, self.c_out)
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
        self.partial_points = (0.0, *chardecks.ON_TIME_FRACTIONS, 1.0)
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
    def run_cycle(self, st: State, t0: float, rec: list[float]) -> tuple[State, float]:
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
        last_t = rec[-SAMPLE_WIDTH] if rec else -math.inf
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
                                del rec[-SAMPLE_WIDTH:]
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
                            del rec[-SAMPLE_WIDTH:]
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
                        del rec[-SAMPLE_WIDTH:]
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
                    del rec[-SAMPLE_WIDTH:]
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
                del rec[-SAMPLE_WIDTH:]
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
            del rec[-SAMPLE_WIDTH:]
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
        last_t = rec[-SAMPLE_WIDTH]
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
            del rec[-SAMPLE_WIDTH:]
        rec += (t_next, x0, x1, x2, vb, 0.0)
        return State(x0, x1, x2, vb, en), rail_min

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
