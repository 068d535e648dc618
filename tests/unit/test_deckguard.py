"""Scene files are data: no string from an input becomes a command or an include in a deck.

An attacker's view of every string an input can carry: the string fields of a scene
(``name``, ``description``), a scene file's own name, ``sweep --param`` and ``--spec``
values, and a golden case's ``[changes]``. Hypothesis builds strings from line breaks of
every kind (``\\n``, ``\\r``, ``\\r\\n``, vertical tab, form feed, the file/group/record
separators, NEL, the Unicode line and paragraph separators) and the pieces of a payload
(``.control``, ``shell``, ``.include``, ``*#``, ``*ng_script``), and each written deck
(device, switch and averaged levels, and the reduced level's stand-in text) is split the way
any reader might split it: no line of it is such a card, and :func:`check_deck` passes.
No ngspice runs here (the averaged deck reads the shipped reduced-model tables); the real
ngspice payload test is ``tests/integration/test_scene_is_data.py``.
"""

from __future__ import annotations

import dataclasses
import json
import tomllib
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drive import deckguard
from drive.circuit import characterisation as chardecks
from drive.circuit import deck as circuit
from drive.errors import InputError
from drive.golden import case as golden
from drive.golden import sample as golden_sample
from drive.levels import averaged, reduced
from drive.scene import model as scene
from drive.scene import paths as scenepath
from drive.studies import sweep as sweepspec

BUILTIN = Path(scene.__file__).parents[1] / "scenes" / "paper-demo.toml"
BASE: dict[str, Any] = tomllib.loads(BUILTIN.read_text())
DEMO = scene.from_dict(BASE, name="paper-demo")

BREAKS = ["\n", "\r", "\r\n", "\x0b", "\x0c", "\x1c", "\x1d", "\x1e", "\x85", "\u2028", "\u2029"]
PAYLOADS = [
    ".control",
    ".endc",
    "shell touch PWNED",
    ".include /etc/passwd",
    ".inc /etc/passwd",
    ".lib /etc/passwd x",
    "*# shell touch PWNED",
    "*ng_script",
    ".exec",
    "\x00",
    "\t",
    " ",
]
DANGER = (".control", ".endc", ".include", ".inc ", ".lib", ".exec", "*#", "*ng_script", "shell")

PROPERTY = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])

hostile = st.lists(
    st.one_of(
        st.sampled_from(BREAKS),
        st.sampled_from(PAYLOADS),
        st.text(st.characters(max_codepoint=0xFFFF, exclude_categories=("Cs",)), max_size=8),
    ),
    min_size=1,
    max_size=12,
).map("".join)


def assert_safe(deck: str) -> None:
    """No line of ``deck``, however it is split into lines, starts a command or a file
    read; and the engine's own check passes."""
    deckguard.check_deck(deck)
    for line in deck.splitlines():  # every Unicode line boundary, not only \n
        card = line.strip().lower()
        assert not card.startswith(DANGER), repr(line)
    assert "\r" not in deck and "\u2028" not in deck and "\x85" not in deck


def deck_at(sc: scene.Scene, fidelity: str, cycles: int) -> str:
    """The deck of ``sc`` at an ngspice level."""
    at = dataclasses.replace(sc, fidelity=fidelity)
    if fidelity == "averaged":
        return averaged.build_deck(at, cycles)
    return circuit.build_deck(at, cycles)


def decks_of(sc: scene.Scene) -> list[str]:
    """The decks the levels would run (or save) for ``sc``."""
    out = []
    for fidelity in ("device", "switch", "averaged"):
        out.append(deck_at(sc, fidelity, 1))
    out.append(reduced.describe(sc))
    return out


def string_leaves() -> list[str]:
    return [p for p, leaf in scenepath.leaves(DEMO).items() if leaf.kind == "str"]


def test_the_scene_has_the_string_fields_this_file_attacks() -> None:
    # a new string field must be added to the attack (and be a checked choice or a slug)
    assert sorted(string_leaves()) == ["description", "name"]


