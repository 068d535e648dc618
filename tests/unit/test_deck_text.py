"""The deck text, golden: the writer's pieces against literal text (in the style of PySpice's
own netlist tests), and every kind of deck of the built-in scenes against a stored copy.

The stored copies (``tests/data/decks``) hold each deck with its inlined model files cut to
their banner lines (the files are ``spice/``'s, checked here to be inlined whole). A change
of deck text is a change of what ngspice runs: regenerate them with
``DRIVE_UPDATE_DECKS=1 python -m pytest tests/unit/test_deck_text.py``, read the diff, and
say in the commit why the physics moved or that it did not.
"""

from __future__ import annotations

import dataclasses
import os
import re
from collections.abc import Callable
from pathlib import Path

import pytest
from PySpice.Spice.Netlist import Circuit

from drive.circuit import characterisation as chardecks
from drive.circuit import deck as circuit
from drive.circuit import netlist
from drive.levels import averaged, tables
from drive.parts import SPICE_DIR
from drive.scene import model as scene


@pytest.fixture(autouse=True)
def _shipped_tables_only(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The averaged decks carry the tables' numbers: read them from the package's shipped
    characterisation, never from this user's cache (which another ngspice build may have
    written) nor from what this process read before."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "empty-cache"))
    monkeypatch.setattr(tables, "_MEMO", {})


STORED = Path(__file__).resolve().parents[1] / "data" / "decks"
UPDATE = os.environ.get("DRIVE_UPDATE_DECKS") == "1"
BANNER = re.compile(r"^\* ---- (\S+) \(inlined from spice/\) ----$", re.MULTILINE)


def test_a_small_deck_in_every_part() -> None:
    c = Circuit("rc step")
    c.V("in", "in", c.gnd, netlist.pulse(0, 1, 1e-6, 1e-9, 1e-9, 5e-7, 2e-6, 3))
    c.R("1", "in", "out", "1k")
    c.C("1", "out", c.gnd, "1n")
    cards = netlist.Control(
        netlist.Tran(1e-8, 1e-5, 1e-8),
        {"reltol": 1e-3, "method": "gear"},
        ("acct",),
        ["v(out)", "i(vin)"],
        {"out": 0.25},
    )
    text = netlist.render(c, cards, comments=["* a comment"])
    assert text == (
        ".title rc step\n"
        "* a comment\n"
        "Vin in 0 PULSE(0 1 1e-06 1e-09 1e-09 5e-07 2e-06 3)\n"
        "R1 in out 1k\n"
        "C1 out 0 1n\n"
        ".options reltol=0.001 method=gear acct\n"
        ".save v(out) i(vin)\n"
        ".tran 1e-08 1e-05 0 1e-08\n"
        ".ic v(out)=0.25\n"
        ".end\n"
    )


def test_an_operating_point_saves_and_ends() -> None:
    c = Circuit("divider")
    c.V("s", "a", c.gnd, 2)
    c.R("1", "a", "b", "1k")
    c.R("2", "b", c.gnd, "1k")
    text = netlist.render(c, netlist.Control("op", save=["v(b)"]))
    assert text.splitlines()[-3:] == [".save v(b)", ".op", ".end"]
    assert ".options" not in text and ".tran" not in text


def test_a_transient_without_tmax_leaves_it_to_ngspice() -> None:
    assert netlist.Tran(2e-5, 0.0116279069767, None).line() == ".tran 2e-05 0.011627907"
    assert netlist.Control(netlist.Tran(1e-6, 1.0)).lines() == [".tran 1e-06 1"]


def test_unknown_analysis_is_refused() -> None:
    with pytest.raises(ValueError, match="unknown analysis"):
        netlist.Control("ac").lines()


