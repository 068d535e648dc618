"""Named tolerances for ``drive-sim montecarlo``: what may vary from board to board, by how
much, and where the figure comes from.

Each :class:`PartTolerance` spreads one scene field between two limits around a centre. Where a
datasheet gives only limits (the usual case), the true distribution of a production lot is
not known; :func:`sample` draws either a normal distribution peaked at the centre with
each limit at 3 σ of its own side, truncated at the limits (``truncnormal``, the default:
most parts near typical, none outside the datasheet; where the centre is not midway, as for
the MOSFET thresholds centred on the models, the two sides have their own σ, a split
normal), or a uniform one between the limits (``uniform``, a harsher reading: every value
the datasheet allows equally likely). The state of charge is
an operating condition, not a part tolerance, and is always uniform.

Draws are reproducible: each tolerance has its own random stream, seeded by the study's
seed and the tolerance's name (:func:`stream`), so the same seed gives the same inputs
bit for bit, and adding or leaving out one tolerance does not change the others' draws.
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from drive import parts
from drive.errors import InputError, unknown_name_error
from drive.scene import paths as scenepath
from drive.scene.model import Scene
from drive.studies import sweep as sweepspec

Distribution = Literal["truncnormal", "uniform"]
DISTRIBUTIONS: tuple[str, ...] = ("truncnormal", "uniform")

SIGMAS_TO_LIMIT = 3.0
"""Standard deviations from the centre to a limit in the ``truncnormal`` reading [1]: the
datasheet's limits taken as ±3 σ of the lot (0.27 % of a normal lot outside, cut off)."""


@dataclass(frozen=True)
class PartTolerance:
    """The spread of one scene field.

    ``low``, ``centre`` and ``high`` are in the field's SI unit, or, when ``relative``,
    factors of the scene's own value (the model's default where the scene leaves the field
    absent: :func:`base_value`).
    """

    name: str
    path: str
    """The scene field (dotted path, :mod:`drive.scene.paths`)."""
    low: float
    centre: float
    high: float
    relative: bool
    source: str
    """Where the limits come from (datasheet, estimate and why)."""
    always_uniform: bool = False
    """An operating condition (uniform whatever the study's distribution)."""
    model_parameter: str = ""
    """The ``flyback_channel`` parameter in ``spice/channel.lib`` whose default the field
    overrides (the base value of a part field the scene leaves absent)."""

    def limits(self, scene: Scene) -> tuple[float, float, float]:
        """(low, centre, high) in the field's unit for ``scene`` [SI]."""
        if not self.relative:
            return self.low, self.centre, self.high
        base = base_value(self, scene)
        return self.low * base, self.centre * base, self.high * base


