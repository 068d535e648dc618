"""The fidelity ladder: which level and preset a scene runs at under ``fidelity = "auto"``.

Levels, cheapest first (:data:`LEVELS`):

* ``reduced``: the per-pulse energy map in Python (:mod:`drive.levels.reduced`);
* ``averaged``: ngspice with each flyback averaged over its PWM period (:mod:`drive.levels.averaged`);
* ``switch``: ngspice with simplified switches and diodes (``spice/switch/``);
* ``device``: ngspice with the full device models (``spice/``).

``auto`` picks the cheapest (level, preset) whose error, as measured by ``drive-sim bench``
against each bench scene's reference and taken at its worst over the bench scenes, stays
within the scene's :class:`~drive.scene.model.Tolerance` for the outputs the scene asks for. The
measured errors ship with the package (``drive/data/ladder.json``, written by a full bench
run: ``drive-sim bench`` writes ``reports/bench/ladder.json``, which is copied here). A scene
that asks for part stress or an energy audit always gets device models: only they resolve
the drain spike, the diode's breakdown and the rail's branch currents. A level that was not
benchmarked (no rung in the data) is never chosen, nor is a rung of a level this version
does not know.
"""

from __future__ import annotations

import dataclasses
import functools
import json
from collections.abc import Callable
from dataclasses import dataclass
from importlib import resources
from typing import Any

from drive.scene import model as scene_mod
from drive.scene import paths as scenepath
from drive.scene.model import Scene

LEVELS = ("reduced", "averaged", "switch", "device")
"""The fidelity levels, cheapest and coarsest first; rungs of equal measured speed are taken
in this order."""

METRICS = {
    "charge_deficit": ("err_charge_deficit_pp", "charge_deficit_pp", "pp"),
    "v_c_peak": ("err_v_c_peak_rel", "v_c_peak_rel", "%"),
    "stroke": ("err_stroke_floored", "stroke_rel", "%"),
}
"""metric → (column of the bench's error table, field of the scene's Tolerance, unit shown)."""


STRESS_BUDGETS: dict[str, float] = {
    "err_energy_per_cycle_rel": 2e-2,
    "err_primary_peak_rel": 3e-2,
    "err_d1_reverse_peak_rel": 3e-2,
    "err_q1_vds_peak_rel": 3e-2,
}
"""What a part-stress answer must meet against the bench's reference, worst over its scenes
(relative): 2 % on the energy per cycle, 3 % on Q1's peak current, D1's peak reverse voltage
and Q1's peak drain voltage, the figures the stress lines judge against the 2N7002K's and
the CMSD2004S's ratings. ``auto`` runs a scene that asks for part stress at the fastest
device-level preset within them (:func:`stress_preset`)."""

STRESS_DEFAULT_PRESET = "stress"
"""The preset a part-stress scene runs at when the shipped bench data has no stress scores:
the one made for them (on the quick bench ``accurate`` missed them, Q1's peak drain voltage
14 % low, and ``stress`` met them; docs/fidelity-and-bench.md)."""


def _shown(metric: str, value: float) -> str:
    unit = METRICS[metric][2]
    return f"{metric} {value * (100 if unit == '%' else 1):.3g} {unit}"


@dataclass(frozen=True)
class Choice:
    """The level and preset a scene runs at, and why."""

    fidelity: str
    preset: str
    reason: str


@dataclass(frozen=True)
class Rung:
    """One (level, preset) with its worst measured error over the bench scenes."""

    fidelity: str
    preset: str
    errors: dict[str, float]
    """Error column (as in results.csv) → worst value over the bench scenes."""
    speedup_vs_accurate: float
    """Median over the bench scenes of the device/accurate wall time over this one's [1]."""
    scenes: int
    stress_errors: dict[str, float | None] = dataclasses.field(default_factory=dict)
    """Stress column (:data:`STRESS_BUDGETS`) → worst value over the bench scenes (None: the
    level has no such node; inf: a scene missed it); empty in data from before the scores."""


def load_rungs(data: dict[str, Any] | None = None) -> list[Rung]:
    """The measured rungs of the known levels (:data:`LEVELS`), fastest first (from the
    package's ``data/ladder.json``)."""
    if data is None:
        try:
            text = (resources.files("drive") / "data" / "ladder.json").read_text()
        except FileNotFoundError:
            return []
        data = json.loads(text)
    rungs = [
        Rung(
            fidelity=r["fidelity"],
            preset=r["preset"],
            errors={k: float(v) for k, v in r["errors"].items()},
            speedup_vs_accurate=float(r["speedup_vs_accurate"]),
            scenes=int(r["scenes"]),
            stress_errors={
                k: None if v is None else float(v) for k, v in r.get("stress_errors", {}).items()
            },
        )
        for r in data.get("rungs", [])
        if r.get("fidelity") in LEVELS
    ]
    return sorted(rungs, key=lambda r: (-r.speedup_vs_accurate, LEVELS.index(r.fidelity)))


