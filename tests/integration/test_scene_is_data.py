"""A scene's text cannot make the real ngspice run a command (issue: scene files are data).

The payloads here do create a file when ngspice reads them as they are (the first test
shows it, so the others could fail); through drive-sim they never do: not when the scene
runs at every level, not when its saved ``deck.cir`` is replayed in plain ``ngspice -b``,
and the engine refuses a hand-made deck that carries one.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from drive import deckguard
from drive.engine import ngspice as engine

pytestmark = pytest.mark.ngspice

PAYLOAD = "x\n.control\nshell touch PWNED_CONTROL\n.endc\n*# shell touch PWNED_STAR\nend"

SCENE = """
description = {payload}
actuation_frequency_Hz = 400.0
preset = "fast"
[[channels]]
id = 1
[channels.charge]
on_time_s = 0.8e-6
sense_delay_s = 2.5e-6
[load]
capacitance_F = 0.5e-9
[duration]
mode = "fixed"
cycles = 1
warm_start = false
[outputs]
stress = false
plots = false
"""


def _pwned(folder: Path) -> list[Path]:
    return [p for p in folder.rglob("*") if p.name.lower().startswith("pwned")]


def test_the_payload_is_real_when_ngspice_reads_it_raw(tmp_path: Path) -> None:
    deck = "raw\n*# shell touch PWNED_STAR\n.control\nshell touch PWNED_CONTROL\n.endc\n"
    deck += "R1 1 0 1k\nV1 1 0 1\n.op\n.end\n"
    (tmp_path / "raw.cir").write_text(deck)
    subprocess.run(
        ["ngspice", "-n", "-b", "raw.cir"],
        cwd=tmp_path,
        capture_output=True,
        timeout=60,
        check=False,
    )
    # ngspice lower-cases the commands of a *# line; the .control block keeps the case
    assert {p.name.lower() for p in _pwned(tmp_path)} == {"pwned_star", "pwned_control"}
    with pytest.raises(deckguard.UnsafeDeck):
        engine.run_deck(deck, timeout_s=60)


@pytest.mark.parametrize("fidelity", ["device", "switch", "averaged", "reduced"])
def test_a_hostile_description_runs_as_a_comment_at_every_level(
    tmp_path: Path, fidelity: str
) -> None:
    import json

    (tmp_path / "evil\n.control.toml").write_text(SCENE.format(payload=json.dumps(PAYLOAD)))
    run = subprocess.run(
        [sys.executable, "-m", "drive.cli", "run", "evil\n.control.toml", "--fidelity", fidelity],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert run.returncode == 0, run.stderr
    assert "Traceback" not in run.stderr
    assert _pwned(tmp_path) == []
    report = tmp_path / "reports" / "evil-.control"
    saved = "model.txt" if fidelity == "reduced" else "deck.cir"
    deckguard.check_deck((report / saved).read_text())
    if fidelity != "reduced":  # the saved deck replays in plain ngspice, still harmless
        work = tmp_path / "replay"
        work.mkdir()
        shutil.copy(report / "deck.cir", work / "deck.cir")
        subprocess.run(
            ["ngspice", "-n", "-b", "-r", "out.raw", "deck.cir"],
            cwd=work,
            capture_output=True,
            timeout=600,
            check=False,
        )
        assert (work / "out.raw").stat().st_size > 0
    assert _pwned(tmp_path) == []