def test_pulse_counts_and_digits() -> None:
    assert netlist.pulse(0, 1, 0.0116279069767442, 1e-8, 1e-8, 7.9e-7, 4e-6, 1454) == (
        "PULSE(0 1 0.0116279069767442 1e-08 1e-08 7.9e-07 4e-06 1454)"
    )
    assert (
        netlist.pulse(0, 3.3, 0, 1e-9, 1e-9, 1e-8, 2e-8) == "PULSE(0 3.3 0 1e-09 1e-09 1e-08 2e-08)"
    )


def test_continued_lines_rejoin_to_the_expression() -> None:
    expression = ", ".join(f"{k},{k * 0.5:g}" for k in range(60))
    text = netlist.continued("Bx x gnd v=", expression, width=80)
    lines = text.split("\n")
    assert len(lines) > 3 and all(ln.startswith("+ ") for ln in lines[1:])
    assert len("Bx x gnd v=" + lines[0]) <= 80 and all(len(ln) <= 80 for ln in lines[1:])
    assert ", ".join(ln.removeprefix("+ ").rstrip(", ") for ln in lines) == expression


def test_a_library_is_inlined_whole_under_its_banner() -> None:
    block = netlist.library_block(["dea.lib", "cmsd2004s.lib"])
    assert BANNER.findall(block) == ["dea.lib", "cmsd2004s.lib"]
    assert (SPICE_DIR / "dea.lib").read_text() in block
    assert (SPICE_DIR / "cmsd2004s.lib").read_text() in block


def _elided(text: str) -> str:
    """``text`` with each inlined model file cut to its banner (checked to be whole)."""
    for name in BANNER.findall(text):
        body = (SPICE_DIR / name).read_text()
        banner = f"* ---- {name} (inlined from spice/) ----\n"
        assert banner + body in text, f"{name} is not inlined whole"
        text = text.replace(banner + body, banner, 1)
    return text


def _shipped(sc: scene.Scene) -> scene.Scene:
    """``sc``, after checking its tables are the shipped ones (no ngspice run in this test)."""
    for ch in sc.active_channels:
        assert (tables.SHIPPED_DIR / tables.cache_name(sc, ch)).exists(), "tables not shipped"
    return sc


def _fidelity(name: str, fidelity: str) -> scene.Scene:
    return dataclasses.replace(scene.resolve(name), fidelity=fidelity)


WARM = {"vc1": 100.0, "out1": 101.5, "x1.sn": 0.5}

DECKS: dict[str, Callable[[], str]] = {
    "paper-demo-device": lambda: circuit.build_deck(_fidelity("paper-demo", "device"), 2),
    "paper-demo-switch": lambda: circuit.build_deck(_fidelity("paper-demo", "switch"), 1),
    "paper-demo-averaged": lambda: averaged.build_deck(
        _shipped(_fidelity("paper-demo", "averaged")), 1, initial_V=WARM
    ),
    "paper-demo-warm-reference": lambda: circuit.build_deck(
        scene.resolve("paper-demo"), 1, circuit.PRESETS["reference"], initial_V=WARM
    ),
    "paper-demo-naive": lambda: circuit.build_deck(
        scene.resolve("paper-demo"), 1, circuit.NAIVE, save_all=True
    ),
    "three-channel-device": lambda: circuit.build_deck(scene.resolve("three-channel"), 1),
    # channel 2's deck of the split solution: the other channels' draw as a PWL sink
    "three-channel-split-channel2": lambda: circuit.split_channel_deck(
        scene.resolve("three-channel"),
        scene.resolve("three-channel").active_channels[1],
        1,
        [0.0, 1e-3, 2e-3, 0.0116279],
        [0.0, 0.12, 0.05, 0.0],
    ),
    "three-channel-unskipped": lambda: circuit.build_deck(
        scene.resolve("three-channel"), 1, idle_channels=True, mcu_clock=True
    ),
    "three-channel-averaged": lambda: averaged.build_deck(
        _shipped(_fidelity("three-channel", "averaged")), 1
    ),
    "regulated-averaged": lambda: averaged.build_deck(
        _shipped(_fidelity("paper-demo-regulated", "averaged")), 1
    ),
    "characterisation-pulse-part1of2": lambda: chardecks.pulse_deck(
        scene.resolve("paper-demo"), scene.resolve("paper-demo").active_channels[0], 0, 2
    )[0],
    "characterisation-dc": lambda: chardecks.dc_deck(scene.resolve("paper-demo"))[0],
}


