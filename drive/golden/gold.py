"""A golden case's gold: the files (``<case>.gold.json`` and ``.gold.npz``), the comparison
of a new sample with them, and the derivation of each check's tolerance from perturbed
runs (``drive-sim check --update``)."""

from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import math
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from drive import io as dio
from drive import provenance
from drive.errors import DriveError
from drive.golden import compare as check
from drive.golden import sample as sample_mod
from drive.golden.case import (
    DEFAULT_FLOOR_REL,
    DEFAULT_TIME_TOLERANCE_PWM_PERIODS,
    FORMAT_VERSION,
    GoldenCase,
    MetricSpec,
    Perturbation,
    PointSpec,
    Progress,
    SignalSpec,
)
from drive.golden.sample import Sample
from drive.scene.model import Scene


@dataclass(frozen=True)
class CheckTolerance:
    """The tolerance of one check: ``abstol + reltol·|gold|`` (per sample for signals)."""

    reltol: float
    abstol: float
    unit: str = ""
    how: str = ""
    """``fixed`` (the case says), ``derived`` (factor × the noise) or ``floor``."""
    noise: float | None = None
    """The worst perturbed run's error, in the check's own terms (the RMS difference or
    excursion for signals) [unit]."""
    worst: str = ""
    """The perturbation that made it."""
    per_perturbation: dict[str, float] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        """JSON form."""
        return sample_mod.jsonable(dataclasses.asdict(self))


@dataclass
class Gold:
    """A case's gold: the nominal run's sample and the tolerance of every check."""

    sample: Sample
    tolerances: dict[str, CheckTolerance]
    record: dict[str, Any]
    """What made it (versions, commit, date, the derivation's perturbations)."""


def read_gold(case: GoldenCase) -> Gold | None:
    """The case's gold, or None when it has none yet; a :class:`DriveError` when its
    files do not belong together or cannot be read (not JSON, a missing key, a broken
    npz), naming the file."""
    if not case.gold_json.exists():
        return None
    try:
        return _read_gold(case)
    except DriveError:
        raise
    except (
        OSError,
        ValueError,
        KeyError,
        TypeError,
        AttributeError,
        EOFError,
        OverflowError,
        RecursionError,
    ) as err:
        raise DriveError(
            f"{case.gold_json} (or {case.gold_npz.name} beside it) cannot be read: "
            f"{type(err).__name__}: {err}; regenerate both with drive-sim check --update "
            f"{case.name}"
        ) from None


def _read_gold(case: GoldenCase) -> Gold:
    record = json.loads(case.gold_json.read_text(encoding="utf-8"))
    if not isinstance(record, dict):
        raise TypeError("the record is not a JSON object")
    if record.get("format") != FORMAT_VERSION:
        raise DriveError(
            f"{case.gold_json}: gold format {record.get('format')}, this drive-sim reads "
            f"{FORMAT_VERSION}: regenerate it with drive-sim check --update {case.name}"
        )
    blob = case.gold_npz.read_bytes() if case.gold_npz.exists() else b""
    digest = hashlib.sha256(blob).hexdigest()
    if digest != record.get("npz_sha256"):
        raise DriveError(
            f"{case.gold_npz} does not match {case.gold_json.name} (missing or from another "
            f"update): regenerate both with drive-sim check --update {case.name}"
        )
    with np.load(io.BytesIO(blob)) as data:
        time_s = np.asarray(data["time_s"], dtype=float)
        signals = {
            s.name: np.asarray(data[s.name], dtype=float) for s in case.signals if s.name in data
        }
    tolerances = {
        key: CheckTolerance(
            reltol=float(t["reltol"]),
            abstol=float(t["abstol"]),
            unit=t.get("unit", ""),
            how=t.get("how", ""),
            noise=t.get("noise"),
            worst=t.get("worst", ""),
            per_perturbation=t.get("per_perturbation", {}),
        )
        for key, t in record.get("tolerances", {}).items()
    }
    sample = Sample(
        time_s,
        signals,
        dict(record.get("points", {})),
        dict(record.get("metrics", {})),
        dict(record.get("made_by", {})),
    )
    return Gold(sample, tolerances, record)