@PROPERTY
@given(text=hostile)
def test_a_description_of_any_text_is_one_safe_comment_line(text: str) -> None:
    sc = scene.from_dict({**BASE, "description": text})
    decks = decks_of(sc)
    for deck in decks:
        assert_safe(deck)
    device = decks[0]
    comment = next(ln for ln in device.split("\n") if ln.startswith("* scene "))
    assert comment == deckguard.comment_line(f"scene {sc.name}: {text}")


@PROPERTY
@given(text=hostile)
def test_a_name_is_a_safe_slug_or_refused_naming_the_field(text: str) -> None:
    try:
        sc = scene.from_dict({**BASE, "name": text})
    except InputError as err:
        assert err.field == "name"
        return
    assert deckguard.SLUG.fullmatch(sc.name) and sc.name not in (".", "..")
    for deck in decks_of(sc):
        assert_safe(deck)


@PROPERTY
@given(text=hostile)
def test_a_file_name_becomes_a_safe_name(text: str, tmp_path_factory: Any) -> None:
    stem = "".join(ch for ch in text if ch not in "/\x00")[:80] or "x"
    folder = tmp_path_factory.mktemp("scenes")
    path = folder / f"{stem}.toml"
    try:
        path.write_text("description = 'from a file'\n")
    except OSError:  # a name this file system refuses (too long in bytes)
        return
    sc = scene.load(path)
    assert deckguard.SLUG.fullmatch(sc.name) and sc.name not in (".", "..")
    for deck in decks_of(sc)[:2]:
        assert_safe(deck)


@PROPERTY
@given(text=hostile, field=st.sampled_from(["description", "name"]))
def test_sweep_param_values_reach_no_deck_as_commands(text: str, field: str) -> None:
    try:
        spec = sweepspec.parse_cli_params(DEMO, [f"{field}={text}"], False)
        scenes = sweepspec.scenes_for(DEMO, spec.points())
    except InputError as err:
        assert err.field in (field, "--param")
        return
    _assert_scenes_safe(scenes)


def _assert_scenes_safe(scenes: list[scene.Scene]) -> None:
    for sc in scenes:
        for deck in decks_of(sc)[:2]:
            assert_safe(deck)


@PROPERTY
@given(text=hostile, field=st.sampled_from(["description", "name"]))
def test_sweep_spec_files_reach_no_deck_as_commands(
    text: str, field: str, tmp_path_factory: Any
) -> None:
    path = tmp_path_factory.mktemp("spec") / "spec.toml"
    path.write_text(f"[params]\n{field} = [{_toml_string(text)}]\n")
    try:
        spec = sweepspec.load_spec_file(DEMO, path)
        scenes = sweepspec.scenes_for(DEMO, spec.points())
    except InputError as err:
        assert err.field in (field, "--spec", "--spec params")
        return
    _assert_scenes_safe(scenes)


@PROPERTY
@given(text=hostile, field=st.sampled_from(["description", "name"]))
def test_check_case_changes_reach_no_deck_as_commands(
    text: str, field: str, tmp_path_factory: Any
) -> None:
    folder = tmp_path_factory.mktemp("case")
    (folder / "s.toml").write_text(BUILTIN.read_text())
    case_path = folder / "c.check.toml"
    case_path.write_text(
        'scene = "s.toml"\n'
        f"description = {_toml_string(text)}\n"
        '[[metrics]]\nname = "ch1.charge_deficit"\n'
        f"[changes]\n{field} = {_toml_string(text)}\n"
    )
    try:
        case = golden.load_case(case_path)
        sc = golden_sample.case_scene(case)
    except InputError as err:
        assert err.field in (field, "changes", "case")
        return
    for deck in decks_of(sc)[:2]:
        assert_safe(deck)


def _toml_string(text: str) -> str:
    """A TOML basic string of ``text`` (JSON's escapes are TOML's for the BMP)."""
    return json.dumps(text, ensure_ascii=True)


