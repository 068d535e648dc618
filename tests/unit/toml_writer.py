"""A minimal TOML writer for the tests' scene, spec and case files (tables, arrays of
tables, scalars; nan and inf spelled as TOML spells them)."""

from __future__ import annotations

import math
from typing import Any


def toml_text(data: Any, prefix: str = "") -> str:
    """A minimal TOML writer for the scenes here (tables, arrays of tables, scalars)."""
    scalars, tables, arrays = [], [], []
    for k, v in data.items():
        if isinstance(v, dict):
            tables.append((k, v))
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            arrays.append((k, v))
        else:
            scalars.append(f"{k} = {_value(v)}")
    out = "\n".join(scalars) + "\n"
    for k, v in tables:
        out += f"[{prefix}{k}]\n" + toml_text(v, f"{prefix}{k}.")
    for k, items in arrays:
        for item in items:
            out += f"[[{prefix}{k}]]\n" + toml_text(item, f"{prefix}{k}.")
    return out


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return (
            "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
        )
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return '"' + v.replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(v)