def asked_metrics(scene: Scene) -> list[str]:
    """The metrics whose error a scene's outputs depend on."""
    names = ["charge_deficit", "v_c_peak"]
    if scene.outputs.stroke:
        names.append("stroke")
    return names


def choose(scene: Scene, rungs: list[Rung] | None = None, *, keep_preset: bool = False) -> Choice:
    """The fidelity level and preset a scene runs at.

    An explicit ``scene.fidelity`` is kept as it is (with ``scene.preset``). Under ``auto``
    the preset is chosen too, unless ``keep_preset`` (the user named one): then only
    ngspice levels at ``scene.preset`` are weighed."""
    if scene.fidelity != "auto":
        return Choice(scene.fidelity, scene.preset, f"{scene.fidelity} models, as the scene asks")
    if scene.outputs.stress and not keep_preset:
        preset, why = stress_preset(load_rungs() if rungs is None else rungs)
        return Choice(
            "device",
            preset,
            f"the scene asks for part stress: device models at preset {preset}, {why}",
        )
    if scene.outputs.stress or scene.outputs.energy_audit:
        asked = "part stress" if scene.outputs.stress else "an energy audit"
        return Choice(
            "device",
            scene.preset,
            f"the scene asks for {asked}: device models at preset {scene.preset}",
        )
    unlike = _unlike_the_bench(scene)
    if unlike:
        return Choice(
            "device",
            scene.preset,
            f"the bench measured no level on {unlike}: device models at preset {scene.preset}",
        )
    if scene.preset == "reference":
        return Choice("device", "reference", "the scene asks for the reference preset")
    rungs = load_rungs() if rungs is None else [r for r in rungs if r.fidelity in LEVELS]
    if not rungs:
        return Choice(
            "device",
            scene.preset,
            f"no benchmark data shipped: device models at preset {scene.preset}",
        )
    wanted = asked_metrics(scene)
    if keep_preset:
        rungs = [r for r in rungs if r.preset == scene.preset]
    for rung in rungs:
        misses = []
        for metric in wanted:
            column, tol_field, _ = METRICS[metric]
            limit = getattr(scene.tolerance, tol_field)
            measured = rung.errors.get(column)
            if measured is None or not measured <= limit:
                misses.append(metric)
        if not misses:
            shown = ", ".join(_shown(m, rung.errors[METRICS[m][0]]) for m in wanted)
            label = "reduced" if rung.fidelity == "reduced" else f"{rung.fidelity}/{rung.preset}"
            return Choice(
                rung.fidelity,
                # the reduced model has no ngspice preset: the scene keeps its own
                scene.preset if rung.fidelity == "reduced" else rung.preset,
                f"{label}: the cheapest level whose worst benchmarked "
                f"error over {rung.scenes} scenes ({shown}) meets the scene's tolerance, "
                f"{rung.speedup_vs_accurate:.3g}x the speed of device/accurate",
            )
    if keep_preset and not rungs:
        return Choice(
            "device",
            scene.preset,
            f"no level was benchmarked at preset {scene.preset}: device models at it",
        )
    return Choice(
        "device",
        scene.preset,
        "no cheaper level is benchmarked within the scene's tolerance: device models at "
        f"preset {scene.preset} (their own benchmarked error is in reports/bench/README.md)",
    )


def stress_preset(rungs: list[Rung]) -> tuple[str, str]:
    """The device-level preset a part-stress scene runs at under ``auto``, and why: the
    fastest benchmarked one whose stress errors all meet :data:`STRESS_BUDGETS`; the
    reference where none does; :data:`STRESS_DEFAULT_PRESET` where the data has no stress
    scores."""
    device = [r for r in rungs if r.fidelity == "device" and r.stress_errors]
    if not device:
        return STRESS_DEFAULT_PRESET, (
            "made for them (the shipped bench data has no stress scores; on the quick bench "
            "it met 2 % on energy and 3 % on the peaks, and accurate did not)"
        )
    for rung in device:  # fastest first
        values = [rung.stress_errors.get(c) for c in STRESS_BUDGETS]
        if all(v is not None and v <= STRESS_BUDGETS[c] for c, v in zip(STRESS_BUDGETS, values)):
            shown = ", ".join(
                f"{c.removeprefix('err_').removesuffix('_rel')} {v * 100:.2g} %"
                for c, v in zip(STRESS_BUDGETS, values)
                if v is not None
            )
            return rung.preset, (
                f"the fastest whose worst benchmarked stress error over {rung.scenes} scenes "
                f"({shown}) meets 2 % on energy and 3 % on the peaks"
            )
    return "reference", "as no faster preset's benchmarked stress errors meet 2 % and 3 %"


