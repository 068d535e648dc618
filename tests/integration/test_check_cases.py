"""drive-sim check on the project's golden cases with real ngspice: a case passes under
solver perturbations it was not derived from (held out: another step, another tolerance,
another start), and fails when a part really changes (T1's Lp −10 %, C1 doubled), its lines
naming the signal, the error and the tolerance."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import pytest
from click.testing import CliRunner

from drive.cli import main
from drive.golden import case as golden
from drive.golden import gold as gold_files
from drive.golden import sample as golden_sample
from drive.scene import paths as scenepath

pytestmark = pytest.mark.ngspice

LP_H = 7.03e-6
"""T1's primary inductance in spice/atb322515.lib [H]."""

HELD_OUT = [
    ("stress-huge-dea-1khz", golden.Perturbation("reltol x0.9", reltol_scale=0.9)),
    ("stress-huge-dea-1khz", golden.Perturbation("reltol x1.1", reltol_scale=1.1)),
    ("paper-demo", golden.Perturbation("step cap 1 us", max_step_s=1e-6)),
    ("paper-demo", golden.Perturbation("reltol x0.9", reltol_scale=0.9)),
    ("paper-demo", golden.Perturbation("start +2 mV", nudge_V=2e-3)),
]
"""Perturbations that none of the cases' tolerances were derived from (their .check.toml
files list the ones that were). three-channel's held-out RELTOL x0.9 is not run here: with
its channels charging from 0 V each cycle the run takes about 90 s (``drive-sim check`` in
``make test`` runs the case itself)."""


def _case(name: str) -> golden.GoldenCase:
    (case,) = golden.find_cases([name])
    return case


@pytest.mark.parametrize(("name", "perturbation"), HELD_OUT, ids=lambda v: getattr(v, "name", v))
def test_a_case_passes_under_a_held_out_solver_perturbation(
    name: str, perturbation: golden.Perturbation
) -> None:
    case = _case(name)
    gold = gold_files.read_gold(case)
    assert gold is not None
    assert all(p.name != perturbation.name for p in case.perturbations)
    sample = golden_sample.run_case(case, perturbation)
    outcomes = gold_files.compare(case, gold, sample)
    assert len(outcomes) == len(case.items())
    failed = [o.line() for o in outcomes if not o.passed]
    assert not failed, "\n".join(failed)
    # and it moved something: the perturbation is not a no-op
    assert max(o.error / o.tolerance for o in outcomes if o.tolerance > 0) > 0.01


def _fail_lines(case: golden.GoldenCase, changes: dict[str, float]) -> dict[str, str]:
    gold = gold_files.read_gold(case)
    assert gold is not None
    scene = scenepath.with_changes(golden_sample.case_scene(case), changes)
    outcomes = gold_files.compare(case, gold, golden_sample.run_case(case, scene=scene))
    return {f"{o.kind} {o.item}": o.line() for o in outcomes if not o.passed}


LINE = re.compile(
    r"^FAIL (?P<case>\S+): (?P<kind>rms|envelope|point|metric) (?P<item>.+?): "
    r"(normalised rms error (?P<e>[\d.e+-]+) \(tolerance 1\)"
    r"|error (?P<err>[\d.e+-]+(?: \S+)?) \(tolerance (?P<tol>[\d.e+-]+(?: \S+)?)\))"
)


def test_the_stress_corner_fails_with_lp_ten_percent_lower() -> None:
    case = _case("stress-huge-dea-1khz")
    failed = _fail_lines(case, {"parts.t1_lp_H": 0.9 * LP_H})
    # a weaker transformer charges the 20 nF DEA slower: V_C, its peak and the energy move
    for key in (
        "rms v(vc1)",
        "envelope v(vc1)",
        "metric ch1.v_c_peak_V",
        "metric ch1.energy_per_cycle_J",
    ):
        assert key in failed, sorted(failed)
    line = failed["rms v(vc1)"]
    match = LINE.match(line)
    assert match and match["item"] == "v(vc1)", line
    # V_C about 0.8 V lower against a 0.23 V rms tolerance (RELTOL x0.8-x1.2 move it 0.3-0.6 %)
    assert float(match["e"]) > 2
    peak = LINE.match(failed["metric ch1.v_c_peak_V"])
    assert peak and peak["err"].endswith("V") and peak["tol"].endswith("V")


@pytest.mark.slow  # a new set of reduced-model tables for the warm start (~35 s, cached)
def test_paper_demo_fails_with_a_high_threshold_q2() -> None:
    """A BSS127S-7 at 4.2 V, inside its 3.0-4.5 V datasheet range, above the cell's 3.7 V on
    its gate: the discharge stalls, so V_C's waveform, the residual and the stroke move."""
    case = _case("paper-demo")
    failed = _fail_lines(case, {"parts.q2_vto_V": 4.24})
    for key in (
        "rms v(vc1)",
        "envelope v(vc1)",
        "point V_C at the discharge's end",
        "metric ch1.discharge_residual",
        "metric ch1.stroke_pp_m",
    ):
        assert key in failed, sorted(failed)
    for line in failed.values():
        match = LINE.match(line)
        assert match and match["case"] == "paper-demo", line
    stroke = LINE.match(failed["metric ch1.stroke_pp_m"])
    assert stroke and stroke["err"].endswith("um") and stroke["tol"].endswith("um")


def test_the_command_on_a_users_folder_exits_1_and_writes_the_plots(tmp_path: Path) -> None:
    """A user's copy of the corner's case with T1's Lp 10 % lower in its [changes]: drive-sim
    check on the folder fails, names the signal, and writes the overlay and difference plots."""
    case = _case("stress-huge-dea-1khz")
    folder = tmp_path / "cases"
    folder.mkdir()
    text = case.path.read_text()
    (folder / case.path.name).write_text(text + f'\n[changes]\n"parts.t1_lp_H" = {0.9 * LP_H!r}\n')
    for path in (case.gold_json, case.gold_npz):
        shutil.copy(path, folder / path.name)
    out = tmp_path / "check"
    junit = tmp_path / "junit.xml"
    result = CliRunner().invoke(
        main, ["check", str(folder), "--out", str(out), "--junit", str(junit)]
    )
    assert result.exit_code == 1, result.stdout + result.stderr
    assert (
        "note stress-huge-dea-1khz: the scene differs from the gold's: parts.t1_lp_H"
        in result.stdout
    )
    assert re.search(
        r"^FAIL stress-huge-dea-1khz: rms v\(vc1\): normalised rms error",
        result.stdout,
        re.MULTILINE,
    )
    for name in ("overlay.png", "difference.png", "new.npz"):
        assert (out / case.name / name).stat().st_size > 1000
    assert "<failure" in junit.read_text()
