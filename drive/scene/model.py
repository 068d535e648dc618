"""Scenes: what to simulate and what to report, as TOML on disk and frozen dataclasses.

A scene is validated once, at load: every field is checked for type and range,
unknown keys are refused with the closest valid key, and timing that the driver
cannot produce (a PWM on-time longer than its period, windows longer than the
actuation period) is refused before ngspice starts. Every error is an
:class:`~drive.errors.InputError` naming the field by its path, e.g.
``channels[1].charge.on_time_s``.

Units are SI and are part of every key name (``_Hz``, ``_s``, ``_V``, ``_F``,
``_ohm``). See ``drive/scenes/paper-demo.toml`` for a commented example.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, is_dataclass, replace
from importlib import resources
from pathlib import Path
from typing import Any, Literal, get_args, get_origin, get_type_hints

from drive.dea import geometry as geo
from drive.dea.geometry import Geometry
from drive.deckguard import check_slug, slug_of
from drive.errors import DriveError, InputError, unknown_name_error
from drive.io import read_input_toml

ChargeMode = Literal["regulate", "burst"]
McuSupply = Literal["regulator", "cell"]
GateTopology = Literal["pulldown", "series"]
DurationMode = Literal["fixed", "steady_state"]
Preset = Literal["reference", "stress", "accurate", "fast"]
PRESET_NAMES: tuple[str, ...] = get_args(Preset)
"""The accuracy presets a scene may name (:data:`drive.circuit.deck.PRESETS`)."""
Fidelity = Literal["auto", "device", "switch", "averaged", "reduced"]

INF = math.inf

DEAD_TIME_S = 1e-6
"""Dead time between the phases of a channel [s]: Q2 turns on this long after the charge
window closes, and turns off this long before the next one opens. Firmware practice (one
PWM period or so, so Q1 and Q2 never conduct together) and numerics both want it: edges of
two sources that coincide to the last bit make ngspice's breakpoints collide ("timestep too
small" at 5.5 periods in a run before it existed)."""


def _f(
    default: Any = None,
    *,
    low: float = -INF,
    high: float = INF,
    low_open: bool = False,
    doc: str = "",
) -> Any:
    meta = {"low": low, "high": high, "low_open": low_open, "doc": doc}
    if default is None:
        return field(default=None, metadata=meta)
    return field(default=default, metadata=meta)


@dataclass(frozen=True)
class Charge:
    """Charge phase of one channel: Q1 pulses at a PWM rate inside a window."""

    mode: ChargeMode = "regulate"
    pwm_frequency_Hz: float = _f(250e3, low=1e3, high=5e6, doc="PWM carrier frequency")
    on_time_s: float = _f(1.0e-6, low=10e-9, high=1e-3, doc="Q1 on-time per PWM pulse")
    window_s: float | None = _f(
        low=0.0,
        high=10.0,
        low_open=True,
        doc="length of the charge window; default half the period",
    )
    sense_delay_s: float = _f(2e-6, low=1e-9, high=1e-2, doc="regulation sense lag (regulate)")
    hysteresis_V: float = _f(
        1.0,
        low=0.0,
        high=50.0,
        low_open=True,
        doc="regulation resumes below target - hysteresis (estimate: a few "
        "LSB of a 10-bit ADC over ~300 V)",
    )
    burst_pulses: int | None = _f(low=1, high=1e7, doc="pulses per cycle (burst)")


@dataclass(frozen=True)
class Discharge:
    """Discharge phase of one channel: Q2 turns on ``delay_s`` plus a dead time of
    :data:`DEAD_TIME_S` after the charge window closes, for ``on_time_s``."""

    on_time_s: float | None = _f(
        low=0.0, high=10.0, low_open=True, doc="Q2 on-time; default the rest of the period"
    )
    delay_s: float = _f(
        0.0, low=0.0, high=10.0, doc="gap between the end of the charge window and Q2 turning on"
    )


