"""The reduced model's core: one channel as a per-PWM-pulse map into the linear RC network.

Between pulses the state (output node, V_C, sense node, rail) is linear and is stepped
exactly with precomputed matrix exponentials (:mod:`drive.levels.network`); a pulse is a
jump of the charge its tables give (:mod:`drive.levels.tables`); the discharge follows the
tabulated quasi-static discharge through Q2 (:mod:`drive.levels.discharge`).
:meth:`ChannelModel.run_cycle` runs one actuation cycle in its steps (the charge window,
the holds with Q2 off, the discharge); the loop to periodic steady state and the result are
:mod:`drive.levels.reduced`'s.
"""

from __future__ import annotations

import bisect
import itertools
import math
import threading
from typing import Any

import numpy as np

from drive.circuit import board
from drive.circuit import characterisation as chardecks
from drive.circuit import deck as circuit
from drive.levels import discharge, tables
from drive.levels.network import SAMPLE_WIDTH, Linear, State
from drive.scene.model import Channel, Scene

_LOCK = threading.Lock()
"""Guards the memo of channel set-ups."""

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
        self.discharge = discharge.DischargePath(
            scene, chz, p, self.c_out, self.timing.discharge_on_s, self.lin.tau_rail
        )
        self._slot_maps()

    def _slot_maps(self) -> None:
        """What every cycle reuses: the transition matrices of a PWM slot's three stretches
        and of the quiet jumps, and the pulse tables as (value, slope) rows per grid
        interval."""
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
        self.dis_zero = np.zeros(self.discharge.tt.size)

    # one cycle ----------------------------------------------------------------------------
    def run_cycle(self, st: State, t0: float, rec: list[float]) -> tuple[State, float]:
        """Advance ``st`` from the cycle start ``t0`` to the next one, appending samples to
        ``rec`` (flat, :data:`~drive.levels.network.SAMPLE_FIELDS` per sample; a sample at
        or before the last one replaces it). Returns the state and the rail's lowest value
        in the charge window.

        The steps in order: the charge window (:meth:`_charge_window`), the hold with Q2
        off to its turn-on (:meth:`_hold`), the discharge (:meth:`_discharge`) and the hold
        with Q2 off to the next cycle. The comparator is updated between them as the sense
        node moved: after the first hold it switches off if the sense node, lagging the
        last pulses, has passed the target; after the discharge it switches on if the sense
        node has fallen below the lower threshold.
        """
        ch = self.ch
        tm = self.timing
        vt = self.scene.target_voltage_V
        vlow = vt - ch.charge.hysteresis_V
        regulate = ch.charge.mode == "regulate"
        st, t, last_t, rail_min = self._charge_window(st, t0, rec, vt, vlow, regulate)
        t_q2 = tm.discharge_start_s - tm.start_s + t0
        st = self._hold(st, t, t_q2, last_t, rec)
        if regulate and st.enabled and st.v_sn > vt:
            st.enabled = False
        st, last_t = self._discharge(st, t_q2, rec)
        if regulate and st.v_sn < vlow:
            st.enabled = True
        st = self._hold(st, t_q2 + tm.discharge_on_s, t0 + self.scene.period_s, last_t, rec)
        return st, rail_min

    def _charge_window(
        self, st: State, t0: float, rec: list[float], vt: float, vlow: float, regulate: bool
    ) -> tuple[State, float, float, float]:
        """The charge window: from the cycle start ``t0`` through every PWM slot of the
        window, a pulse fired or not per slot, the comparator deciding under regulation
        (``vt`` the target, ``vlow`` the lower threshold) and the pulse count in a burst.
        Returns the state at the end of the last slot, that time, the last sample's time
        and the rail's lowest value.

        Per slot: the comparator reads the sense node at the slot's start; quiet stretches
        go in jumps (:meth:`_quiet_jumps`). A fired pulse is a charge jump into the output
        node at its charge centroid (``t_inj``), the charge the tables give at V_out and
        the rail (linear in both, plus the follow-on table's excess after a pulse in the
        previous slot: the transformer's residual ring changes the next pulse), and draws
        its rail charge from the bus capacitor over the on-time; a pulse the comparator
        cuts or starts inside its on-time (the sense node crossing the target or vlow,
        linear over the on-time) is a shortened one (:meth:`_partial`). Between these
        instants the network and the rail are linear and are stepped exactly (the rail
        relaxing to its idle value with R_int C_bus). The primary current is recorded as
        each fired slot's average (its rail charge over the PWM period), stepping within
        :data:`CURRENT_STEP_S`.

        The hot loop: one pass per PWM slot, everything it reads held in locals, the matrices
        unpacked into scalars and each sample one ``list +=``.
        """
        chz = self.chz
        ch = self.ch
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
        # (the bound needs vlow > 0: a weighted mean may reach 0)
        vlow_sure = vlow - PRUNE_MARGIN_V if vlow > PRUNE_MARGIN_V else -math.inf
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
                jumped, x0, x1, x2, vb, last_t = self._quiet_jumps(
                    (x0, x1, x2, vb),
                    s,
                    total_slots - j,
                    j >= n_slots,
                    vlow,
                    vlow_sure,
                    last_t,
                    last_ip,
                    rec,
                )
                if jumped:
                    last_ip = 0.0  # (the jumps' samples carry no current)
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
        return State(x0, x1, x2, vb, en), t, last_t, rail_min

    def _quiet_jumps(
        self,
        x: tuple[float, float, float, float],
        s: float,
        room: int,
        forced: bool,
        vlow: float,
        vlow_sure: float,
        last_t: float,
        last_ip: float,
        rec: list[float],
    ) -> tuple[int, float, float, float, float, float]:
        """Jumps over a quiet stretch from the slot that starts at ``s``, with ``room``
        slots left in the window and the state ``x`` (V_out, V_C, V_sn, V_bus). Returns the
        slots jumped (0: none, nothing changed), the state after them and the last
        sample's time; each jump's end is a sample with no primary current.

        While the comparator holds (the sense node above the output, falling towards it)
        or once a burst's pulse count is spent (``forced``) no pulse fires and the network
        is linear, so 2**k PWM periods are one matrix product. The largest jump that fits
        is tried first and kept if the sense node ends at or above ``vlow`` (any jump when
        forced), the same span again while it fits, else the next shorter. When V_C ends
        even one slot below ``vlow_sure`` the longer jumps are bounded from the shortest
        one whose whole end state lies below it, and the search starts below that one
        (:data:`PRUNE_MARGIN_V` says why they must fail).
        """
        x0, x1, x2, vb = x
        period = self.chz.pwm_period_s
        vinf = self.v_idle_charge
        p3, p4, p5 = self.skips[0][3:6]
        skips = self.skips
        sense_rows = self.sense_rows
        spans = self.spans
        # jumps of 2**k slots, the largest that fits first, each kept if the sense
        # node stays at or above vlow (any jump once the pulse count is spent)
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
        return jumped, x0, x1, x2, vb, last_t

    def _hold(
        self, st: State, t_from: float, t_to: float, last_t: float, rec: list[float]
    ) -> State:
        """The network from ``t_from`` to ``t_to`` with no pulse and Q2 off, and the sample
        at ``t_to`` (replacing a last one at ``last_t`` not before it): between the charge
        window and Q2's turn-on, and from Q2's turn-off to the next cycle's start.

        With the flyback idle and Q2 off the only paths are the electrode resistance, the
        leaks and the sense lag, all linear: one matrix exponential steps it exactly, and
        the rail relaxes to its idle value with the cell's R_int C_bus. The comparator is
        the caller's (``st.enabled`` is kept).
        """
        x0, x1, x2, vb = st.v_out, st.v_c, st.v_sn, st.v_bus
        if t_to > t_from:
            m = self.lin.phi(t_to - t_from)
            x0, x1, x2 = (
                m[0] * x0 + m[1] * x1 + m[2] * x2,
                m[3] * x0 + m[4] * x1 + m[5] * x2,
                m[6] * x0 + m[7] * x1 + m[8] * x2,
            )
            vinf = self.v_idle_charge
            vb = vinf + (vb - vinf) * m[9]
        if t_to <= last_t:
            del rec[-SAMPLE_WIDTH:]
        rec += (t_to, x0, x1, x2, vb, 0.0)
        return State(x0, x1, x2, vb, st.enabled)

    def _discharge(self, st: State, t_q2: float, rec: list[float]) -> tuple[State, float]:
        """Q2 on from ``t_q2`` for the discharge window: the samples of the quasi-static
        path through Q2 (:meth:`drive.levels.discharge.DischargePath.window`) appended in
        one block. Returns the state at Q2's turn-off and the last sample's time.

        The window lasts far longer than the sense lag, so the sense node is taken equal
        to the output; no PWM pulse fires, so the primary current is zero.
        """
        vcs, us, buses = self.discharge.window(st.v_out, st.v_c, st.v_bus)
        tt = self.discharge.tt
        block = np.stack((t_q2 + tt, us, vcs, us, buses, self.dis_zero), axis=1)
        rec += block.ravel().tolist()
        x0 = float(us[-1])
        return State(x0, float(vcs[-1]), x0, float(buses[-1]), st.enabled), rec[-SAMPLE_WIDTH]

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
