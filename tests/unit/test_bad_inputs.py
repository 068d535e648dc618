"""A table of bad inputs: every one a clear message, its exit code, and nothing written.

Each case is a command line run in an empty working folder holding only the case's input
files and a report of an earlier run (``reports/keep/summary.md``), with the caches pointed
inside it. Each must exit with its code (2 for bad input), print a message naming the field,
option or file, raise no traceback, and leave every file and folder as it was: no report,
no cache entry, no temporary folder, the earlier report untouched.

Over scenes (every numeric field of a channel, the cell, the MCU, the load, the parts, the
duration and the tolerance, each given a word, a boolean and a value outside its range; names,
unreadable files), CLI options, sweep specs, golden case files; the cache entries are in
``test_cache_entries_are_checked`` at the end. No simulator runs: every case is refused first.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import math
import os
import tomllib
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner
from toml_writer import toml_text

from drive import io as dio
from drive.cli import main
from drive.golden import gold as gold_files
from drive.levels import tables as char_tables
from drive.scene import model as scene
from drive.scene import paths as scenepath
from drive.studies import cache as study_cache

BUILTIN = Path(scene.__file__).parents[1] / "scenes" / "paper-demo.toml"
BASE: dict[str, Any] = tomllib.loads(BUILTIN.read_text())
DEMO = scene.from_dict(BASE)

DIR = object()
"""A file entry that is made a folder."""
FIFO = ("fifo",)
"""A file entry that is made a named pipe (reading it would block)."""
LINK_TO_TARGET = ("link", "target")
LINK_TO_ELSEWHERE = ("link", "../elsewhere/s")
"""File entries that are made symbolic links to the path given."""


@dataclasses.dataclass(frozen=True)
class Case:
    id: str
    args: tuple[str, ...]
    words: tuple[str, ...]
    code: int = 2
    files: tuple[tuple[str, Any], ...] = ()
    unreadable: str | None = None


def _scene_with(path: str, value: Any) -> str:
    data = copy.deepcopy(BASE)
    scenepath.set_path(data, path, value)
    return toml_text(data)


def _shown(path: str) -> str:
    """The field as the scene's messages name it: ``channels[0].charge.on_time_s``."""
    parts = path.split(".")
    return ".".join(parts[:1]) + "".join(f"[{p}]" if p.isdigit() else f".{p}" for p in parts[1:])


def _outside(leaf: scenepath.Leaf) -> float | int | None:
    if math.isfinite(leaf.high):
        value = leaf.high * 10 + 1
    elif math.isfinite(leaf.low):
        value = leaf.low - 1
    else:
        return None
    return int(value) if leaf.kind == "int" else float(value)


def _scene_field_cases() -> list[Case]:
    cases = []
    for path, leaf in scenepath.leaves(DEMO).items():
        if leaf.kind not in ("float", "int") or path.startswith(("channels.1", "channels.2")):
            continue
        shown = _shown(path)
        bad: list[tuple[str, Any]] = [("word", "3k"), ("bool", True)]
        outside = _outside(leaf)
        if outside is not None:
            bad.append(("range", outside))
        for what, value in bad:
            cases.append(
                Case(
                    f"scene-{path}-{what}",
                    ("run", "s.toml"),
                    ("input error", shown),
                    files=(("s.toml", _scene_with(path, value)),),
                )
            )
    for path, leaf in scenepath.leaves(DEMO).items():
        if leaf.kind == "choice" and not path.startswith(("channels.1", "channels.2")):
            cases.append(
                Case(
                    f"scene-{path}-choice",
                    ("run", "s.toml"),
                    ("input error", _shown(path), repr(leaf.choices[0])),
                    files=(("s.toml", _scene_with(path, "bogus")),),
                )
            )
        if leaf.kind == "bool" and not path.startswith(("channels.1", "channels.2")):
            cases.append(
                Case(
                    f"scene-{path}-bool",
                    ("run", "s.toml"),
                    ("input error", _shown(path), "true or false"),
                    files=(("s.toml", _scene_with(path, "yes")),),
                )
            )
    return cases


def _scene(text: str) -> tuple[tuple[str, Any], ...]:
    return (("s.toml", text),)