def write_gold(case: GoldenCase, gold: Gold) -> tuple[int, int]:
    """Write the gold's two files atomically; returns their sizes [bytes]."""
    arrays: dict[str, np.ndarray] = {"time_s": gold.sample.time_s.astype(np.float64)}
    dtypes = {}
    for s in case.signals:
        values = gold.sample.signals[s.name]
        smallest = min(
            (t.abstol for k, t in gold.tolerances.items() if k.endswith(f" {s.name}")),
            default=0.0,
        )
        single = values.astype(np.float32)
        rounding = float(np.max(np.abs(single.astype(np.float64) - values)))
        keep = single if rounding <= 1e-3 * smallest else values
        arrays[s.name] = keep
        dtypes[s.name] = str(keep.dtype)
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)  # type: ignore[arg-type]
    blob = buffer.getvalue()
    record = dict(gold.record)
    record.update(
        {
            "format": FORMAT_VERSION,
            "case": case.name,
            "case_spec": case_spec(case),
            "npz": case.gold_npz.name,
            "npz_sha256": hashlib.sha256(blob).hexdigest(),
            "signal_dtypes": dtypes,
            "grid": {
                "points": int(gold.sample.time_s.size),
                "step_s": gold.sample.step_s,
                "length_s": float(gold.sample.time_s[-1]),
            },
            "made_by": sample_mod.jsonable(gold.sample.info),
            "points": sample_mod.jsonable(gold.sample.points),
            "metrics": sample_mod.jsonable(
                {m.name: gold.sample.metrics.get(m.name) for m in case.metrics}
            ),
            "tolerances": {k: t.as_dict() for k, t in gold.tolerances.items()},
        }
    )
    text = json.dumps(record, indent=2) + "\n"
    dio.write_bytes_atomic(case.gold_npz, blob)
    dio.write_text_atomic(case.gold_json, text)
    return len(text.encode()), len(blob)


def case_spec(case: GoldenCase) -> dict[str, Any]:
    """What of a case file shapes its gold (the scene, window, grid, the signals' and
    points' definitions), as JSON; tolerances and perturbations aside."""
    spec = dataclasses.asdict(case)
    keep = ("scene", "stress_corner", "changes", "fidelity", "preset", "window", "grid_points")
    out: dict[str, Any] = {k: spec[k] for k in keep}
    out["signals"] = {s["name"]: {"average_s": s["average_s"]} for s in spec["signals"]}
    out["points"] = {
        p["name"]: {k: p[k] for k in ("signal", "at", "time_s", "offset_s", "cycle", "average_s")}
        for p in spec["points"]
    }
    result: dict[str, Any] = sample_mod.jsonable(out)
    return result


def case_changes(case: GoldenCase, gold: Gold) -> list[str]:
    """What of the case file changed since its gold was made (so the gold may no longer
    answer it: run ``--update``)."""
    old = gold.record.get("case_spec")
    if old is None:
        return []
    new = case_spec(case)
    found = []
    for key, value in new.items():
        if key in ("signals", "points"):
            for name, definition in value.items():
                if name in old.get(key, {}) and old[key][name] != definition:
                    found.append(f"{key} {name!r}: {old[key][name]} -> {definition}")
        elif old.get(key) != value:
            found.append(f"{key} {old.get(key)!r} -> {value!r}")
    return found