@dataclass(frozen=True)
class Channel:
    """One output channel and its drive pattern."""

    id: int = _f(1, low=1, high=3, doc="channel number 1-3")
    active: bool = True
    phase_deg: float = _f(0.0, low=0.0, high=360.0, doc="phase offset of the cycle start")
    charge: Charge = field(default_factory=Charge)
    discharge: Discharge = field(default_factory=Discharge)


@dataclass(frozen=True)
class Cell:
    """The LP311013 cell and the shared 10 µF capacitor."""

    open_circuit_voltage_V: float = _f(3.7, low=2.5, high=4.35, doc="state of charge 3.0-4.2 V")
    internal_resistance_ohm: float = _f(2.5, low=0.0, high=100.0, low_open=True)
    bus_capacitance_F: float = _f(10e-6, low=0.0, high=1.0, low_open=True)


@dataclass(frozen=True)
class Mcu:
    """The LPC1102 as timed gate drivers.

    ``supply``: ``"cell"`` (the default, the paper's text: the MCU and the flyback "both
    powered by a 3.7V onboard battery", no regulator in Table 1) or ``"regulator"`` (a
    3.3 V linear regulator at ``regulator_voltage_V``, a board the paper does not describe).
    """

    supply: McuSupply = "cell"
    regulator_voltage_V: float = _f(3.3, low=1.8, high=5.0)
    output_resistance_ohm: float = _f(75.0, low=0.0, high=1e4, low_open=True)
    gate_resistor_topology: GateTopology = "pulldown"
    supply_current_A: float = _f(2e-3, low=0.0, high=0.1, doc="MCU's own current (estimate)")


@dataclass(frozen=True)
class Load:
    """The DEA load: electrode resistance in series with the capacitance."""

    resistance_ohm: float = _f(0.41e6, low=0.0, high=1e9, low_open=True)
    capacitance_F: float = _f(1.69e-9, low=0.0, high=1e-6, low_open=True)
    leakage_ohm: float | None = _f(
        low=0.0, high=1e16, low_open=True, doc="parallel leakage; absent means none"
    )


@dataclass(frozen=True)
class Parts:
    """Overrides of device-model values (absent: the value in ``spice/``).

    For corners and tolerances: the BSS127S-7 threshold spans 3.0-4.5 V
    (``q2_vto_V`` 3.04-4.54 V), the 2N7002K's 1.0-2.5 V (``q1_vto_V`` about
    1.06-2.56 V), the ATB322515's Lp ±20 % and its DCRs (at most 0.5 and 60 Ω; typical
    about 70 % of that, an estimate).
    """

    q1_vto_V: float | None = _f(low=0.0, high=10.0, doc="2N7002K VDMOS Vto (model 2.0 V)")
    q2_vto_V: float | None = _f(low=0.0, high=10.0, doc="BSS127S VDMOS Vto (model 3.52 V)")
    q2_subthreshold_V: float | None = _f(
        low=0.01,
        high=0.5,
        doc="BSS127S VDMOS ksubthres (model 0.1 V: about 120 mV/decade, 2.5-25 uA)",
    )
    t1_lp_H: float | None = _f(low=0.0, high=1e-3, low_open=True, doc="T1 Lp (7.03 uH)")
    t1_leakage_H: float | None = _f(low=0.0, high=1e-4, low_open=True, doc="T1 leakage (0.2 uH)")
    t1_winding_capacitance_F: float | None = _f(
        low=0.0, high=1e-8, low_open=True, doc="T1 secondary capacitance (10 pF)"
    )
    t1_primary_dcr_ohm: float | None = _f(
        low=0.0, high=100.0, doc="T1 primary DCR (0.5 ohm, the datasheet's maximum)"
    )
    t1_secondary_dcr_ohm: float | None = _f(
        low=0.0, high=1e4, doc="T1 secondary DCR (60 ohm, the datasheet's maximum)"
    )
    c1_F: float | None = _f(low=0.0, high=1e-6, low_open=True, doc="output capacitor (100 pF)")

    def channel_params(self) -> dict[str, float]:
        """The ``flyback_channel`` parameters these overrides set."""
        names = {
            "q1_vto_V": "q1_vto",
            "q2_vto_V": "q2_vto",
            "q2_subthreshold_V": "q2_ksub",
            "t1_lp_H": "lp",
            "t1_leakage_H": "llk",
            "t1_winding_capacitance_F": "cw",
            "t1_primary_dcr_ohm": "rp",
            "t1_secondary_dcr_ohm": "rs",
            "c1_F": "c1",
        }
        return {
            spice: getattr(self, attr)
            for attr, spice in names.items()
            if getattr(self, attr) is not None
        }