TOLERANCES: dict[str, PartTolerance] = {
    t.name: t
    for t in (
        PartTolerance(
            "t1_lp",
            "parts.t1_lp_H",
            0.8,
            1.0,
            1.2,
            True,
            "TDK ATB3225 catalog (e6813_atb3225): primary inductance 7.0 uH ±20 % at 100 kHz "
            "(datasheet); around the model's 7.03 uH",
            model_parameter="lp",
        ),
        PartTolerance(
            "t1_dcr_primary",
            "parts.t1_primary_dcr_ohm",
            0.25,
            0.35,
            0.5,
            False,
            "TDK ATB3225 catalog: primary DCR 0.5 ohm max (datasheet; the model uses the "
            "maximum); typical about 70 % of the maximum, 0.35 ohm, and at least half of it "
            "(estimate from the TDK ATB3225 catalogue's values)",
        ),
        PartTolerance(
            "t1_dcr_secondary",
            "parts.t1_secondary_dcr_ohm",
            30.0,
            42.0,
            60.0,
            False,
            "TDK ATB3225 catalog: secondary DCR 60 ohm max (datasheet; the model uses the "
            "maximum); typical about 70 %, 42 ohm, and at least half (estimate)",
        ),
        PartTolerance(
            "q1_threshold",
            "parts.q1_vto_V",
            1.06,
            2.0,
            2.56,
            False,
            "Vishay 2N7002K (doc 71333): VGS(th) 1.0-2.5 V at 250 uA (datasheet); the VDMOS "
            "Vto 0.06 V above it (the model's Vto 2.0 V gives VGS(th) 1.94 V), centred on "
            "the model",
        ),
        PartTolerance(
            "q2_threshold",
            "parts.q2_vto_V",
            3.04,
            3.52,
            4.54,
            False,
            "Diodes BSS127S-7 (DS35476): VGS(th) 3.0-4.5 V at 250 uA (datasheet); the VDMOS "
            "Vto 0.04 V above it (the model's Vto 3.52 V gives VGS(th) 3.48 V), centred on "
            "the model",
        ),
        PartTolerance(
            "q2_subthreshold",
            "parts.q2_subthreshold_V",
            0.08,
            0.1,
            0.14,
            False,
            "estimate: DS35476 gives no subthreshold slope; VDMOS ksubthres 0.08-0.14 V "
            "(about 100-165 mV/decade from 2.5 to 25 uA; the model's 0.1 V about 120) spans typical "
            "small power MOSFETs. Below the threshold it sets the discharge current at a "
            "3.3 V gate",
        ),
        PartTolerance(
            "dea_capacitance",
            "load.capacitance_F",
            0.8,
            1.0,
            1.2,
            True,
            "estimate: the paper measured one actuator (1.69 nF) and gives no spread. "
            "C = eps A / t with each spin-coated Ecoflex layer pre-stretched 2.5 x 2.5 grows "
            "as lambda_x^2 lambda_y^2 / t0: ±10 % in the spun thickness t0 and ±2.5 % per "
            "axis in a hand pre-stretch give about ±20 % between actuators (uncertain by a "
            "factor of two either way)",
        ),
        PartTolerance(
            "state_of_charge",
            "cell.open_circuit_voltage_V",
            3.0,
            3.6,
            4.2,
            False,
            "the LP311013's usable range, 3.0 V (cut-off) to 4.2 V (full), generic LiPo "
            "values (estimate, no datasheet found); uniform in EMF over a run",
            always_uniform=True,
        ),
    )
}
"""The named tolerances (``--tolerance NAME``; all of them by default)."""


def base_value(tol: PartTolerance, scene: Scene) -> float:
    """The value a relative tolerance scales: the scene's, or the device model's default
    (``spice/channel.lib``) where the scene leaves a part field absent [SI]."""
    value = scenepath.get_path(scenepath.scene_table(scene), tol.path)
    if value is None:
        value = parts.subckt_defaults("channel.lib", "flyback_channel")[tol.model_parameter]
    return float(value)


def named(names: Sequence[str] | None) -> list[PartTolerance]:
    """The tolerances of these names (all when None or empty), or an :class:`InputError`
    naming the closest valid name."""
    if not names:
        return list(TOLERANCES.values())
    out = []
    for name in names:
        if name not in TOLERANCES:
            raise unknown_name_error("--tolerance", name, TOLERANCES)
        if TOLERANCES[name] not in out:
            out.append(TOLERANCES[name])
    return out


def stream(seed: int, name: str) -> np.random.Generator:
    """The random stream of one tolerance: PCG64 seeded by (seed, CRC-32 of the name)."""
    return np.random.Generator(
        np.random.PCG64(np.random.SeedSequence([seed, zlib.crc32(name.encode())]))
    )


def _draw(u: np.ndarray, low: float, centre: float, high: float, distribution: str) -> np.ndarray:
    """Map uniform numbers in [0, 1) onto the distribution (inverse CDF).

    ``truncnormal``: a split normal peaked at ``centre``, σ = (centre − low)/3 below it and
    (high − centre)/3 above (:data:`SIGMAS_TO_LIMIT`), each side cut at its limit; the two
    halves' weights are in proportion to their σ, so the density is continuous at the
    centre."""
    if distribution == "uniform":
        return low + u * (high - low)
    # heavy: scipy.stats takes most of a second to load
    from scipy import stats

    sigma_low = (centre - low) / SIGMAS_TO_LIMIT
    sigma_high = (high - centre) / SIGMAS_TO_LIMIT
    if sigma_low + sigma_high <= 0.0:
        return np.full_like(u, centre, dtype=float)
    p_low = sigma_low / (sigma_low + sigma_high)
    edge = float(stats.norm.cdf(-SIGMAS_TO_LIMIT))  # mass beyond 3 σ on one side
    below = u < p_low
    # within each half, the truncated half-normal's CDF runs from the limit to the centre
    v_low = np.where(below, u / p_low if p_low > 0 else 0.0, 0.0)
    v_high = np.where(below, 0.0, (u - p_low) / (1.0 - p_low) if p_low < 1 else 0.0)
    z_low = stats.norm.ppf(edge + v_low * (0.5 - edge))
    z_high = stats.norm.ppf(0.5 + v_high * (0.5 - edge))
    values = np.where(below, centre + sigma_low * z_low, centre + sigma_high * z_high)
    return np.clip(values, low, high)