def compare(case: GoldenCase, gold: Gold, new: Sample) -> list[check.Outcome]:
    """Every check of the case: the new sample against the gold, one outcome each."""
    out: list[check.Outcome] = []
    same_grid = gold.sample.time_s.size == new.time_s.size and abs(
        float(gold.sample.time_s[-1]) - float(new.time_s[-1])
    ) <= 1e-9 * max(float(gold.sample.time_s[-1]), 1e-12)
    for s in case.signals:
        for kind in s.checks:
            key = f"{kind} {s.name}"
            fixed = s.rms_abstol if kind == "rms" else s.envelope_abstol
            tol = _tolerance(gold, key, s.reltol, fixed)
            if tol is None or s.name not in gold.sample.signals:
                out.append(_missing(case, kind, s.name, "no gold for it: run --update"))
                continue
            if not same_grid:
                out.append(
                    _missing(
                        case,
                        kind,
                        s.name,
                        f"the window is {new.time_s[-1] * 1e3:.4g} ms, the gold's "
                        f"{gold.sample.time_s[-1] * 1e3:.4g} ms (the scene's period or "
                        "cycles changed)",
                    )
                )
                continue
            g, n = gold.sample.signals[s.name], new.signals[s.name]
            if kind == "rms":
                e = check.normalised_rms(n, g, tol.reltol, tol.abstol)
                detail = (
                    f"rms difference {check.format_value(check.rms(n - g), s.unit)}, "
                    f"each sample allowed {_tolerance_text(tol, s.unit)}"
                )
                out.append(check.Outcome(case.name, kind, s.name, e <= 1.0, e, 1.0, s.unit, detail))
            else:
                time_tol = signal_time_tolerance_s(s, gold.sample.info.get("scene"))
                env = check.envelope(n, g, gold.sample.step_s, time_tol, tol.reltol, tol.abstol)
                t_worst = float(gold.sample.time_s[env.worst_index])
                detail = (
                    f"band {_tolerance_text(tol, s.unit)} around the gold's range over "
                    f"±{check.format_value(time_tol, 's')}; worst at "
                    f"{check.format_value(t_worst, 's')}, {env.outside} of {n.size} samples "
                    "outside"
                )
                out.append(
                    check.Outcome(
                        case.name,
                        kind,
                        s.name,
                        env.ratio <= 1.0,
                        env.excursion,
                        env.tolerance,
                        s.unit,
                        detail,
                    )
                )
    for p in case.points:
        out.append(_value_outcome(case, "point", p, gold, gold.sample.points, new.points))
    for m in case.metrics:
        out.append(_value_outcome(case, "metric", m, gold, gold.sample.metrics, new.metrics))
    return out


def _tolerance(gold: Gold, key: str, reltol: float, fixed: float | None) -> CheckTolerance | None:
    """The tolerance of a check: the case's own where it fixes one (a change to it takes
    effect at once), else the gold's derived one."""
    tol = gold.tolerances.get(key)
    if fixed is None or tol is None:
        return tol
    return dataclasses.replace(tol, reltol=reltol, abstol=fixed, how="fixed")


def _tolerance_text(tol: CheckTolerance, unit: str) -> str:
    parts = [check.format_value(tol.abstol, unit)]
    if tol.reltol:
        parts.append(f"{tol.reltol:.3g}·|gold|")
    return " + ".join(parts)


def _missing(case: GoldenCase, kind: str, item: str, why: str) -> check.Outcome:
    return check.Outcome(case.name, kind, item, False, math.inf, 0.0, "", why)


def _value_outcome(
    case: GoldenCase,
    kind: str,
    spec: PointSpec | MetricSpec,
    gold: Gold,
    gold_values: dict[str, float | None],
    new_values: dict[str, float | None],
) -> check.Outcome:
    name, unit = spec.name, spec.unit
    key = f"{kind} {name}"
    tol = _tolerance(gold, key, spec.reltol, spec.abstol)
    if tol is None or name not in gold_values:
        return _missing(case, kind, name, "no gold for it: run --update")
    g, n = gold_values[name], new_values.get(name)
    error = check.value_error(n, g)
    allowed = check.value_tolerance(g, tol.reltol, tol.abstol)
    detail = f"gold {check.format_value(g, unit)}, new {check.format_value(n, unit)}"
    return check.Outcome(case.name, kind, name, error <= allowed, error, allowed, unit, detail)


def signal_time_tolerance_s(s: SignalSpec, scene_table: dict[str, Any] | None) -> float:
    """The envelope's time tolerance of a signal [s]: the case's, or
    :data:`DEFAULT_TIME_TOLERANCE_PWM_PERIODS` of the fastest active channel's PWM period
    in the scene that made the gold (``scene_table``, as in :attr:`Sample.info`)."""
    if s.time_tolerance_s is not None:
        return s.time_tolerance_s
    channels = (scene_table or {}).get("channels", [])
    rates = [
        c.get("charge", {}).get("pwm_frequency_Hz", 250e3)
        for c in channels
        if c.get("active", True)
    ] or [250e3]
    return DEFAULT_TIME_TOLERANCE_PWM_PERIODS / max(rates)


