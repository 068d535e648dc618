"""The reduced model's tables: what one PWM pulse of a channel does, measured once on the
device models (:mod:`drive.circuit.characterisation`'s decks) and cached.

:func:`characterise` gives a channel's :class:`Characterisation`: from this process's
memory, the user's cache (``$XDG_CACHE_HOME/drive-sim/reduced``, keyed by a digest of the
deck text, written atomically, checked and made again when spoiled), the tables shipped
for the built-in scenes (``drive/data/reduced``), or else by running the decks in ngspice.
``python -m drive.levels.tables`` rewrites the shipped tables.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import re
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from drive import io as dio
from drive import parts
from drive.circuit import characterisation as chardecks
from drive.circuit import deck as circuit
from drive.engine import ngspice as engine
from drive.scene import model as scene_mod
from drive.scene.model import Channel, Scene

Progress = Callable[[str], None]

FORMAT_VERSION = 3
"""Version of the cached characterisation's layout and of how it is run (3: the pulse
instances split over :data:`chardecks.PULSE_DECK_PARTS` decks); part of the cache key [1]."""


SHIPPED_DIR = Path(__file__).resolve().parents[1] / "data" / "reduced"
"""Characterisations shipped with the package for the built-in scenes (written by
``python -m drive.levels.tables``; a test fails when one is stale), read when the user's cache
has no entry, so a fresh install's first warm start costs no ngspice run."""


class BadCache(ValueError):
    """A cached characterisation failed its check (it is made again)."""


