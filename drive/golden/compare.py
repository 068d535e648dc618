"""Comparison of a run against its golden data: pure functions, no ngspice, no files.

Every check compares one item of a golden case (:mod:`drive.golden.case`) with the same item of
a new run and says whether it passes, by how much it missed and what it was allowed:

* **rms** (signals): the RMS of the difference on the common time grid, each sample
  normalised by its own tolerance ``reltol·|gold| + abstol`` (the normalised error of
  Xyce's ``xyce_verify``): ``e = sqrt(mean(((new − gold)/(reltol·|gold| + abstol))²))``;
  passes when ``e ≤ 1``.
* **envelope** (signals): the new signal stays inside a band around the gold. At each grid
  instant the band spans the gold's range over ``±time_tolerance_s`` (so an edge that moves
  by less than that is not an error), widened by ``reltol·|gold| + abstol``; passes when no
  sample leaves it.
* **point** (a signal at a named instant) and **metric** (charge deficit, V_C peak, stroke,
  t95, energy, ...): ``|new − gold| ≤ abstol + reltol·|gold|``.

Tolerances come from measured solver noise (:func:`abstol_for_rms`,
:func:`abstol_for_envelope`, :func:`abstol_for_value`): the smallest ``abstol`` at which the
worst perturbed run (another preset within budget, another step, another start) uses a
``1/factor`` share of its tolerance, never below a stated floor.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import maximum_filter1d, minimum_filter1d

Array = NDArray[np.float64]

KINDS = ("rms", "envelope", "point", "metric", "run")
"""Kinds of check: the three comparisons of a signal or value, and ``run`` (the case could
not be run or has no gold: always a failure)."""


# Comparisons ------------------------------------------------------------------------------
def normalised_rms(new: Array, gold: Array, reltol: float, abstol: float) -> float:
    """RMS of the difference, each sample over its own tolerance [1].

    Parameters
    ----------
    new, gold : array
        The signal of the new run and the gold, on the same grid [unit].
    reltol : float
        Relative part of each sample's tolerance, of ``|gold|`` [1].
    abstol : float
        Absolute part of each sample's tolerance [unit].

    Returns
    -------
    float
        ``sqrt(mean(((new − gold)/(reltol·|gold| + abstol))²))`` [1]; 1 is the limit.
    """
    scale = reltol * np.abs(gold) + abstol
    if np.any(scale <= 0):
        raise ValueError("reltol·|gold| + abstol must be positive at every sample")
    return float(np.sqrt(np.mean(((new - gold) / scale) ** 2)))


def rms(values: Array) -> float:
    """Root mean square [unit]."""
    return float(np.sqrt(np.mean(np.square(values))))


def _window_samples(time_tolerance_s: float, step_s: float) -> int:
    """Samples of the gold's ±time tolerance window on a grid of ``step_s`` (odd) [1]."""
    half = math.floor(time_tolerance_s / step_s + 1e-9) if step_s > 0 else 0
    return 2 * half + 1


def gold_range(gold: Array, step_s: float, time_tolerance_s: float) -> tuple[Array, Array]:
    """The gold's lowest and highest value within ``±time_tolerance_s`` of each sample.

    Parameters
    ----------
    gold : array
        The gold signal on a uniform grid [unit].
    step_s : float
        Grid spacing [s].
    time_tolerance_s : float
        Time tolerance [s]; below one grid step the range is the sample itself.

    Returns
    -------
    (array, array)
        Lower and upper bound at each sample [unit].
    """
    size = _window_samples(time_tolerance_s, step_s)
    if size == 1:
        return gold.copy(), gold.copy()
    return (
        minimum_filter1d(gold, size, mode="nearest"),
        maximum_filter1d(gold, size, mode="nearest"),
    )


def excursion(new: Array, low: Array, high: Array) -> Array:
    """How far each sample of ``new`` lies outside ``[low, high]`` (0 inside) [unit]."""
    return np.maximum(np.maximum(new - high, low - new), 0.0)


@dataclass(frozen=True)
class SignalEnvelope:
    """The envelope check of one signal.

    Attributes
    ----------
    ratio : float
        Worst excursion outside the gold's ±time range over the tolerance there [1]; the
        check passes when it is at most 1.
    worst_index : int
        The grid sample of that worst ratio.
    excursion : float
        The excursion there [unit].
    tolerance : float
        ``reltol·|gold| + abstol`` there [unit].
    outside : int
        Samples outside the band.
    lower, upper : array
        The band [unit].
    """

    ratio: float
    worst_index: int
    excursion: float
    tolerance: float
    outside: int
    lower: Array = field(repr=False)
    upper: Array = field(repr=False)


