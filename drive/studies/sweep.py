"""Sweep specifications and requirements: parsed strictly, refused before any run.

Parameters
----------
A parameter is a scene field by its dotted path (:mod:`drive.scene.paths`), with values as

* a list: ``0.5n,1n,2n`` (also one value: ``2n``);
* a linear range: ``START:STOP:N``, N points from START to STOP inclusive;
* a logarithmic range: ``START:STOP:N:log`` (START and STOP > 0);
* words for fields that take them: ``regulator,cell``, ``true,false``, and ``none`` to
  leave an optional field absent (``load.leakage_ohm=none,1e9``).

Numbers are SI, with an optional SI prefix: ``f p n u µ m k M G`` and SPICE's ``meg``
(``m`` is milli, ``M`` and ``meg`` mega); no unit letters (``2nF`` is refused, as in
scene files). Several parameters combine as a grid (cartesian product, the default) or
zipped (``zip``: the i-th values together; every list the same length).

On the command line: ``--param PATH=VALUES`` (repeatable) and ``--zip``; or a TOML file
(``--spec FILE``)::

    combine = "grid"                           # or "zip"
    [params]
    "load.capacitance_F" = [0.5e-9, 1e-9, 2e-9]
    "cell.open_circuit_voltage_V" = "3.0:4.2:4"
    "parts.t1_lp_H" = { start = 5.6e-6, stop = 8.4e-6, num = 3, scale = "log" }

Requirements
------------
``METRIC OP VALUE`` with OP one of ``<= < >= >``, e.g. ``charge_deficit_pp<=5`` or
``stroke_um>=50``; METRIC is a numeric column of the rows (:data:`drive.studies.row.METRICS`).
"""

from __future__ import annotations

import itertools
import math
import operator
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from drive.errors import InputError, unknown_name_error
from drive.io import read_input_toml
from drive.scene import paths as scenepath
from drive.scene.model import Scene
from drive.studies.row import ROW_COLUMNS

MAX_POINTS = 100_000
"""Most points a sweep may have [1] (a typo in a grid should not queue a year of runs)."""

MAX_RANGE_POINTS = 10_000
"""Most points of one range [1]."""

PREFIXES = {
    "f": 1e-15,
    "p": 1e-12,
    "n": 1e-9,
    "u": 1e-6,
    "µ": 1e-6,
    "m": 1e-3,
    "k": 1e3,
    "meg": 1e6,
    "M": 1e6,
    "G": 1e9,
}
"""SI prefixes accepted after a number."""

_NUMBER = re.compile(r"^([+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)(meg|[fpnuµmkMG])?$")


def parse_number(text: str, field: str) -> float:
    """A number with an optional SI prefix (``2n`` = 2e-9), or an :class:`InputError`."""
    match = _NUMBER.fullmatch(text.strip())
    if not match:
        raise InputError(
            field,
            text,
            "a number in SI units with an optional SI prefix (f p n u m k M G, meg), "
            "no unit letters: e.g. 2n or 2e-9 for 2 nF",
        )
    value = float(match.group(1)) * PREFIXES.get(match.group(2) or "", 1.0)
    if not math.isfinite(value):
        raise InputError(field, text, "a finite number")
    return value


def _typed(value: Any, leaf: scenepath.Leaf, field: str) -> Any:
    """A value of the field's kind (words parsed; numbers checked for a whole number)."""
    if value is None:
        if not leaf.optional:
            raise InputError(field, "none", f"{leaf.path} cannot be left absent: {leaf.allowed}")
        return None
    if leaf.kind in ("float", "int"):
        if isinstance(value, str):
            value = parse_number(value, field)
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise InputError(field, value, leaf.allowed)
        try:
            if leaf.kind == "int":
                if not float(value).is_integer():
                    raise InputError(
                        field, value, f"{leaf.allowed} ({leaf.path} is a whole number)"
                    )
                return int(value)
            return float(value)
        except OverflowError:
            raise InputError(field, f"{str(value)[:20]}...", leaf.allowed) from None
    if leaf.kind == "bool":
        if isinstance(value, str) and value.lower() in ("true", "false"):
            return value.lower() == "true"
        if not isinstance(value, bool):
            raise InputError(field, value, leaf.allowed)
        return value
    if not isinstance(value, str):
        raise InputError(field, value, leaf.allowed)
    if leaf.kind == "choice" and value not in leaf.choices:
        raise InputError(field, value, leaf.allowed)
    return value