SCENE_FILE_CASES = [
    Case("scene-not-toml", ("run", "s.toml"), ("scene", "valid TOML"), files=_scene("x = = 1")),
    Case(
        "scene-not-utf8",
        ("run", "s.toml"),
        ("scene", "UTF-8"),
        files=(("s.toml", b"description = '\xff\xfe'\n"),),
    ),
    Case("scene-is-a-folder", ("run", "s.toml"), ("scene", "folder"), files=(("s.toml", DIR),)),
    Case("scene-missing", ("run", "nothere.toml"), ("scene", "no such file")),
    Case(
        "scene-unreadable",
        ("run", "s.toml"),
        ("scene", "permission denied"),
        files=_scene("description = 'x'\n"),
        unreadable="s.toml",
    ),
    Case("scene-unknown-name", ("run", "no-such-scene"), ("scene", "valid names")),
    Case(
        "scene-huge-integer",
        ("run", "s.toml"),
        ("target_voltage_V", "within range"),
        files=_scene("target_voltage_V = " + "9" * 400 + "\n"),
    ),
    Case(
        "scene-nested-deeply",
        ("run", "s.toml"),
        ("scene", "nested"),
        files=_scene("a = " + "[" * 5000 + "]" * 5000 + "\n"),
    ),
    Case(
        "scene-too-large",
        ("run", "s.toml"),
        ("scene", "at most"),
        files=_scene("# " + "x" * 1_000_100 + "\n"),
    ),
    Case("scene-device", ("run", "/dev/zero"), ("scene", "regular file")),
    Case("scene-fifo", ("run", "s.toml"), ("scene", "regular file"), files=(("s.toml", FIFO),)),
    Case("scene-unknown-key", ("run", "s.toml"), ("did you mean",), files=_scene("nme = 'x'\n")),
    Case(
        "scene-unit-in-value",
        ("run", "s.toml"),
        ("actuation_frequency_Hz", "SI"),
        files=_scene("actuation_frequency_Hz = '86 Hz'\n"),
    ),
    Case(
        "scene-nan",
        ("run", "s.toml"),
        ("target_voltage_V",),
        files=_scene("target_voltage_V = nan\n"),
    ),
    Case(
        "scene-inf",
        ("run", "s.toml"),
        ("target_voltage_V",),
        files=_scene("target_voltage_V = inf\n"),
    ),
    Case(
        "scene-table-for-value", ("run", "s.toml"), ("cell", "a table"), files=_scene("cell = 3\n")
    ),
    Case(
        "scene-empty-channels",
        ("run", "s.toml"),
        ("channels", "non-empty array"),
        files=_scene("channels = []\n"),
    ),
    Case(
        "scene-duplicate-channel",
        ("run", "s.toml"),
        ("channels[].id",),
        files=_scene("[[channels]]\nid = 1\n[[channels]]\nid = 1\n"),
    ),
    Case(
        "scene-no-active-channel",
        ("run", "s.toml"),
        ("channels", "active"),
        files=_scene("[[channels]]\nid = 1\nactive = false\n"),
    ),
    Case(
        "scene-burst-without-pulses",
        ("run", "s.toml"),
        ("burst_pulses", "required"),
        files=_scene("[[channels]]\nid = 1\n[channels.charge]\nmode = 'burst'\n"),
    ),
    Case(
        "scene-pulses-without-burst",
        ("run", "s.toml"),
        ("burst_pulses", "only with"),
        files=_scene("[[channels]]\nid = 1\n[channels.charge]\nburst_pulses = 3\n"),
    ),
    Case(
        "scene-on-time-over-period",
        ("run", "s.toml"),
        ("on_time_s", "PWM period"),
        files=_scene(
            "[[channels]]\nid = 1\n[channels.charge]\npwm_frequency_Hz = 1e6\non_time_s = 2e-6\n"
        ),
    ),
    Case(
        "scene-window-over-period",
        ("run", "s.toml"),
        ("window_s", "actuation period"),
        files=_scene("[[channels]]\nid = 1\n[channels.charge]\nwindow_s = 1.0\n"),
    ),
    Case(
        "scene-max-cycles-below-cycles",
        ("run", "s.toml"),
        ("duration.max_cycles",),
        files=_scene("[duration]\ncycles = 5\nmax_cycles = 3\n"),
    ),
    Case(
        "scene-audit-two-channels",
        ("run", "s.toml"),
        ("outputs.energy_audit",),
        files=_scene(
            "[outputs]\nenergy_audit = true\n[[channels]]\nid = 1\n[[channels]]\nid = 2\n"
        ),
    ),
    Case(
        "scene-description-too-long",
        ("run", "s.toml"),
        ("description", "2000"),
        files=_scene(f"description = '{'x' * 2001}'\n"),
    ),
    *[
        Case(f"scene-name-{k}", ("run", "s.toml"), ("name", "letters, digits"), files=_scene(text))
        for k, text in enumerate(
            [
                "name = '../x'\n",
                "name = '/tmp/x'\n",
                "name = ''\n",
                "name = '..'\n",
                "name = 'a b'\n",
                "name = 'a\\nb'\n",
                f"name = '{'x' * 65}'\n",
                "name = 'x/../../y'\n",
                "name = '\u00e9t\u00e9'\n",
            ]
        )
    ],
]