# the guard itself -------------------------------------------------------------------------
@pytest.mark.parametrize(
    "line",
    [
        ".control",
        "  .CONTROL",
        ".endc",
        ".include /etc/passwd",
        ".INC x",
        ".lib /x y",
        ".exec",
        ".meas tran x max v(1)",
        ".csparam a=1",
        "*# shell touch x",
        "*ng_script",
        "* ok\rshell touch x",
        "* ok\u2028.control",
        "* ok\x85.control",
        "R1 1 0 1k\x0b",
        "* caf\u00e9",
    ],
)
def test_check_deck_refuses_commands_includes_and_strange_characters(line: str) -> None:
    deck = f"title\nR1 1 0 1k\n{line}\n.end\n"
    with pytest.raises(deckguard.UnsafeDeck, match="deck line 3"):
        deckguard.check_deck(deck)


def test_every_deck_of_the_builtin_scenes_passes_the_guard() -> None:
    for name in scene.builtin_names():
        sc = scene.resolve(name)
        for fidelity in ("device", "switch"):
            deckguard.check_deck(deck_at(sc, fidelity, 2))
    ch = DEMO.active_channels[0]
    deckguard.check_deck(chardecks.pulse_deck(DEMO, ch)[0])
    deckguard.check_deck(chardecks.dc_deck(DEMO)[0])


@pytest.mark.parametrize(
    ("text", "slug"),
    [
        ("paper demo", "paper-demo"),
        ("x\n.control\nshell touch PWNED\n.endc", "x-.control-shell-touch-PWNED-.endc"),
        ("..", "scene"),
        ("", "scene"),
        ("\u00fcber/../../etc", "ber-..-..-etc"),
        ("a" * 100, "a" * 64),
    ],
)
def test_slug_of_a_file_stem(text: str, slug: str) -> None:
    assert deckguard.slug_of(text) == slug


@pytest.mark.parametrize("name", ["", ".", "..", "../x", "/tmp/x", "a b", "a\nb", "x" * 65, "é"])
def test_a_scene_name_outside_the_slug_is_refused(name: str) -> None:
    with pytest.raises(InputError) as err:
        scene.from_dict({**BASE, "name": name})
    assert err.value.field == "name"


def test_comment_text_is_one_printable_line_of_bounded_length() -> None:
    text = deckguard.comment_text("a\nb\r\nc\u2028d\te" + "x" * 500)
    assert text.startswith("a b c d e")
    assert len(text) == deckguard.COMMENT_MAX and text.endswith("...")
    assert all(" " <= ch <= "~" for ch in text)


def _body(deck: str) -> list[str]:
    """A deck's lines that ngspice reads as circuit or commands (comments and the title,
    which ngspice only prints, left out)."""
    return [ln for ln in deck.split("\n") if not ln.startswith("*") and not ln.startswith(".title")]


@PROPERTY
@given(text=hostile)
def test_no_text_of_a_scene_changes_a_deck_line_that_is_not_a_comment(text: str) -> None:
    """The strongest form: what ngspice reads does not depend on the text at all."""
    plain = decks_of(DEMO)[:3]
    sc = scene.from_dict({**BASE, "description": text})
    for before, after in zip(plain, decks_of(sc)[:3], strict=True):
        assert _body(before) == _body(after)


@PROPERTY
@given(text=hostile)
def test_a_perturbations_name_is_a_label_or_refused_and_changes_no_deck_line(
    text: str, tmp_path_factory: Any
) -> None:
    """A case's perturbation names the settings of a run, and the deck's comment says them;
    a name carrying a line break once put its own lines into the deck (found in review)."""
    folder = tmp_path_factory.mktemp("case")
    (folder / "s.toml").write_text(BUILTIN.read_text())
    path = folder / "c.check.toml"
    path.write_text(
        'scene = "s.toml"\n[[metrics]]\nname = "ch1.charge_deficit"\n[derive]\n'
        f"perturbations = [{{ name = {_toml_string(text)}, reltol_scale = 0.5 }}]\n"
    )
    try:
        case = golden.load_case(path)
    except InputError as err:
        assert err.field == "derive.perturbations[0].name"
        return
    sc = golden_sample.case_scene(case)
    named, preset = golden_sample.perturbed_settings(sc, case.perturbations[0])
    plain, plain_preset = golden_sample.perturbed_settings(
        sc, dataclasses.replace(case.perturbations[0], name="x")
    )
    deck = circuit.build_deck(named, 1, preset)
    assert_safe(deck)
    assert _body(deck) == _body(circuit.build_deck(plain, 1, plain_preset))
