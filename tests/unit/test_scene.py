"""Scene files: validated at load, every error naming its field."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import pytest

from drive.errors import InputError
from drive.scene import model as scene


def base() -> dict:
    return {
        "name": "t",
        "actuation_frequency_Hz": 86.0,
        "channels": [{"id": 1, "charge": {"pwm_frequency_Hz": 250e3, "on_time_s": 0.8e-6}}],
    }


def refused(data: dict) -> InputError:
    with pytest.raises(InputError) as info:
        scene.from_dict(data)
    return info.value


def test_builtin_scenes_load() -> None:
    names = scene.builtin_names()
    assert {"paper-demo", "three-channel"} <= set(names)
    demo = scene.resolve(None)
    assert demo.name == "paper-demo"
    assert [c.id for c in demo.active_channels] == [1]
    assert demo.actuation_frequency_Hz == 86.0 and demo.target_voltage_V == 220.0
    three = scene.resolve("three-channel")
    assert [c.phase_deg for c in three.active_channels] == [0.0, 120.0, 240.0]


def test_default_windows_split_the_period() -> None:
    s = scene.from_dict(base())
    ch = s.channels[0]
    assert s.charge_window_s(ch) == pytest.approx(s.period_s / 2)
    assert s.discharge_on_time_s(ch) == pytest.approx(s.period_s / 2 - 2 * scene.DEAD_TIME_S)


def test_paper_demo_on_time_stays_below_t1_knee_at_full_cell() -> None:
    from drive.parts import ATB322515, T1_KNEE

    demo = scene.resolve(None)
    on = demo.channels[0].charge.on_time_s
    assert ATB322515.current_after(4.2 * on) < T1_KNEE.limit


def test_unknown_key_suggests_the_closest() -> None:
    data = base()
    data["channels"][0]["charge"]["on_tme_s"] = 1e-6
    err = refused(data)
    assert err.field == "channels[0].charge.key"
    assert "did you mean 'on_time_s'" in str(err)


def test_unknown_top_level_key() -> None:
    data = base()
    data["actuation_frequency"] = 86
    assert "did you mean 'actuation_frequency_Hz'" in str(refused(data))


def test_negative_capacitance_is_refused() -> None:
    data = base()
    data["load"] = {"capacitance_F": -1.69e-9}
    err = refused(data)
    assert err.field == "load.capacitance_F" and "(0, 1e-06]" in str(err)


def test_on_time_longer_than_period_is_refused() -> None:
    data = base()
    data["channels"][0]["charge"]["on_time_s"] = 5e-6
    err = refused(data)
    assert err.field == "channels[0].charge.on_time_s"
    assert "shorter than the PWM period" in str(err)


@pytest.mark.parametrize(
    ("path", "value", "field"),
    [
        (("actuation_frequency_Hz",), "86 Hz", "actuation_frequency_Hz"),
        (("actuation_frequency_Hz",), math.nan, "actuation_frequency_Hz"),
        (("target_voltage_V",), 0.0, "target_voltage_V"),
        (("cell", "open_circuit_voltage_V"), 5.0, "cell.open_circuit_voltage_V"),
        (("mcu", "supply"), "battery", "mcu.supply"),
        (("duration", "cycles"), 2.5, "duration.cycles"),
        (("outputs", "plots"), "yes", "outputs.plots"),
    ],
)
def test_bad_values_name_their_field(path: tuple[str, ...], value: object, field: str) -> None:
    data = base()
    node = data
    for key in path[:-1]:
        node = node.setdefault(key, {})
    node[path[-1]] = value
    assert refused(data).field == field


def test_windows_longer_than_the_period_are_refused() -> None:
    data = base()
    data["channels"][0]["discharge"] = {"on_time_s": 8e-3}
    err = refused(data)
    assert err.field == "channels[0].discharge.on_time_s"


def test_burst_needs_pulses_that_fit() -> None:
    data = base()
    data["channels"][0]["charge"]["mode"] = "burst"
    assert refused(data).field == "channels[0].charge.burst_pulses"
    data["channels"][0]["charge"]["burst_pulses"] = 10**6
    assert "pulses fit" in str(refused(data))
    data["channels"][0]["charge"]["burst_pulses"] = 100
    assert scene.from_dict(data).channels[0].charge.burst_pulses == 100


def test_duplicate_or_missing_active_channels() -> None:
    data = base()
    data["channels"].append({"id": 1})
    assert refused(data).field == "channels[].id"
    data = base()
    data["channels"][0]["active"] = False
    assert refused(data).field == "channels"


def test_scene_file_errors(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("actuation_frequency_Hz = = 3\n")
    with pytest.raises(InputError, match="valid TOML"):
        scene.load(bad)
    with pytest.raises(InputError, match="no such file"):
        scene.load(tmp_path / "missing.toml")
    with pytest.raises(InputError, match="did you mean 'paper-demo'"):
        scene.resolve("paper-dem")


def test_shipped_scene_files_parse_as_plain_toml() -> None:
    folder = Path(scene.__file__).parents[1] / "scenes"
    for path in folder.glob("*.toml"):
        assert isinstance(tomllib.loads(path.read_text()), dict)


def test_explicit_q2_on_time_must_leave_the_dead_times() -> None:
    data = base()
    period = 1 / 86.0
    data["channels"][0]["discharge"] = {"on_time_s": period / 2}
    err = refused(data)
    assert err.field == "channels[0].discharge.on_time_s" and "dead times" in str(err)
    data["channels"][0]["discharge"] = {"on_time_s": period / 2 - 2 * scene.DEAD_TIME_S}
    assert scene.from_dict(data).channels[0].discharge.on_time_s is not None


def test_full_period_window_is_blamed_on_the_window() -> None:
    data = base()
    data["channels"][0]["charge"]["window_s"] = 1 / 86.0
    err = refused(data)
    assert err.field == "channels[0].charge.window_s" and "at most" in str(err)