RUN_OPTION_CASES = [
    Case(
        "run-out-file",
        ("run", "--out", "afile"),
        ("--out", "existing file"),
        files=(("afile", "x"),),
    ),
    Case("run-out-dot", ("run", "--out", "."), ("--out", "working folder")),
    Case("run-out-parent", ("run", "--out", ".."), ("--out", "without '..'")),
    Case("run-out-dotdot-inside", ("run", "--out", "reports/x/.."), ("--out", "without '..'")),
    Case(
        "run-out-symlink",
        ("run", "--out", "link"),
        ("--out", "symbolic link"),
        files=(("target", DIR), ("link", LINK_TO_TARGET)),
    ),
    Case(
        "run-out-user-folder",
        ("run", "--out", "mine"),
        ("--out", "notes.txt"),
        files=(("mine/notes.txt", "a user's notes\n"),),
    ),
    Case("run-out-dotgit", ("run", "--out", ".git"), ("--out",), files=((".git/HEAD", "ref\n"),)),
    Case("run-out-reports", ("run", "--out", "reports"), ("--out", "keep")),
    Case(
        "run-default-through-link",
        ("run", "s.toml"),
        ("symbolic link",),
        files=(
            ("s.toml", "description = 'x'\n"),
            ("elsewhere/s/notes.txt", "x"),
            ("reports/s", LINK_TO_ELSEWHERE),
        ),
    ),
    Case("run-out-root", ("run", "--out", "/"), ("--out", "working folder")),
    Case(
        "run-out-project",
        ("run", "--out", "proj"),
        ("--out", "project"),
        files=(("proj", DIR), ("proj/pyproject.toml", "[project]\n")),
    ),
    Case(
        "run-out-git", ("run", "--out", "repo"), ("--out", "project"), files=(("repo/.git", DIR),)
    ),
    Case("run-time-budget-0", ("run", "--time-budget", "0"), ("--time-budget",)),
    Case("run-time-budget-neg", ("run", "--time-budget", "-5"), ("--time-budget",)),
    Case("run-time-budget-nan", ("run", "--time-budget", "nan"), ("--time-budget",)),
    Case("run-time-budget-inf", ("run", "--time-budget", "inf"), ("--time-budget",)),
    Case("run-time-budget-word", ("run", "--time-budget", "soon"), ("--time-budget",)),
    Case("run-q-zero", ("run", "--quality-factor", "0"), ("--quality-factor",)),
    Case("run-q-neg", ("run", "--quality-factor", "-1"), ("--quality-factor",)),
    Case("run-q-nan", ("run", "--quality-factor", "nan"), ("--quality-factor",)),
    Case("run-max-span-0", ("run", "--max-span", "0"), ("--max-span",)),
    Case("run-max-raw-neg", ("run", "--max-raw-mb", "-1"), ("--max-raw-mb",)),
    Case("run-preset", ("run", "--preset", "exact"), ("--preset",)),
    Case("run-fidelity", ("run", "--fidelity", "spice"), ("--fidelity",)),
    Case("run-unknown-option", ("run", "--colour"), ("--colour",)),
    Case("unknown-command", ("fly",), ("fly",)),
]


def _spec(text: str | bytes | object) -> tuple[tuple[str, Any], ...]:
    return (("spec.toml", text),)


