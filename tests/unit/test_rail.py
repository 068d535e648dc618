"""The rail as a linear network (drive.circuit.rail) and the split solution's pieces."""

from __future__ import annotations

import numpy as np
import pytest

from drive.circuit import deck as circuit
from drive.circuit import rail
from drive.engine import relaxation
from drive.scene.model import resolve


def test_constant_draw_settles_to_the_cell_law() -> None:
    """A constant draw I from the DC state stays at V_oc − R·I (the network's DC point)."""
    scene = resolve("three-channel")
    t = np.linspace(0.0, 1e-3, 101)
    v = rail.rail_voltage_V(scene, t, np.full(t.shape, 0.02))
    assert np.allclose(v, 3.7 - 2.5 * 0.02, atol=1e-12)


def test_step_follows_the_time_constant() -> None:
    """A step of draw ΔI moves the rail by −R·ΔI with τ = (R + R_esr)·C (25 µs), within
    the ESR's share at the step; femtosecond steps do not accumulate error."""
    scene = resolve("three-channel")
    tau = (2.5 + rail.BUS_ESR_OHM) * 10e-6
    t = np.concatenate(
        [
            [0.0, 1e-6 - 1e-12, 1e-6],
            1e-6 + np.cumsum(np.full(20000, 1e-15)),
            np.linspace(2e-6, 200e-6, 2000),
        ]
    )
    t = np.unique(t)
    draw = np.where(t < 1e-6, 0.0, 0.04)
    v = rail.rail_voltage_V(scene, t, draw, emf_V=0.0)
    later = t >= 2e-6
    expected = -2.5 * 0.04 * (1 - np.exp(-(t[later] - 1e-6) / tau))
    assert np.max(np.abs(v[later] - expected)) < 0.04 * rail.BUS_ESR_OHM + 1e-5


def test_binned_pwl_keeps_the_charge() -> None:
    """The bins' means carry the charge of the draw, and a quiet stretch is two points."""
    edges = np.linspace(0.0, 1e-3, 101)
    current = np.where(edges < 5e-4, 0.03, 0.0)
    charge = np.concatenate([[0.0], np.cumsum(np.diff(edges) * current[:-1])])
    t, i = rail.binned_pwl(edges, charge)
    assert t[0] == 0.0 and t[-1] == 1e-3
    assert t.size < 10
    assert np.interp(2.5e-4, t, i) == pytest.approx(0.03)


def test_vdd_follows_the_supply() -> None:
    scene = resolve("paper-demo-regulated")
    assert rail.vdd_V(scene, np.array([3.7, 3.35]))[0] == pytest.approx(3.3)
    assert rail.vdd_V(scene, np.array([3.35]))[0] == pytest.approx(3.25)
    assert rail.vdd_V(resolve("three-channel"), np.array([3.6]))[0] == 3.6


def test_split_deck_is_one_channel_with_the_sink() -> None:
    """A split deck holds its channel alone at phase 0, the sink on vbus, and saves the
    MCU supply's current; the monolithic deck is untouched."""
    scene = resolve("three-channel")
    ch = scene.active_channels[1]
    text = circuit.split_channel_deck(scene, ch, 1, [0.0, 1e-3], [0.0, 0.01])
    assert "Iothers vbus 0 PWL(0 0 0.001 0.01)" in text
    assert "Xflyback" not in text and " x1 " not in text.lower()
    assert "i(v.xsup.vdd)" in text
    assert "x2 vbus" in text.lower()
    assert "x1 vbus" not in text.lower() and "x3 vbus" not in text.lower()


def test_draw_repeats_its_last_period() -> None:
    """A channel's draw is 0 before its cycle and repeats its last period after its deck."""
    d = relaxation._Draw(np.array([0.0, 0.5, 1.0]), np.array([1.0, 1.0, 1.0]), 1.0, 1.0)
    assert d.charge_C(np.array([-0.5]))[0] == 0.0
    assert d.charge_C(np.array([1.5]))[0] == pytest.approx(1.5)
    assert d.at(np.array([1.25]))[0] == 1.0


def test_split_size_is_the_largest_deck() -> None:
    """The split raw estimate is one channel's deck, a fraction of the monolithic one."""
    scene = resolve("three-channel")
    _, mono = circuit.estimated_size(scene, 1)
    _, split = circuit.split_estimated_size(scene, 1)
    assert split < mono / 2