def envelope(
    new: Array,
    gold: Array,
    step_s: float,
    time_tolerance_s: float,
    reltol: float,
    abstol: float,
) -> SignalEnvelope:
    """Check that ``new`` stays inside the gold's band.

    Parameters
    ----------
    new, gold : array
        Signals on the same uniform grid [unit].
    step_s : float
        Grid spacing [s].
    time_tolerance_s : float
        How far in time an edge may move [s].
    reltol : float
        Relative part of the band's half-width, of ``|gold|`` [1].
    abstol : float
        Absolute part of the band's half-width [unit].

    Returns
    -------
    SignalEnvelope
    """
    low, high = gold_range(gold, step_s, time_tolerance_s)
    tol = reltol * np.abs(gold) + abstol
    if np.any(tol <= 0):
        raise ValueError("reltol·|gold| + abstol must be positive at every sample")
    out = excursion(new, low, high)
    ratios = out / tol
    worst = int(np.argmax(ratios))
    return SignalEnvelope(
        ratio=float(ratios[worst]),
        worst_index=worst,
        excursion=float(out[worst]),
        tolerance=float(tol[worst]),
        outside=int(np.count_nonzero(ratios > 1.0)),
        lower=low - tol,
        upper=high + tol,
    )


def value_error(new: float | None, gold: float | None) -> float:
    """``|new − gold|`` [unit]; 0 when both are None (e.g. t95 never reached in either),
    infinite when only one is."""
    if new is None and gold is None:
        return 0.0
    if new is None or gold is None or not (math.isfinite(new) and math.isfinite(gold)):
        return math.inf
    return abs(new - gold)


def value_tolerance(gold: float | None, reltol: float, abstol: float) -> float:
    """``abstol + reltol·|gold|`` [unit]."""
    return abstol + (reltol * abs(gold) if gold is not None and math.isfinite(gold) else 0.0)


# Tolerances from measured noise -------------------------------------------------------------
def abstol_for_rms(
    diffs: Sequence[Array], gold: Array, reltol: float, factor: float, floor: float
) -> float:
    """The least ``abstol`` [unit] at which every perturbed run's normalised RMS error is
    at most ``1/factor``, and at least ``floor``.

    Parameters
    ----------
    diffs : sequence of array
        Perturbed run less the gold, one array per perturbation [unit].
    gold : array
        The gold [unit].
    reltol : float
        The relative part, fixed [1].
    factor : float
        How far above the noise the tolerance sits [1].
    floor : float
        Least abstol [unit].
    """

    def worst(a: float) -> float:
        scale = reltol * np.abs(gold) + a
        return max(float(np.sqrt(np.mean((d / scale) ** 2))) for d in diffs)

    if not diffs:
        return floor
    high = factor * max(rms(d) for d in diffs)
    target = 1.0 / factor
    if high <= 0.0:
        return floor
    if reltol > 0 and worst(0.0 + 1e-300) <= target:
        return floor
    low = 0.0
    for _ in range(80):
        mid = 0.5 * (low + high)
        if mid > 0 and worst(mid) <= target:
            high = mid
        else:
            low = mid
    return max(high, floor)


def abstol_for_envelope(
    excursions: Sequence[Array], gold: Array, reltol: float, factor: float, floor: float
) -> float:
    """The least ``abstol`` [unit] at which every perturbed run's excursion outside the
    gold's ±time range is at most ``1/factor`` of the band, and at least ``floor``.

    ``excursions`` are :func:`excursion` of each perturbed run against the gold's range.
    """
    need = 0.0
    for e in excursions:
        need = max(need, float(np.max(factor * e - reltol * np.abs(gold))))
    return max(need, floor)


def abstol_for_value(
    errors: Sequence[float], gold: float | None, reltol: float, factor: float, floor: float
) -> float:
    """The least ``abstol`` [unit] at which each perturbed run's error is at most
    ``1/factor`` of its tolerance, and at least ``floor``; an infinite error (the value
    exists in one run only) is left out."""
    finite = [e for e in errors if math.isfinite(e)]
    if not finite:
        return floor
    rel = reltol * abs(gold) if gold is not None and math.isfinite(gold) else 0.0
    return max(factor * max(finite) - rel, floor)


