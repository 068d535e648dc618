"""The reduced model without ngspice: exact linear stepping, regulation, the cache.

A synthetic characterisation (made-up but plausible tables) stands in for the device-level
one, so these tests run in milliseconds and test the stepping and the logic, not the
tables' numbers (the integration test compares against ngspice).
"""

from __future__ import annotations

import dataclasses
import math
import os
from pathlib import Path

import numpy as np
import pytest

from drive.circuit import board
from drive.circuit import characterisation as chardecks
from drive.levels import network, pulse_map, reduced
from drive.levels import tables as char_tables
from drive.report import run as report
from drive.scene import model as scene

SHORT = {
    "name": "short-reduced",
    "actuation_frequency_Hz": 400.0,
    "channels": [{"id": 1, "charge": {"on_time_s": 0.8e-6, "sense_delay_s": 2.5e-6}}],
    "load": {"capacitance_F": 0.5e-9},
    "duration": {"mode": "fixed", "cycles": 3},
    "outputs": {"stress": False, "plots": False},
}


def _synthetic(
    sc: scene.Scene, q_scale: float = 1.0, q2_A: float = 0.0
) -> char_tables.Characterisation:
    """Tables of a made-up flyback: the pulse charge falls linearly from 8 nC at 0 V to 0 at
    1.2 x the target; the rail gives 0.12 uC per pulse; Q2 a constant current above 10 mV."""
    ch = sc.active_channels[0]
    step, n = chardecks.output_grid(sc)
    top = 1.2 * sc.target_voltage_V
    q = tuple(q_scale * 8e-9 * max(0.0, 1.0 - k * step / top) for k in range(n))
    qr = tuple(0.12e-6 for _ in range(n))
    vds = chardecks.Q2_VDS_GRID_V
    on = tuple(0.0 if v == 0.0 else q2_A * min(1.0, v / 0.01) for v in vds)
    return char_tables.Characterisation(
        key="synthetic",
        on_time_s=ch.charge.on_time_s,
        pwm_period_s=1 / ch.charge.pwm_frequency_Hz,
        v0_step_V=step,
        rails_V=chardecks.rail_voltages(sc),
        q_iso_C=(q, q, q),
        qr_iso_C=(qr, qr, qr),
        q_follow_C=q,
        qr_follow_C=qr,
        q_partial_C=tuple(tuple(f * x for x in q) for f in chardecks.ON_TIME_FRACTIONS),
        qr_partial_C=tuple(tuple(f * x for x in qr) for f in chardecks.ON_TIME_FRACTIONS),
        t_inject_s=1e-6,
        vds_V=tuple(vds),
        i_q2_on_A=on,
        i_q2_off_A=tuple(0.0 for _ in vds),
        i_d1_A=tuple(0.0 for _ in vds),
        q2_gate_V=3.3,
    )


@pytest.fixture
def short() -> scene.Scene:
    return scene.from_dict(SHORT)


def _model(sc: scene.Scene, **kw: float) -> pulse_map.ChannelModel:
    return pulse_map.ChannelModel(sc, sc.active_channels[0], _synthetic(sc, **kw))


def _step(model: pulse_map.ChannelModel, x: tuple[float, float, float], h: float) -> list[float]:
    m = model.lin.phi(h)
    return [sum(m[3 * r + c] * x[c] for c in range(3)) for r in range(3)]


# exact linear stepping -------------------------------------------------------------------
def test_rc_charging_matches_the_analytic_exponential(short: scene.Scene) -> None:
    """C1 precharged to V0 into a DEA at 0 V behind R: both relax to the shared voltage
    with tau = R C1 C/(C1 + C)."""
    model = _model(short)
    c1, c = model.c_out, short.load.capacitance_F
    r = short.load.resistance_ohm
    tau = r * c1 * c / (c1 + c)
    v0 = 200.0
    v_inf = v0 * c1 / (c1 + c)
    for h in (1e-6, 10e-6, 40e-6, 200e-6):
        v_out, v_c, _ = _step(model, (v0, 0.0, 0.0), h)
        expect_out = v_inf + (v0 - v_inf) * math.exp(-h / tau)
        expect_c = v_inf - v_inf * math.exp(-h / tau)
        # the only other path is the off-state leakage (~2 nS here, zero in the tables)
        assert v_out == pytest.approx(expect_out, rel=1e-9, abs=1e-9)
        assert v_c == pytest.approx(expect_c, rel=1e-9, abs=1e-9)


