"""The fidelity ladder's ordering, with real ngspice: error falls as the settings tighten.

An open-loop burst (20 pulses from rest into 0.5 nF, one 400 Hz cycle) has no regulation to
hide a per-pulse error behind more or fewer pulses, and no pulse-skipping dither: the V_C it
reaches is a smooth function of the numerics. Measured here (V_C after the burst):
accurate 67.33 V, reference 64.831 V, reference/2 64.810 V, reference/4 64.803 V: the device
level converges as its step cap and tolerances are halved (the error falls 4x a halving, the
trapezoidal rule's second order), and `accurate` is 3.9 % high on such a burst. (The Gear
reference before 40de903 gave 65.91, 65.23, 64.92 and 64.83 V at 1, 1/2, 1/4 and 1/8 of its
settings.) Regulated scenes are far less sensitive (reports/bench/README.md).
"""

from __future__ import annotations

import pytest

from drive.circuit import deck as circuit
from drive.scene import model as scene
from drive.simulation import Simulation

pytestmark = pytest.mark.ngspice

BURST = {
    "name": "burst-ladder",
    "actuation_frequency_Hz": 400.0,
    "channels": [{"id": 1, "charge": {"mode": "burst", "burst_pulses": 20, "on_time_s": 0.8e-6}}],
    "load": {"capacitance_F": 0.5e-9},
    "duration": {"mode": "fixed", "cycles": 1, "warm_start": False},
    "outputs": {"stress": False, "plots": False, "waveforms": False},
    "fidelity": "device",
}


def peak(preset: str, override: circuit.AccuracyPreset | None = None) -> float:
    sc = scene.from_dict({**BURST, "preset": preset})
    return Simulation(sc, preset=override).run().channels[0].final.v_c_peak_V


@pytest.fixture(scope="module")
def peaks() -> dict[str, float]:
    ref = circuit.PRESETS["reference"]
    return {
        "accurate": peak("accurate"),
        "reference": peak("reference"),
        "reference/2": peak("reference", ref.halved()),
        "reference/4": peak("reference", ref.halved().halved()),
    }


def test_device_level_error_falls_as_the_settings_tighten(peaks: dict[str, float]) -> None:
    truth = peaks["reference/4"]
    errors = [abs(peaks[p] / truth - 1) for p in ("accurate", "reference", "reference/2")]
    assert errors[0] > errors[1] > errors[2]
    # each halving at least halves the error here (0.043 % -> 0.011 % measured)
    assert errors[2] < 0.5 * errors[1]
    assert errors[2] < 0.01


def test_burst_reaches_a_physical_voltage(peaks: dict[str, float]) -> None:
    # 20 pulses of at most 1/2 L I^2 (I <= 0.6 A, the saturation knee) into 0.6 nF
    from drive.parts import ATB322515

    ceiling = (2 * 20 * ATB322515.energy(0.6) / 0.6e-9) ** 0.5
    for value in peaks.values():
        assert 20.0 < value < ceiling