@pytest.mark.parametrize("name", sorted(DECKS))
def test_deck_text_is_the_stored_one(name: str) -> None:
    text = _elided(DECKS[name]())
    stored = STORED / f"{name}.cir"
    if UPDATE:
        if not stored.exists() or stored.read_text() != text:
            stored.parent.mkdir(parents=True, exist_ok=True)
            stored.write_text(text)
            pytest.fail(f"rewrote {stored}: read its diff, then rerun without DRIVE_UPDATE_DECKS")
        pytest.skip("DRIVE_UPDATE_DECKS=1: the stored deck is already this text")
    assert stored.exists(), f"no stored deck {stored}: run with DRIVE_UPDATE_DECKS=1"
    expected = stored.read_text()
    if text != expected:
        old, new = expected.splitlines(), text.splitlines()
        first = next(
            (i for i, (a, b) in enumerate(zip(old, new, strict=False)) if a != b),
            min(len(old), len(new)),
        )
        shown = (
            old[first] if first < len(old) else "<end>",
            new[first] if first < len(new) else "<end>",
        )
        pytest.fail(
            f"{name}: line {first + 1} differs:\n  stored: {shown[0]}\n  now:    {shown[1]}"
        )


def test_every_deck_ends_once_and_inlines_what_it_instantiates() -> None:
    for name, build in DECKS.items():
        text = build()
        lines = text.splitlines()
        assert lines[0].startswith(".title drive-sim"), name
        assert lines[-1] == ".end" and lines.count(".end") == 1, name
        assert not re.search(r"^\.(include|lib)\b", text, re.MULTILINE | re.IGNORECASE), name
        pins = {}
        for line in lines:
            if line.lower().startswith(".subckt "):
                name, *rest = line.split()[1:]
                ends = [i for i, w in enumerate(rest) if w.lower() == "params:" or "=" in w]
                pins[name] = ends[0] if ends else len(rest)
        used = 0
        for line in lines:
            if line.startswith("X"):
                words = [t for t in line.split() if "=" not in t]
                name, nets = words[-1], words[1:-1]
                assert name in pins, (name, line[:80])
                assert len(nets) == pins[name], (name, len(nets), pins[name], line[:80])
                used += 1
        assert used, name


def test_carrier_times_are_written_as_ngspices_reader_puts_them_on_the_grid() -> None:
    grid = netlist.BREAKPOINT_GRID_S
    # ngspice builds the digits up in a double and scales by pow(10, e): this decimal, which
    # Python reads as the grid multiple, reaches ngspice as the double beside it
    assert float("0.007751967984404473") / grid == round(float("0.007751967984404473") / grid)
    assert netlist.ngspice_reads("0.007751967984404473") != float("0.007751967984404473")
    for t in (3e-8, 7.9e-7, 4e-6, 0.007751967984404473, 5.000001):
        text = netlist.grid_text(t, grid)
        exact = netlist.ngspice_reads(text)
        assert exact / grid == round(exact / grid) and abs(exact - t) <= 3 * grid
    wave = netlist.pulse(0, 1, 3e-8, 1e-8, 1e-8, 7.9e-7, 4e-6, 5, grid_s=grid)
    times = [netlist.ngspice_reads(x) for x in wave[6:-1].split()[2:7]]
    assert all(t / grid == round(t / grid) for t in times)
    with pytest.raises(ValueError):
        netlist.grid_text(1e-6, 3e-12)  # not a power of two