SWEEP_CASES = [
    Case(
        "sweep-bad-path", ("sweep", "--param", "load.capacitance=1n"), ("--param", "capacitance_F")
    ),
    Case("sweep-table-path", ("sweep", "--param", "load=1n"), ("--param", "a table")),
    Case(
        "sweep-past-channels", ("sweep", "--param", "channels.5.charge.on_time_s=1u"), ("channel",)
    ),
    Case(
        "sweep-word-value",
        ("sweep", "--param", "load.capacitance_F=big"),
        ("load.capacitance_F", "SI prefix"),
    ),
    Case(
        "sweep-empty-value",
        ("sweep", "--param", "load.capacitance_F="),
        ("load.capacitance_F", "at least one"),
    ),
    Case(
        "sweep-empty-item",
        ("sweep", "--param", "load.capacitance_F=1n,,2n"),
        ("load.capacitance_F", "empty"),
    ),
    Case(
        "sweep-bad-range",
        ("sweep", "--param", "load.capacitance_F=1n:2n"),
        ("load.capacitance_F", "range"),
    ),
    Case(
        "sweep-out-of-range",
        ("sweep", "--param", "load.capacitance_F=-1n"),
        ("load.capacitance_F",),
    ),
    Case("sweep-no-equals", ("sweep", "--param", "load.capacitance_F"), ("--param", "PATH=VALUES")),
    Case("sweep-name-slug", ("sweep", "--param", "name=../x"), ("name", "letters, digits")),
    Case("sweep-choice", ("sweep", "--param", "mcu.supply=battery"), ("mcu.supply",)),
    Case("sweep-int", ("sweep", "--param", "duration.cycles=1.5"), ("duration.cycles", "whole")),
    Case(
        "sweep-fidelity-param", ("sweep", "--param", "fidelity=device"), ("fidelity", "--fidelity")
    ),
    Case(
        "sweep-spec-and-param",
        ("sweep", "--spec", "spec.toml", "--param", "load.capacitance_F=1n"),
        ("--spec", "not both"),
        files=_spec("[params]\n'load.capacitance_F' = [1e-9]\n"),
    ),
    Case(
        "sweep-zip-and-spec",
        ("sweep", "--spec", "spec.toml", "--zip"),
        ("--zip", "combine"),
        files=_spec("[params]\n'load.capacitance_F' = [1e-9]\n"),
    ),
    Case(
        "sweep-no-cache-and-dir",
        ("sweep", "--param", "load.capacitance_F=1n", "--no-cache", "--cache-dir", "c"),
        ("--no-cache",),
    ),
    Case(
        "sweep-require-metric",
        ("sweep", "--param", "load.capacitance_F=1n", "--require", "x<=1"),
        ("--require", "valid names"),
    ),
    Case(
        "sweep-require-op",
        ("sweep", "--param", "load.capacitance_F=1n", "--require", "stroke_um~1"),
        ("--require",),
    ),
    Case("sweep-jobs-0", ("sweep", "--param", "load.capacitance_F=1n", "--jobs", "0"), ("--jobs",)),
    Case(
        "sweep-time-budget",
        ("sweep", "--param", "load.capacitance_F=1n", "--time-budget", "0"),
        ("--time-budget",),
    ),
    Case(
        "sweep-out-file",
        ("sweep", "--param", "load.capacitance_F=1n", "--out", "f"),
        ("--out",),
        files=(("f", "x"),),
    ),
    Case("sweep-out-dot", ("sweep", "--param", "load.capacitance_F=1n", "--out", "."), ("--out",)),
    Case(
        "spec-not-toml",
        ("sweep", "--spec", "spec.toml"),
        ("--spec", "valid TOML"),
        files=_spec("[params\n"),
    ),
    Case(
        "spec-not-utf8",
        ("sweep", "--spec", "spec.toml"),
        ("--spec", "UTF-8"),
        files=_spec(b"[params]\n'x' = '\xff'\n"),
    ),
    Case("spec-folder", ("sweep", "--spec", "spec.toml"), ("spec.toml",), files=_spec(DIR)),
    Case("spec-missing", ("sweep", "--spec", "spec.toml"), ("spec.toml",)),
    Case(
        "spec-huge-integer",
        ("sweep", "--spec", "spec.toml"),
        ("duration.cycles",),
        files=_spec("[params]\n'duration.cycles' = [" + "9" * 400 + "]\n"),
    ),
    Case(
        "spec-nested-deeply",
        ("sweep", "--spec", "spec.toml"),
        ("--spec", "nested"),
        files=_spec("a = " + "[" * 5000 + "]" * 5000 + "\n"),
    ),
    Case(
        "spec-unreadable",
        ("sweep", "--spec", "spec.toml"),
        ("--spec", "permission denied"),
        files=_spec("[params]\n'load.capacitance_F' = [1e-9]\n"),
        unreadable="spec.toml",
    ),
    Case(
        "spec-unknown-key",
        ("sweep", "--spec", "spec.toml"),
        ("--spec key", "params"),
        files=_spec("parms = 1\n"),
    ),
    Case(
        "spec-no-params",
        ("sweep", "--spec", "spec.toml"),
        ("--spec params",),
        files=_spec("combine = 'grid'\n"),
    ),
    Case(
        "spec-bad-combine",
        ("sweep", "--spec", "spec.toml"),
        ("combine",),
        files=_spec("combine = 'mix'\n[params]\n'load.capacitance_F' = [1e-9]\n"),
    ),
    Case(
        "spec-bad-path",
        ("sweep", "--spec", "spec.toml"),
        ("capacitance",),
        files=_spec("[params]\n'load.capacitance' = [1e-9]\n"),
    ),
    Case(
        "spec-bool-value",
        ("sweep", "--spec", "spec.toml"),
        ("load.capacitance_F",),
        files=_spec("[params]\n'load.capacitance_F' = [true]\n"),
    ),
    Case(
        "spec-name-value",
        ("sweep", "--spec", "spec.toml"),
        ("name", "letters, digits"),
        files=_spec("[params]\nname = ['../../x']\n"),
    ),
    Case(
        "spec-zip-lengths",
        ("sweep", "--spec", "spec.toml"),
        ("zip",),
        files=_spec(
            "combine = 'zip'\n[params]\n'load.capacitance_F' = [1e-9, 2e-9]\n'load.resistance_ohm' = [1e5]\n"
        ),
    ),
]

