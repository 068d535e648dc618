"""Deck assembly: only what the scene uses, self-contained, options from the preset."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from drive import parts
from drive.circuit import deck as circuit
from drive.cli.app import MULTICHANNEL_CHOICES, PRESET_CHOICES
from drive.engine import relaxation
from drive.scene import model as scene


def test_idle_channels_are_absent() -> None:
    deck = circuit.build_deck(scene.resolve("paper-demo"), 3)
    assert "\nX1 " in deck and "\nX2 " not in deck and "\nX3 " not in deck
    deck3 = circuit.build_deck(scene.resolve("three-channel"), 3)
    assert all(f"\nX{k} " in deck3 for k in (1, 2, 3))


def test_deck_is_self_contained() -> None:
    deck = circuit.build_deck(scene.resolve("paper-demo"), 1)
    assert ".include" not in deck
    for name in ("q2n7002k", "bss127s", "atb322515", "cmsd2004s", "flyback_channel"):
        assert f".subckt {name}" in deck
    assert deck.rstrip().endswith(".end")


def test_only_needed_vectors_are_saved() -> None:
    demo = scene.resolve("paper-demo")
    lean = dataclasses.replace(
        demo, outputs=scene.Outputs(stroke=True, stress=False, plots=False, waveforms=False)
    )
    saved = circuit.saved_vectors(lean)
    assert saved == ["v(vbus)", "v(vc1)", "v(out1)", "i(v.x1.vip)"]
    assert len(circuit.saved_vectors(demo)) > len(saved)


@pytest.mark.parametrize("supply", ["cell", "regulator"])
def test_the_rail_vectors_not_saved_follow_from_vbus(supply: str) -> None:
    demo = scene.resolve("paper-demo")
    demo = dataclasses.replace(demo, mcu=dataclasses.replace(demo.mcu, supply=supply))
    assert not set(circuit.DERIVED_VECTORS) & set(circuit.saved_vectors(demo))
    vbus = np.array([3.7, 3.6, 3.3, 3.0])
    got = circuit.with_derived(demo, {"v(vbus)": vbus})
    # the LP311013 as its EMF behind 2.5 ohm: 0, 40, 160 and 280 mA
    assert got["i(vcs)"] == pytest.approx([0.0, 0.04, 0.16, 0.28])
    want = vbus if supply == "cell" else np.minimum(3.3, vbus - 0.1)
    assert got["v(vdd)"] == pytest.approx(want)
    # a vector ngspice did save is kept as it is
    assert circuit.with_derived(demo, {"v(vbus)": vbus, "i(vcs)": vbus})["i(vcs)"] is vbus


def test_timing_of_phase_offsets() -> None:
    three = scene.resolve("three-channel")
    starts = [circuit.channel_timing(three, c).start_s for c in three.active_channels]
    assert np.allclose(starts, [0.0, three.period_s / 3, 2 * three.period_s / 3])
    assert circuit.stop_time(three, 2) == pytest.approx(2 * three.period_s + starts[-1])


def test_reference_preset_caps_the_step_from_the_pwm_period() -> None:
    demo = scene.resolve("paper-demo")
    lines = circuit.control(demo, 1, circuit.PRESETS["reference"]).lines()
    tran = lines[-1].split()
    assert float(tran[-1]) == pytest.approx(4e-6 / 800)
    assert "method=trap" in lines[0] and "xmu=0.5" in lines[0] and "reltol=5e-05" in lines[0]
    halved = circuit.control(demo, 1, circuit.PRESETS["reference"].halved()).lines()
    assert float(halved[-1].split()[-1]) == pytest.approx(4e-6 / 1600)
    assert "reltol=2.5e-05" in halved[0] and "method=trap" in halved[0]


def test_accurate_preset_is_the_damped_trapezoidal_rule_without_a_step_cap() -> None:
    demo = scene.resolve("paper-demo")
    lines = circuit.control(demo, 1, circuit.PRESETS["accurate"]).lines()
    assert len(lines[-1].split()) == 3  # no TMAX of our own
    assert "method=trap" in lines[0] and f"xmu={circuit.ACCURATE_XMU:g}" in lines[0]
    assert "reltol=0.001" in lines[0] and "trtol" not in lines[0]


def test_fast_preset_leaves_the_step_to_ngspice() -> None:
    demo = scene.resolve("paper-demo")
    lines = circuit.control(demo, 1, circuit.PRESETS["fast"]).lines()
    tran = lines[-1].split()
    assert len(tran) == 3  # .tran TSTEP TSTOP: no TMAX of our own
    assert float(tran[1]) == pytest.approx(demo.period_s / 500)
    assert "method=gear" in lines[0] and "reltol=0.003" in lines[0]


def test_naive_baseline_is_ngspice_defaults_saving_everything() -> None:
    demo = scene.resolve("paper-demo")
    lines = circuit.control(demo, 5, circuit.NAIVE).lines()
    assert lines == [".options acct", f".tran 1e-06 {circuit.stop_time(demo, 5):.9g}"]
    deck = circuit.build_deck(demo, 5, circuit.NAIVE, save_all=True)
    assert ".save" not in deck


def test_undone_skips_add_what_they_say() -> None:
    demo = scene.resolve("paper-demo")
    plain = circuit.build_deck(demo, 1)
    idle = circuit.build_deck(demo, 1, idle_channels=True)
    clock = circuit.build_deck(demo, 1, mcu_clock=True)
    subckts = [ln for ln in idle.splitlines() if ln.startswith("X") and "flyback_channel" in ln]
    assert len(subckts) == 3 and ".save" in plain
    assert "Vclk" in clock and "Vclk" not in plain
    assert " 2e-08)" in next(ln for ln in clock.splitlines() if ln.startswith("Vclk"))


def test_parts_overrides_reach_the_channel() -> None:
    demo = scene.resolve("paper-demo")
    corner = dataclasses.replace(demo, parts=scene.Parts(q2_vto_V=4.54, t1_lp_H=5.6e-6))
    line = next(ln for ln in circuit.build_deck(corner, 1).splitlines() if ln.startswith("X1 "))
    assert "q2_vto=4.54" in line and "lp=5.6e-06" in line


def test_transformer_table_in_lib_matches_the_fit() -> None:
    text = (parts.SPICE_DIR / "atb322515.lib").read_text()
    assert parts.atb322515_pwl_table() in text


def test_channel_defaults_match_the_part_models() -> None:
    ch = parts.subckt_defaults("channel.lib", "flyback_channel")
    t1 = parts.subckt_defaults("atb322515.lib", "atb322515")
    for key in ("lp", "llk", "rp", "rs", "cw"):
        assert ch[key] == t1[key], key
    assert ch["q1_vto"] == parts.subckt_defaults("2n7002k.lib", "q2n7002k")["vto"]
    assert ch["q2_vto"] == parts.subckt_defaults("bss127s.lib", "bss127s")["vto"]
    dea = parts.subckt_defaults("dea.lib", "dea_load")
    assert (ch["r_dea"], ch["c_dea"]) == (dea["r"], dea["c"]) == (0.41e6, 1.69e-9)


def test_saturation_fit_reproduces_the_parts_notes() -> None:
    # from the TDK ATB3225 catalogue's DC-bias curve: lambda 1.94/3.11/3.67/4.71/5.50 V*us, E 0.28/0.75/1.06/1.78/2.49 uJ
    check = parts.magnetizing_energy_check()
    for amps, lam, energy in [
        (0.3, 1.94, 0.28),
        (0.5, 3.11, 0.75),
        (0.6, 3.67, 1.06),
        (0.8, 4.71, 1.78),
        (1.0, 5.50, 2.49),
    ]:
        assert check[f"lambda_Vus_{amps}"] == pytest.approx(lam, abs=0.01)
        assert check[f"energy_uJ_{amps}"] == pytest.approx(energy, abs=0.01)
    # digitised L(I) points, within the fit's stated 0.045 uH
    for amps, l_uH in [(0.0, 7.03), (0.3, 6.05), (0.6, 5.49), (0.8, 4.77), (1.0, 2.97)]:
        assert float(parts.ATB322515.inductance(amps)) * 1e6 == pytest.approx(l_uH, abs=0.045)


def test_spice_numbers() -> None:
    assert parts.spice_number("0.41meg") == pytest.approx(0.41e6)
    assert parts.spice_number("10p") == pytest.approx(1e-11)
    assert parts.spice_number("2.5") == 2.5
    with pytest.raises(ValueError):
        parts.spice_number("abc")


def test_source_edges_never_coincide() -> None:
    # coincident edges of two sources make ngspice's breakpoints collide
    s = scene.from_dict(
        {
            "actuation_frequency_Hz": 100.0,  # period = 2500 PWM periods exactly
            "channels": [{"id": 1, "charge": {"on_time_s": 0.8e-6}}],
        }
    )
    tm = circuit.channel_timing(s, s.channels[0])
    window_end = tm.start_s + tm.charge_window_s
    assert tm.discharge_start_s - window_end >= scene.DEAD_TIME_S
    assert tm.discharge_start_s + tm.discharge_on_s <= s.period_s - scene.DEAD_TIME_S * 0.999
    pwm_line = next(ln for ln in circuit.build_deck(s, 1).splitlines() if ln.startswith("Vpwm1"))
    delay = float(pwm_line.split("PULSE(")[1].split()[2].rstrip("s"))
    assert delay == pytest.approx(circuit.PWM_OFFSET_S)
    assert delay >= 2 * circuit.EDGE_TIME_S  # clear of the window's rising edge


def test_every_channel_pulses_until_the_end_of_the_run() -> None:
    # channel 1 starts first and keeps charging while channels 2 and 3 finish their cycles
    three = scene.resolve("three-channel")
    deck = circuit.build_deck(three, 3)
    counts = {k: sum(ln.startswith(f"Vpwm{k}_") for ln in deck.splitlines()) for k in (1, 2, 3)}
    assert counts == {1: 4, 2: 4, 3: 3}
    single = circuit.build_deck(scene.resolve("paper-demo"), 3)
    assert sum(ln.startswith("Vpwm1_") for ln in single.splitlines()) == 3


def test_accurate_keeps_gear_for_a_scene_that_asks_for_the_energy_books() -> None:
    demo = scene.resolve("paper-demo")
    books = dataclasses.replace(demo, outputs=dataclasses.replace(demo.outputs, energy_audit=True))
    assert circuit.preset_of(demo) is circuit.PRESETS["accurate"]
    assert circuit.preset_of(books) is circuit.ACCURATE_BOOKS
    assert "method=trap" in circuit.control(demo, 1).lines()[0]
    options = circuit.control(books, 1).lines()[0]
    assert "method=gear" in options and "xmu" not in options and "reltol=0.001" in options
    # other presets are the table's whatever the outputs
    ref = dataclasses.replace(books, preset="reference")
    assert circuit.preset_of(ref) is circuit.PRESETS["reference"]


def test_stress_preset_is_the_plain_trapezoidal_rule_at_a_tight_reltol() -> None:
    demo = dataclasses.replace(scene.resolve("paper-demo"), preset="stress")
    assert circuit.preset_of(demo) is circuit.PRESETS["stress"]
    options = circuit.control(demo, 1).lines()[0]
    assert "method=trap" in options and "xmu=0.5" in options and "reltol=0.0001" in options
    assert len(circuit.control(demo, 1).lines()[-1].split()) == 3  # no TMAX of its own


def test_every_preset_name_is_known_to_the_scene_the_cli_and_both_deck_kinds() -> None:
    assert tuple(circuit.PRESETS) == scene.PRESET_NAMES == PRESET_CHOICES
    assert MULTICHANNEL_CHOICES == relaxation.METHODS
    assert set(circuit.AVERAGED_PRESETS) == set(scene.PRESET_NAMES)
    assert set(circuit.POINTS_PER_PWM_SLOT) == {*scene.PRESET_NAMES, "naive"}