BUDGET_METRICS = ("charge_deficit", "v_c_peak_V", "stroke_pp_m")


def outside_budget(
    scene: Scene, nominal: Sample, perturbed: Sample, override: Sequence[tuple[str, float]] = ()
) -> list[str]:
    """How a perturbed run's charge deficit, V_C peak or stroke leaves the scene's accuracy
    budget (``[tolerance]``, with the case's ``[derive] budget`` over it) against the nominal
    run; empty when it stays inside."""
    budget = dataclasses.replace(scene.tolerance, **dict(override))
    problems = []
    for key, a in nominal.metrics.items():
        head, _, name = key.partition(".")
        if not head.startswith("ch") or name not in BUDGET_METRICS:
            continue
        b = perturbed.metrics.get(key)
        if a is None or b is None:
            continue
        if name == "charge_deficit":
            moved, allowed, shown = abs(b - a) * 100, budget.charge_deficit_pp, "pp"
        elif name == "v_c_peak_V":
            moved, allowed, shown = abs(b - a) / abs(a) * 100, budget.v_c_peak_rel * 100, "%"
        else:
            ref = nominal.metrics.get(f"{head}.reference_stroke_pp_m") or 0.0
            base = max(abs(a), 0.01 * abs(ref))
            if base <= 0:
                continue
            moved, allowed, shown = abs(b - a) / base * 100, budget.stroke_rel * 100, "%"
        if moved > allowed:
            problems.append(f"{key} moved {moved:.3g} {shown} > budget {allowed:.3g} {shown}")
    return problems


def derive(
    case: GoldenCase, nominal: Sample, perturbed: Sequence[tuple[Perturbation, Sample]]
) -> dict[str, CheckTolerance]:
    """The tolerance of every check of a case from the perturbed runs' spread about the
    nominal one (fixed ones as the case says). Perturbations outside the budget must have
    been left out by the caller (:func:`outside_budget`)."""
    f = case.factor
    tols: dict[str, CheckTolerance] = {}
    for s in case.signals:
        g = nominal.signals[s.name]
        floor = s.floor if s.floor is not None else DEFAULT_FLOOR_REL * float(np.max(np.abs(g)))
        floor = max(floor, 1e-30)
        diffs = {p.name: smp.signals[s.name] - g for p, smp in perturbed}
        if "rms" in s.checks:
            per = {k: check.rms(d) for k, d in diffs.items()}
            if s.rms_abstol is not None:
                tols[f"rms {s.name}"] = _fixed(s.reltol, s.rms_abstol, s.unit, per)
            else:
                a = check.abstol_for_rms(list(diffs.values()), g, s.reltol, f, floor)
                tols[f"rms {s.name}"] = _derived(s.reltol, a, floor, s.unit, per)
        if "envelope" in s.checks:
            time_tol = signal_time_tolerance_s(s, nominal.info.get("scene"))
            low, high = check.gold_range(g, nominal.step_s, time_tol)
            exc = {p.name: check.excursion(smp.signals[s.name], low, high) for p, smp in perturbed}
            per = {k: float(np.max(e)) for k, e in exc.items()}
            if s.envelope_abstol is not None:
                tols[f"envelope {s.name}"] = _fixed(s.reltol, s.envelope_abstol, s.unit, per)
            else:
                a = check.abstol_for_envelope(list(exc.values()), g, s.reltol, f, floor)
                tols[f"envelope {s.name}"] = _derived(s.reltol, a, floor, s.unit, per)
    for kind, specs, values in (
        ("point", case.points, lambda smp: smp.points),
        ("metric", case.metrics, lambda smp: smp.metrics),
    ):
        for spec in specs:
            g_value = values(nominal).get(spec.name)
            per = {
                p.name: check.value_error(values(smp).get(spec.name), g_value)
                for p, smp in perturbed
            }
            scale = abs(g_value) if g_value is not None and math.isfinite(g_value) else 0.0
            floor = spec.floor if spec.floor is not None else DEFAULT_FLOOR_REL * scale
            floor = max(floor, 1e-30)
            if spec.abstol is not None:
                tols[f"{kind} {spec.name}"] = _fixed(spec.reltol, spec.abstol, spec.unit, per)
            else:
                a = check.abstol_for_value(list(per.values()), g_value, spec.reltol, f, floor)
                tols[f"{kind} {spec.name}"] = _derived(spec.reltol, a, floor, spec.unit, per)
    return tols


