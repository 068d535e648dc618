"""A reduced channel's state, its linear network between pulses and its sample record.

Between PWM pulses, with Q2 off, the output node, V_C and the sense node follow
``x' = A x`` (the electrode resistance, the leaks and the sense lag) and the rail relaxes
to its idle value with the cell's R_int C_bus: :class:`Linear` steps both exactly. A run's
samples go into one flat list of floats (:data:`SAMPLE_FIELDS`). The per-pulse map that
uses them is :mod:`drive.levels.pulse_map`'s.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from drive.circuit import board
from drive.levels import tables
from drive.scene.model import Scene

SAMPLE_FIELDS = ("t", "out", "vc", "sn", "vbus", "ip")
"""What a sample of a reduced run holds, in order: time [s], V_out, V_C, V_sn, V_bus [V] and
the primary current [A]. A run appends its samples to one flat list of floats, six per
sample (one ``list +=`` per sample), and turns it into arrays once per cycle."""


SAMPLE_WIDTH = len(SAMPLE_FIELDS)


def sample_rows(rec: list[float]) -> np.ndarray:
    """Flat samples (:data:`SAMPLE_FIELDS` per sample) as an array of one row per sample."""
    # struct packs the floats about twice as fast as numpy converts a list
    return np.frombuffer(struct.pack(f"{len(rec)}d", *rec), dtype=float).reshape(-1, SAMPLE_WIDTH)


@dataclass
class State:
    """A channel's state at an instant of a reduced run: the output node, V_C across the
    DEA capacitance, the sense node, the rail [V] and the comparator latch (True: pulses
    enabled)."""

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
