"""Physics of one flyback channel, with real ngspice: conservation laws and regulation.

A short scene keeps the run to seconds: 400 Hz, a 0.5 nF DEA (same 0.41 Mohm),
two cycles, every vector the energy audit needs.
"""

from __future__ import annotations

import pytest

from drive.scene import model as scene
from drive.simulation import Simulation

pytestmark = pytest.mark.ngspice

SHORT = {
    "name": "short",
    "actuation_frequency_Hz": 400.0,
    "channels": [{"id": 1, "charge": {"on_time_s": 0.8e-6, "sense_delay_s": 2.5e-6}}],
    "load": {"capacitance_F": 0.5e-9},
    "duration": {"mode": "fixed", "cycles": 2},
    "outputs": {"energy_audit": True, "plots": False, "waveforms": False},
}


@pytest.fixture(scope="module")
def short_run():  # type: ignore[no-untyped-def]
    """The default preset, ``accurate``: with the energy audit asked for, its Gear settings
    (``circuit.ACCURATE_BOOKS``)."""
    return Simulation(scene.from_dict(SHORT)).run()


@pytest.fixture(scope="module")
def reference_run():  # type: ignore[no-untyped-def]
    """The ``reference`` preset (trapezoidal, reltol 5e-5, step 1/800 of the PWM period)."""
    return Simulation(scene.from_dict({**SHORT, "preset": "reference"})).run()


def test_energy_balance_within_2_percent(short_run) -> None:  # type: ignore[no-untyped-def]
    audit = short_run.channels[0].audit
    assert audit is not None
    assert abs(audit.energy_error) <= 0.02
    # no element creates energy (the diode-in-breakdown trap of the notes)
    for name, value in audit.terms_J.items():
        if "stored" not in name:
            assert value >= 0.0, name


def test_charge_conservation_on_the_output_node(short_run, reference_run) -> None:  # type: ignore[no-untyped-def]
    # accurate: within 2 % (gear's steps against the audit's trapezoidal sums: 1.8 % seen)
    assert abs(short_run.channels[0].audit.charge_error) <= 0.02
    # reference: the trapezoidal rule, as the audit's sums are (a Gear reference left
    # 0.34 % open)
    assert abs(reference_run.channels[0].audit.charge_error) <= 5e-3
    assert abs(reference_run.channels[0].audit.energy_error) <= 0.005


def test_regulation_holds_the_target(short_run) -> None:  # type: ignore[no-untyped-def]
    ch = short_run.channels[0]
    # one pulse adds ~0.45 uJ to 0.6 nF: ~3 V at 220 V; the sense lag adds a little
    assert ch.final.v_c_peak_V == pytest.approx(220.0, abs=6.0)
    assert ch.final.t95_s is not None and ch.final.t95_s < 1.25e-3


def test_delivered_energy_is_the_power_into_the_capacitance(short_run) -> None:  # type: ignore[no-untyped-def]
    # 1/2 C (Vpk^2 - Vstart^2) against the integral of V_C * i(DEA) up to the peak
    import numpy as np

    from drive.analysis.metrics import integrate

    c = short_run.channels[0].final
    wave = short_run.waveforms
    t = wave.time_s
    in_cycle = (t >= c.start_s) & (t <= c.start_s + 1 / 400.0)
    vc = wave["v(vc1)"]
    t_peak = t[in_cycle][np.argmax(vc[in_cycle])]
    w = wave.window(c.start_s, float(t_peak))
    power_in = integrate(w.time_s, w["v(vc1)"] * w["i(v.x1.vdea)"])
    assert c.delivered_J == pytest.approx(power_in, rel=0.01)
    assert 0 < c.delivered_J < c.energy_J  # the flyback's input exceeds what the DEA stores


def test_open_loop_burst_delivers_per_pulse_energy(short_run) -> None:  # type: ignore[no-untyped-def]
    # 10 pulses from rest into the DEA: each stores at most 1/2 L I^2 with I <= 0.6 A
    from drive.parts import ATB322515

    data = dict(SHORT)
    data["channels"] = [
        {"id": 1, "charge": {"mode": "burst", "burst_pulses": 10, "on_time_s": 0.8e-6}}
    ]
    data["duration"] = {"mode": "fixed", "cycles": 1}
    run = Simulation(scene.from_dict(data)).run()
    cyc = run.channels[0].final
    stored_max = 10 * ATB322515.energy(0.6)
    c_total = 0.5e-9 + 100e-12
    assert 0.0 < cyc.delivered_J < stored_max
    assert 0.5 * c_total * cyc.v_c_peak_V**2 < stored_max  # cannot store more than it got
    assert cyc.v_c_peak_V < 220.0  # open loop, far from the target after 10 pulses
    assert cyc.v_c_peak_V > 20.0