def _range(
    start: Any, stop: Any, num: Any, scale: str, leaf: scenepath.Leaf, field: str, shown: str
) -> list[Any]:
    if leaf.kind not in ("float", "int"):
        raise InputError(field, shown, f"a list of values ({leaf.path} is not a number)")
    if isinstance(num, str):
        num = parse_number(num, field)
    if isinstance(num, bool) or not isinstance(num, int | float) or not float(num).is_integer():
        raise InputError(field, shown, "START:STOP:N with N a whole number of points")
    n = int(num)
    if n < 1:
        raise InputError(field, shown, f"an empty range (N = {n}): N must be at least 1")
    if n > MAX_RANGE_POINTS:
        raise InputError(field, shown, f"at most {MAX_RANGE_POINTS} points in one range")
    a = parse_number(start, field) if isinstance(start, str) else start
    b = parse_number(stop, field) if isinstance(stop, str) else stop
    for end in (a, b):
        if isinstance(end, bool) or not isinstance(end, int | float):
            raise InputError(field, shown, "START and STOP numbers")
    if n == 1 and a != b:
        raise InputError(field, shown, "one point (N = 1) but START != STOP: give one value")
    if scale == "log":
        if a <= 0 or b <= 0:
            raise InputError(field, shown, "a log range needs START > 0 and STOP > 0")
        values = np.geomspace(float(a), float(b), n)
    elif scale == "linear":
        values = np.linspace(float(a), float(b), n)
    else:
        raise InputError(field, scale, "scale 'linear' or 'log'")
    return [_typed(float(v), leaf, field) for v in values]


def parse_values(text: str, leaf: scenepath.Leaf, field: str) -> list[Any]:
    """The values of one ``--param`` (see the module's docstring)."""
    text = text.strip()
    if not text:
        raise InputError(field, text, "at least one value: a list a,b,c or a range START:STOP:N")
    if ":" in text:
        parts = text.split(":")
        if len(parts) == 3:
            return _range(parts[0], parts[1], parts[2], "linear", leaf, field, text)
        if len(parts) == 4 and parts[3] in ("log", "lin", "linear"):
            scale = "log" if parts[3] == "log" else "linear"
            return _range(parts[0], parts[1], parts[2], scale, leaf, field, text)
        raise InputError(field, text, "a range START:STOP:N or START:STOP:N:log")
    out = []
    for item in text.split(","):
        item = item.strip()
        if not item:
            raise InputError(field, text, "a list without empty items, e.g. 0.5n,1n,2n")
        out.append(_typed(None if item.lower() == "none" else item, leaf, field))
    return out


def spec_values(value: Any, leaf: scenepath.Leaf, field: str) -> list[Any]:
    """The values of one parameter of a spec file: a list, a range string, or a table
    ``{start, stop, num, scale}``."""
    if isinstance(value, str):
        return parse_values(value, leaf, field)
    if isinstance(value, list):
        if not value:
            raise InputError(field, value, "at least one value (the list is empty)")
        return [_typed(None if v == "none" else v, leaf, field) for v in value]
    if isinstance(value, dict):
        allowed = {"start", "stop", "num", "scale"}
        for key in value:
            if key not in allowed:
                raise unknown_name_error(f"{field} key", key, allowed)
        missing = [k for k in ("start", "stop", "num") if k not in value]
        if missing:
            raise InputError(
                field, value, f"a range table with start, stop and num (missing {missing})"
            )
        shown = f"{value['start']}:{value['stop']}:{value['num']}"
        return _range(
            value["start"],
            value["stop"],
            value["num"],
            value.get("scale", "linear"),
            leaf,
            field,
            shown,
        )
    return [_typed(value, leaf, field)]


@dataclass(frozen=True)
class SweepSpec:
    """What a sweep varies: each parameter's values, and how they combine."""

    params: tuple[tuple[str, tuple[Any, ...]], ...]
    """(dotted path, values) per parameter, in the order given."""
    combine: str = "grid"
    """``grid`` (cartesian product) or ``zip`` (the i-th values together)."""

    @property
    def paths(self) -> list[str]:
        """The parameters' paths."""
        return [p for p, _ in self.params]

    def points(self) -> list[dict[str, Any]]:
        """Each point's changes (path → value), the first parameter varying slowest."""
        if self.combine == "zip":
            n = len(self.params[0][1])
            return [{p: values[k] for p, values in self.params} for k in range(n)]
        return [
            dict(zip(self.paths, combo, strict=True))
            for combo in itertools.product(*(v for _, v in self.params))
        ]