def check_seed(seed: Any) -> int:
    """The seed as an int, or an :class:`InputError` (a whole number in [0, 2**63))."""
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**63:
        raise InputError("--seed", seed, "a whole number in [0, 2**63)")
    return seed


def sample(
    scene: Scene,
    tolerances: Sequence[PartTolerance],
    samples: int,
    seed: int,
    distribution: str = "truncnormal",
) -> list[dict[str, float]]:
    """The inputs of each sample: ``samples`` dicts of scene path → value [SI].

    Parameters
    ----------
    scene : Scene
        The base scene (relative tolerances scale its values).
    tolerances : sequence of PartTolerance
        What varies.
    samples : int
        How many samples [1], 1 to 100000.
    seed : int
        The study's seed: the same seed gives the same inputs, bit for bit.
    distribution : {"truncnormal", "uniform"}
        How limit-only tolerances are read (see the module's docstring).
    """
    if isinstance(samples, bool) or not isinstance(samples, int) or not 1 <= samples <= 100_000:
        raise InputError("--samples", samples, "a whole number in [1, 100000]")
    seed = check_seed(seed)
    if distribution not in DISTRIBUTIONS:
        raise InputError("--distribution", distribution, f"one of {', '.join(DISTRIBUTIONS)}")
    if not tolerances:
        raise InputError("--tolerance", "none", "at least one tolerance")
    columns: dict[str, np.ndarray] = {}
    for tol in tolerances:
        low, centre, high = tol.limits(scene)
        if not (math.isfinite(low) and low <= centre <= high):
            raise InputError(tol.name, (low, centre, high), "low <= centre <= high")
        u = stream(seed, tol.name).random(samples)
        kind = "uniform" if tol.always_uniform else distribution
        columns[tol.path] = _draw(u, low, centre, high, kind)
    return [{path: float(col[k]) for path, col in columns.items()} for k in range(samples)]


def parse_vary(scene: Scene, text: str) -> PartTolerance:
    """A user's own tolerance from ``PATH=LOW:HIGH`` (centred between them) or
    ``PATH=LOW:CENTRE:HIGH``, in the field's SI unit with optional SI prefixes; drawn as
    ``--distribution`` says. Raises :class:`InputError` for an unknown or non-numeric field
    or limits out of order."""
    path, sep, limits = text.partition("=")
    if not sep or not path.strip():
        raise InputError("--vary", text, "PATH=LOW:HIGH or PATH=LOW:CENTRE:HIGH")
    leaf = scenepath.leaf(scene, path.strip(), "--vary")
    if leaf.kind != "float":
        raise InputError("--vary", text, f"a field that is a number ({leaf.path}: {leaf.allowed})")
    parts = limits.split(":")
    if len(parts) not in (2, 3):
        raise InputError("--vary", text, "PATH=LOW:HIGH or PATH=LOW:CENTRE:HIGH")
    values = [sweepspec.parse_number(p, leaf.path) for p in parts]
    low, high = values[0], values[-1]
    centre = values[1] if len(values) == 3 else (low + high) / 2
    if not low < high or not low <= centre <= high:
        raise InputError("--vary", text, "LOW < HIGH and LOW <= CENTRE <= HIGH")
    return PartTolerance(
        leaf.path, leaf.path, low, centre, high, False, "stated by the user (--vary)"
    )
