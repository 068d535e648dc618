"""drive-sim run end to end on a short scene, and its failure modes."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest
from click.testing import CliRunner

from drive.cli import main
from drive.engine import ngspice as engine

pytestmark = pytest.mark.ngspice

SHORT_TOML = """
name = "short"
description = "400 Hz, 0.5 nF, two cycles"
actuation_frequency_Hz = 400.0
[[channels]]
id = 1
[channels.charge]
on_time_s = 0.8e-6
sense_delay_s = 2.5e-6
[load]
capacitance_F = 0.5e-9
[duration]
mode = "steady_state"
cycles = 2
max_cycles = 2
"""

CHANNEL_KEYS = {
    "v_c_peak_V",
    "charge_deficit",
    "discharge_residual",
    "t95_s",
    "energy_per_cycle_J",
    "efficiency",
    "stroke_pp_m",
    "stroke_ratio",
    "stress",
    "answer",
    "verdict",
    "limited_by",
    "conditions",
}


@pytest.fixture(scope="module")
def short_report(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, Path]:
    folder = tmp_path_factory.mktemp("run")
    scene_file = folder / "short.toml"
    scene_file.write_text(SHORT_TOML)
    out = folder / "report"
    result = CliRunner().invoke(main, ["run", str(scene_file), "--json", "--out", str(out)])
    assert result.exit_code == 0, result.stderr
    return json.loads(result.stdout), out


def test_json_has_the_documented_keys(short_report) -> None:  # type: ignore[no-untyped-def]
    data, _ = short_report
    assert {"wall_s", "cycles_simulated", "steady_state"} <= set(data)
    assert data["cycles_simulated"] == 2
    channel = data["channels"][0]
    assert CHANNEL_KEYS <= set(channel)
    for item in channel["stress"]:
        assert {"name", "value", "limit", "pass", "kind", "margin", "meaning"} <= set(item)
        if item["kind"] == "test condition":
            assert item["pass"] is None and item["margin"] is None
        else:
            margin = (item["limit"] - item["value"]) / item["limit"]
            assert item["margin"] == pytest.approx(margin) and item["pass"] == (margin >= 0)
    assert channel["charge_deficit"] == pytest.approx(1 - channel["v_c_peak_V"] / 220.0)
    assert 0 < channel["stroke_ratio"] < 1.5
    # the verdict is true to the figures: ratings named exactly when one is past its limit
    over = [s for s in channel["stress"] if s["pass"] is False]
    assert ("ratings" in channel["limited_by"]) == bool(over)
    assert ("discharge" in channel["limited_by"]) == (channel["discharge_residual"] > 0.05)
    assert channel["verdict"].startswith(
        {"yes": "Yes:", "yes, out of rating": "Yes, but", "partly": "Partly:", "no": "No:"}[
            channel["answer"]
        ]
    )


def test_report_folder_and_deck_run_in_plain_ngspice(short_report, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    _, out = short_report
    names = {p.name for p in out.iterdir()}
    assert {
        "summary.md",
        "result.json",
        "deck.cir",
        "overview.png",
        "switching.png",
        "stroke.png",
        "waveforms.npz",
    } <= names
    deck = (out / "deck.cir").read_text()
    shutil.copy(out / "deck.cir", tmp_path / "deck.cir")
    proc = subprocess.run(
        ["ngspice", "-b", "-r", "again.raw", "deck.cir"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert proc.returncode == 0
    again = engine.read_raw(tmp_path / "again.raw")
    assert "v(vc1)" in again.names and ".include" not in deck
    summary = (out / "summary.md").read_text()
    assert "charge deficit" in summary and "V_C peak" in summary


def test_missing_ngspice_is_a_clear_error_and_writes_nothing(tmp_path: Path) -> None:
    out = tmp_path / "report"
    env = {"PATH": str(tmp_path)}  # no ngspice here
    result = CliRunner(env=env).invoke(main, ["run", "--out", str(out)])
    assert result.exit_code == 1
    assert "ngspice is not installed" in result.stderr and "apt-get install" in result.stderr
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_bad_scene_is_refused_before_ngspice_starts(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(SHORT_TOML.replace("on_time_s = 0.8e-6", "on_time_s = 8e-6"))
    env = {"PATH": str(tmp_path)}  # ngspice absent: a refusal must come first
    result = CliRunner(env=env).invoke(main, ["run", str(bad), "--out", str(tmp_path / "r")])
    assert result.exit_code == 2
    assert "channels[0].charge.on_time_s" in result.stderr
    assert not (tmp_path / "r").exists()


def test_ngspice_failure_is_a_typed_error() -> None:
    deck = "* singular\nV1 a 0 DC 1\nV2 a 0 DC 2\n.tran 1u 10u\n.end\n"
    with pytest.raises(engine.NgspiceError) as info:
        engine.run_deck(deck, timeout_s=60)
    assert "ngspice" in str(info.value)


def _children() -> set[int]:
    """Processes whose parent is this test process (pgrep leaves itself out)."""
    proc = subprocess.run(
        ["pgrep", "-P", str(os.getpid())], capture_output=True, text=True, check=False
    )
    return {int(p) for p in proc.stdout.split()}


def test_timeout_ends_ngspice_cleanly() -> None:
    before = _children()
    deck = "* long\nV1 a 0 SIN(0 1 1meg)\nR1 a 0 1k\n.tran 1n 10 0 1n\n.end\n"
    with pytest.raises(engine.NgspiceTimeout, match="time budget"):
        engine.run_deck(deck, timeout_s=1.0)
    assert _children() <= before  # the killed ngspice left no process behind