def _fixed(reltol: float, abstol: float, unit: str, per: dict[str, float]) -> CheckTolerance:
    worst = max(per, key=lambda k: per[k]) if per else ""
    return CheckTolerance(reltol, abstol, unit, "fixed", per.get(worst), worst, per)


def _derived(
    reltol: float, abstol: float, floor: float, unit: str, per: dict[str, float]
) -> CheckTolerance:
    worst = max(per, key=lambda k: per[k]) if per else ""
    how = "floor" if abstol <= floor * (1 + 1e-12) else "derived"
    return CheckTolerance(reltol, abstol, unit, how, per.get(worst), worst, per)


def update(case: GoldenCase, progress: Progress | None = None) -> tuple[Gold, list[str]]:
    """Run the case and its perturbations, derive every tolerance and make the new gold
    (not written: :func:`write_gold`); returns it with the notes of the derivation (the
    perturbations left out and why)."""
    say = progress or (lambda _: None)
    scene = sample_mod.case_scene(case)
    began = time.perf_counter()
    say(f"{case.name}: the gold run")
    nominal = sample_mod.run_case(case, progress=progress)
    kept: list[tuple[Perturbation, Sample]] = []
    notes: list[str] = []
    record_runs = []
    for p in case.perturbations:
        if p.nudge_V and not (scene.duration.mode == "steady_state" and scene.duration.warm_start):
            notes.append(f"perturbation {p.name!r} skipped: the scene has no warm start to nudge")
            continue
        say(f"{case.name}: perturbed run {p.name!r}")
        smp = sample_mod.run_case(case, p, progress=progress)
        problems = outside_budget(scene, nominal, smp, case.budget)
        entry = {"perturbation": dataclasses.asdict(p), "wall_s": smp.info.get("wall_s")}
        if problems:
            notes.append(
                f"perturbation {p.name!r} left out, not noise within the "
                + ("case's [derive] budget: " if case.budget else "scene's budget: ")
                + "; ".join(problems)
            )
            entry["left_out"] = problems
        else:
            kept.append((p, smp))
        record_runs.append(entry)
    if not kept:
        notes.append("no perturbation kept: every derived tolerance is its floor")
    tolerances = derive(case, nominal, kept)
    record = {
        "description": case.description,
        "how": (
            f"each abstol is the least at which the worst of the kept perturbed runs uses "
            f"1/{case.factor:g} of its tolerance (factor {case.factor:g} above the noise), "
            "never below its floor; fixed ones as the case file says; perturbations whose "
            "charge deficit, V_C peak or stroke moved beyond the "
            + (
                "case's [derive] budget (over the scene's [tolerance]) "
                if case.budget
                else "scene's [tolerance] budget "
            )
            + "are left out"
        ),
        "factor": case.factor,
        "budget": dict(case.budget) or None,
        "perturbations": record_runs,
        "notes": notes,
        "machine": _machine(),
        "update_wall_s": time.perf_counter() - began,
    }
    return Gold(nominal, tolerances, record), notes


def _machine() -> dict[str, str]:
    """The commit, versions and machine of an update (as the bench records them)."""

    return provenance.machine("drive", "spice")


FLOAT32_ROUNDING = 2.0**-23
"""Relative rounding of a float32 gold sample [1]: a signal that moved less is unchanged."""