@dataclass(frozen=True)
class Duration:
    """How long to simulate: a fixed number of cycles, or until periodic steady state."""

    mode: DurationMode = "steady_state"
    cycles: int = _f(3, low=1, high=1000, doc="fixed: cycles; steady_state: first attempt")
    max_cycles: int = _f(12, low=1, high=1000)
    warm_start: bool = True
    """steady_state only: start ngspice from the periodic state of the reduced model (one
    cycle from rest at the ``fast`` preset where the reduced model cannot run), so no
    start-up is simulated at the scene's settings; a run that is not yet periodic continues
    from where it ended. A run at the reduced level (Python) of a regulated scene starts
    from the discharge floor of the target instead (from rest where the flyback cannot lift
    V_C back to it); the ngspice warm state is still found from rest. False: start from
    rest."""
    tolerance: float = _f(
        2e-3,
        low=0.0,
        high=1.0,
        low_open=True,
        doc="periodicity: change of V_C over a cycle and of the metrics from cycle to "
        "cycle, relative to the target voltage",
    )


@dataclass(frozen=True)
class Tolerance:
    """The error a scene accepts in each output, against the full device-model reference.

    ``--fidelity auto`` picks the cheapest fidelity level and preset whose error, as
    measured by ``drive-sim bench`` on every bench scene, stays within these. The defaults
    are the ``accurate`` preset's budgets.
    """

    charge_deficit_pp: float = _f(
        0.2, low=0.0, high=100.0, low_open=True, doc="charge deficit, absolute [pp of target]"
    )
    v_c_peak_rel: float = _f(3e-3, low=0.0, high=1.0, low_open=True, doc="V_C peak, relative")
    stroke_rel: float = _f(
        5e-3,
        low=0.0,
        high=1.0,
        low_open=True,
        doc="stroke, relative to the reference's stroke or to 1 % of the full-scale stroke "
        "(the reference drive's), whichever is larger",
    )


@dataclass(frozen=True)
class Outputs:
    """What the run reports (and so which vectors ngspice saves)."""

    stroke: bool = True
    stress: bool = True
    plots: bool = True
    waveforms: bool = True
    energy_audit: bool = False


