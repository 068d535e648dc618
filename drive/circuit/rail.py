"""The shared rail as a linear network, for decks that hold one channel each.

The rail of every device and switch deck (:func:`drive.circuit.deck.add_supply`) is the
LP311013 cell (its EMF behind ``rint``, ``spice/lp311013.lib``), the sense source ``Vcs``
and the 10 µF bus capacitor with its ESR on ``vbus``; everything else that touches ``vbus``
draws a current from it (each channel's primary through ``Vip``, the MCU supply ``Xsup``,
whose ``Bdraw`` takes from the rail what ``vdd`` delivers). That network is linear, so
with the draws known the rail follows exactly:

    C dv_C/dt = (v_eq − v_C) / (R + R_esr),   v_eq = V_oc − R·I,
    v_bus = (v_C + R_esr (V_oc/R − I)) / (1 + R_esr/R)

(R the cell's internal resistance, C the bus capacitance, I the total draw), integrated
here exactly for a draw that is linear between samples (:func:`rail_voltage_V`). The
split solution of a multi-channel scene (:mod:`drive.engine.relaxation`) uses it twice:
to put back the rail all channels see together, from their actual draws, and to measure
how far the rail a channel's deck saw is from that one.

:func:`binned_pwl` writes the other channels' draw as few PWL points: their pulse
currents reach a channel through the bus capacitor, whose time constant
(R + R_esr)·C = 25 µs spans about six PWM periods at 250 kHz, so a mean over a few PWM
periods keeps the rail they cause and drops the ripple the bus capacitor filters.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from drive.scene.model import Scene

Array = NDArray[np.float64]

BUS_ESR_OHM = 0.01
"""ESR of the 10 µF ceramic bus capacitor [Ω] (estimate; the deck's ``Rbesr``)."""

REGULATOR_DROPOUT_V = 0.1
"""Dropout of the MCU's linear regulator [V]: ``mcu_supply_regulated``'s default in
``spice/lpc1102.lib``, which :func:`drive.circuit.deck.add_supply` does not override."""


def rail_voltage_V(scene: Scene, time_s: Array, draw_A: Array, emf_V: float | None = None) -> Array:
    """``v(vbus)`` [V] at ``time_s`` for a total draw ``draw_A`` [A] from the rail, linear
    between samples, from the DC state of the first sample's draw (the module's equations).

    ``emf_V`` replaces the cell's EMF (0: the rail's linear response to ``draw_A`` alone,
    for a difference of draws)."""
    cell = scene.cell
    r, c, esr = cell.internal_resistance_ohm, cell.bus_capacitance_F, BUS_ESR_OHM
    emf = cell.open_circuit_voltage_V if emf_V is None else emf_V
    tau = (r + esr) * c
    v_eq = emf - r * np.asarray(draw_A, dtype=float)
    dt = np.diff(np.asarray(time_s, dtype=float))
    if np.any(dt < 0):
        raise ValueError("time_s must not decrease")
    # a ramp of v_eq over each step: v1 = u1 + a (v0 - u0) - r_ (u1 - u0), with
    # a = exp(-dt/tau), r_ = (1 - a) tau / dt (-> 1 as dt -> 0); expm1 keeps 1 - a exact
    # for the femtosecond steps ngspice takes at breakpoints
    one_minus_a = -np.expm1(-dt / tau)
    a = 1.0 - one_minus_a
    with np.errstate(invalid="ignore", divide="ignore"):
        ramp = np.where(dt > 0, one_minus_a * tau / np.where(dt > 0, dt, 1.0), 1.0)
    v_c = np.empty_like(v_eq)
    v_c[0] = v_eq[0]
    du = np.diff(v_eq)
    for n in range(dt.size):  # a recursion: each step needs the last
        v_c[n + 1] = v_eq[n + 1] + a[n] * (v_c[n] - v_eq[n]) - ramp[n] * du[n]
    return (v_c + esr * (emf / r - np.asarray(draw_A))) / (1.0 + esr / r)


def cell_current_A(scene: Scene, vbus_V: Array) -> Array:
    """``i(vcs)`` [A]: the cell's current, its EMF less the rail over its resistance."""
    cell = scene.cell
    return (cell.open_circuit_voltage_V - np.asarray(vbus_V)) / cell.internal_resistance_ohm


def vdd_V(scene: Scene, vbus_V: Array) -> Array:
    """``v(vdd)`` [V] for a rail ``vbus_V``: the rail itself with the MCU on the cell
    (``mcu_supply_cell``), min(V_reg, max(V_bus − dropout, 0)) on the regulator
    (``mcu_supply_regulated``, :data:`REGULATOR_DROPOUT_V`)."""
    vbus = np.asarray(vbus_V, dtype=float)
    if scene.mcu.supply == "regulator":
        return np.minimum(scene.mcu.regulator_voltage_V, np.maximum(vbus - REGULATOR_DROPOUT_V, 0))
    return vbus.copy()


def binned_pwl(edges_s: Array, charge_C: Array, tolerance_A: float = 2e-4) -> tuple[Array, Array]:
    """A draw as few PWL points [s], [A]: its mean over each bin between ``edges_s`` (the
    change of its integral ``charge_C`` at the edges over the bin, so the charge is kept), at
    the bins' centres and held to the first and last edge, with the points dropped where the
    line between their neighbours passes within ``tolerance_A`` of them (a quiet stretch
    becomes two points, so the source adds few breakpoints to the deck)."""
    edges = np.asarray(edges_s, dtype=float)
    mean = np.diff(np.asarray(charge_C, dtype=float)) / np.diff(edges)
    tt = np.concatenate([[edges[0]], 0.5 * (edges[1:] + edges[:-1]), [edges[-1]]])
    ii = np.concatenate([[mean[0]], mean, [mean[-1]]])
    keep = [0]
    for j in range(1, tt.size - 1):
        a = keep[-1]
        line = ii[a] + (ii[j + 1] - ii[a]) * (tt[j] - tt[a]) / (tt[j + 1] - tt[a])
        if abs(line - ii[j]) > tolerance_A:
            keep.append(j)
    keep.append(tt.size - 1)
    return tt[keep], ii[keep]
