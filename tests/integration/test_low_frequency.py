"""A slow actuation, with real ngspice: at 2 Hz the charge window is 0.25 s, some 62,500 PWM
periods of 4 µs, and the driver holds V_C in its regulation band through all of them.

ngspice's step may grow far past the carrier's period in the hold, where nothing switches
for thousands of periods; the carrier's PULSE sources put a breakpoint on every edge, so no
step passes over a pulse the comparator would have fired. What this test sees if one does:
V_C sags below the band (each skipped maintenance pulse leaves the DEA's leak uncorrected),
and the charge books open (the audit integrates D1's current over samples that straddle it).
"""

from __future__ import annotations

import numpy as np
import pytest

from drive.scene import model as scene
from drive.simulation import Simulation

pytestmark = pytest.mark.ngspice

SLOW = {
    "name": "slow-2hz",
    "actuation_frequency_Hz": 2.0,
    "channels": [{"id": 1, "charge": {"on_time_s": 0.8e-6, "sense_delay_s": 2.5e-6}}],
    "duration": {"mode": "fixed", "cycles": 1, "warm_start": False},
    "outputs": {"energy_audit": True, "plots": False, "waveforms": False, "stress": False},
}


@pytest.fixture(scope="module")
def slow_run():  # type: ignore[no-untyped-def]
    """One cycle from rest at device models, ``accurate`` (with the energy audit: Gear at
    reltol 1e-3), the paper's board and DEA otherwise."""
    sc = scene.from_dict(SLOW)
    return sc, Simulation(sc, timeout_s=900).run()


def test_the_hold_stays_in_the_regulation_band(slow_run) -> None:  # type: ignore[no-untyped-def]
    sc, result = slow_run
    assert result.flags == []
    wave = result.waveforms
    assert wave is not None
    t, v_c = wave.time_s, wave["v(vc1)"]
    window = sc.charge_window_s(sc.active_channels[0])
    band_low = sc.target_voltage_V - sc.active_channels[0].charge.hysteresis_V
    # the hold: from V_C's first arrival in the band (3.6 ms from rest) to the end of the
    # charge window, 0.25 s
    arrived = float(t[np.argmax(v_c >= band_low)])
    assert 1e-3 < arrived < 0.02
    hold = (t >= arrived) & (t < window)
    assert hold.sum() > 1000
    # below the band: the comparator re-arms at 219 V and the next pulse (about 0.3 V into
    # 1.7 nF at 220 V) lands within the sense lag; 0.5 V below it is a skipped pulse or more
    assert float(np.min(v_c[hold])) > band_low - 0.5
    # above: one pulse past the target, as at 86 Hz (the regulation's overshoot)
    assert float(np.max(v_c[hold])) < sc.target_voltage_V + 1.5
    # the hold keeps firing: D1's leak and the DEA's, replaced pulse by pulse
    i_p = wave["i(v.x1.vip)"][hold]
    assert float(np.max(i_p)) > 0.1  # primary current of a fired pulse [A]


def test_the_books_close_over_the_whole_slow_cycle(slow_run) -> None:  # type: ignore[no-untyped-def]
    _, result = slow_run
    audit = result.channels[0].audit
    assert audit is not None
    # the same bounds as at 400 Hz (tests/integration/test_flyback_physics.py): Gear's steps
    # against the audit's trapezoidal sums
    assert abs(audit.charge_error) <= 0.02
    assert abs(audit.energy_error) <= 0.02