@dataclass(frozen=True)
class Scene:
    """A whole scene."""

    name: str = "scene"
    """A safe name (:data:`drive.deckguard.SLUG`: letters, digits, ``._-``, at most 64): it
    names the report folder ``reports/<name>``. Absent: the scene file's stem, with every
    other character made a ``-``."""
    description: str = ""
    """Text for people, at most :data:`DESCRIPTION_MAX` characters; a deck carries it as one
    comment line of printable ASCII (:func:`drive.deckguard.comment_line`)."""
    actuation_frequency_Hz: float = _f(86.0, low=0.1, high=10e3)
    target_voltage_V: float = _f(220.0, low=0.0, high=600.0, low_open=True)
    channels: tuple[Channel, ...] = (Channel(),)
    cell: Cell = field(default_factory=Cell)
    mcu: Mcu = field(default_factory=Mcu)
    load: Load = field(default_factory=Load)
    geometry: Geometry | None = None
    """The TS-DEA's elastomer geometry (a ``[geometry]`` table, fields of
    :class:`drive.dea.geometry.Geometry`; absent: the paper's TS-DEA). When given, it sets the
    load's ``resistance_ohm`` and ``capacitance_F`` (derived from its sheet resistance, area,
    thickness and layers) and the mechanics the stroke uses. Precedence: the geometry wins;
    R and C written in ``[load]`` beside it are replaced by the derived ones (so a scene
    written back out, with its derived load, reads the same). ``load.leakage_ohm`` stays."""
    parts: Parts = field(default_factory=Parts)
    duration: Duration = field(default_factory=Duration)
    outputs: Outputs = field(default_factory=Outputs)
    tolerance: Tolerance = field(default_factory=Tolerance)
    preset: Preset = "accurate"
    fidelity: Fidelity = "auto"
    """``device``: full device models in ngspice; ``switch``: ngspice with simplified
    switches and diodes; ``averaged``: ngspice with each flyback averaged over its PWM
    period; ``reduced``: the per-pulse model in Python; ``auto``: the cheapest of them whose
    benchmarked error meets :attr:`tolerance` for the outputs asked for."""

    @property
    def period_s(self) -> float:
        """Actuation period [s]."""
        return 1.0 / self.actuation_frequency_Hz

    @property
    def active_channels(self) -> tuple[Channel, ...]:
        """The channels that are driven (idle ones are left out of the deck)."""
        return tuple(c for c in self.channels if c.active)

    def charge_window_s(self, channel: Channel) -> float:
        """Charge window length of a channel [s]."""
        w = channel.charge.window_s
        return self.period_s / 2 if w is None else w

    def discharge_on_time_s(self, channel: Channel) -> float:
        """Q2 on-time of a channel [s]."""
        on = channel.discharge.on_time_s
        if on is None:
            return (
                self.period_s
                - self.charge_window_s(channel)
                - channel.discharge.delay_s
                - 2 * DEAD_TIME_S
            )
        return on


