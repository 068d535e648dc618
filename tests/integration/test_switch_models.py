"""The switch-level models of spice/switch/ against the device models, with real ngspice.

The switch level (``scene.fidelity = "switch"``) swaps in simplified Q1, Q2, D1 and T1
models with the same subcircuit names and pins. They are calibrated from the device
models only; these tests re-measure each calibrated point against the device model at
the conditions the circuit applies, and run one short flyback scene at both levels.
"""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest
from scipy.integrate import trapezoid

from drive.circuit import deck as circuit
from drive.dea import PAPER, oscillator
from drive.engine import ngspice as engine
from drive.parts import SPICE_DIR
from drive.scene import model as scene

pytestmark = pytest.mark.ngspice

LEVELS = {"device": "", "switch": "switch/"}


def lib(level: str, name: str) -> str:
    return LEVELS[level] + name


def drain_current(ngspice, level: str, name: str, sub: str, vgs: float, vds: float) -> float:  # type: ignore[no-untyped-def]
    d = ngspice(f"Vg g 0 DC {vgs}\nVd d 0 DC {vds}\nX1 d g 0 {sub}", ".op", lib(level, name))
    return float(-d["i(vd)"][0])


def test_switch_libraries_are_the_ones_the_circuit_swaps_in() -> None:
    libs = circuit.libraries_for("switch")
    for key, name in (
        ("q1", "2n7002k.lib"),
        ("q2", "bss127s.lib"),
        ("d1", "cmsd2004s.lib"),
        ("t1", "atb322515.lib"),
    ):
        assert libs[key] == "switch/" + name
        text = (SPICE_DIR / libs[key]).read_text()
        device = (SPICE_DIR / name).read_text()
        # same subcircuit line: name, pins and parameters with their defaults
        head = re.search(r"^\.subckt .*$", device, re.MULTILINE)
        assert head is not None and head.group(0) in text


def test_switch_transformer_has_the_device_flux_table() -> None:
    def table(text: str) -> str:
        return text[text.index("Bm pb p2") : text.index("Esec")]

    device = (SPICE_DIR / "atb322515.lib").read_text()
    switch = (SPICE_DIR / "switch/atb322515.lib").read_text()
    assert table(switch) == table(device)


# Q1 2N7002K ----------------------------------------------------------------------
@pytest.mark.parametrize("vgs", [2.9, 3.3, 3.7])  # regulator at a 3.0 V cell, 3.3 V, raw cell
def test_q1_current_limit_matches_the_device_model(ngspice, vgs: float) -> None:  # type: ignore[no-untyped-def]
    # the saturation current sets each pulse's energy (~0.37 A at a 3.3 V gate)
    dev = drain_current(ngspice, "device", "2n7002k.lib", "q2n7002k", vgs, 5.0)
    sw = drain_current(ngspice, "switch", "2n7002k.lib", "q2n7002k", vgs, 5.0)
    assert sw == pytest.approx(dev, rel=0.01)
    if vgs == 3.3:
        assert sw == pytest.approx(0.37, rel=0.1)


def test_q1_on_resistance_and_blocking_match(ngspice) -> None:  # type: ignore[no-untyped-def]
    for vgs, vds in ((3.3, 0.1), (0.0, 30.0), (0.0, 75.0)):
        dev = drain_current(ngspice, "device", "2n7002k.lib", "q2n7002k", vgs, vds)
        sw = drain_current(ngspice, "switch", "2n7002k.lib", "q2n7002k", vgs, vds)
        assert sw == pytest.approx(dev, rel=0.02, abs=1e-12), (vgs, vds)


# Q2 BSS127S-7 --------------------------------------------------------------------
@pytest.mark.parametrize("vgs", [0.0, 3.0, 3.3, 3.7, 4.2])
def test_q2_drain_current_at_200_v_matches_the_device_model(ngspice, vgs: float) -> None:  # type: ignore[no-untyped-def]
    # subthreshold at 3.3 V (~14 uA: the DEA hardly discharges), on at the raw cell
    dev = drain_current(ngspice, "device", "bss127s.lib", "bss127s", vgs, 200.0)
    sw = drain_current(ngspice, "switch", "bss127s.lib", "bss127s", vgs, 200.0)
    assert sw == pytest.approx(dev, rel=0.02, abs=1e-12)
    if vgs == 0.0:
        assert sw <= 0.1e-6  # gate off: IDSS
    if vgs == 3.3:
        assert 5e-6 < sw < 0.1 * 0.54e-3


# D1 CMSD2004S --------------------------------------------------------------------
def test_d1_forward_drop_matches(ngspice) -> None:  # type: ignore[no-untyped-def]
    for amps in (1e-3, 20e-3, 100e-3):
        v = {
            level: float(
                ngspice(f"If 0 a DC {amps}\nX1 a 0 cmsd2004s", ".op", lib(level, "cmsd2004s.lib"))[
                    "v(a)"
                ][0]
            )
            for level in LEVELS
        }
        assert v["switch"] == pytest.approx(v["device"], abs=2e-3), amps
    assert v["switch"] <= 1.0  # datasheet VF <= 1.0 V at 100 mA