MONTECARLO_CASES = [
    Case("mc-samples-0", ("montecarlo", "--samples", "0"), ("--samples",)),
    Case("mc-samples-word", ("montecarlo", "--samples", "many"), ("--samples",)),
    Case("mc-seed-word", ("montecarlo", "--seed", "x"), ("--seed",)),
    Case(
        "mc-vary-order",
        ("montecarlo", "--vary", "load.capacitance_F=3n:1n"),
        ("--vary", "LOW < HIGH"),
    ),
    Case("mc-vary-path", ("montecarlo", "--vary", "load.capacity=1n:3n"), ("capacity",)),
    Case("mc-vary-form", ("montecarlo", "--vary", "load.capacitance_F"), ("--vary",)),
    Case("mc-tolerance-name", ("montecarlo", "--tolerance", "q9_vto"), ("q9_vto",)),
    Case("mc-distribution", ("montecarlo", "--distribution", "cauchy"), ("--distribution",)),
    Case("mc-jobs", ("montecarlo", "--jobs", "-1"), ("--jobs",)),
    Case("mc-out-dot", ("montecarlo", "--out", "."), ("--out",)),
]

OTHER_COMMAND_CASES = [
    Case("dea-set-unknown", ("dea", "--set", "x=1"), ("x", "valid names")),
    Case("dea-set-word", ("dea", "--set", "mass_kg=heavy"), ("mass_kg", "number")),
    Case("dea-set-form", ("dea", "--set", "mass_kg"), ("--set", "NAME=VALUE")),
    Case("dea-voltage-word", ("dea", "--voltage", "high"), ("--voltage",)),
    Case("dea-q-neg", ("dea", "--quality-factor", "-2"), ("quality",)),
    Case("dea-out-file", ("dea", "--sweep-voltage", "--out", "f"), ("--out",), files=(("f", "x"),)),
    *[
        Case(f"dea-no-solution-{k}", ("dea", "--set", text), ("no solution", text), code=1)
        for k, text in enumerate(
            [
                "gent_limit=0.01",
                "layer_thickness_m=1e-300",
                "mass_kg=1e-320",
                "capacitance_F=1e-320",
            ]
        )
    ],
    Case(
        "whatif-no-solution",
        ("whatif", "capacitance", "--set", "gent_limit=0.01"),
        ("no solution",),
        code=1,
    ),
    Case(
        "dea-default-through-link",
        ("dea", "--sweep-voltage"),
        ("symbolic link",),
        files=(("elsewhere/d/notes.txt", "x"), ("reports/dea", ("link", "../elsewhere/d"))),
    ),
    Case(
        "dea-out-inside-git",
        ("dea", "--sweep-voltage", "--out", ".git/refs/tags"),
        ("--out", ".git"),
        files=((".git/refs/tags", DIR),),
    ),
    Case(
        "bench-default-through-link",
        ("bench", "--quick"),
        ("symbolic link",),
        files=(("elsewhere/b/notes.txt", "x"), ("build", ("link", "elsewhere"))),
    ),
    Case("whatif-areas-word", ("whatif", "capacitance", "--areas", "x"), ("--areas", "number")),
    Case(
        "whatif-min-fraction", ("whatif", "capacitance", "--min-fraction", "2"), ("--min-fraction",)
    ),
    Case("whatif-by", ("whatif", "capacitance", "--by", "height"), ("--by",)),
    Case("whatif-policy", ("whatif", "capacitance", "--policy", "all"), ("--policy",)),
    Case("whatif-set", ("whatif", "capacitance", "--set", "bogus=1"), ("bogus", "valid names")),
    Case("whatif-out-dot", ("whatif", "capacitance", "--out", "."), ("--out",)),
    Case("stress-jobs", ("stress", "--jobs", "0"), ("--jobs",)),
    Case("stress-out-file", ("stress", "--out", "f"), ("--out",), files=(("f", "x"),)),
    Case("bench-jobs", ("bench", "--jobs", "100"), ("--jobs",)),
    Case("bench-out-parent", ("bench", "--out", ".."), ("--out",)),
]


def _case_file(text: str | bytes | object) -> tuple[tuple[str, Any], ...]:
    return (("s.toml", BUILTIN.read_text()), ("c.check.toml", text))


GOOD_CASE = 'scene = "s.toml"\n[[metrics]]\nname = "ch1.charge_deficit"\n'


def _top(extra: str) -> str:
    """A valid case with ``extra`` top-level keys (before its first table)."""
    return 'scene = "s.toml"\n' + extra + '[[metrics]]\nname = "ch1.charge_deficit"\n'