# Parsing ---------------------------------------------------------------------------
def _convert(path: str, hint: Any, value: Any, meta: dict[str, Any]) -> Any:
    origin = get_origin(hint)
    args = get_args(hint)
    if origin is Literal:
        if value not in args:
            raise InputError(path, value, f"one of {', '.join(repr(a) for a in args)}")
        return value
    if origin is tuple:
        if not isinstance(value, list) or not value:
            raise InputError(path, value, "a non-empty array of tables")
        return tuple(_build(args[0], item, f"{path}[{k}]") for k, item in enumerate(value))
    if args and type(None) in args:  # Optional[X]
        inner = next(a for a in args if a is not type(None))
        return _convert(path, inner, value, meta)
    if is_dataclass(hint):
        return _build(hint, value, path)
    if hint is bool:
        if not isinstance(value, bool):
            raise InputError(path, value, "true or false")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise InputError(path, value, "a string")
        return value
    if hint in (int, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            kind = "a whole number" if hint is int else "a number"
            raise InputError(path, value, f"{kind} in SI units, without a unit suffix")
        try:
            if hint is int and not float(value).is_integer():
                raise InputError(path, value, "a whole number")
            number = int(value) if hint is int else float(value)
            math.isfinite(number)
        except OverflowError:
            raise InputError(path, f"{str(value)[:20]}...", "a number within range") from None
        low, high = meta.get("low", -INF), meta.get("high", INF)
        low_ok = number > low if meta.get("low_open") else number >= low
        if not math.isfinite(number) or not low_ok or number > high:
            left = "(" if meta.get("low_open") else "["
            raise InputError(path, value, f"must lie in {left}{low:g}, {high:g}]{_unit(path)}")
        return number
    raise TypeError(f"unsupported field type {hint!r} at {path}")  # pragma: no cover


_UNITS = {
    "Hz": "Hz",
    "s": "s",
    "V": "V",
    "F": "F",
    "ohm": "ohm",
    "A": "A",
    "H": "H",
    "deg": "degrees",
    "m": "m",
    "Pa": "Pa",
    "kg": "kg",
}


def _unit(path: str) -> str:
    suffix = path.rsplit(".", 1)[-1].rsplit("_", 1)[-1]
    return f" {_UNITS[suffix]}" if suffix in _UNITS else ""


def _build(cls: Any, data: Any, path: str) -> Any:
    if not isinstance(data, dict):
        raise InputError(path or "scene", data, "a table")
    hints = get_type_hints(cls)
    known = {f.name: f for f in fields(cls)}
    for key in data:
        if key not in known:
            where = f"{path}." if path else ""
            err = unknown_name_error(f"{where}key", key, known)
            raise err
    kwargs = {}
    for name, value in data.items():
        sub = f"{path}.{name}" if path else name
        kwargs[name] = _convert(sub, hints[name], value, dict(known[name].metadata))
    return cls(**kwargs)


def _check_timing(scene: Scene) -> None:
    period = scene.period_s
    ids = [c.id for c in scene.channels]
    if len(set(ids)) != len(ids):
        raise InputError("channels[].id", ids, "each channel id 1-3 at most once")
    if not scene.active_channels:
        raise InputError("channels", "no active channel", "at least one channel with active = true")
    if scene.outputs.energy_audit and len(scene.active_channels) != 1:
        raise InputError("outputs.energy_audit", True, "only with exactly one active channel")
    if (
        scene.duration.mode == "steady_state"
        and scene.duration.cycles < 2
        and not scene.duration.warm_start
    ):
        raise InputError(
            "duration.cycles",
            scene.duration.cycles,
            "at least 2 with mode = 'steady_state' and warm_start = false (a first cycle "
            "from rest is start-up, not steady state)",
        )
    if scene.duration.max_cycles < scene.duration.cycles:
        raise InputError(
            "duration.max_cycles",
            scene.duration.max_cycles,
            f">= duration.cycles ({scene.duration.cycles})",
        )
    for k, ch in enumerate(scene.channels):
        p = f"channels[{k}]"
        pwm_period = 1.0 / ch.charge.pwm_frequency_Hz
        if ch.charge.on_time_s >= pwm_period:
            raise InputError(
                f"{p}.charge.on_time_s",
                ch.charge.on_time_s,
                f"must be shorter than the PWM period 1/pwm_frequency_Hz = {pwm_period:.4g} s",
            )
        window = scene.charge_window_s(ch)
        if window > period:
            raise InputError(
                f"{p}.charge.window_s", window, f"at most the actuation period {period:.6g} s"
            )
        if window < pwm_period:
            raise InputError(
                f"{p}.charge.window_s", window, f"at least one PWM period ({pwm_period:.4g} s)"
            )
        if ch.charge.mode == "burst":
            if ch.charge.burst_pulses is None:
                raise InputError(
                    f"{p}.charge.burst_pulses", None, "required when charge.mode = 'burst'"
                )
            if ch.charge.burst_pulses * pwm_period > window * (1 + 1e-9):
                raise InputError(
                    f"{p}.charge.burst_pulses",
                    ch.charge.burst_pulses,
                    f"at most {int(window / pwm_period)} pulses fit in the "
                    f"charge window of {window:.4g} s",
                )
        elif ch.charge.burst_pulses is not None:
            raise InputError(
                f"{p}.charge.burst_pulses",
                ch.charge.burst_pulses,
                "only with charge.mode = 'burst'",
            )
        room = period - 2 * DEAD_TIME_S
        if window + ch.discharge.delay_s > room * (1 + 1e-12):
            raise InputError(
                f"{p}.charge.window_s",
                window,
                f"with discharge.delay_s ({ch.discharge.delay_s:g} s) it must leave room for "
                f"Q2 and two dead times of {DEAD_TIME_S:g} s: at most {room:.9g} s",
            )
        discharge = scene.discharge_on_time_s(ch)
        used = window + ch.discharge.delay_s + discharge + 2 * DEAD_TIME_S
        if discharge <= 0 or used > period * (1 + 1e-12):
            raise InputError(
                f"{p}.discharge.on_time_s",
                discharge,
                f"charge window + delay + Q2 on-time + 2 dead times of {DEAD_TIME_S:g} s must "
                f"fit in the period {period:.9g} s (they add up to {used:.9g} s); at most "
                f"{period - window - ch.discharge.delay_s - 2 * DEAD_TIME_S:.9g} s",
            )


DESCRIPTION_MAX = 2000
"""Longest scene description [characters]."""


def from_dict(data: dict[str, Any], name: str | None = None) -> Scene:
    """Build and validate a scene from a parsed TOML table.

    ``name`` (a file's stem) names the scene when the table does not; it is made a safe
    name first (:func:`drive.deckguard.slug_of`). A ``name`` in the table must already be
    one, or it is refused."""
    scene = _build(Scene, data, "")
    if "name" in data:
        check_slug("name", scene.name)
    elif name is not None:
        scene = replace(scene, name=slug_of(name))
    if len(scene.description) > DESCRIPTION_MAX:
        raise InputError(
            "description",
            scene.description[:40] + "...",
            f"at most {DESCRIPTION_MAX} characters (it has {len(scene.description)})",
        )
    _check_timing(scene)
    if scene.geometry is not None:
        scene = with_geometry(scene, scene.geometry)
    return scene


def with_geometry(scene: Scene, geometry: Geometry | None) -> Scene:
    """``scene`` with the TS-DEA geometry ``geometry`` and the load R and C it gives.

    ``None`` gives the paper's TS-DEA back, with the paper's 0.41 MΩ and 1.69 nF.

    Raises
    ------
    InputError
        Naming ``geometry`` when the geometry has no free state (the tensioner cannot hold
        the layers, or they lock at the Gent limit), or gives an R or C outside the load's
        ranges.
    """
    if geometry is None:
        return replace(scene, geometry=None, load=replace(scene.load, **_LOAD_DEFAULTS))
    try:
        params = geo.parameters(geometry)
    except InputError as err:
        raise InputError(f"geometry.{err.field}", err.value, err.allowed) from None
    except DriveError as err:
        raise InputError(
            "geometry", geo.describe_changes(geometry), f"a TS-DEA with a free state: {err}"
        ) from None
    derived = {
        "resistance_ohm": params.electrode_resistance_ohm,
        "capacitance_F": params.capacitance_F,
    }
    load_fields = {f.name: f for f in fields(Load)}
    for key, value in derived.items():
        meta = load_fields[key].metadata
        if not (meta["low"] < value <= meta["high"]):
            raise InputError(
                "geometry",
                geo.describe_changes(geometry),
                f"a geometry whose load.{key} ({value:.4g}) lies in ({meta['low']:g}, "
                f"{meta['high']:g}]{_unit(key)}",
            )
    return replace(scene, geometry=geometry, load=replace(scene.load, **derived))


_LOAD_DEFAULTS = {"resistance_ohm": Load().resistance_ohm, "capacitance_F": Load().capacitance_F}


def load(path: str | Path) -> Scene:
    """Load and validate a scene file (TOML)."""
    path = Path(path)
    if not path.exists() and not path.is_symlink():
        raise InputError(
            "scene", str(path), f"no such file; built-in scenes: {', '.join(builtin_names())}"
        )
    return from_dict(read_input_toml(path, "scene"), name=path.stem)


def builtin_names() -> list[str]:
    """Names of the scenes shipped in ``drive/scenes`` (not the golden cases beside them,
    ``*.check.toml``: :mod:`drive.golden.case`)."""
    folder = resources.files("drive") / "scenes"
    return sorted(
        p.name[:-5]
        for p in folder.iterdir()
        if p.name.endswith(".toml") and not p.name.endswith(".check.toml")
    )


def resolve(name_or_path: str | None) -> Scene:
    """A built-in scene by name (default ``paper-demo``), or a scene file by path."""
    if name_or_path is None:
        name_or_path = "paper-demo"
    candidate = Path(name_or_path)
    if candidate.suffix == ".toml" or candidate.exists():
        return load(candidate)
    if name_or_path in builtin_names():
        with resources.as_file(resources.files("drive") / "scenes" / f"{name_or_path}.toml") as p:
            return load(p)
    raise unknown_name_error("scene", name_or_path, builtin_names())