# The bench's scenes: what ladder.json measured, so where auto trusts it -------------
BENCH_OUTPUTS = {"stroke": True, "stress": False, "plots": False, "waveforms": False}
"""What bench scenes ask for: the three scored metrics, no stress (so every level can run
them; stress needs device models whatever the bench says)."""


def bench_variant(base: Scene, name: str, description: str, **changes: Any) -> Scene:
    """``base`` with ``changes`` (dotted paths), its active channels only, asking for what
    the bench scores (:data:`BENCH_OUTPUTS`)."""
    data = scenepath.scene_table(base)
    for path, value in changes.items():
        scenepath.set_path(data, path, value)
    data["channels"] = [c for c in data["channels"] if c["active"]]
    data["name"], data["description"] = name, description
    data["outputs"] = {**data["outputs"], **BENCH_OUTPUTS}
    return scene_mod.from_dict(data)


def bench_scenes(quick: bool) -> dict[str, Scene]:
    """The scenes of the grid: the default scene and variants no level was tuned on."""
    base = scene_mod.resolve("paper-demo")
    if quick:
        short = bench_variant(
            base,
            "short-250Hz",
            "paper-demo at 250 Hz with a 0.5 nF DEA (quick bench)",
            actuation_frequency_Hz=250.0,
            **{"load.capacitance_F": 0.5e-9},
        )
        return {
            "short-250Hz": short,
            "short-250Hz-mcu-on-regulator": bench_variant(
                short,
                "short-250Hz-mcu-on-regulator",
                "the quick scene with the MCU on a 3.3 V regulator (Q2 gate at 3.3 V)",
                **{"mcu.supply": "regulator"},
            ),
        }
    return {
        "paper-demo": bench_variant(base, "paper-demo", base.description),
        "dea-0.4nF": bench_variant(
            base, "dea-0.4nF", "paper-demo with a 0.4 nF DEA", **{"load.capacitance_F": 0.4e-9}
        ),
        "dea-3nF": bench_variant(
            base, "dea-3nF", "paper-demo with a 3 nF DEA", **{"load.capacitance_F": 3e-9}
        ),
        "cell-3.0V": bench_variant(
            base, "cell-3.0V", "paper-demo, empty cell", **{"cell.open_circuit_voltage_V": 3.0}
        ),
        "cell-4.2V": bench_variant(
            base, "cell-4.2V", "paper-demo, full cell", **{"cell.open_circuit_voltage_V": 4.2}
        ),
        "pwm-150kHz": bench_variant(
            base,
            "pwm-150kHz",
            "paper-demo with a 150 kHz PWM",
            **{"channels.0.charge.pwm_frequency_Hz": 150e3},
        ),
        "mcu-on-regulator": bench_variant(
            base,
            "mcu-on-regulator",
            "paper-demo with the MCU on a 3.3 V regulator (paper-demo-regulated)",
            **{"mcu.supply": "regulator"},
        ),
    }


ENVELOPE_MARGIN = 1.5
"""How far past the span of the bench scenes, as a factor either way, ``auto`` still takes
their measured errors for a scene's [1]. A judgement, not a measurement: over the bench
scenes (DEA 0.4-3 nF, PWM 150-250 kHz) the worst errors of each level changed by less than
a factor of two, with no trend that would make them jump just outside. Past it ``auto``
runs device models and says why; an explicit fidelity is always run as asked."""

_SCALED: dict[str, Callable[[Scene], list[float]]] = {
    "PWM frequency [Hz]": lambda s: [c.charge.pwm_frequency_Hz for c in s.active_channels],
    "PWM on-time [s]": lambda s: [c.charge.on_time_s for c in s.active_channels],
    "DEA capacitance [F]": lambda s: [s.load.capacitance_F],
    "electrode resistance [ohm]": lambda s: [s.load.resistance_ohm],
    "cell internal resistance [ohm]": lambda s: [s.cell.internal_resistance_ohm],
    "actuation frequency [Hz]": lambda s: [s.actuation_frequency_Hz],
    "target voltage [V]": lambda s: [s.target_voltage_V],
}
"""Inputs whose bench span is widened by :data:`ENVELOPE_MARGIN` (scale-like quantities)."""

