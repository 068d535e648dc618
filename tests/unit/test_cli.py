"""drive-sim dea: the table, the JSON, the sweep files and the errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from drive.cli import main

KEYS = {
    "free_length_m",
    "stretch_y",
    "k_actuator_N_per_m",
    "k_tensioner_N_per_m",
    "natural_frequency_Hz",
    "displacement_m",
    "blocking_force_N",
    "cutoff_frequency_Hz",
}


def run(*args: str) -> tuple[int, str, str]:
    result = CliRunner().invoke(main, list(args))
    return result.exit_code, result.stdout, result.stderr


def test_table_shows_both_readings_and_the_paper() -> None:
    code, out, _ = run("dea")
    assert code == 0
    assert "as_printed" in out and "calibrated" in out and "paper" in out
    row = next(line for line in out.splitlines() if line.startswith("natural frequency"))
    assert row.split()[-2:] == ["86.00", "86.00"]
    row = next(line for line in out.splitlines() if line.startswith("static displacement"))
    assert row.split()[-2:] == ["82.00", "82.00"]


def test_json_keys_and_si_values() -> None:
    code, out, _ = run("dea", "--json")
    assert code == 0
    data = json.loads(out)
    for block in ("as_printed", "calibrated", "paper"):
        assert KEYS <= set(data[block])
    assert data["calibrated"]["displacement_m"] == pytest.approx(82e-6, rel=1e-6)
    assert data["calibrated"]["blocking_force_N"] == pytest.approx(15e-3, rel=1e-6)
    assert data["paper"]["cutoff_frequency_Hz"] == 230.0
    assert data["paper"]["free_length_m"] is None


def test_voltage_option_scales_force_as_u_squared() -> None:
    code, out, _ = run("dea", "--json", "--voltage", "110")
    assert code == 0
    data = json.loads(out)
    assert data["calibrated"]["blocking_force_N"] == pytest.approx(15e-3 / 4, rel=0.01)
    assert data["paper"]["blocking_force_N"] is None  # the paper measured at 220 V


@pytest.mark.parametrize(
    ("args", "field"),
    [
        (("--voltage", "-5"), "voltage"),
        (("--set", "prestretch_y=0.8"), "prestretch_y"),
        (("--set", "mass_kg=0"), "mass_kg"),
        (("--set", "masss_kg=1e-3"), "masss_kg"),
        (("--set", "mass_kg=1.2g"), "mass_kg"),
        (("--set", "mass_kg"), "--set"),
        (("--quality-factor", "0"), "quality_factor"),
    ],
)
def test_bad_input_exits_2_naming_the_field(args: tuple[str, ...], field: str) -> None:
    code, out, err = run("dea", *args)
    assert code == 2
    assert field in err and "input error" in err
    assert out == ""


def test_sweep_writes_plot_and_csv(tmp_path: Path) -> None:
    out = tmp_path / "dea"
    code, _, _ = run("dea", "--sweep-voltage", "--out", str(out))
    assert code == 0
    png = (out / "voltage-sweep.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    rows = (out / "voltage-sweep.csv").read_text().splitlines()
    assert rows[0].startswith("voltage_V,")
    last = rows[-1].split(",")
    assert float(last[0]) == 220.0
    header = rows[0].split(",")
    assert float(last[header.index("calibrated_displacement_m")]) == pytest.approx(82e-6, rel=1e-4)


def test_bad_input_with_sweep_leaves_existing_report_untouched(tmp_path: Path) -> None:
    out = tmp_path / "dea"
    out.mkdir()
    (out / "keep.txt").write_text("earlier report")
    code, _, _ = run("dea", "--sweep-voltage", "--out", str(out), "--set", "mass_kg=-1")
    assert code == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dea"]
    assert (out / "keep.txt").read_text() == "earlier report"


SCENE = """
name = "s"
actuation_frequency_Hz = 86.0
[[channels]]
id = 1
[channels.charge]
on_time_s = 0.8e-6
"""


@pytest.mark.parametrize(
    ("old", "new", "field"),
    [
        ("on_time_s = 0.8e-6", "on_tme_s = 0.8e-6", "channels[0].charge.key"),
        (
            "on_time_s = 0.8e-6",
            "on_time_s = 0.8e-6\n[load]\ncapacitance_F = -1.69e-9",
            "load.capacitance_F",
        ),
        ("on_time_s = 0.8e-6", "on_time_s = 5e-6", "channels[0].charge.on_time_s"),
    ],
)
def test_run_refuses_bad_scenes_with_exit_2(tmp_path: Path, old: str, new: str, field: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(SCENE.replace(old, new))
    out = tmp_path / "report"
    result = CliRunner(env={"PATH": str(tmp_path)}).invoke(
        main, ["run", str(path), "--out", str(out)]
    )
    assert result.exit_code == 2
    assert field in result.stderr
    assert not out.exists()


def test_dea_parameters_without_a_stiffness_exit_1_with_a_reason() -> None:
    code, out, err = run("dea", "--set", "tensioner_modulus_Pa=1")
    assert code == 1
    assert "cannot hold the prestretch" in err and "Traceback" not in err
    assert out == ""


def test_no_report_does_not_look_at_the_report_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``--no-report`` writes nothing, so a ``reports/`` that leads elsewhere (which a
    report would refuse) is no reason to fail."""
    monkeypatch.chdir(tmp_path)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (tmp_path / "reports").symlink_to(elsewhere)
    result = CliRunner().invoke(main, ["run", "--fidelity", "reduced", "--no-report"])
    assert result.exit_code == 0, result.output
    assert "effective stroke" in result.output
    assert list(elsewhere.iterdir()) == []
    refused = CliRunner().invoke(main, ["run", "--fidelity", "reduced"])
    assert refused.exit_code == 2 and "reports" in refused.output
