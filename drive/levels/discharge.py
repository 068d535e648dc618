"""The reduced model's discharge window: one channel's DEA emptied through Q2.

With C1 ≪ C_DEA the output node follows V_C quasi-statically while Q2 conducts,
``(V_C - V_out) / R = I(V_out)`` with I the tabulated Q2 drain current plus D1's reverse
leak, so V_C(t) is the inverse of ``t(V_C) = ∫ C_eff dV / I_total`` along that path. The
path is tabulated once per channel set-up; a cycle's discharge is then a few
interpolations (:meth:`DischargePath.window`). :mod:`drive.levels.pulse_map` records the
samples and steps the rest of the cycle.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from drive.circuit import board
from drive.levels import tables
from drive.scene.model import Scene

DISCHARGE_SAMPLES = 240
"""Samples of the discharge window in the waveforms [1]."""


class DischargePath:
    """The quasi-static discharge path of one channel and its window's sample times.

    ``vc``, ``u``: V_C and the output (drain) voltage along the path [V]; ``f``: the
    integral ``∫ C_eff dV / I`` from the path's lowest point [s], increasing with V_C, so
    that a time ``t`` after a start at ``f0`` lands at V_C = f⁻¹(f0 - t); ``g``: Q2's (and
    D1's) incremental conductance dI/dV along the path [S]; ``tt``: the window's sample
    times after Q2 turns on [s]; ``decay``: the rail's decay factor towards its idle value
    at those times [1].
    """

    def __init__(
        self,
        scene: Scene,
        chz: tables.Characterisation,
        params: dict[str, Any],
        c_out: float,
        on_s: float,
        tau_rail: float,
    ) -> None:
        self.r_dea = params["r_dea"]
        self.c_dea = params["c_dea"]
        self.c_out = c_out
        self._tabulate(scene, chz, params)
        self.tt = np.linspace(0.0, on_s, DISCHARGE_SAMPLES + 1)[1:]
        self.decay = np.exp(-self.tt / tau_rail)
        self.v_idle = board.rail_idle_V(scene, discharging=True)

    def _tabulate(self, scene: Scene, chz: tables.Characterisation, p: dict[str, Any]) -> None:
        """t(V_C) = ∫ C_eff dV / I over the quasi-static discharge path, tabulated.

        Along the path the DEA's charge leaves through the electrode resistance into Q2
        (and D1's reverse leak) and through the DEA's own leak; C1 follows the drain, so
        the charge moved per volt of V_C is C_DEA + C1 du/dV_C. Geometric in the drain
        voltage, from 10 µV to the target's 1.5 times (or the table's end).
        """
        r = self.r_dea
        c = self.c_dea
        top = min(1.5 * scene.target_voltage_V, chz.vds_V[-1])
        u = np.geomspace(1e-5, top, 3000)
        i_dis = np.interp(u, chz.vds_V, chz.i_q2_on_A) + np.interp(u, chz.vds_V, chz.i_d1_A)
        vc = u + r * i_dis
        i_tot = i_dis + vc / p["rleak"]
        dudv = np.gradient(u, vc)
        integrand = (c + self.c_out * dudv) / np.maximum(i_tot, 1e-30)
        # F(V_C) = ∫_{vc[0]}^{V_C} integrand dV, from the smallest point (10 µV at the drain)
        f = np.concatenate([[0.0], np.cumsum(0.5 * (integrand[1:] + integrand[:-1]) * np.diff(vc))])
        self.vc = vc
        self.u = u
        self.f = f
        self.g = np.gradient(i_dis, u)

    def settle(self, v_out: float, v_c: float) -> float:
        """V_C once the output node has settled on the quasi-static path after Q2 turns on.

        The output's excess over the path, V_out - u(V_C), drains from C1 in a few µs
        through the electrode resistance (into the DEA) and through Q2 (to ground), in the
        ratio of their conductances (Q2's is its incremental dI/dV at u): a weak Q2 leaves
        C1's excess charge to the DEA, a strong one takes it.
        """
        u = float(np.interp(v_c, self.vc, self.u))
        g = float(np.interp(u, self.u, self.g))
        share = (1.0 / self.r_dea) / (1.0 / self.r_dea + max(g, 0.0))
        return v_c + share * self.c_out * (v_out - u) / self.c_dea

    def window(
        self, v_out: float, v_c: float, v_bus: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """V_C, the output node and the rail at the window's sample times (:attr:`tt`
        after Q2 turns on) from the state as Q2 turns on [V].

        C1's excess settles first (:meth:`settle`); from there V_C runs down the
        tabulated path, t after the start being f⁻¹(f(V_C) - t), the output on the path
        beside it. The rail, with no PWM pulse drawn, relaxes to its idle value with the
        cell's RC time constant.
        """
        vq = self.settle(v_out, v_c)
        f_start = float(np.interp(vq, self.vc, self.f))
        vcs = np.interp(f_start - self.tt, self.f, self.vc)
        us = np.interp(vcs, self.vc, self.u)
        vinf = self.v_idle
        buses = vinf + (v_bus - vinf) * self.decay
        return vcs, us, buses