CHECK_CASES = [
    Case("check-missing", ("check", "nothere.check.toml"), ("case", "no")),
    Case("check-unknown-name", ("check", "nothere"), ("CASE", "valid names")),
    Case(
        "check-not-toml",
        ("check", "c.check.toml"),
        ("case", "valid TOML"),
        files=_case_file("x = = 1"),
    ),
    Case(
        "check-not-utf8",
        ("check", "c.check.toml"),
        ("case", "UTF-8"),
        files=_case_file(b"scene = '\xff'\n"),
    ),
    Case(
        "check-folder-file",
        ("check", "c.check.toml"),
        ("c.check.toml", "folder"),
        files=_case_file(DIR),
    ),
    Case(
        "check-unreadable",
        ("check", "c.check.toml"),
        ("case", "permission denied"),
        files=_case_file(GOOD_CASE),
        unreadable="c.check.toml",
    ),
    Case(
        "check-empty-folder", ("check", "empty"), ("CASE", "at least one"), files=(("empty", DIR),)
    ),
    Case(
        "check-scene-device",
        ("check", "c.check.toml"),
        ("scene", "regular file"),
        files=_case_file('scene = "/dev/zero"\n[[metrics]]\nname = "ch1.charge_deficit"\n'),
    ),
    Case(
        "check-huge-budget",
        ("check", "c.check.toml"),
        ("case", "within range"),
        files=_case_file(_top("time_budget_s = " + "9" * 400 + "\n")),
    ),
    Case(
        "check-perturbation-name",
        ("check", "c.check.toml"),
        ("derive.perturbations[0].name", "label"),
        files=_case_file(
            GOOD_CASE
            + '[derive]\nperturbations = [{ name = "x\\nR666 vbus 0 0.001", reltol_scale = 0.5 }]\n'
        ),
    ),
    Case(
        "check-point-name",
        ("check", "c.check.toml"),
        ("points[0].name", "label"),
        files=_case_file(
            GOOD_CASE + '[[points]]\nname = "a\\nb"\nsignal = "v(vc1)"\nat = "window_end"\n'
        ),
    ),
    Case(
        "check-window",
        ("check", "c.check.toml"),
        ("window",),
        files=_case_file(_top("window = 'first'\n")),
    ),
    Case(
        "check-grid",
        ("check", "c.check.toml"),
        ("grid_points",),
        files=_case_file(_top("grid_points = 3\n")),
    ),
    Case(
        "check-fidelity",
        ("check", "c.check.toml"),
        ("fidelity",),
        files=_case_file(_top("fidelity = 'spice'\n")),
    ),
    Case(
        "check-preset",
        ("check", "c.check.toml"),
        ("preset",),
        files=_case_file(_top("preset = 'exact'\n")),
    ),
    Case(
        "check-unknown-key",
        ("check", "c.check.toml"),
        ("did you mean",),
        files=_case_file(_top("scnee = 'x'\n")),
    ),
    Case(
        "check-nothing-held",
        ("check", "c.check.toml"),
        ("signals",),
        files=_case_file('scene = "s.toml"\n'),
    ),
    Case(
        "check-signal-name",
        ("check", "c.check.toml"),
        ("signals[0].name",),
        files=_case_file('scene = "s.toml"\n[[signals]]\nname = "vc1"\n'),
    ),
    Case(
        "check-signal-checks",
        ("check", "c.check.toml"),
        ("signals[0].checks",),
        files=_case_file('scene = "s.toml"\n[[signals]]\nname = "v(vc1)"\nchecks = ["peak"]\n'),
    ),
    Case(
        "check-metric-name",
        ("check", "c.check.toml"),
        ("metrics[0].name",),
        files=_case_file('scene = "s.toml"\n[[metrics]]\nname = "charge_deficit_pp"\n'),
    ),
    Case(
        "check-point-both",
        ("check", "c.check.toml"),
        ("points[0].at",),
        files=_case_file(
            GOOD_CASE
            + '[[points]]\nname = "p"\nsignal = "v(vc1)"\nat = "window_end"\ntime_s = 1e-3\n'
        ),
    ),
    Case(
        "check-point-event",
        ("check", "c.check.toml"),
        ("points[0].at",),
        files=_case_file(
            GOOD_CASE + '[[points]]\nname = "p"\nsignal = "v(vc1)"\nat = "ch1.lunch"\n'
        ),
    ),
    Case(
        "check-scene-and-corner",
        ("check", "c.check.toml"),
        ("stress_corner",),
        files=_case_file(_top('stress_corner = "x"\n')),
    ),
    Case(
        "check-changes-path",
        ("check", "c.check.toml"),
        ("capacity", "capacitance_F"),
        files=_case_file(GOOD_CASE + '[changes]\n"load.capacity" = 1e-9\n'),
    ),
    Case(
        "check-changes-value",
        ("check", "c.check.toml"),
        ("load.capacitance_F",),
        files=_case_file(GOOD_CASE + '[changes]\n"load.capacitance_F" = -1e-9\n'),
    ),
    Case(
        "check-changes-name",
        ("check", "c.check.toml"),
        ("name", "letters, digits"),
        files=_case_file(GOOD_CASE + '[changes]\nname = "../../x"\n'),
    ),
    Case(
        "check-changes-index",
        ("check", "c.check.toml"),
        ("channels.7.charge.on_time_s",),
        files=_case_file(GOOD_CASE + '[changes]\n"channels.7.charge.on_time_s" = 1e-6\n'),
    ),
    Case(
        "check-junit-folder",
        ("check", "c.check.toml", "--junit", "j"),
        ("--junit",),
        files=(*_case_file(GOOD_CASE), ("j", DIR)),
    ),
    Case("check-out-dot", ("check", "--out", "."), ("--out",)),
]

