"""The averaged level against the device models, and its own books, with real ngspice.

The scene is the quick bench's short-250Hz (paper-demo at 250 Hz with a 0.5 nF DEA), run
to periodic steady state from the reduced model's warm start at both levels. Budgets are
the fastest ngspice level's (drive.studies.bench_score.BUDGETS["fastest ngspice"]): charge deficit within
1 percentage point, V_C peak within 1 %, stroke within 2 % of the device models at preset
accurate. The characterisation of that scene's parts (~35 s of device-level ngspice) goes
to the user's cache, where the quick bench that ``make test`` runs next finds it.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from drive.analysis.metrics import integrate
from drive.analysis.result import Result
from drive.engine import ngspice as engine
from drive.levels import averaged, ladder, reduced, tables
from drive.scene.model import Scene
from drive.simulation import Simulation
from drive.studies import bench_plan

pytestmark = pytest.mark.ngspice

REPORTS = Path(__file__).resolve().parents[2] / "reports"


@pytest.fixture(scope="module")
def short() -> Scene:
    return bench_plan.steady(ladder.bench_scenes(True)["short-250Hz"])


@pytest.fixture(scope="module")
def runs(short: Scene) -> dict[str, Result]:
    out = {}
    for level in ("device", "averaged"):
        sc = dataclasses.replace(short, fidelity=level, preset="accurate")
        out[level] = Simulation(sc).run()
    return out


def test_averaged_within_the_budgets_of_the_device_models(runs: dict[str, Result]) -> None:
    dev, avg = runs["device"], runs["averaged"]
    assert dev.steady_state and avg.steady_state
    d, a = dev.channels[0], avg.channels[0]
    target = dev.scene.target_voltage_V
    deficit_pp = 100 * abs(a.final.charge_deficit(target) - d.final.charge_deficit(target))
    assert deficit_pp <= 1.0
    assert a.final.v_c_peak_V == pytest.approx(d.final.v_c_peak_V, rel=0.01)
    assert d.stroke_pp_m is not None and a.stroke_pp_m is not None
    assert a.stroke_pp_m == pytest.approx(d.stroke_pp_m, rel=0.02)
    # the discharge floor (Q2's table at the gate drive) within 0.5 % of the target
    assert a.final.v_c_min_V == pytest.approx(d.final.v_c_min_V, abs=0.005 * target)
    # the flyback's energy per cycle from the tables within 10 % (regulated scenes: a few %)
    assert a.energy_per_cycle_J == pytest.approx(d.energy_per_cycle_J, rel=0.10)


def test_averaged_takes_no_pwm_resolution(runs: dict[str, Result], short: Scene) -> None:
    # about 600 points a cycle (the step cap is 1/500 of the period) against the device
    # level's ~25 per PWM period (1,000 periods a charge window here)
    per_cycle = (
        runs["averaged"].attempts[-1].stats.accepted_points / runs["averaged"].cycles_simulated
    )
    assert per_cycle < 2000
    device = runs["device"].attempts[-1].stats.accepted_points / runs["device"].cycles_simulated
    assert device > 20 * per_cycle
    assert "averaged_channel1" in runs["averaged"].deck and "Vpwm" not in runs["averaged"].deck


def test_charge_and_energy_books_close(short: Scene) -> None:
    """Charge conservation at the output node over one periodic cycle: what the averaged
    source puts in equals what C1, Q2 and the DEA capacitance took (the source's own current
    is saved as ngspice's device vector); energy: the cell gives more than the flyback draws,
    the flyback more than its source delivers, and the source more than the DEA stores."""
    # preset reference (the averaged level's is a 2000th of the period: cheap): the output
    # rises from 0 V to 220 V as the window opens, and at accurate's samples the trapezoidal
    # integral differs from ngspice's own integration by about 1 % there
    sc = dataclasses.replace(short, fidelity="averaged", preset="reference")
    ch = sc.active_channels[0]
    deck = averaged.build_deck(sc, 1, initial_V=reduced.periodic_state(sc))
    deck = deck.replace(".save ", ".save @b.x1.bout[i] @b.x1.bq2[i] ", 1)
    data = engine.run_deck(deck, timeout_s=120).raw.data
    t = data["time"]
    i_src = data["i(@b.x1.bout[i])"]  # ngspice: from gnd through Bout into out
    i_q2 = data["i(@b.x1.bq2[i])"]
    tab = averaged.tables(sc, ch, tables.characterise(sc, ch))
    vout, vc = data["v(out1)"], data["v(vc1)"]
    c_dea = sc.load.capacitance_F
    q_in = integrate(t, i_src)
    assert q_in > 0
    q_taken = tab.c_out_F * (vout[-1] - vout[0]) + integrate(t, i_q2) + c_dea * (vc[-1] - vc[0])
    # within 0.5 %: the trapezoidal integral of ngspice's samples against its own integration
    assert q_taken == pytest.approx(q_in, rel=5e-3)
    # the charge ends at the hold level: over the window's last fifth the source is off and
    # V_C sits within the dither of the hold level
    window = sc.charge_window_s(ch)
    late = (t > 0.8 * window) & (t < window)
    assert np.max(i_src[late]) < 1e-3 * np.max(i_src)
    assert np.mean(vc[late]) == pytest.approx(tab.hold_level_V, abs=tab.dither_V + 0.05)
    e_cell = sc.cell.open_circuit_voltage_V * integrate(t, data["i(vcs)"])
    e_flyback = integrate(t, data["v(vbus)"] * data["i(v.x1.vip)"])
    e_source = integrate(t, vout * i_src)
    e_stored = 0.5 * c_dea * (float(vc.max()) ** 2 - vc[0] ** 2)
    assert e_cell > e_flyback > e_source > e_stored > 0
    # the tables' efficiency over the charge: 20-45 % of the rail's energy leaves the
    # flyback (the DEA's store plus what its 0.41 Mohm and Q2 take; the device models give
    # about 23 % rail -> DEA capacitance on paper-demo, reports/paper-demo/result.json)
    assert 0.15 < e_source / e_flyback < 0.6
    assert 0.1 < e_stored / e_flyback < e_source / e_flyback


def test_run_at_the_averaged_level_from_the_command_line(tmp_path: Path) -> None:
    from click.testing import CliRunner

    from drive.cli import main

    out = tmp_path / "report"
    result = CliRunner().invoke(
        main, ["run", "paper-demo", "--fidelity", "averaged", "--json", "--out", str(out)]
    )
    assert result.exit_code == 0, result.stderr
    data = json.loads(result.stdout)
    assert data["fidelity"] == "averaged" and data["steady_state"]
    ch = data["channels"][0]
    assert ch["stress"] == []  # no switching parts at this level, said on stderr
    assert "averaged level (no switching) reports none" in result.stderr
    # paper-demo's figures at the device models, from the committed reference report: V_C
    # peak within 0.5 V (the 1 V band's dither), the stroke within the level's 2 % budget
    reference = json.loads((REPORTS / "paper-demo" / "result.json").read_text())["channels"][0]
    assert ch["v_c_peak_V"] == pytest.approx(reference["v_c_peak_V"], abs=0.5)
    assert ch["stroke_pp_m"] == pytest.approx(reference["stroke_pp_m"], rel=0.02)
    files = {p.name for p in out.iterdir()}
    assert {"deck.cir", "summary.md", "overview.png", "stroke.png"} <= files
    assert "switching.png" not in files
    # the deck beside the report runs as it is in plain ngspice, elsewhere
    (tmp_path / "again").mkdir()
    shutil.copy(out / "deck.cir", tmp_path / "again" / "deck.cir")
    ran = subprocess.run(
        ["ngspice", "-b", "-r", "again.raw", "deck.cir"],
        cwd=tmp_path / "again",
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert ran.returncode == 0
    again = engine.read_raw(tmp_path / "again" / "again.raw")
    assert {"v(vc1)", "v(out1)", "i(v.x1.vip)"} <= set(again.names)