def test_stepping_conserves_charge_between_c1_and_the_dea(short: scene.Scene) -> None:
    model = _model(short)
    c1, c = model.c_out, short.load.capacitance_F
    x = (250.0, 100.0, 0.0)
    q0 = c1 * x[0] + c * x[1]
    for h in (0.3e-6, 4e-6, 1e-3):
        v_out, v_c, _ = _step(model, x, h)
        assert c1 * v_out + c * v_c == pytest.approx(q0, rel=1e-12)


def test_energy_lost_in_the_resistor_is_half_c_v_squared_of_the_shared_charge(
    short: scene.Scene,
) -> None:
    """From (V0, 0) to the common voltage the resistor takes ½·C1·C/(C1+C)·V0², whatever R."""
    model = _model(short)
    c1, c = model.c_out, short.load.capacitance_F
    v0 = 220.0
    v_out, v_c, _ = _step(model, (v0, 0.0, 0.0), 5e-3)  # 150 time constants
    e0 = 0.5 * c1 * v0**2
    e1 = 0.5 * c1 * v_out**2 + 0.5 * c * v_c**2
    assert e0 - e1 == pytest.approx(0.5 * c1 * c / (c1 + c) * v0**2, rel=1e-9)


def test_sense_node_is_a_first_order_lag(short: scene.Scene) -> None:
    """With V_out held (C1 and the DEA at the same voltage, nothing flows), the sense node
    follows it with the scene's time constant."""
    model = _model(short)
    tau = short.channels[0].charge.sense_delay_s
    for h in (1e-6, 2.5e-6, 10e-6):
        _, _, v_sn = _step(model, (200.0, 200.0, 0.0), h)
        assert v_sn == pytest.approx(200.0 * (1 - math.exp(-h / tau)), rel=1e-6)


def test_discharge_at_constant_current_is_a_linear_ramp(short: scene.Scene) -> None:
    """A 5 uA sink (the synthetic Q2) takes V_C down at I/(C + C1) per second."""
    model = _model(short, q2_A=5e-6)
    c_total = short.load.capacitance_F + model.c_out
    f100 = float(np.interp(100.0, model.discharge.vc, model.discharge.f))
    f50 = float(np.interp(50.0, model.discharge.vc, model.discharge.f))
    assert f100 - f50 == pytest.approx(50.0 * c_total / 5e-6, rel=0.01)


# regulation ------------------------------------------------------------------------------
def _named(rec: list[float]) -> dict[str, np.ndarray]:
    """A run's flat sample record as one array per field."""
    rows = network.sample_rows(rec)
    return {name: rows[:, k] for k, name in enumerate(network.SAMPLE_FIELDS)}


def _cycle(sc: scene.Scene, **kw: float) -> tuple[pulse_map.ChannelModel, dict[str, np.ndarray]]:
    model = _model(sc, **kw)
    rec: list[float] = []
    st = reduced._rest_state(model)
    for j in range(2):
        st, _ = model.run_cycle(st, j * sc.period_s, rec)
    return model, _named(rec)


def _pulse_starts(out: dict[str, np.ndarray]) -> np.ndarray:
    """Indices of the samples at the start of a fired PWM slot (current steps up there)."""
    ip = np.asarray(out["ip"])
    t = np.asarray(out["t"])
    step_up = (ip[1:] > 0) & (np.diff(t) <= 1.5 * pulse_map.CURRENT_STEP_S)
    return np.nonzero(step_up)[0] + 1


def test_regulation_stops_pulses_at_the_target(short: scene.Scene) -> None:
    _, out = _cycle(short)
    vc = np.asarray(out["vc"])
    sn = np.asarray(out["sn"])
    # one synthetic pulse at 220 V adds ~1.3 nC: 2.2 V on 0.6 nF; the sense lag adds some
    assert vc.max() == pytest.approx(220.0, abs=3.0)
    starts = _pulse_starts(out)
    assert starts.size > 20
    # no pulse starts with the sensed output above the target (a pulse may start just
    # below it and be cut inside its on-time)
    assert float(sn[starts].max()) < 220.0