# Outcomes ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Outcome:
    """One check of one item of a case.

    Attributes
    ----------
    case : str
        The case's name.
    kind : str
        One of :data:`KINDS`.
    item : str
        The signal, point or metric (``v(vc1)``, ``ch1.t95_s``).
    passed : bool
    error : float
        What the check measured: the normalised RMS [1] (rms), the worst excursion outside
        the gold's range [unit] (envelope), ``|new − gold|`` [unit] (point, metric).
    tolerance : float
        What it was allowed, in the same terms: 1 (rms), the band's half-width at the worst
        sample [unit] (envelope), ``abstol + reltol·|gold|`` [unit] (point, metric).
    unit : str
    detail : str
        The rest of the line: the raw RMS and the tolerance's parts, where the worst sample
        is, the gold and new values.
    """

    case: str
    kind: str
    item: str
    passed: bool
    error: float
    tolerance: float
    unit: str = ""
    detail: str = ""

    def line(self) -> str:
        """One line: pass or fail, the case, the check, its error and its tolerance."""
        verdict = "pass" if self.passed else "FAIL"
        if self.kind == "run":
            return f"{verdict} {self.case}: {self.item}: {self.detail}"
        if self.kind == "rms":
            measured = f"normalised rms error {_num(self.error)} (tolerance {_num(self.tolerance)})"
        else:
            measured = (
                f"error {format_value(self.error, self.unit)} "
                f"(tolerance {format_value(self.tolerance, self.unit)})"
            )
        tail = f"; {self.detail}" if self.detail else ""
        return f"{verdict} {self.case}: {self.kind} {self.item}: {measured}{tail}"


def _num(value: float) -> str:
    if not math.isfinite(value):
        return str(value)
    return f"{value:.3g}"


_PREFIXES = ((1e-15, "f"), (1e-12, "p"), (1e-9, "n"), (1e-6, "u"), (1e-3, "m"), (1.0, ""))


def format_value(value: float | None, unit: str) -> str:
    """``value`` with an SI prefix on ``unit`` (``0.6915 ms``, ``44.8 uJ``); plain for a
    unitless value or an infinite one."""
    if value is None:
        return "none"
    if not math.isfinite(value):
        return f"{value} {unit}".strip()
    if unit in ("", "1"):
        return f"{value:.4g}"
    magnitude = abs(value)
    scale, prefix = 1.0, ""
    if magnitude >= 1e3 and unit in ("V", "A", "J", "s", "m", "W"):
        scale, prefix = 1e3, "k"
    elif magnitude > 0:
        for s, p in _PREFIXES:
            if magnitude >= s * 0.9995:
                scale, prefix = s, p
    return f"{value / scale:.4g} {prefix}{unit}"


# JUnit XML -------------------------------------------------------------------------------------
def junit_xml(outcomes: Sequence[Outcome], times_s: dict[str, float] | None = None) -> str:
    """JUnit XML of the outcomes: one ``testsuite`` per case, one ``testcase`` per check,
    a ``failure`` element (its message the check's line) for each failed one.

    Parameters
    ----------
    outcomes : sequence of Outcome
    times_s : dict, optional
        Wall time of each case [s] (the suite's ``time``).
    """
    times_s = times_s or {}
    root = ET.Element("testsuites", name="drive-sim check")
    cases: dict[str, list[Outcome]] = {}
    for o in outcomes:
        cases.setdefault(o.case, []).append(o)
    total = failed = 0
    for case, items in cases.items():
        bad = sum(not o.passed for o in items)
        suite = ET.SubElement(
            root,
            "testsuite",
            name=case,
            tests=str(len(items)),
            failures=str(bad),
            errors="0",
            time=f"{times_s.get(case, 0.0):.3f}",
        )
        for o in items:
            test = ET.SubElement(
                suite, "testcase", classname=f"drive-sim.check.{case}", name=f"{o.kind} {o.item}"
            )
            if not o.passed:
                failure = ET.SubElement(test, "failure", message=o.line(), type=o.kind)
                failure.text = o.line()
            else:
                ET.SubElement(test, "system-out").text = o.line()
        total += len(items)
        failed += bad
    root.set("tests", str(total))
    root.set("failures", str(failed))
    root.set("errors", "0")
    ET.indent(root)
    return ET.tostring(root, encoding="unicode", xml_declaration=True) + "\n"