def test_d1_breakdown_and_leakage_match(ngspice) -> None:  # type: ignore[no-untyped-def]
    curves = {}
    for level in LEVELS:
        d = ngspice(
            "Vr k 0 DC 240\nX1 0 k cmsd2004s", ".dc Vr 200 320 0.1", lib(level, "cmsd2004s.lib")
        )
        v = d["v(v-sweep)"] if "v(v-sweep)" in d else d["v-sweep"]
        curves[level] = (v, -d["i(vr)"])
    for level, (v, i) in curves.items():
        assert float(np.interp(240.0, v, i)) <= 100e-9, level  # IR <= 100 nA at 240 V
    (vd, idv), (vs, isw) = curves["device"], curves["switch"]
    assert float(np.interp(100e-6, isw, vs)) == pytest.approx(
        float(np.interp(100e-6, idv, vd)), abs=0.2
    )  # breakdown at 300 V, 100 uA
    assert float(np.interp(300.0, vs, isw)) == pytest.approx(
        float(np.interp(300.0, vd, idv)), rel=0.02
    )
    assert float(np.interp(240.0, vs, isw)) == pytest.approx(
        float(np.interp(240.0, vd, idv)), rel=0.02
    )


def test_d1_recovery_charge_matches(ngspice) -> None:  # type: ignore[no-untyped-def]
    # the datasheet's trr condition (IF = IR = 30 mA, RL = 100 ohm): the charge pulled
    # back at turn-off, which sets the rail energy per cycle, within 5 %
    q = {}
    for level in LEVELS:
        d = ngspice(
            "Vs s 0 PWL(0 3.78 1u 3.78 1.001u -3 2u -3)\nRl s a 100\nX1 a 0 cmsd2004s",
            ".tran 0.1n 1.5u 0 0.2n",
            lib(level, "cmsd2004s.lib"),
        )
        t, i = d["time"], -d["i(vs)"]
        late = t > 1.0e-6
        q[level] = float(trapezoid(np.clip(-i[late], 0.0, None), t[late]))  # reverse charge
    assert q["switch"] == pytest.approx(q["device"], rel=0.05)


# one short flyback scene at both levels ------------------------------------------
SHORT = {
    "name": "short",
    "actuation_frequency_Hz": 400.0,
    "channels": [{"id": 1, "charge": {"on_time_s": 0.8e-6, "sense_delay_s": 2.5e-6}}],
    "load": {"capacitance_F": 0.5e-9},
    "duration": {"mode": "fixed", "cycles": 2},
    "outputs": {"plots": False, "waveforms": False, "stress": False},
}


def short_metrics(fidelity: str) -> dict[str, float]:
    """Two cycles from rest at the ``accurate`` preset: V_C peak and min of the second
    cycle, t95 of the first (from 0 V), the stroke, the ngspice time points."""
    sc = dataclasses.replace(scene.from_dict(SHORT), fidelity=fidelity)
    out = engine.run_deck(circuit.build_deck(sc, 2, circuit.PRESETS["accurate"]), timeout_s=300)
    d = out.raw.data
    t, v = d["time"], d["v(vc1)"]
    period = sc.period_s
    second = t >= period
    assert out.stats.accepted_points is not None
    return {
        "peak": float(v[second].max()),
        "min": float(v[t >= 1.5 * period].min()),
        "t95": float(t[np.nonzero(v >= 0.95 * 220.0)[0][0]]),
        "stroke": oscillator(PAPER).steady_stroke(t, v, 400.0),
        "points": float(out.stats.accepted_points),
    }


def test_short_flyback_switch_level_within_the_budgets_of_the_device_level() -> None:
    dev, sw = short_metrics("device"), short_metrics("switch")
    # budgets: charge deficit 1 pp, V_C peak 1 %, stroke 2 %; measured here:
    # peak 219.25 vs 219.27 V (device; 219.20 V at the reference preset), t95 0.737 vs
    # 0.721 ms (0.728), stroke 528.2 vs 526.2 um (523.9), points 80 k vs 171 k
    assert abs(sw["peak"] - dev["peak"]) / 220.0 <= 0.01
    assert sw["peak"] == pytest.approx(dev["peak"], rel=0.01)
    assert sw["min"] == pytest.approx(dev["min"], rel=0.01)
    assert sw["t95"] == pytest.approx(dev["t95"], rel=0.05)
    assert sw["stroke"] == pytest.approx(dev["stroke"], rel=0.02)
    assert sw["points"] < 0.6 * dev["points"]