@dataclass(frozen=True)
class Characterisation:
    """Device-level tables of one channel of a scene (SI units).

    Pulse tables are on a uniform grid of the output voltage at the pulse's start,
    ``v0_step_V * k`` for k = 0..n-1.

    Attributes
    ----------
    key : str
        Hash of the characterisation decks (the cache key).
    on_time_s, pwm_period_s : float
        The scene's PWM on-time and period [s].
    v0_step_V : float
        Step of the output-voltage grid [V].
    rails_V : tuple of float
        Rail voltages of the isolated-pulse tables, increasing [V]; the middle one is the
        reference of the other tables.
    q_iso_C, qr_iso_C : tuple of tuple of float
        Per rail: charge through D1 into ``out`` and charge drawn from the rail by an
        isolated pulse [C].
    q_follow_C, qr_follow_C : tuple of float
        The same for a pulse one PWM period after another, at the middle rail [C].
    q_partial_C, qr_partial_C : tuple of tuple of float
        Per :data:`chardecks.ON_TIME_FRACTIONS`: isolated pulses of a shortened on-time, middle rail [C].
    t_inject_s : float
        Median charge centroid of a pulse after its start [s].
    vds_V, i_q2_on_A, i_q2_off_A, i_d1_A : tuple of float
        Q2 drain current at the scene's discharge gate drive and with the gate low, and D1's
        reverse current, against the voltage of ``out`` [V], [A].
    q2_gate_V : float
        Q2's gate voltage in the discharge window (after the pin and gate resistors) [V].
    cost_s : float
        Wall time of the ngspice runs that made it [s].
    """

    key: str
    on_time_s: float
    pwm_period_s: float
    v0_step_V: float
    rails_V: tuple[float, ...]
    q_iso_C: tuple[tuple[float, ...], ...]
    qr_iso_C: tuple[tuple[float, ...], ...]
    q_follow_C: tuple[float, ...]
    qr_follow_C: tuple[float, ...]
    q_partial_C: tuple[tuple[float, ...], ...]
    qr_partial_C: tuple[tuple[float, ...], ...]
    t_inject_s: float
    vds_V: tuple[float, ...]
    i_q2_on_A: tuple[float, ...]
    i_q2_off_A: tuple[float, ...]
    i_d1_A: tuple[float, ...]
    q2_gate_V: float
    cost_s: float = 0.0
    cached: bool = False

    @property
    def points(self) -> int:
        """Points of the output-voltage grid [1]."""
        return len(self.q_follow_C)

    def as_json(self) -> str:
        """JSON text of the tables (the cache file's content), with the SHA-256 of its
        content, so that an entry changed by hand or cut short is not used."""
        data: dict[str, Any] = dataclasses.asdict(self)
        data.pop("cached")
        data["format"] = FORMAT_VERSION
        data["sha256"] = _content_digest(data)
        return json.dumps(data)

    @classmethod
    def from_json(
        cls,
        text: str,
        key: str | None = None,
        channel: Channel | None = None,
        grid_points: int | None = None,
    ) -> Characterisation:
        """Read :meth:`as_json` back, checked: the format, every field and no other, the
        content's SHA-256, ``key`` (the digest of the decks that should have made it), the
        channel's on-time and PWM period, the shapes of the tables (``grid_points`` of
        the output-voltage grid, three rails, one partial table per on-time fraction, the
        Q2 grid) and finite numbers throughout.

        Raises
        ------
        BadCache
            Naming what failed.
        """
        try:
            data = json.loads(text, parse_constant=_no_constant)
        except RecursionError:
            raise BadCache("nested too deeply") from None
        if not isinstance(data, dict):
            raise BadCache("not a JSON object")
        if data.pop("format", None) != FORMAT_VERSION:
            raise BadCache("characterisation cache of another format")
        stored_digest = data.pop("sha256", None)
        if stored_digest != _content_digest({**data, "format": FORMAT_VERSION}):
            raise BadCache("its content does not match its SHA-256 (changed or cut short)")
        names = {f.name for f in dataclasses.fields(cls)} - {"cached"}
        if set(data) != names:
            missing, extra = sorted(names - set(data)), sorted(set(data) - names)
            raise BadCache(f"fields missing {missing} or unknown {extra}")
        if key is not None and data["key"] != key:
            raise BadCache("its key is not the digest of the decks it stands for")

        def tup(v: Any) -> Any:
            return tuple(tup(x) for x in v) if isinstance(v, list) else v

        tables = cls(**{k: tup(v) for k, v in data.items()}, cached=True)
        tables.check(channel, grid_points)
        return tables

    def check(self, channel: Channel | None = None, grid_points: int | None = None) -> None:
        """Raise :class:`BadCache` unless the tables have their shapes and finite values."""
        n = self.points if grid_points is None else grid_points
        shapes: dict[str, tuple[int, ...]] = {
            "rails_V": (3,),
            "q_iso_C": (3, n),
            "qr_iso_C": (3, n),
            "q_follow_C": (n,),
            "qr_follow_C": (n,),
            "q_partial_C": (len(chardecks.ON_TIME_FRACTIONS), n),
            "qr_partial_C": (len(chardecks.ON_TIME_FRACTIONS), n),
            "vds_V": (len(chardecks.Q2_VDS_GRID_V),),
            "i_q2_on_A": (len(chardecks.Q2_VDS_GRID_V),),
            "i_q2_off_A": (len(chardecks.Q2_VDS_GRID_V),),
            "i_d1_A": (len(chardecks.Q2_VDS_GRID_V),),
        }
        for name, shape in shapes.items():
            try:
                values = np.asarray(getattr(self, name), dtype=float)
            except (TypeError, ValueError):
                raise BadCache(f"{name} is not a table of numbers") from None
            if values.shape != shape:
                raise BadCache(f"{name} has shape {values.shape}, not {shape}")
            if not np.all(np.isfinite(values)):
                raise BadCache(f"{name} holds a value that is not finite")
        for name in ("on_time_s", "pwm_period_s", "v0_step_V", "t_inject_s", "q2_gate_V"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise BadCache(f"{name} is not a number")
            if not math.isfinite(value) or (name != "q2_gate_V" and value <= 0):
                raise BadCache(f"{name} = {value!r} is not a positive finite number")
        if not isinstance(self.key, str):
            raise BadCache("key is not a string")
        if channel is not None:
            for name, want in (
                ("on_time_s", channel.charge.on_time_s),
                ("pwm_period_s", 1.0 / channel.charge.pwm_frequency_Hz),
            ):
                if not math.isclose(getattr(self, name), want, rel_tol=1e-9):
                    raise BadCache(f"{name} is {getattr(self, name)!r}, the scene's {want!r}")


def _no_constant(name: str) -> Any:
    raise BadCache(f"{name} is not a number a cache may hold")


def _content_digest(data: dict[str, Any]) -> str:
    """SHA-256 of a cache entry's fields (its own ``sha256`` left out), keys sorted."""
    body = {k: v for k, v in data.items() if k != "sha256"}
    return hashlib.sha256(json.dumps(body, sort_keys=True).encode()).hexdigest()


def cache_dir() -> Path:
    """Folder of the cached characterisations: ``$XDG_CACHE_HOME/drive-sim/reduced``, or
    ``~/.cache/drive-sim/reduced``."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "drive-sim" / "reduced"


def d1_junction() -> dict[str, float]:
    """D1's junction-capacitance parameters (CJO [F], VJ [V], M [1], FC [1]) as the
    ``cmsd2004s.lib`` card gives them."""
    text = (parts.SPICE_DIR / circuit.LIBRARIES["d1"]).read_text()
    card = " ".join(
        ln.lstrip("+") for ln in text.splitlines() if ln.startswith((".model", "+"))
    ).lower()
    out = {}
    for name in ("cjo", "vj", "m", "fc"):
        match = re.search(rf"\b{name}=([0-9.e+-]+[a-z]*)", card)
        if match is None:
            raise ValueError(f"no {name.upper()} in the D1 card")
        out[name] = parts.spice_number(match.group(1))
    return out


def junction_charge_C(v_ak: float, card: dict[str, float]) -> float:
    """Depletion charge of a SPICE junction at a voltage (anode to cathode) [C], the
    integral of CJO/(1 - V/VJ)^M (linearised above FC·VJ, as SPICE does)."""
    cjo, vj, m, fc = card["cjo"], card["vj"], card["m"], card["fc"]
    if v_ak < fc * vj:
        return cjo * vj / (1 - m) * (1 - (1 - v_ak / vj) ** (1 - m))
    f1 = vj / (1 - m) * (1 - (1 - fc) ** (1 - m))
    f2 = (1 - fc) ** (1 + m)
    f3 = 1 - fc * (1 + m)
    dv = v_ak - fc * vj
    return cjo * (f1 + (f3 * dv + m / (2 * vj) * (v_ak**2 - (fc * vj) ** 2)) / f2)


def _integral(t: np.ndarray, y: np.ndarray, a: float, b: float) -> float:
    inner = (t > a) & (t < b)
    tt = np.concatenate([[a], t[inner], [b]])
    yy = np.concatenate([[np.interp(a, t, y)], y[inner], [np.interp(b, t, y)]])
    return float(np.sum(0.5 * (yy[1:] + yy[:-1]) * np.diff(tt)))


def _measure(
    scene: Scene,
    channel: Channel,
    pulse: engine.RunOutput | Sequence[engine.RunOutput],
    instances: list[chardecks.PulseInstance],
    dc: engine.RunOutput,
    key: str,
    cost: float,
) -> Characterisation:
    ch = channel.charge
    period = 1.0 / ch.pwm_frequency_Hz
    offset = circuit.PWM_OFFSET_S
    step, n = chardecks.output_grid(scene)
    runs = [pulse] if isinstance(pulse, engine.RunOutput) else list(pulse)
    data_of = {
        f"i(v.x{inst.name}.vid)": run.raw.data
        for run in runs
        for inst in instances
        if f"i(v.x{inst.name}.vid)" in run.raw.data
    }
    by_name = {inst.name: inst for inst in instances}

    card = d1_junction()

    def pulse_of(name: str, k: int) -> tuple[float, float, float, float]:
        d = data_of[f"i(v.x{name}.vid)"]  # the deck that held the instance
        t = d["time"]
        a, b = offset + k * period, offset + (k + 1) * period
        i_d = d[f"i(v.x{name}.vid)"]
        v_ak = d[f"v(x{name}.s2)"] - d[f"v(o{name})"]
        # D1's current includes the displacement current of its junction: the secondary
        # still rings at the window's end, so take out the change of the junction's charge
        # (it flows back as the ring decays) and keep the conducted charge
        displaced = junction_charge_C(float(np.interp(b, t, v_ak)), card) - junction_charge_C(
            float(np.interp(a, t, v_ak)), card
        )
        q = _integral(t, i_d, a, b) - displaced
        qr = _integral(t, d[f"i(v.x{name}.vip)"], a, b)
        tc = _integral(t, i_d * (t - a), a, b) / q if q > 0 else math.nan
        return float(np.interp(a, t, d[f"v(o{name})"])), q, qr, tc

    q_iso: list[list[float]] = [[0.0] * n for _ in range(3)]
    qr_iso: list[list[float]] = [[0.0] * n for _ in range(3)]
    q_part: list[list[float]] = [[0.0] * n for _ in chardecks.ON_TIME_FRACTIONS]
    qr_part: list[list[float]] = [[0.0] * n for _ in chardecks.ON_TIME_FRACTIONS]
    follow_v, follow_q, follow_qr, centroids = [], [], [], []
    for k in range(n):
        _, q, qr, tc = pulse_of(f"p{k}", 0)
        q_iso[1][k], qr_iso[1][k] = q, qr
        if math.isfinite(tc) and q > 0:
            centroids.append(tc)
        v, q, qr, _ = pulse_of(f"p{k}", 1)
        follow_v.append(v)
        follow_q.append(q)
        follow_qr.append(qr)
        for r in (0, 2):
            _, q_iso[r][k], qr_iso[r][k], _ = pulse_of(f"r{r}_{k}", 0)
        for m, f in enumerate(chardecks.ON_TIME_FRACTIONS):
            name = f"f{round(f * 1000)}_{k}"
            assert by_name[name].fraction == f
            _, q_part[m][k], qr_part[m][k], _ = pulse_of(name, 0)
    # the follow-on pulses start where the first one left the output: resample them onto
    # the grid, and below the lowest (0 V cannot follow a pulse) take the isolated pulse
    # scaled by the ratio at the lowest follow-on point
    order = np.argsort(follow_v)
    fv = np.asarray(follow_v)[order]
    grid = np.arange(n) * step
    fq = np.interp(grid, fv, np.asarray(follow_q)[order])
    fqr = np.interp(grid, fv, np.asarray(follow_qr)[order])
    below = grid < fv[0]
    if below.any():
        iso_at = float(np.interp(fv[0], grid, q_iso[1]))
        isor_at = float(np.interp(fv[0], grid, qr_iso[1]))
        first_q = float(np.asarray(follow_q)[order][0])
        first_qr = float(np.asarray(follow_qr)[order][0])
        ratio = first_q / iso_at if iso_at > 0 else 1.0
        ratio_r = first_qr / isor_at if isor_at > 0 else 1.0
        fq[below] = np.asarray(q_iso[1])[below] * ratio
        fqr[below] = np.asarray(qr_iso[1])[below] * ratio_r

    dd = dc.raw.data
    m = len(chardecks.Q2_VDS_GRID_V)
    # ngspice's source current flows into the + terminal: the device current is its negative
    i_on = tuple(max(-float(dd[f"i(vqon{j})"][0]), 0.0) for j in range(m))
    i_off = tuple(max(-float(dd[f"i(vqoff{j})"][0]), 0.0) for j in range(m))
    i_d1 = tuple(max(-float(dd[f"i(vd{j})"][0]), 0.0) for j in range(m))
    i_on = (0.0, *i_on[1:])
    i_off = (0.0, *i_off[1:])
    i_d1 = (0.0, *i_d1[1:])
    return Characterisation(
        key=key,
        on_time_s=ch.on_time_s,
        pwm_period_s=period,
        v0_step_V=step,
        rails_V=chardecks.rail_voltages(scene),
        q_iso_C=tuple(tuple(row) for row in q_iso),
        qr_iso_C=tuple(tuple(row) for row in qr_iso),
        q_follow_C=tuple(float(x) for x in fq),
        qr_follow_C=tuple(float(x) for x in fqr),
        q_partial_C=tuple(tuple(row) for row in q_part),
        qr_partial_C=tuple(tuple(row) for row in qr_part),
        t_inject_s=float(np.median(centroids)) if centroids else 1e-6,
        vds_V=tuple(float(v) for v in chardecks.Q2_VDS_GRID_V),
        i_q2_on_A=i_on,
        i_q2_off_A=i_off,
        i_d1_A=i_d1,
        q2_gate_V=float(dd["v(gon0)"][0]),
        cost_s=cost,
    )


_LOCK = threading.Lock()


_MEMO: dict[tuple[Any, Channel], Characterisation] = {}
"""Tables this process has read, by (:func:`model_key` of the scene, channel): building
the decks to hash them and reading the file costs ~1 ms, a quarter of a reduced run."""


_NOT_IN_MODEL = ("name", "description", "duration", "outputs", "tolerance", "preset", "fidelity")
"""Scene fields that neither the characterisation decks nor a reduced cycle read: what to
simulate and report, for how long, and at which level (the decks run at
:data:`chardecks.CHAR_PRESET` whatever the scene's preset)."""


_MODEL_FIELDS = tuple(f.name for f in dataclasses.fields(Scene) if f.name not in _NOT_IN_MODEL)


def model_key(scene: Scene) -> tuple[Any, ...]:
    """The scene's fields that the reduced model depends on (all but :data:`_NOT_IN_MODEL`):
    a warm start of a device-level run and a reduced run of the same scene share the tables
    and the per-channel set-up."""
    return tuple(getattr(scene, name) for name in _MODEL_FIELDS)


def _digest(pulse_deck: str, dc_deck: str) -> str:
    return hashlib.sha256(
        f"format {FORMAT_VERSION}\n{pulse_deck}\n----\n{dc_deck}".encode()
    ).hexdigest()


def cache_name(scene: Scene, channel: Channel) -> str:
    """File name of a channel's characterisation in the cache (a hash of its decks)."""
    return (
        f"{_digest(chardecks.pulse_deck(scene, channel)[0], chardecks.dc_deck(scene)[0])[:32]}.json"
    )


def ship_builtin(progress: Progress | None = None) -> list[Path]:
    """Characterise every channel of every built-in scene and write the tables into
    :data:`SHIPPED_DIR` (what ``python -m drive.levels.tables`` does; the files are committed)."""
    written = []
    for name in scene_mod.builtin_names():
        sc = scene_mod.resolve(name)
        for ch in sc.active_channels:
            result = characterise(sc, ch, progress=progress)
            target = SHIPPED_DIR / cache_name(sc, ch)
            dio.write_text_atomic(target, result.as_json())
            written.append(target)
    return sorted(set(written))


def characterise(
    scene: Scene, channel: Channel, *, progress: Progress | None = None, timeout_s: float = 900.0
) -> Characterisation:
    """The device-level tables of one channel, from the cache or from ngspice (cached).

    Two decks run in parallel: the pulse deck (one pulse or a pair from each precharged
    output voltage, three rail voltages, three shortened on-times) and the DC deck (Q2 on
    and off, D1 reverse). The cache key is a hash of both deck texts, so a change in a
    model file, in the scene's part values or in the tables' grid makes a new entry.
    """
    memo_key = (model_key(scene), channel)
    known = _MEMO.get(memo_key)
    if known is not None:  # this process has read or made it already
        return known
    pulse_deck, instances, _ = chardecks.pulse_deck(scene, channel)
    dc_deck, _ = chardecks.dc_deck(scene)
    digest = _digest(pulse_deck, dc_deck)
    path = cache_dir() / f"{digest[:32]}.json"
    with _LOCK:
        for stored in (path, SHIPPED_DIR / path.name):
            if not (stored.exists() or stored.is_symlink()):
                continue
            try:
                tables = Characterisation.from_json(
                    stored.read_text(encoding="utf-8"),
                    digest,
                    channel,
                    chardecks.output_grid(scene)[1],
                )
            except (OSError, ValueError, TypeError, KeyError, OverflowError, RecursionError) as err:
                if progress:  # never trusted blindly: made again
                    why = err.strerror if isinstance(err, OSError) else err
                    progress(f"reduced model: cached tables {stored} fail their check ({why})")
                continue
            _MEMO[memo_key] = tables
            return tables
        if progress:
            progress(
                f"reduced model: characterising channel {channel.id} with ngspice "
                f"({len(instances)} pulse instances, {3 * len(chardecks.Q2_VDS_GRID_V)} DC points)"
            )
        start = time.perf_counter()
        results: dict[str, engine.RunOutput] = {}
        errors: list[BaseException] = []

        def run(name: str, deck: str) -> None:
            try:
                results[name] = engine.run_deck(deck, timeout_s=timeout_s)
            except BaseException as err:  # noqa: BLE001 - re-raised below
                errors.append(err)

        decks = {"dc": dc_deck}
        for part in range(chardecks.PULSE_DECK_PARTS):
            decks[f"pulse{part}"] = chardecks.pulse_deck(
                scene, channel, part, chardecks.PULSE_DECK_PARTS
            )[0]
        workers = [threading.Thread(target=run, args=(name, deck)) for name, deck in decks.items()]
        for worker in workers:
            worker.start()
        deadline = time.monotonic() + timeout_s + engine.KILL_WAIT_S  # run_deck ends by then
        for worker in workers:
            worker.join(timeout=max(deadline - time.monotonic(), 0.0))
        if any(worker.is_alive() for worker in workers):
            raise engine.NgspiceTimeout(
                f"a characterisation deck did not end within {timeout_s:g} s"
            )
        if errors:
            raise errors[0]
        cost = time.perf_counter() - start
        pulses = [results[f"pulse{part}"] for part in range(chardecks.PULSE_DECK_PARTS)]
        result = _measure(scene, channel, pulses, instances, results["dc"], digest, cost)
        try:
            dio.write_text_atomic(path, result.as_json())
            where = f"cached in {path}"
        except OSError as err:  # a folder in the way, a full or read-only cache: run on
            where = f"not cached ({path}: {err.strerror or err})"
        if progress:
            progress(f"  characterised in {cost:.1f} s, {where}")
        return result


if __name__ == "__main__":  # pragma: no cover (a maintenance command)
    import argparse

    argparse.ArgumentParser(
        prog="python -m drive.levels.tables",
        description="Characterise the built-in scenes' channels in ngspice and rewrite the "
        "shipped tables (drive/data/reduced).",
    ).parse_args()
    for shipped in ship_builtin(progress=print):
        print(f"wrote {shipped}")
