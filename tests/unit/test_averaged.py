"""The averaged level's deck text and tables (no ngspice: the built-in scene's shipped
characterisation, ``drive/data/reduced``, feeds them)."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

from drive.circuit import averaged as deck_averaged
from drive.circuit import deck as circuit
from drive.errors import InputError
from drive.levels import averaged, tables
from drive.scene import model as scene


def demo(**changes: object) -> scene.Scene:
    base = scene.resolve("paper-demo-regulated")
    return dataclasses.replace(base, fidelity="averaged", **changes)  # type: ignore[arg-type]


def demo_tables() -> tuple[scene.Scene, deck_averaged.Tables, tables.Characterisation]:
    sc = demo()
    ch = sc.active_channels[0]
    chz = tables.characterise(sc, ch)
    return sc, averaged.tables(sc, ch, chz), chz


def test_the_deck_has_the_averaged_sources_and_no_switching_parts() -> None:
    sc = demo()
    deck = averaged.build_deck(sc, 1, initial_V={"vc1": 191.0, "out1": 187.6, "x1.sn": 187.6})
    assert deck.rstrip().endswith(".end") and ".include" not in deck
    for element in ("Bd ", "Bs ", "Bqi ", "Bqf ", "Bri ", "Brf ", "Bout gnd out i=", "Bq2 "):
        assert f"\n{element}" in deck, element
    assert ".subckt averaged_channel1 vbus gnd vdd chg dis out vc" in deck
    assert "\nX1 vbus 0 vdd chg1 dis1 out1 vc1 averaged_channel1" in deck
    assert "\nVip vbus p1 0\nBdraw p1 gnd i=" in deck  # the rail draw through the sense
    # the cell, its capacitor and the MCU supply as at the other ngspice levels
    for element in ("XB cellp 0 lp311013", "Vcs cellp vbus", "Cbus vbus", "Xsup vbus vdd 0"):
        assert f"\n{element}" in deck, element
    for sub in ("lp311013", "mcu_supply_regulated", "dea_load"):
        assert f".subckt {sub}" in deck
    # no PWM carrier, no Q1, T1, D1 or channel subcircuit: nothing switches at the PWM rate
    for absent in ("Vpwm", "flyback_channel", "q2n7002k", "atb322515", "cmsd2004s", "bss127s"):
        assert absent not in deck, absent
    # the charge and discharge windows, one PULSE each
    assert re.search(r"\nVchg1 chg1 0 DC 0V PULSE\(", deck)
    assert re.search(r"\nVdis1 dis1 0 DC 0V PULSE\(", deck)
    # the analysis' vectors, and only those; the initial state without the sense node
    save = next(ln for ln in deck.splitlines() if ln.startswith(".save"))
    assert save.split()[1:] == ["v(vbus)", "i(vcs)", "v(vc1)", "v(out1)", "i(v.x1.vip)"]
    ic = next(ln for ln in deck.splitlines() if ln.startswith(".ic"))
    assert ic == ".ic v(vc1)=191 v(out1)=187.6"


def test_presets_cap_the_step_at_a_fraction_of_the_actuation_period() -> None:
    for name, cap in (("reference", 1 / 2000), ("accurate", 1 / 500), ("fast", 1 / 200)):
        sc = demo(preset=name)
        tran = next(ln for ln in averaged.build_deck(sc, 2).splitlines() if ln.startswith(".tran"))
        _, tstep, tstop, _, tmax = tran.split()
        assert float(tmax) == pytest.approx(sc.period_s * cap, rel=1e-5)
        assert float(tstep) <= float(tmax)
        assert float(tstop) == pytest.approx(2 * sc.period_s, rel=1e-8)
    options = next(
        ln for ln in averaged.build_deck(demo(), 1).splitlines() if ln.startswith(".opt")
    )
    assert "reltol=0.001" in options and "method=gear" in options


def test_tables_are_indexed_by_an_increasing_mean_output() -> None:
    _, tab, chz = demo_tables()
    for x in (tab.follow_V, tab.isolated_V):
        assert np.all(np.diff(x) > 0)
        assert x[0] > 0.0  # the mean sits above the pulses' start (0 V at the first point)
    # mean = start + q/C_out (1/2 - t_inject/T): at 0 V start, q = 9.5 nC, C_out = 103.5 pF
    where = chz.t_inject_s / chz.pwm_period_s
    expected = chz.q_follow_C[0] / tab.c_out_F * (0.5 - where)
    assert tab.follow_V[0] == pytest.approx(expected, rel=1e-9)
    assert 20.0 < tab.follow_V[0] < 30.0


def test_pulse_charge_falls_and_draw_stays_positive_as_the_output_rises() -> None:
    sc, tab, _ = demo_tables()
    below = np.asarray(tab.follow_V) < sc.target_voltage_V
    for q in (tab.follow_C, tab.isolated_C):
        qq = np.asarray(q)[below]
        # the flyback puts less charge per pulse into a higher output (the energy per pulse
        # is about fixed): 8.5-9.5 nC at 0 V, under 1 nC near 220 V
        assert np.all(np.diff(qq) < 0)
        assert qq[0] > 8e-9 and qq[-1] < 1e-9
    for draw in (tab.follow_draw_C, tab.isolated_draw_C):
        assert min(draw) > 50e-9  # ~80-175 nC from the rail per pulse at 3.6 V
    # a fuller rail gives more charge per pulse
    assert all(
        s > 0 for s, v in zip(tab.isolated_slope_C_per_V, tab.isolated_V, strict=True) if v < 200
    )


def test_q2_tables_conduct_more_with_the_gate_on_and_with_the_drain_voltage() -> None:
    _, tab, _ = demo_tables()
    on, off = np.asarray(tab.i_q2_on_A), np.asarray(tab.i_q2_off_A)
    assert np.all(np.diff(on) >= 0) and np.all(on >= off)
    assert on[0] == 0.0 and off[0] == 0.0
    # the 3.3 V gate of paper-demo-regulated: a µA sink (6-14 µA over the swing)
    vds = np.asarray(tab.vds_V)
    assert 5e-6 < np.interp(200.0, vds, on) < 15e-6


def test_regulation_levels() -> None:
    sc, tab, chz = demo_tables()
    ch = sc.active_channels[0]
    low = sc.target_voltage_V - ch.charge.hysteresis_V
    # the 1 V band is narrower than one pulse's 3.4 V jump: the mean output at the target
    assert tab.charge_level_V == pytest.approx(sc.target_voltage_V)
    # a 10 V band is wider: the mean output rides its middle, 215 V
    wide = dataclasses.replace(ch, charge=dataclasses.replace(ch.charge, hysteresis_V=10.0))
    assert averaged.charge_level_V(sc, wide, chz, tab.c_out_F) == pytest.approx(215.0)
    # a 2 V band: middle 219 V plus half the 1.6 V by which a 3.6 V jump overshoots it
    two = dataclasses.replace(ch, charge=dataclasses.replace(ch.charge, hysteresis_V=2.0))
    jump = float(np.interp(218.0, np.arange(chz.points) * chz.v0_step_V, chz.q_iso_C[-1]))
    jump /= tab.c_out_F
    assert 3.4 < jump < 3.8
    assert averaged.charge_level_V(sc, two, chz, tab.c_out_F) == pytest.approx(
        219.0 + 0.5 * (jump - 2.0)
    )
    # the hold ends half a pulse's DEA step above the lower threshold: q_iso(219 V) about
    # 0.35 nC into 1.79 nF is 0.20 V, so 219.10 V
    assert tab.hold_level_V == pytest.approx(low + tab.dither_V)
    assert 0.05 < tab.dither_V < 0.15
    small = dataclasses.replace(sc, load=dataclasses.replace(sc.load, capacitance_F=0.4e-9))
    _, dither = averaged.hold_level_V(small, ch, chz, tab.c_out_F)
    assert dither == pytest.approx(tab.dither_V * (tab.c_out_F + 1.69e-9) / (tab.c_out_F + 0.4e-9))


def test_slot_charge_mixes_isolated_and_follow_pulses() -> None:
    iso, fol = 1.0e-9, 1.3e-9
    assert averaged.slot_charge_C(1.0, iso, fol) == pytest.approx(fol)
    assert averaged.slot_charge_C(0.4, iso, fol) == pytest.approx(0.4 * iso)
    assert averaged.slot_charge_C(0.5, iso, fol) == pytest.approx(0.5 * iso)
    assert averaged.slot_charge_C(0.75, iso, fol) == pytest.approx(0.75 * iso + 0.5 * 0.3e-9)
    # and the deck's source is the same mix, smoothed at d = 1/2
    deck = averaged.build_deck(demo(), 1)
    assert "Bs s gnd v=0.5 * ((2 * V(d) - 1) + sqrt((2 * V(d) - 1) ^ 2 + 0.0004)) - " in deck
    source = "Bout gnd out i=0.00025 * (V(d) * V(qi) + V(s) * (V(qf) - V(qi)))"
    assert f"\n{source}\n" in deck
    assert "\nBqi qi gnd v=pwl(V(out, gnd), " in deck  # [nC] per slot, in the mean output


def test_burst_channels_fire_every_slot_of_their_window() -> None:
    sc = demo()
    ch = sc.channels[0]
    burst = dataclasses.replace(
        sc,
        channels=(
            dataclasses.replace(
                ch, charge=dataclasses.replace(ch.charge, mode="burst", burst_pulses=20)
            ),
            *sc.channels[1:],
        ),
    )
    deck = averaged.build_deck(burst, 1)
    assert "Bd d gnd v=V(chg, gnd)\n" in deck
    assert "tanh" not in deck.split("Bd d gnd v=")[1].splitlines()[0]


def test_bad_input_is_refused() -> None:
    sc, _, chz = demo_tables()
    ch = sc.active_channels[0]
    other = dataclasses.replace(ch, charge=dataclasses.replace(ch.charge, pwm_frequency_Hz=150e3))
    with pytest.raises(ValueError, match="characterisation of a 250000 Hz PWM"):
        averaged.tables(sc, other, chz)
    with pytest.raises(ValueError, match="averaged level's deck"):
        circuit.build_deck(sc, 1, save_all=True)
    with pytest.raises(InputError) as err:
        scene.from_dict({"fidelity": "average"})
    assert "'averaged'" in str(err.value) and "'switch'" in str(err.value)
    assert scene.from_dict({"fidelity": "averaged"}).fidelity == "averaged"


def test_pipeline_runs_the_averaged_deck_and_reports_no_stress(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from drive.engine import ngspice as engine
    from drive.simulation import Simulation

    decks: list[str] = []

    def fake(deck: str, timeout_s: float = 0.0) -> engine.RunOutput:
        decks.append(deck)
        stop = float(next(ln for ln in deck.splitlines() if ln.startswith(".tran")).split()[2])
        t = np.linspace(0.0, stop, 4001)
        phase = np.mod(t * 86.0, 1.0)
        vc = np.where(phase < 0.5, 219.0, 191.0)
        data = {
            "time": t,
            "v(vc1)": vc,
            "v(out1)": vc,
            "v(vbus)": np.full_like(t, 3.6),
            "i(vcs)": np.full_like(t, 5e-3),
            "i(v.x1.vip)": np.full_like(t, 3e-3),
        }
        raw = engine.RawData("fake", "Transient Analysis", tuple(data), ("",) * len(data), data)
        return engine.RunOutput(raw, engine.RunStats(wall_s=0.0, ngspice_version="fake"), "")

    monkeypatch.setattr(engine, "run_deck", fake)
    sc = demo(duration=scene.Duration(mode="fixed", cycles=1, max_cycles=1, warm_start=False))
    notes: list[str] = []
    result = Simulation(sc, progress=notes.append).run()
    assert len(decks) == 1 and "averaged_channel1" in decks[0]
    assert result.scene.fidelity == "averaged" and result.attempts[-1].fidelity == "averaged"
    assert result.channels[0].stress == [] and result.channels[0].audit is None
    assert any("averaged level (no switching) reports none" in n for n in notes)
    assert result.channels[0].final.v_c_peak_V == pytest.approx(219.0)