_EXACT: dict[str, Callable[[Scene], list[float]]] = {
    "cell open-circuit voltage [V]": lambda s: [s.cell.open_circuit_voltage_V],
}
"""Inputs held to the bench's own span: the cell's 3.0-4.2 V already is its whole state of
charge."""


@functools.cache
def bench_envelope() -> dict[str, tuple[float, float]]:
    """The span of each checked input over the full bench's scenes (:func:`bench_scenes`, those ``data/ladder.json`` was measured on), widened where
    :data:`ENVELOPE_MARGIN` says: name → (low, high)."""
    scenes = list(bench_scenes(quick=False).values())
    out: dict[str, tuple[float, float]] = {}
    for table, margin in ((_SCALED, ENVELOPE_MARGIN), (_EXACT, 1.0)):
        for name, get in table.items():
            values = [v for s in scenes for v in get(s)]
            out[name] = (min(values) / margin, max(values) * margin)
    return out


def _unlike_the_bench(scene: Scene, *, from_rest: bool = False) -> str:
    """What puts a scene outside what the bench measured ("" when nothing does): its scenes
    are single regulated channels run to periodic steady state from a warm start, without a
    parallel leakage, inside :func:`bench_envelope`. Part overrides are not checked: the
    table-based levels are rebuilt from device-level runs of the scene's own parts.
    ``from_rest``: a run from rest is not counted (the stress grid's points all are)."""
    if any(c.charge.mode != "regulate" for c in scene.active_channels):
        return "open-loop bursts"
    if len(scene.active_channels) > 1:
        return "several channels at once"
    if not from_rest and (scene.duration.mode != "steady_state" or not scene.duration.warm_start):
        return "runs from rest"
    if scene.load.leakage_ohm is not None:
        return "a DEA with a parallel leakage"
    for name, (low, high) in bench_envelope().items():
        for value in (_SCALED | _EXACT)[name](scene):
            if not low * (1 - 1e-9) <= value <= high * (1 + 1e-9):
                article = "an" if name[0] in "aeiou" else "a"
                return f"{article} {name} of {value:.4g} (benchmarked near {low:.4g} to {high:.4g})"
    return ""


LOWER_LEVELS = ("switch", "averaged", "reduced")
"""The levels below device models, whose errors the bench measured only on its scenes."""


def outside_envelope(scene: Scene, rungs: list[Rung] | None = None) -> str:
    """A warning for a lower level asked for explicitly where the bench measured it on no
    scene like this one ("" inside the envelope, for device models or under ``auto``, which
    runs device models there itself): what is outside, the level's own worst benchmarked
    error inside the envelope, and the level that is validated here, device models, with
    its worst benchmarked error. Runs from rest are not counted: every level is checked
    from rest against device models by the tests, and the bench's warm start is its choice."""
    if scene.fidelity not in LOWER_LEVELS:
        return ""
    unlike = _unlike_the_bench(scene)
    if not unlike or unlike == "runs from rest":
        return ""
    rungs = load_rungs() if rungs is None else rungs
    wanted = asked_metrics(scene)

    def worst(fidelity: str, preset: str) -> str:
        if fidelity == "averaged" and preset == "stress":
            preset = "accurate"  # the averaged level runs stress as accurate
        rung = next(
            (r for r in rungs if r.fidelity == fidelity and r.preset in (preset, "-")), None
        )
        if rung is None:
            return "not benchmarked"
        return ", ".join(_shown(m, rung.errors[METRICS[m][0]]) for m in wanted)

    label = scene.fidelity if scene.fidelity == "reduced" else f"{scene.fidelity}/{scene.preset}"
    device_preset = "accurate" if scene.preset not in ("accurate", "fast") else scene.preset
    return (
        f"{label} runs outside the bench's envelope: the bench measured no level on {unlike}. "
        f"On the bench's scenes {label}'s worst error was {worst(scene.fidelity, scene.preset)}. "
        "Device models are the level validated here (the bench's reference is made of them; "
        f"device/{device_preset}'s worst error on the bench's scenes was "
        f"{worst('device', device_preset)}): run --fidelity device to rely on these figures"
    )


def outside_inputs(scene: Scene) -> str:
    """What puts a lower level's run outside the bench's envelope, runs from rest aside
    ("" for device models, or inside it): for ``drive-sim stress``, which refuses such
    points before they run (every point runs from rest, as the tests check every level)."""
    if scene.fidelity not in LOWER_LEVELS:
        return ""
    return _unlike_the_bench(scene, from_rest=True)