def test_hysteresis_holds_pulses_until_the_lower_threshold(short: scene.Scene) -> None:
    """With a 20 V hysteresis, a pulse after a pause starts only once the sensed output
    has fallen ~20 V below the target."""
    wide = dataclasses.replace(
        short,
        channels=(
            dataclasses.replace(
                short.channels[0],
                charge=dataclasses.replace(short.channels[0].charge, hysteresis_V=20.0),
            ),
        ),
        load=dataclasses.replace(short.load, leakage_ohm=2e8),  # V_C droops while held
    )
    _, out = _cycle(wide)
    t = np.asarray(out["t"])
    sn = np.asarray(out["sn"])
    period = 1 / wide.channels[0].charge.pwm_frequency_Hz
    starts = _pulse_starts(out)
    gaps = np.diff(t[starts])
    after_pause = starts[1:][gaps > 1.5 * period]
    # in the hold (V_C near the target) the sense node moves by mV per PWM period, so a
    # pulse resumes at the first slot after it crosses 200 V (or is started inside it)
    vc = np.asarray(out["vc"])
    hold = after_pause[vc[after_pause] > 190.0]
    assert hold.size >= 1, "the held output never drooped to the lower threshold"
    assert float(sn[hold].max()) < 200.0 + 0.5
    assert float(sn[hold].min()) > 200.0 - 0.5
    # while charging up from 0 V (big pulses, fast sense) it can fall a PWM period's
    # worth below before the next slot: still well above the target - 2 x hysteresis
    assert float(sn[after_pause].min()) > 180.0


def test_burst_fires_its_pulse_count(short: scene.Scene) -> None:
    burst = dataclasses.replace(
        short,
        channels=(
            dataclasses.replace(
                short.channels[0],
                charge=dataclasses.replace(short.channels[0].charge, mode="burst", burst_pulses=25),
            ),
        ),
    )
    model = _model(burst)
    rec: list[float] = []
    model.run_cycle(reduced._rest_state(model), 0.0, rec)
    out = _named(rec)
    t = np.asarray(out["t"])
    ip = np.asarray(out["ip"])
    period = 1 / burst.channels[0].charge.pwm_frequency_Hz
    # each fired slot is a constant current over one PWM period
    charge = float(np.sum(0.5 * (ip[1:] + ip[:-1]) * np.diff(t)))
    assert charge == pytest.approx(25 * 0.12e-6, rel=1e-3)
    assert t[ip > 0].max() < 26 * period


def test_primary_current_integrates_to_the_tabulated_charge(short: scene.Scene) -> None:
    model, out = _cycle(short)
    t = np.asarray(out["t"])
    ip = np.asarray(out["ip"])
    fired = model.steps  # slots stepped one by one (skips are counted once)
    charge = float(np.sum(0.5 * (ip[1:] + ip[:-1]) * np.diff(t)))
    # every fired pulse draws 0.12 uC (partial ones less): a whole number of pulses
    pulses = charge / 0.12e-6
    assert 10 < pulses <= fired
    assert np.all(np.diff(t) > 0)


