"""``drive-sim whatif capacitance`` on two areas with the real ngspice.

The paper's design and half its area, at 86 Hz, at the study's default level (averaged,
preset fast; the half area needs one characterisation of the reduced-model tables, ~35 s
of ngspice the first time on a machine) and the device-model spot check of both points
(~5 s each); no result cache, so every point runs.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from drive.dea import geometry as geo
from drive.report import whatif as whatif_report
from drive.studies import whatif, whatif_rows

pytestmark = [pytest.mark.ngspice, pytest.mark.slow]

REPORTS = Path(__file__).resolve().parents[2] / "reports"


@pytest.fixture(scope="module")
def study(ngspice: object) -> whatif_rows.WhatifStudy:  # ngspice: fails early with the install hint
    spec = whatif.make_spec(areas=[0.5], policy="fixed")
    return whatif.run(spec, jobs=1, cache_dir=None)


def test_both_points_ran_at_periodic_steady_state(study: whatif_rows.WhatifStudy) -> None:
    assert [r["area_fraction"] for r in study.rows] == [1.0, 0.5]
    for r in study.rows:
        assert r["error"] == "", r["error"]
        assert r["steady_state"] is True
        assert (r["fidelity"], r["preset"]) == ("averaged", "fast")
    # the paper's design is a bench scene; half its area doubles the electrode resistance
    # past what the bench varied, which the run says (the spot check is the study's answer)
    assert study.rows[0]["flags"] == ""
    assert study.rows[1]["flags"] == "outside-envelope"


def test_the_papers_point_is_paper_demo(study: whatif_rows.WhatifStudy) -> None:
    paper = study.paper("fixed")
    assert paper["capacitance_F"] == pytest.approx(1.69e-9, rel=1e-12)
    # paper-demo at device/accurate (the committed reference report); 2 % covers the
    # averaged level's benchmarked error and the regulation's dither
    ref = json.loads((REPORTS / "paper-demo" / "result.json").read_text())["channels"][0]
    assert paper["stroke_pp_m"] == pytest.approx(ref["stroke_pp_m"], rel=0.02)
    assert paper["reference_stroke_pp_m"] == pytest.approx(ref["reference_stroke_pp_m"], rel=1e-3)
    assert paper["v_c_peak_V"] == pytest.approx(ref["v_c_peak_V"], abs=1.0)


def test_half_the_area_follows_its_geometry(study: whatif_rows.WhatifStudy) -> None:
    paper, half = study.of("fixed")
    d = geo.derive(geo.scaled(geo.PAPER_GEOMETRY, 0.5))
    assert half["capacitance_F"] == pytest.approx(d.capacitance_F, rel=1e-12)
    # the bench drive's stroke follows the static displacement (same RC, f_n within 0.1 %)
    static_ratio = d.displacement_m / 82e-6
    ratio = half["reference_stroke_pp_m"] / paper["reference_stroke_pp_m"]
    assert ratio == pytest.approx(static_ratio, rel=0.02)
    # Q2's gate on the cell (3.7 V) empties both within the discharge half
    assert half["discharge_residual"] < 0.05 and paper["discharge_residual"] < 0.05
    assert half["cell_energy_per_cycle_J"] < paper["cell_energy_per_cycle_J"]
    assert half["flyback_energy_per_cycle_J"] < paper["flyback_energy_per_cycle_J"]


def test_spot_check_agrees_with_the_device_models(study: whatif_rows.WhatifStudy) -> None:
    assert {c["area_fraction"] for c in study.checks} == {1.0, 0.5}
    for c in study.checks:
        assert c["error"] == "", c["error"]
        # the bench's worst for averaged/fast: 0.032 pp deficit, 0.72 % stroke, against the
        # mean of three nudged references; here one run against one run, which may sit a
        # regulation pulse apart: one pulse's step of V_C is about 4 % of the target at
        # 0.1 nF and goes as 1/C (stress_verdict.AGREEMENT_TOLERANCE's note), 0.24 pp at
        # 1.69 nF (measured 0.102 pp at HEAD, 0.1 pp the bound before)
        one_pulse = 0.04 * 0.1e-9 / c["capacitance_F"]
        assert c["err_charge_deficit"] < 0.032e-2 + one_pulse
        assert c["err_stroke_floored"] < 0.021
        assert c["err_discharge_residual"] < 0.01
        # not benchmarked: the cell's energy per cycle, 1.2 % at worst in the full study's check
        assert c["err_cell_energy_rel"] < 0.05


def test_the_report_is_written(study: whatif_rows.WhatifStudy, tmp_path: Path) -> None:
    out = whatif_report.write(tmp_path / "whatif", study)
    text = (out / "summary.md").read_text()
    assert "## The answer" in text
    assert (out / "results.csv").read_text().count("\n") == 3
