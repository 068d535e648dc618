"""Fuzzing of scene files (issue 5), with hypothesis.

Random *invalid* scenes (a wrong type, an unknown key, NaN or infinity, a unit written into
the value or the key, a value outside its range) each give exactly one InputError that
names the field, and the CLI exits 2 with it. Random *valid* scenes drawn inside the
envelope a user may ask for (the stress grid's) either validate and build a deck, or are
refused with an InputError: nothing else escapes. The real ngspice runs of such scenes are
the stress grid's (``drive-sim stress``); here no simulator runs.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import tempfile
import tomllib
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from toml_writer import toml_text as _toml

from drive.circuit import deck as circuit
from drive.cli import main
from drive.errors import InputError
from drive.levels import ladder
from drive.scene import model as scene

BUILTIN = Path(scene.__file__).parents[1] / "scenes" / "paper-demo.toml"
BASE: dict[str, Any] = tomllib.loads(BUILTIN.read_text())

FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _walk(data: Any, path: tuple[Any, ...] = ()) -> list[tuple[tuple[Any, ...], Any]]:
    """Every node of a parsed scene (tables, arrays and scalars) with its path (keys and
    list indices), parents before children."""
    out = [(path, data)]
    items = (
        data.items()
        if isinstance(data, dict)
        else enumerate(data)
        if isinstance(data, list)
        else ()
    )
    for k, v in items:
        out += _walk(v, (*path, k))
    return out


def _leaves(data: Any) -> list[tuple[tuple[Any, ...], Any]]:
    """Every scalar of a parsed scene with its path."""
    return [(p, v) for p, v in _walk(data) if not isinstance(v, dict | list)]


def _tables(data: Any) -> list[tuple[Any, ...]]:
    """The path of every table of a parsed scene."""
    return [p for p, v in _walk(data) if isinstance(v, dict)]


def _dotted(path: tuple[Any, ...]) -> str:
    """The field path as InputError names it: ``channels[0].charge.on_time_s``."""
    text = ""
    for part in path:
        text += f"[{part}]" if isinstance(part, int) else (f".{part}" if text else part)
    return text


def _set(data: dict[str, Any], path: tuple[Any, ...], value: Any) -> dict[str, Any]:
    out = copy.deepcopy(data)
    node: Any = out
    for part in path[:-1]:
        node = node[part]
    node[path[-1]] = value
    return out


NUMERIC = [
    (p, v) for p, v in _leaves(BASE) if isinstance(v, float | int) and not isinstance(v, bool)
]
ALL = _leaves(BASE)
TABLES = _tables(BASE)


def _one_error(data: dict[str, Any]) -> InputError:
    with pytest.raises(InputError) as info:
        scene.from_dict(data)
    return info.value


@FUZZ
@given(st.sampled_from(ALL), st.sampled_from(["text", [1, 2], {"a": 1}]))
def test_a_wrong_type_names_its_field(leaf: tuple[tuple[Any, ...], Any], bad: Any) -> None:
    path, value = leaf
    if isinstance(value, str) and isinstance(bad, str):
        bad = 3.5  # a number where a string (name, mode, supply) belongs
    err = _one_error(_set(BASE, path, bad))
    assert err.field == _dotted(path)
    assert str(err).startswith(_dotted(path))


@FUZZ
@given(st.sampled_from(NUMERIC), st.sampled_from([math.nan, math.inf, -math.inf]))
def test_nan_and_infinity_name_their_field(leaf: tuple[tuple[Any, ...], Any], bad: float) -> None:
    path, _ = leaf
    err = _one_error(_set(BASE, path, bad))
    assert err.field == _dotted(path)


@FUZZ
@given(st.sampled_from(NUMERIC), st.sampled_from(["k", "kHz", " V", "u", "meg"]))
def test_a_unit_in_the_value_is_refused_and_says_si(
    leaf: tuple[tuple[Any, ...], Any], unit: str
) -> None:
    path, value = leaf
    err = _one_error(_set(BASE, path, f"{value}{unit}"))
    assert err.field == _dotted(path)
    assert "without a unit suffix" in err.allowed or "whole number" in err.allowed


@FUZZ
@given(st.sampled_from(TABLES), st.text(alphabet="abcdefghijklmnopqrstuvwxyz_", min_size=1))
def test_an_unknown_key_is_named_with_its_table(table: tuple[Any, ...], key: str) -> None:
    node: Any = BASE
    for part in table:
        node = node[part]
    if key in node or key in _known_keys(table):
        return
    err = _one_error(_set(BASE, (*table, key), 1.0))
    where = _dotted(table)
    assert err.field == (f"{where}.key" if where else "key")
    assert err.value == key and "unknown name" in err.allowed


def _known_keys(table: tuple[Any, ...]) -> set[str]:
    from dataclasses import fields

    cls: Any = scene.Scene
    for part in table:
        if isinstance(part, int):
            continue
        hint = {f.name: f for f in fields(cls)}[part].type
        cls = {
            "channels": scene.Channel,
            "charge": scene.Charge,
            "discharge": scene.Discharge,
            "cell": scene.Cell,
            "mcu": scene.Mcu,
            "load": scene.Load,
            "parts": scene.Parts,
            "duration": scene.Duration,
            "outputs": scene.Outputs,
            "tolerance": scene.Tolerance,
        }.get(part, hint)
    return {f.name for f in fields(cls)}


def test_a_unit_in_the_key_suggests_the_si_key() -> None:
    data = copy.deepcopy(BASE)
    charge = data["channels"][0]["charge"]
    charge["pwm_frequency_kHz"] = charge.pop("pwm_frequency_Hz") / 1e3
    err = _one_error(data)
    assert err.field == "channels[0].charge.key"
    assert "did you mean 'pwm_frequency_Hz'" in err.allowed


def test_a_missing_required_key_is_named() -> None:
    data = _set(BASE, ("channels", 0, "charge", "mode"), "burst")
    err = _one_error(data)
    assert err.field == "channels[0].charge.burst_pulses" and "required" in err.allowed


@FUZZ
@given(st.sampled_from(NUMERIC), st.sampled_from([-1e30, 1e30]))
def test_a_value_far_outside_its_range_names_its_field_and_range(
    leaf: tuple[tuple[Any, ...], Any], bad: float
) -> None:
    path, value = leaf
    if isinstance(value, int):
        bad = int(bad)
    data = _set(BASE, path, bad)
    with pytest.raises(InputError) as info:
        scene.from_dict(data)
    # the field itself, or (for a value only the timing check can judge) a field it sets
    assert info.value.field.startswith(_dotted(path).split(".")[0].split("[")[0])
    assert "must" in info.value.allowed or "at" in info.value.allowed


@settings(max_examples=25, deadline=None)
@given(st.sampled_from(NUMERIC), st.sampled_from(["text", math.nan, -1e30, "3k"]))
def test_the_cli_exits_2_naming_the_field_and_writes_nothing(
    leaf: tuple[tuple[Any, ...], Any], bad: Any
) -> None:
    path, _ = leaf
    data = _set(BASE, path, bad)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        (folder / "bad.toml").write_text(_toml(data))
        report = folder / "report"
        result = CliRunner().invoke(main, ["run", str(folder / "bad.toml"), "--out", str(report)])
        assert result.exit_code == 2, result.output
        assert "drive-sim: input error:" in result.output
        assert _dotted(path).split("[")[0].split(".")[0] in result.output
        assert not report.exists()
        assert sorted(p.name for p in folder.iterdir()) == ["bad.toml"]
        lines = [ln for ln in result.output.splitlines() if "error" in ln]
        assert len(lines) == 1


def test_the_toml_writer_round_trips_the_builtin_scene() -> None:
    assert tomllib.loads(_toml(BASE)) == BASE


# Valid scenes inside the envelope --------------------------------------------------
def _log_uniform(low: float, high: float) -> st.SearchStrategy[float]:
    return st.floats(math.log10(low), math.log10(high)).map(lambda x: 10.0**x)


ENVELOPE = st.fixed_dictionaries(
    {
        "capacitance_F": _log_uniform(0.1e-9, 20e-9),
        "resistance_ohm": _log_uniform(1e3, 10e6),
        "leakage_ohm": st.one_of(st.none(), _log_uniform(10e6, 1e12)),
        "cell_V": st.floats(2.8, 4.3),
        "r_int": _log_uniform(0.1, 20.0),
        "pwm_Hz": _log_uniform(20e3, 1e6),
        "on_fraction": st.floats(0.02, 0.95),
        "f_Hz": _log_uniform(1.0, 1e3),
        "fidelity": st.sampled_from(["auto", "device", "switch", "averaged", "reduced"]),
        "preset": st.sampled_from(["reference", "accurate", "fast"]),
        "mode": st.sampled_from(["regulate", "burst"]),
        "channels": st.integers(1, 3),
    }
)


def _envelope_scene(p: dict[str, Any]) -> dict[str, Any]:
    data = copy.deepcopy(BASE)
    data["actuation_frequency_Hz"] = p["f_Hz"]
    data["fidelity"], data["preset"] = p["fidelity"], p["preset"]
    load = {"capacitance_F": p["capacitance_F"], "resistance_ohm": p["resistance_ohm"]}
    if p["leakage_ohm"] is not None:
        load["leakage_ohm"] = p["leakage_ohm"]
    data["load"] = load
    data["cell"] |= {"open_circuit_voltage_V": p["cell_V"], "internal_resistance_ohm": p["r_int"]}
    charge = data["channels"][0]["charge"]
    charge["pwm_frequency_Hz"] = p["pwm_Hz"]
    charge["on_time_s"] = max(0.1e-6, p["on_fraction"] / p["pwm_Hz"])
    if p["mode"] == "burst":
        charge["mode"] = "burst"
        charge["burst_pulses"] = 20
    for k in range(1, p["channels"]):
        data["channels"][k] = {"id": k + 1, "active": True, "charge": dict(charge)}
    return data


@FUZZ
@given(ENVELOPE)
def test_valid_scenes_in_the_envelope_build_a_deck_or_give_a_documented_error(
    p: dict[str, Any],
) -> None:
    data = _envelope_scene(p)
    try:
        sc = scene.from_dict(data)
    except InputError as err:
        # the documented refusals of an envelope point: timing that does not fit
        assert err.field.startswith("channels")
        assert "must" in err.allowed or "at most" in err.allowed
        return
    choice = ladder.choose(sc)
    assert choice.fidelity in ("device", "switch", "averaged", "reduced")
    # the deck of the ngspice levels (the reduced model's decks are its characterisation's)
    ngspice = (
        sc if sc.fidelity in ("device", "switch") else dataclasses.replace(sc, fidelity="device")
    )
    deck = circuit.build_deck(ngspice, cycles=1)
    assert deck.rstrip().endswith(".end")
    assert "nan" not in deck.lower().split() and " inf" not in deck.lower()