def test_pruned_skip_searches_make_the_same_jumps(
    short: scene.Scene, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Jumps passed over because an earlier end state lies below vlow (the pruning) would
    all have failed: with pruning off (an infinite margin) the samples are the same, bit for
    bit (in this scene 50 of the 52 skip searches are pruned, 34 of them to none)."""
    _, pruned = _cycle(short)
    monkeypatch.setattr(pulse_map, "PRUNE_MARGIN_V", math.inf)
    _, full = _cycle(short)
    assert pruned["t"].size > 100
    for name in network.SAMPLE_FIELDS:
        assert np.array_equal(pruned[name], full[name]), name


# the figures of a run, pinned --------------------------------------------------------------
PINNED = {
    # (V_C peak [V], V_C min [V], flyback energy [J]) per cycle and the stroke [m] of the
    # synthetic scene (q2_A = 20 uA), from the implementation before the speed-up (a sample
    # closure, per-table interpolation, the full skip search). They are held to PINNED_REL,
    # not to the bit: another numpy/scipy build rounds expm and the interpolation otherwise
    # in the last bits (numpy 2.4.6 / scipy 1.17.1 on an AMD EPYC: 1e-8 V in cycle 2).
    "cycles": (
        (221.61777741558686, 0.0, 3.223912638592711e-05),
        (220.96912970923137, 179.74328021765243, 6.971632898421271e-06),
        (222.63164132647128, 179.70381648368485, 7.453782419411759e-06),
    ),
    "stroke_m": 1.1221827147024383e-06,
    "samples": 1270,
}


PINNED_REL = (
    (1e-9, 1e-9, 1e-9),
    (2e-5, 2e-5, 2e-5),
    (2e-2, 2e-5, 1e-1),
)
"""Relative tolerance of each pinned figure [1], from how far the figures move when the
pulse-charge table is scaled by 1 +- 1e-15 .. 1e-13 (a last-bits change, as between library
builds), measured in one process: cycle 1, from rest, moves 4e-12; cycle 2 moves 5e-7 in V_C
and 2.4e-6 in energy; in cycle 3 the regulator sits at a decision edge (a pulse more or
fewer), so its V_C peak moves 0.6 % and its energy 3.6 %, and the stroke 0.38 %."""
STROKE_REL = 2e-2
"""Relative tolerance of the pinned stroke [1] (see PINNED_REL)."""


def test_a_run_keeps_its_figures(short: scene.Scene, monkeypatch: pytest.MonkeyPatch) -> None:
    fake = _synthetic(short, q2_A=20e-6)
    monkeypatch.setattr(
        char_tables, "characterise", lambda *a, **k: dataclasses.replace(fake, cached=True)
    )
    result = reduced.simulate(short)
    got = [(c.v_c_peak_V, c.v_c_min_V, c.energy_J) for c in result.channels[0].cycles]
    for row, want, rels in zip(got, PINNED["cycles"], PINNED_REL, strict=True):
        for value, pinned, rel in zip(row, want, rels, strict=True):
            assert value == pytest.approx(pinned, rel=rel, abs=1e-12)
    assert result.channels[0].stroke_pp_m == pytest.approx(PINNED["stroke_m"], rel=STROKE_REL)
    again = reduced.simulate(short)  # the same build: the same figures to the bit
    assert [(c.v_c_peak_V, c.v_c_min_V, c.energy_J) for c in again.channels[0].cycles] == got
    assert result.waveforms is not None
    t = result.waveforms.time_s
    # a pulse more or fewer in cycle 3 adds or drops samples: 1268-1273 over the perturbations
    assert abs(t.size - PINNED["samples"]) <= 10
    assert np.all(np.diff(t) > 0)  # the cycles' blocks join without a repeated sample


# the cache ---------------------------------------------------------------------------------
def test_cache_is_written_atomically_and_reused(
    short: scene.Scene, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.setattr(char_tables, "_MEMO", {})
    calls: list[str] = []
    fake = _synthetic(short)

    def fake_measure(*args: object, **kw: object) -> char_tables.Characterisation:
        calls.append("measure")
        return dataclasses.replace(fake, key=str(args[5]), cost_s=1.5)

    class Out:
        pass

    monkeypatch.setattr(char_tables, "_measure", fake_measure)
    monkeypatch.setattr(char_tables.engine, "run_deck", lambda deck, timeout_s: Out())
    written: list[Path] = []
    real_write = char_tables.dio.write_text_atomic

    def spy(path: Path, text: str) -> None:
        written.append(Path(path))
        real_write(path, text)

    monkeypatch.setattr(char_tables.dio, "write_text_atomic", spy)
    first = char_tables.characterise(short, short.active_channels[0])
    assert not first.cached and first.cost_s == 1.5
    assert len(written) == 1 and written[0].parent == tmp_path / "drive-sim" / "reduced"
    # no temporary file left beside it
    assert sorted(p.name for p in written[0].parent.iterdir()) == [written[0].name]
    second = char_tables.characterise(short, short.active_channels[0])
    assert calls == ["measure"] and second.cached
    assert second.q_follow_C == pytest.approx(first.q_follow_C)
    assert second.key == first.key
    # another part value is another deck, so another entry
    other = dataclasses.replace(short, parts=dataclasses.replace(short.parts, q2_vto_V=3.2))
    char_tables.characterise(other, other.active_channels[0])
    assert calls == ["measure", "measure"]
    # a corrupt file is made again, not trusted (by a process that has not read it yet)
    char_tables._MEMO.clear()
    written[0].write_text("{not json")
    char_tables.characterise(short, short.active_channels[0])
    assert len(calls) == 3
    assert os.path.getsize(written[0]) > 100


def test_what_to_report_does_not_enter_the_tables() -> None:
    """The fields the memos leave out of their key (what to run, report and for how long)
    leave the characterisation decks as they are."""
    demo = scene.resolve("paper-demo")
    ch = demo.active_channels[0]
    variants = {
        "name": "other",
        "description": "other",
        "duration": dataclasses.replace(demo.duration, max_cycles=3, tolerance=1e-4),
        "outputs": dataclasses.replace(demo.outputs, stroke=False, stress=False),
        "tolerance": dataclasses.replace(demo.tolerance, stroke_rel=0.1),
        "preset": "reference",
        "fidelity": "device",
    }
    assert set(variants) == set(char_tables._NOT_IN_MODEL)
    for name, value in variants.items():
        other = dataclasses.replace(demo, **{name: value})
        assert char_tables.cache_name(other, ch) == char_tables.cache_name(demo, ch), name
        assert char_tables.model_key(other) == char_tables.model_key(demo)
    load = dataclasses.replace(demo, load=dataclasses.replace(demo.load, capacitance_F=1e-9))
    assert char_tables.model_key(load) != char_tables.model_key(demo)


def test_characterisation_json_round_trip(short: scene.Scene) -> None:
    chz = _synthetic(short)
    back = char_tables.Characterisation.from_json(chz.as_json())
    assert back.cached
    assert dataclasses.replace(back, cached=False) == chz
    with pytest.raises(ValueError):
        char_tables.Characterisation.from_json(
            chz.as_json().replace(f'"format": {char_tables.FORMAT_VERSION}', '"format": 0')
        )


def test_simulate_returns_a_comparable_result(
    short: scene.Scene, monkeypatch: pytest.MonkeyPatch
) -> None:
    fake = _synthetic(short, q2_A=20e-6)
    monkeypatch.setattr(
        char_tables, "characterise", lambda *a, **k: dataclasses.replace(fake, cached=True)
    )
    result = reduced.simulate(short)
    assert len(result.channels[0].cycles) == 3
    assert result.attempts[-1].stats.ngspice_version == "reduced model"
    assert result.attempts[-1].stats.accepted_points > 0
    wave = result.waveforms
    assert wave is not None
    for name in ("v(vc1)", "v(out1)", "v(vbus)", "i(vcs)", "i(v.x1.vip)"):
        assert wave[name].shape == wave.time_s.shape
    assert result.channels[0].stress == []
    assert result.channels[0].stroke_pp_m is not None and result.channels[0].stroke_pp_m > 0
    # the rail sags below the idle voltage while charging and the cell current is positive
    assert result.vbus_min_V < board.rail_idle_V(short, discharging=False)
    assert float(wave["i(vcs)"].min()) > 0
    state = reduced.periodic_state(short)
    assert set(state) == {"vc1", "out1", "x1.sn"}
    assert state["vc1"] == pytest.approx(result.channels[0].cycles[-1].v_c_start_V, abs=2.0)


def test_built_in_scenes_ship_fresh_characterisations() -> None:
    # a change in a model file, the channel or the tables' grid changes the key: then
    # `python -m drive.levels.tables` must be rerun and its files committed
    for name in scene.builtin_names():
        sc = scene.resolve(name)
        for ch in sc.active_channels:
            shipped = char_tables.SHIPPED_DIR / char_tables.cache_name(sc, ch)
            assert shipped.exists(), (
                f"{name} channel {ch.id}: stale; run python -m drive.levels.tables"
            )
            tables = char_tables.Characterisation.from_json(shipped.read_text())
            assert tables.on_time_s == pytest.approx(ch.charge.on_time_s)


def test_shipped_tables_are_used_when_the_users_cache_is_empty(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.setattr(char_tables, "_MEMO", {})

    def no_ngspice(*args: object, **kw: object) -> None:
        raise AssertionError("the shipped tables should have been read")

    monkeypatch.setattr(char_tables.engine, "run_deck", no_ngspice)
    demo = scene.resolve("paper-demo")
    tables = char_tables.characterise(demo, demo.active_channels[0])
    assert tables.cached and tables.cost_s > 0  # the cost of making them, when they were made


# the warm start from the discharge floor ---------------------------------------------------
def _steady(**duration: object) -> scene.Scene:
    d = {"mode": "steady_state", "max_cycles": 12, "warm_start": True, **duration}
    return scene.from_dict({**SHORT, "name": "steady-reduced", "duration": d})


def _fake(monkeypatch: pytest.MonkeyPatch, sc: scene.Scene, **kw: float) -> None:
    fake = _synthetic(sc, **kw)
    monkeypatch.setattr(
        char_tables, "characterise", lambda *a, **k: dataclasses.replace(fake, cached=True)
    )


def test_floor_guess_is_the_target_less_the_discharge_windows_ramp() -> None:
    """A constant 20 uA sink (the synthetic Q2) over the discharge window from the target:
    V_C falls by I t / (C + C1); on the quasi-static path the sink's current flows through
    the electrode resistance, so the output sits I R = 8.2 V below V_C."""
    sc = _steady()
    model = _model(sc, q2_A=20e-6)
    floor = reduced._floor_state(model, sc.target_voltage_V)
    drop = 20e-6 * model.timing.discharge_on_s / (sc.load.capacitance_F + model.c_out)
    assert 10.0 < drop < sc.target_voltage_V  # the test means something: a real ramp
    assert floor.v_c == pytest.approx(sc.target_voltage_V - drop, rel=0.01)
    assert floor.v_c - floor.v_out == pytest.approx(20e-6 * sc.load.resistance_ohm, rel=1e-3)
    assert floor.v_sn == floor.v_out
    assert floor.v_bus == model.v_idle_charge
    assert floor.enabled


def test_a_run_from_the_floor_reaches_the_same_periodic_cycle_sooner(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The synthetic flyback's 2.2 V pulses dither V_C peak by ~1 % from cycle to cycle:
    periodicity is asked to 1 % here (the scenes' 0.2 % would take either run to its cycle
    limit on dither alone)."""
    sc = _steady(tolerance=0.01, cycles=1)  # the first attempt no longer than a cycle
    _fake(monkeypatch, sc, q2_A=20e-6)
    warm = reduced._run(sc, None)
    cold = reduced._run(sc, None, from_floor=False)
    assert warm.start == "floor" and cold.start == "rest"
    assert warm.steady and cold.steady
    n_warm, n_cold = len(warm.metrics[1]), len(cold.metrics[1])
    assert n_warm == 2 and n_cold == 3  # from rest the first cycle is start-up
    # the guess is where the periodic cycle starts, to within the dither (a regulated
    # peak overshoots the target by a pulse, which the guess leaves out)
    assert warm.metrics[1][0].v_c_start_V == pytest.approx(cold.metrics[1][-1].v_c_start_V, abs=3.0)
    # both end within the periodicity tolerance of each other
    tol = sc.duration.tolerance * sc.target_voltage_V
    a, b = warm.metrics[1][-1], cold.metrics[1][-1]
    assert a.v_c_peak_V == pytest.approx(b.v_c_peak_V, abs=2 * tol)
    assert a.v_c_start_V == pytest.approx(b.v_c_start_V, abs=2 * tol)
    assert a.charge_deficit(220.0) == pytest.approx(b.charge_deficit(220.0), abs=2 * tol / 220.0)
    result = reduced.simulate(sc)
    assert result.attempts[-1].start == "floor"
    assert result.as_dict()["runs"][-1]["start"] == "floor"


def test_a_steady_state_run_is_at_least_its_first_attempt_long(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """``[duration] cycles`` is a steady-state scene's first attempt at every level: the
    reduced level runs that many before it tests for periodicity (two at least: the test
    compares the last two), and reports how far its last cycle is from periodic."""
    for cycles in (1, 4, 6):
        sc = _steady(tolerance=0.01, cycles=cycles)
        _fake(monkeypatch, sc, q2_A=20e-6)
        run = reduced._run(sc, None)
        assert run.steady and len(run.metrics[1]) == max(2, cycles)
        assert run.change is not None and 0.0 <= run.change <= 0.01


def test_one_fixed_cycle_still_says_how_far_it_is_from_periodic(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    sc = scene.from_dict({**SHORT, "name": "one-cycle", "duration": {"mode": "fixed", "cycles": 1}})
    _fake(monkeypatch, sc, q2_A=20e-6)
    result = reduced.simulate(sc)
    assert result.cycles_simulated == 1
    change = result.last_cycle_change
    # from rest (0 V) the cycle ends where the weak discharge leaves V_C: its end against
    # its start, relative to the target
    assert result.waveforms is not None
    v_c = result.waveforms["v(vc1)"]
    assert change is not None and change > 0.01  # far from periodic: the first cycle
    assert change == pytest.approx((v_c[-1] - v_c[0]) / 220.0, rel=1e-3)
    assert result.as_dict()["last_cycle_change"] == pytest.approx(change)


def test_fixed_runs_and_cold_scenes_start_from_rest(monkeypatch: pytest.MonkeyPatch) -> None:
    _fake(monkeypatch, _steady(), q2_A=20e-6)
    assert reduced._run(_steady(warm_start=False), None).start == "rest"
    assert reduced._run(scene.from_dict(SHORT), None).start == "rest"
    assert reduced._run(_steady(), None, {"vc1": 100.0}).start == "given"
    # the warm start of ngspice runs comes from rest (device results keep their start)
    cold = reduced._run(_steady(), None, from_floor=False)
    assert reduced.periodic_state(_steady())["vc1"] == cold.states[1].v_c


def test_a_flyback_that_cannot_lift_v_c_to_the_floor_starts_again_from_rest(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A flyback a hundredth of the synthetic one (80 pC a pulse: 0.13 V on 0.6 nF) lifts
    V_C by 13 V in a charge window, to 191 V from the floor's 179 V, short of the 220 V
    target, while Q2 sinks it by tens of volts: the guess's first cycle is thrown away, and
    the run is the run from rest."""
    sc = _steady(max_cycles=4)
    _fake(monkeypatch, sc, q_scale=0.01, q2_A=20e-6)
    run = reduced._run(sc, None)
    cold = reduced._run(sc, None, from_floor=False)
    assert run.start == "rest after floor"
    got = [(c.v_c_start_V, c.v_c_peak_V) for c in run.metrics[1]]
    want = [(c.v_c_start_V, c.v_c_peak_V) for c in cold.metrics[1]]
    assert got == want
    assert max(p for _, p in got) < 0.5 * sc.target_voltage_V  # far below the floor guess
    result = reduced.simulate(dataclasses.replace(sc, fidelity="reduced"))
    assert "from rest (a start from the discharge floor failed its first cycle)" in "\n".join(
        report.header_lines(result)
    )


def test_a_flyback_that_hardly_lifts_v_c_while_it_sinks_starts_again_from_rest(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A 0.2 ms discharge takes V_C only 6.7 V below the target (the floor at 97 % of it),
    and a flyback of 4 pC a pulse lifts it by ~0.7 V a charge window, under the 1 V
    hysteresis, while the discharge sinks it: the second test of the guess throws it away.
    The tables' cost is still reported (the tables are made once, before the cycles)."""
    sc = _steady(max_cycles=3)
    sc = dataclasses.replace(
        sc,
        channels=tuple(
            dataclasses.replace(ch, discharge=dataclasses.replace(ch.discharge, on_time_s=0.2e-3))
            for ch in sc.channels
        ),
    )
    fake = dataclasses.replace(_synthetic(sc, q_scale=0.0005, q2_A=20e-6), cost_s=1.5)
    monkeypatch.setattr(char_tables, "characterise", lambda *a, **k: fake)
    model = _model(sc, q2_A=20e-6)
    floor = reduced._floor_state(model, sc.target_voltage_V)
    assert floor.v_c > reduced.FLOOR_REACH * sc.target_voltage_V  # not the first test
    run = reduced._run(sc, None)
    assert run.start == "rest after floor"
    assert run.characterised_now and run.characterisation_s == 1.5
    cold = reduced._run(sc, None, from_floor=False)
    assert [c.v_c_peak_V for c in run.metrics[1]] == [c.v_c_peak_V for c in cold.metrics[1]]


def test_a_floor_start_with_one_cycle_allowed_can_still_be_steady(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The steady test compares two cycles: max_cycles = 1 from the floor runs two (from
    rest, too, the first cycle is not counted against the limit)."""
    sc = _steady(cycles=1, max_cycles=1, tolerance=0.01)
    _fake(monkeypatch, sc, q2_A=20e-6)
    run = reduced._run(sc, None)
    assert run.start == "floor"
    assert len(run.metrics[1]) == 2 and run.steady


def test_bursts_start_from_rest(monkeypatch: pytest.MonkeyPatch) -> None:
    """A burst's charge does not end at the target: no floor guess."""
    sc = _steady()
    sc = dataclasses.replace(
        sc,
        channels=tuple(
            dataclasses.replace(
                ch, charge=dataclasses.replace(ch.charge, mode="burst", burst_pulses=40)
            )
            for ch in sc.channels
        ),
    )
    _fake(monkeypatch, sc, q2_A=20e-6)
    assert reduced._run(sc, None).start == "rest"