CASES = [
    *_scene_field_cases(),
    *SCENE_FILE_CASES,
    *RUN_OPTION_CASES,
    *SWEEP_CASES,
    *MONTECARLO_CASES,
    *OTHER_COMMAND_CASES,
    *CHECK_CASES,
]


def test_the_table_has_at_least_150_cases() -> None:
    assert len(CASES) >= 150, len(CASES)
    assert len({c.id for c in CASES}) == len(CASES)


def _snapshot(folder: Path) -> dict[str, str]:
    out = {}
    for p in sorted(folder.rglob("*")):
        rel = str(p.relative_to(folder))
        if p.is_dir():
            out[rel] = "dir"
        elif p.is_fifo():
            out[rel] = "fifo"
        else:
            with open(p, "rb") as handle:  # not Path.read_bytes, which a case may lock
                out[rel] = hashlib.sha256(handle.read()).hexdigest()
    return out


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_a_bad_input_is_one_message_its_exit_code_and_nothing_written(
    case: Case, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    # matplotlib's own font cache is not drive-sim's output
    monkeypatch.setenv("MPLCONFIGDIR", str(tmp_path.parent / f"{tmp_path.name}-mpl"))
    (tmp_path / "reports" / "keep").mkdir(parents=True)
    (tmp_path / "reports" / "keep" / "summary.md").write_text("an earlier report\n")
    for name, content in case.files:
        path = tmp_path / name
        path.parent.mkdir(parents=True, exist_ok=True)
        if content is DIR:
            path.mkdir(exist_ok=True)
        elif content is FIFO:
            os.mkfifo(path)
        elif isinstance(content, tuple) and content[0] == "link":
            path.symlink_to(content[1])
        elif isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content)
    if case.unreadable is not None:
        locked = (tmp_path / case.unreadable).resolve()
        real = dio._open_input

        def open_input(path: Path) -> int:  # as chmod 000 would for a user who is not root
            if Path(path).resolve() == locked:
                raise PermissionError(13, "Permission denied", str(path))
            return real(path)

        monkeypatch.setattr(dio, "_open_input", open_input)
    before = _snapshot(tmp_path)
    result = CliRunner().invoke(main, list(case.args))
    output = result.output
    assert result.exit_code == case.code, output
    assert result.exception is None or isinstance(result.exception, SystemExit), repr(
        result.exception
    )
    assert "Traceback" not in output
    for word in case.words:
        assert word in output, (word, output)
    assert _snapshot(tmp_path) == before


# cache entries ------------------------------------------------------------------------------
def _demo_entry() -> tuple[Path, dict[str, Any]]:
    ch = DEMO.active_channels[0]
    name = char_tables.cache_name(DEMO, ch)
    shipped = char_tables.SHIPPED_DIR / name
    return shipped, json.loads(shipped.read_text())


def _tampered(kind: str) -> str | None:
    """A cache entry of the paper's tables, spoiled one way (None: a folder)."""
    _, data = _demo_entry()
    data = copy.deepcopy(data)
    if kind == "folder":
        return None
    if kind == "not-json":
        return "{ not json"
    if kind == "nan":
        data["q_follow_C"][3] = float("nan")
        return json.dumps(data)  # json writes NaN, which the reader refuses
    if kind == "short-list":
        data["q_follow_C"] = data["q_follow_C"][:-2]
    elif kind == "wrong-key":
        data["key"] = "0" * 64
    elif kind == "charges-x10":
        data["q_follow_C"] = [10 * q for q in data["q_follow_C"]]
    elif kind == "no-digest":
        data.pop("sha256")
        return json.dumps(data)
    elif kind == "other-format":
        data["format"] = 1
    elif kind == "extra-field":
        data["bonus"] = 1
    elif kind == "list":
        return "[1, 2, 3]"
    elif kind == "deep":  # nested far deeper than any table, its digest made to match
        data["q_follow_C"] = [json.loads("[" * 900 + "1" + "]" * 900)]
    elif kind == "huge-number":
        data["v0_step_V"] = 10**400
    if kind in ("short-list", "wrong-key", "extra-field", "deep", "huge-number"):  # matching digest
        data.pop("sha256")
        data["sha256"] = char_tables._content_digest(data)
    return json.dumps(data)


