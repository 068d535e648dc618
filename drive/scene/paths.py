"""Scene fields by dotted path: read, change and list them (bench, stress, sweeps).

A path names one leaf of a scene's table, as in the TOML file, with list items by their
index: ``load.capacitance_F``, ``channels.0.charge.on_time_s``, ``parts.t1_lp_H``,
``actuation_frequency_Hz``. The form of the scene's error messages,
``channels[0].charge.on_time_s``, is accepted too. Channels are indexed as they stand in
the scene (idle ones included).

Changing a scene goes through its table and :func:`drive.scene.model.from_dict`, so every changed
scene is validated as a scene file would be (ranges, timing), and an error names the field.
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any, Literal, get_args, get_origin, get_type_hints

from drive.errors import InputError, unknown_name_error
from drive.scene import model as scene_mod
from drive.scene.model import Scene


def strip_none(value: Any) -> Any:
    """``value`` with every ``None`` left out of its tables (absent is how a scene file
    says "none"), lists and tuples as lists."""
    if isinstance(value, dict):
        return {k: strip_none(v) for k, v in value.items() if v is not None}
    if isinstance(value, list | tuple):
        return [strip_none(v) for v in value]
    return value


def scene_table(scene: Scene) -> dict[str, Any]:
    """A scene as the table a scene file parses to (``from_dict`` gives the scene back)."""
    table: dict[str, Any] = strip_none(dataclasses.asdict(scene))
    return table


_INDEX = re.compile(r"\[(\d+)\]")


def normalise(path: str) -> str:
    """A path in the dotted form: ``channels[0].charge`` → ``channels.0.charge``."""
    return _INDEX.sub(r".\1", path.strip()).strip(".")


def set_path(data: dict[str, Any], path: str, value: Any) -> None:
    """Set the leaf ``path`` of a scene table in place; ``None`` removes it (the field's
    default then applies). Missing tables on the way are made."""
    keys = normalise(path).split(".")
    target: Any = data
    for key in keys[:-1]:
        if isinstance(target, list):
            target = target[int(key)]
        else:
            target = target.setdefault(key, {})
    if isinstance(target, list):
        target[int(keys[-1])] = value
    elif value is None:
        target.pop(keys[-1], None)
    else:
        target[keys[-1]] = value


def get_path(data: Mapping[str, Any], path: str) -> Any:
    """The value at ``path`` of a scene table (None where it is absent)."""
    target: Any = data
    for key in normalise(path).split("."):
        if isinstance(target, list):
            index = int(key)
            target = target[index] if 0 <= index < len(target) else None
        elif isinstance(target, Mapping):
            target = target.get(key)
        else:
            return None
        if target is None:
            return None
    return target


def with_changes(scene: Scene, changes: Mapping[str, Any] | Iterable[tuple[str, Any]]) -> Scene:
    """A new validated scene: ``scene`` with each (path, value) set (None removes a field).

    Raises :class:`~drive.errors.InputError` naming the field when a value is refused, when
    a path leads nowhere in the scene's table (an index past the list, a key under a
    number), or when the scene overrides the value it was given (the load's R and C of a
    scene with ``[geometry]`` follow from the geometry): a change that would silently not
    happen is an error."""
    data = scene_table(scene)
    items = list(changes.items() if isinstance(changes, Mapping) else changes)
    for path, value in items:
        try:
            set_path(data, path, value)
        except (IndexError, ValueError, TypeError, AttributeError):
            raise InputError(
                path, value, "a path to a field of the scene (e.g. channels.0.charge.on_time_s)"
            ) from None
    changed = scene_mod.from_dict(data)
    table = scene_table(changed)
    for path, value in items:
        if value is None or isinstance(value, bool) or not isinstance(value, int | float):
            continue
        got = get_path(table, path)
        if isinstance(got, int | float) and math.isclose(got, value, rel_tol=1e-12, abs_tol=0):
            continue
        why = (
            "this field follows from the scene's [geometry] (change the geometry instead)"
            if scene.geometry is not None and normalise(path).startswith("load.")
            else "the scene overrides this field"
        )
        raise InputError(path, value, f"no value: {why}; it is {got!r} here")
    return changed


@dataclass(frozen=True)
class Leaf:
    """One settable field of a scene."""

    path: str
    """Dotted path (``channels.0.charge.on_time_s``)."""
    kind: str
    """``float``, ``int``, ``bool``, ``str`` or ``choice``."""
    optional: bool
    """True when the field may be absent (None)."""
    choices: tuple[str, ...] = ()
    """The allowed strings of a ``choice``."""
    low: float = float("-inf")
    high: float = float("inf")
    low_open: bool = False

    @property
    def allowed(self) -> str:
        """What values the field takes, in words."""
        if self.kind == "choice":
            return "one of " + ", ".join(repr(c) for c in self.choices)
        if self.kind == "bool":
            return "true or false"
        if self.kind == "str":
            return "a string"
        left = "(" if self.low_open else "["
        span = f"{left}{self.low:g}, {self.high:g}]"
        return f"{'a whole number' if self.kind == 'int' else 'a number'} in {span}"


def _leaves_of(cls: Any, prefix: str, scene: Scene) -> list[Leaf]:
    out: list[Leaf] = []
    hints = get_type_hints(cls)
    for f in dataclasses.fields(cls):
        hint = hints[f.name]
        path = f"{prefix}{f.name}"
        if get_origin(hint) is tuple:  # the channels: one set per channel of the scene
            inner = get_args(hint)[0]
            for k in range(len(scene.channels)):
                out += _leaves_of(inner, f"{path}.{k}.", scene)
            continue
        if dataclasses.is_dataclass(hint):
            out += _leaves_of(hint, f"{path}.", scene)
            continue
        args = get_args(hint)
        optional = type(None) in args
        if optional:
            hint = next(a for a in args if a is not type(None))
        meta = dict(f.metadata)
        low, high = meta.get("low", float("-inf")), meta.get("high", float("inf"))
        low_open = bool(meta.get("low_open", False))
        if get_origin(hint) is Literal:
            out.append(Leaf(path, "choice", optional, tuple(get_args(hint))))
        elif hint is bool:
            out.append(Leaf(path, "bool", optional))
        elif hint is str:
            out.append(Leaf(path, "str", optional))
        elif hint is int:
            out.append(Leaf(path, "int", optional, (), low, high, low_open))
        elif hint is float:
            out.append(Leaf(path, "float", optional, (), low, high, low_open))
    return out


def leaves(scene: Scene) -> dict[str, Leaf]:
    """Every settable field of ``scene`` by its dotted path (channels by index)."""
    return {leaf.path: leaf for leaf in _leaves_of(Scene, "", scene)}


def leaf(scene: Scene, path: str, what: str = "parameter") -> Leaf:
    """The field at ``path``, or an :class:`InputError` naming the closest valid path.

    ``what`` names the kind of input in the message (``--param``, ``parameter``)."""
    known = leaves(scene)
    dotted = normalise(path)
    if dotted in known:
        return known[dotted]
    channel = re.fullmatch(r"channels\.(\d+)(\..*)?", dotted)
    if channel and int(channel.group(1)) >= len(scene.channels):
        n = len(scene.channels)
        raise InputError(
            what,
            path,
            f"the scene has {n} channel(s), indexed 0" + (f" to {n - 1}" if n > 1 else ""),
        )
    inside = [p for p in known if p.startswith(dotted + ".")]
    if inside:
        raise InputError(what, path, f"a table, not a value; its fields: {', '.join(inside)}")
    keys = dotted.split(".")
    for depth in range(len(keys) - 1, 0, -1):  # suggest among the deepest table's fields
        prefix = ".".join(keys[:depth]) + "."
        under = [p for p in known if p.startswith(prefix)]
        if under:
            raise unknown_name_error(what, path, under)
    raise unknown_name_error(what, path, known)
