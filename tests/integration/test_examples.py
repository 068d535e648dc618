"""Every script of examples/ runs as a user would run it, and prints what it claims."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.ngspice  # two_levels.py runs the averaged level in ngspice

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def run(name: str, *args: str) -> str:
    done = subprocess.run(
        [sys.executable, str(EXAMPLES / name), *args],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    return done.stdout


def numbers(pattern: str, text: str) -> list[float]:
    return [float(x) for x in re.findall(pattern, text)]


def test_every_example_has_a_test() -> None:
    tested = {"first_run.py", "two_levels.py", "dea_alone.py"}
    assert {p.name for p in EXAMPLES.glob("*.py")} == tested


def test_dea_alone_strokes_grow_as_the_square_of_the_amplitude() -> None:
    """Maxwell pressure goes as U²; at these strains the elastomer is near linear, so the
    stroke does too (within 3 %)."""
    out = run("dea_alone.py")
    amplitudes = numbers(r"(\d+) V square wave", out)
    strokes = numbers(r"stroke\s+([\d.]+) um", out)
    assert len(strokes) == 4
    for u, s in zip(amplitudes, strokes, strict=True):
        assert s / strokes[0] == pytest.approx((u / amplitudes[0]) ** 2, rel=0.03)


def test_first_run_reaches_the_target_and_writes_its_report(tmp_path: Path) -> None:
    out = run("first_run.py", str(tmp_path / "report"))
    (peak,) = numbers(r"V_C peak ([\d.]+) V", out)
    (ratio,) = numbers(r"stroke ratio ([\d.]+)", out)
    assert 215.0 < peak <= 220.5  # regulated to the 220 V target, within its hysteresis
    assert 0.0 < ratio <= 1.01
    assert (tmp_path / "report" / "summary.md").read_text().startswith("#")


def test_two_levels_agree_within_the_benchs_tolerances() -> None:
    out = run("two_levels.py")
    peaks = numbers(r"V_C peak\s+([\d.]+) V", out)
    strokes = numbers(r"stroke\s+([\d.]+) um", out)
    assert len(peaks) == 2 and len(strokes) == 2
    assert abs(peaks[0] - peaks[1]) / 220.0 < 0.005
    assert strokes[0] == pytest.approx(strokes[1], rel=0.02)