def _moved(a: float | None, b: float | None, unit: str) -> str:
    """``unchanged at x`` or ``x -> y (+d)``."""
    if a == b or (a is not None and b is not None and math.isclose(a, b, rel_tol=1e-12)):
        return f"unchanged at {check.format_value(b, unit)}"
    shown = "" if unit in ("", "1") else f" {unit}"
    delta = f" ({b - a:+.3g}{shown})" if a is not None and b is not None else ""
    return f"{check.format_value(a, unit)} -> {check.format_value(b, unit)}{delta}"


def changes(case: GoldenCase, old: Gold | None, new: Gold) -> list[str]:
    """What an update changed, per item: the old and new gold value (a signal: how far it
    moved) and tolerance, each ``unchanged`` where it is."""
    if old is None:
        return [f"{case.name}: new gold ({len(new.tolerances)} checks)"]
    lines = []
    for s in case.signals:
        a, b = old.sample.signals.get(s.name), new.sample.signals.get(s.name)
        if a is None or b is None or a.shape != b.shape:
            moved = "new signal" if a is None else "grid changed"
        else:
            d = np.abs(b - a)
            if np.all(d <= 2 * FLOAT32_ROUNDING * np.abs(a)):
                moved = "unchanged (within the float32 gold's rounding)"
            else:
                moved = (
                    f"moved by rms {check.format_value(check.rms(b - a), s.unit)}, "
                    f"at most {check.format_value(float(np.max(d)), s.unit)}"
                )
        tol = []
        for kind in s.checks:
            key = f"{kind} {s.name}"
            t_old, t_new = old.tolerances.get(key), new.tolerances[key]
            was = t_old.abstol if t_old else None
            tol.append(f"{kind} abstol {_moved(was, t_new.abstol, s.unit)}")
        lines.append(f"{case.name}: signal {s.name}: {moved}; " + ", ".join(tol))
    for kind, specs, get in (
        ("point", case.points, lambda g: g.sample.points),
        ("metric", case.metrics, lambda g: g.sample.metrics),
    ):
        for spec in specs:
            key = f"{kind} {spec.name}"
            t_old, t_new = old.tolerances.get(key), new.tolerances[key]
            a, b = get(old).get(spec.name), get(new).get(spec.name)
            u = spec.unit
            was = t_old.abstol if t_old else None
            lines.append(
                f"{case.name}: {kind} {spec.name}: {_moved(a, b, u)}; "
                f"abstol {_moved(was, t_new.abstol, u)}"
            )
    return lines


def scene_differences(gold: Gold, new: Sample) -> list[str]:
    """The scene fields whose values differ between the gold's run and the new one."""
    a = gold.sample.info.get("scene") or {}
    b = new.info.get("scene") or {}
    found: list[str] = []

    def walk(x: Any, y: Any, path: str) -> None:
        if isinstance(x, dict) and isinstance(y, dict):
            for k in sorted(set(x) | set(y)):
                walk(x.get(k), y.get(k), f"{path}.{k}" if path else k)
        elif isinstance(x, list) and isinstance(y, list) and len(x) == len(y):
            for k, (u, v) in enumerate(zip(x, y, strict=True)):
                walk(u, v, f"{path}.{k}")
        elif x != y:
            found.append(f"{path} {x!r} -> {y!r}")

    walk(a, b, "")
    return found


def provenance_notes(gold: Gold, new: Sample) -> list[str]:
    """What differs in how the gold and the new run were made (scene, versions, level)."""
    notes = []
    diff = scene_differences(gold, new)
    if diff:
        shown = "; ".join(diff[:6]) + ("; ..." if len(diff) > 6 else "")
        notes.append(f"the scene differs from the gold's: {shown}")
    for key in ("fidelity", "preset", "tool_version", "ngspice_version"):
        a, b = gold.sample.info.get(key), new.info.get(key)
        if a != b:
            notes.append(f"{key} {a} (gold) -> {b} (now)")
    return notes


def total_size(cases: Iterable[GoldenCase]) -> int:
    """Bytes of the cases' gold files."""
    return sum(p.stat().st_size for c in cases for p in (c.gold_json, c.gold_npz) if p.exists())
