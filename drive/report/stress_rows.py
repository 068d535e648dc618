"""A stress study's rows as data: ``results.csv`` and back, and what is read off them.

The CSV text (:func:`results_csv`, :func:`read_results_csv`); per sweep axis the range in
which the verdicts are trustworthy (:func:`trusted_envelope`); which kind of failure a failed
point's reason names (:func:`failure_kind`); and the axis-value helpers the README and the
figures share. Kept apart from the README's wording (:mod:`drive.report.stress`) and the
plots (:mod:`drive.report.stress_figures`), so reading a ``results.csv`` loads no matplotlib.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from typing import Any

from drive import io as dio
from drive.studies.stress_plan import AXES, Axis, _baseline_value
from drive.studies.stress_point import COLUMNS
from drive.studies.stress_verdict import TRUSTED, _groups


# results.csv ------------------------------------------------------------------------------------
def results_csv(rows: list[dict[str, Any]]) -> str:
    """``results.csv``: one row per point (:data:`COLUMNS`)."""
    return dio.csv_text(rows, COLUMNS)


TEXT = {
    "point",
    "groups",
    "fidelity",
    "preset",
    "preset_used",
    "mcu_supply",
    "flags",
    "recovery_rungs",
    "retry",
    "out_of_rating",
    "compared_with",
    "verdict",
    "reason",
    "message",
}
"""The columns of results.csv that hold words; every other one is a number."""

NUMERIC = set(COLUMNS) - TEXT


def read_results_csv(text: str) -> list[dict[str, Any]]:
    """Rows of a ``results.csv`` back, numbers as numbers and empty cells as None."""
    rows = []
    for raw in csv.DictReader(io.StringIO(text)):
        row: dict[str, Any] = {}
        for k, v in raw.items():
            if v == "":
                row[k] = None
            elif k in NUMERIC:
                row[k] = float(v)
            else:
                row[k] = v
        rows.append(row)
    return rows


# Axis values, as the README and the figures show and match them -----------------------------
def _axis_text(axis: Axis, value: Any) -> str:
    return "none" if value is None else f"{value * axis.scale:g}"


def _same(a: Any, b: Any) -> bool:
    if a is None or b is None:
        return a is None and b is None
    return math.isclose(float(a), float(b), rel_tol=1e-9)


# Read off the rows -------------------------------------------------------------------------------
@dataclass(frozen=True)
class TrustedEnvelope:
    """The trustworthy range of one sweep axis."""

    trusted: bool
    """False when the baseline point itself is not trusted (then there is no range)."""
    low: Any
    high: Any
    """The lowest and highest value of the unbroken run of trusted verdicts that holds the
    baseline (None: the field absent, e.g. no leakage)."""
    outside: list[str]
    """The values outside that run, with their verdicts."""


def trusted_envelope(rows: list[dict[str, Any]]) -> dict[str, TrustedEnvelope]:
    """Per sweep axis, its :class:`TrustedEnvelope` (axes without a sweep are left out)."""
    out: dict[str, TrustedEnvelope] = {}
    for axis in AXES.values():
        mine = [r for r in rows if f"sweep:{axis.key}" in _groups(r)]
        if not mine:
            continue
        base = _baseline_value(axis)
        values = list(axis.sweep)
        verdicts = [
            next((r["verdict"] for r in mine if _same(r.get(axis.key), v)), None) for v in values
        ]
        if base not in values:
            continue
        k = values.index(base)
        lo = hi = k
        while lo > 0 and verdicts[lo - 1] in TRUSTED:
            lo -= 1
        while hi < len(values) - 1 and verdicts[hi + 1] in TRUSTED:
            hi += 1
        outside = [
            f"{_axis_text(axis, v)} {axis.unit}: {verdicts[i]}"
            for i, v in enumerate(values)
            if not lo <= i <= hi and verdicts[i] is not None
        ]
        trusted = verdicts[k] in TRUSTED
        out[axis.key] = TrustedEnvelope(trusted, values[lo], values[hi], outside)
    return out


def failure_kind(reason: str) -> str:
    """Which :data:`drive.report.stress.EXPLANATIONS` entry a failed point's reason falls
    under (the first check named decides, in the order of that table)."""
    if reason.startswith("time budget") or "retry at reference failed: time budget" in reason:
        return "time budget"
    if reason.startswith("disagrees"):
        return "disagrees with the device models"
    if reason.startswith("internal error"):
        return "internal"
    if reason.startswith("the worker"):
        return "worker"
    found = {
        "skipped pulses": reason.find("regulation: "),
        "energy balance": reason.find("energy balance"),
        "charge conservation": reason.find("charge conservation"),
    }
    found = {k: v for k, v in found.items() if v >= 0}
    if "energy: " in reason and "energy balance" not in found:
        found["energy balance"] = reason.find("energy: ")
    if found:
        return min(found, key=lambda k: found[k])
    return "ngspice"