def build_spec(
    base: Scene, params: Mapping[str, Any] | Sequence[tuple[str, Any]], combine: str = "grid"
) -> SweepSpec:
    """A checked :class:`SweepSpec` from (path, values) pairs; values are lists, range
    strings (``"0.5n:2n:5"``) or range tables, as in a spec file.

    Raises :class:`InputError` for an unknown parameter (naming the closest), an empty or
    malformed range, a value of the wrong kind, zipped lists of unequal length, or too many
    points."""
    if combine not in ("grid", "zip"):
        raise InputError("combine", combine, "'grid' or 'zip'")
    items = list(params.items()) if isinstance(params, Mapping) else list(params)
    if not items:
        raise InputError(
            "--param", "none", "at least one parameter, e.g. --param load.capacitance_F=0.5n:2n:5"
        )
    seen: set[str] = set()
    out = []
    for path, values in items:
        leaf = scenepath.leaf(base, path, "--param")
        if leaf.path in ROW_COLUMNS:
            # its column would stand twice in results.csv, the row's value over the input's
            raise InputError(
                "--param",
                path,
                f"a field other than {leaf.path!r}: set it for every point with "
                f"--{leaf.path} (compare levels and presets with drive-sim bench)",
            )
        if leaf.path in seen:
            raise InputError("--param", path, "each parameter once")
        seen.add(leaf.path)
        out.append((leaf.path, tuple(spec_values(values, leaf, leaf.path))))
    if combine == "zip":
        lengths = {p: len(v) for p, v in out}
        if len(set(lengths.values())) > 1:
            shown = ", ".join(f"{p}: {n}" for p, n in lengths.items())
            raise InputError("--zip", shown, "zipped parameters need the same number of values")
    total = len(out[0][1]) if combine == "zip" else math.prod(len(v) for _, v in out)
    if total > MAX_POINTS:
        raise InputError("--param", f"{total} points", f"at most {MAX_POINTS} points in a sweep")
    return SweepSpec(tuple(out), combine)


def parse_cli_params(base: Scene, pairs: Sequence[str], zipped: bool) -> SweepSpec:
    """The spec of ``--param PATH=VALUES`` options (and ``--zip``)."""
    items = []
    for pair in pairs:
        path, sep, values = pair.partition("=")
        if not sep or not path.strip():
            raise InputError(
                "--param", pair, "PATH=VALUES, e.g. --param load.capacitance_F=0.5n:2n:5"
            )
        leaf = scenepath.leaf(base, path.strip(), "--param")
        items.append((leaf.path, parse_values(values, leaf, leaf.path)))
    return build_spec(base, items, "zip" if zipped else "grid")


SPEC_KEYS = ("combine", "params")


def load_spec_file(base: Scene, path: Path) -> SweepSpec:
    """A sweep spec from a TOML file (see the module's docstring)."""
    data = read_input_toml(path, "--spec")
    for key in data:
        if key not in SPEC_KEYS:
            raise unknown_name_error("--spec key", key, SPEC_KEYS)
    params = data.get("params")
    if not isinstance(params, dict) or not params:
        raise InputError("--spec params", params, "a [params] table with at least one parameter")
    return build_spec(base, params, data.get("combine", "grid"))


def scenes_for(
    base: Scene, points: Sequence[Mapping[str, Any]], what: str = "sweep point"
) -> list[Scene]:
    """The validated scene of every point, all before any runs; the first refused point
    raises an :class:`InputError` naming the field, the value, what is allowed and which
    point it was."""
    out = []
    for k, changes in enumerate(points, 1):
        try:
            out.append(scenepath.with_changes(base, changes))
        except InputError as err:
            shown = ", ".join(f"{p}={_show(v)}" for p, v in changes.items())
            raise InputError(
                err.field, err.value, f"{err.allowed} ({what} {k} of {len(points)}: {shown})"
            ) from None
    return out


def _show(value: Any) -> str:
    if value is None:
        return "none"
    return f"{value:g}" if isinstance(value, float) else str(value)


# Requirements ------------------------------------------------------------------------------
OPERATORS: dict[str, Callable[[float, float], bool]] = {
    "<=": operator.le,
    ">=": operator.ge,
    "<": operator.lt,
    ">": operator.gt,
}

_REQUIREMENT = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\s*(<=|>=|<|>)\s*(\S+)\s*$")


@dataclass(frozen=True)
class Requirement:
    """A user's requirement on one metric, e.g. ``charge_deficit_pp <= 5``."""

    metric: str
    op: str
    value: float

    @property
    def text(self) -> str:
        """The requirement as written back."""
        return f"{self.metric} {self.op} {self.value:g}"

    def met(self, row: Mapping[str, Any]) -> bool:
        """True when the row has the metric and meets it (a failed point or a missing
        figure does not)."""
        got = row.get(self.metric)
        if row.get("error") or got is None or isinstance(got, bool):
            return False
        return OPERATORS[self.op](float(got), self.value)


def parse_requirement(text: str, metrics: Sequence[str]) -> Requirement:
    """A :class:`Requirement` from ``METRIC OP VALUE``, or an :class:`InputError` (a bad
    form, an unknown metric with the closest named, a value that is not a number)."""
    match = _REQUIREMENT.fullmatch(text)
    if not match:
        raise InputError(
            "--require",
            text,
            "METRIC OP VALUE with OP one of <=, <, >=, >, e.g. charge_deficit_pp<=5",
        )
    metric, op, value = match.groups()
    if metric not in metrics:
        raise unknown_name_error("--require metric", metric, metrics)
    return Requirement(metric, op, parse_number(value, "--require"))