@pytest.mark.parametrize(
    "kind",
    [
        "folder",
        "not-json",
        "nan",
        "short-list",
        "wrong-key",
        "charges-x10",
        "no-digest",
        "other-format",
        "extra-field",
        "list",
        "deep",
        "huge-number",
    ],
)
def test_cache_entries_are_checked(
    kind: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A spoiled user cache entry for the paper's tables is named and passed over; the
    shipped copy (checked the same way) is used instead, so no ngspice runs here."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.setattr(char_tables, "_MEMO", {})
    shipped, _ = _demo_entry()
    entry = char_tables.cache_dir() / shipped.name
    entry.parent.mkdir(parents=True)
    text = _tampered(kind)
    if text is None:
        entry.mkdir()
    else:
        entry.write_text(text)
    notes: list[str] = []

    def no_ngspice(*args: Any, **kwargs: Any) -> Any:
        raise AssertionError("ngspice must not run: the shipped tables hold")

    monkeypatch.setattr(char_tables.engine, "run_deck", no_ngspice)
    tables = char_tables.characterise(DEMO, DEMO.active_channels[0], progress=notes.append)
    assert any(str(entry) in n and "fail their check" in n for n in notes), notes
    good = char_tables.Characterisation.from_json(shipped.read_text())
    assert tables.q_follow_C == good.q_follow_C


@pytest.mark.parametrize(
    "text",
    [
        "{ not json",
        '{"format": 0, "key": "k", "row": {}}',
        "[1]",
        '{"format": FORMAT, "key": "other", "row": {}}',
        '{"format": FORMAT, "key": "k", "row": [1]}',
        '{"format": FORMAT, "key": "k", "row": {"v_c_peak_V": NaN}}',
        '{"format": FORMAT, "key": "k", "row": {"v_c_peak_V": [1, 2]}}',
        '{"format": FORMAT, "key": "k", "row": {"stroke_um": "abc"}}',
        '{"format": FORMAT, "key": "k", "row": {"cycles": true}}',
        '{"format": FORMAT, "key": "k", "row": {"stroke_um": 10000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000}}',
    ],
)
def test_a_study_cache_entry_that_fails_its_check_is_a_miss(text: str, tmp_path: Path) -> None:
    cache = study_cache.Cache(tmp_path)
    path = cache.path("k" * 8)
    path.parent.mkdir(parents=True)
    path.write_text(
        text.replace("FORMAT", str(study_cache.CACHE_FORMAT)).replace('"k"', '"kkkkkkkk"')
    )
    assert cache.get("k" * 8) is None


def test_a_study_cache_entry_that_is_a_folder_is_a_miss_and_not_overwritten(
    tmp_path: Path,
) -> None:
    cache = study_cache.Cache(tmp_path)
    path = cache.path("k" * 8)
    path.mkdir(parents=True)
    assert cache.get("k" * 8) is None
    cache.put("k" * 8, {"v_c_peak_V": 1.0})  # cannot be stored: no error, nothing changed
    assert path.is_dir() and not any(path.iterdir())


def test_an_unexpected_exception_is_one_line_unless_debugging(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The CLI's backstop: a bug is said in one line (exit 1), its traceback only with
    DRIVE_SIM_DEBUG set (and not to 0)."""
    monkeypatch.chdir(tmp_path)

    def broken(name: Any) -> Any:
        raise RuntimeError("a bug")

    monkeypatch.setattr(scene, "resolve", broken)
    for debug in ("", "0"):
        monkeypatch.setenv("DRIVE_SIM_DEBUG", debug)
        result = CliRunner().invoke(main, ["run"])
        assert result.exit_code == 1
        assert "internal error (RuntimeError: a bug)" in result.output
        assert "Traceback" not in result.output
    monkeypatch.setenv("DRIVE_SIM_DEBUG", "1")
    result = CliRunner().invoke(main, ["run"])
    assert isinstance(result.exception, RuntimeError)
    assert list(tmp_path.iterdir()) == []


def test_a_gold_file_that_cannot_be_read_is_named(tmp_path: Path) -> None:
    from drive.errors import DriveError
    from drive.golden import case as golden

    (tmp_path / "s.toml").write_text(BUILTIN.read_text())
    case_path = tmp_path / "c.check.toml"
    case_path.write_text('scene = "s.toml"\n[[metrics]]\nname = "ch1.charge_deficit"\n')
    case = golden.load_case(case_path)
    for text in ("{ not json", "[" * 5000 + "]" * 5000, '{"format": ' + "9" * 400 + "}"):
        case.gold_json.write_text(text)
        with pytest.raises(DriveError, match="cannot be read|gold format") as err:
            gold_files.read_gold(case)
        assert str(case.gold_json) in str(err.value)
