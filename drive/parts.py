"""Ratings and fitted curves of the Table 1 parts, as cited data.

The SPICE models live in ``spice/`` (one file per part). This module holds what
Python needs besides them: the ratings that the stress checks compare against,
and the transformer's saturation curve, from which ``spice/atb322515.lib``'s
flux table is generated (``python -m drive.parts`` prints it; a test checks that
the file and this module agree).
"""

from __future__ import annotations

import functools
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, get_args

import numpy as np
from numpy.typing import NDArray

from drive.numeric import cumulative_trapezoid, trapezoid

SPICE_DIR = (Path(__file__).parent / "spice").resolve()
"""The folder of the device models [path]: ``spice/`` at the top of the repository, linked
into the package as ``drive/spice`` so that an installed wheel carries the models too."""


RatingKind = Literal[
    "absolute maximum",
    "repetitive peak",
    "working peak",
    "continuous",
    "operating range",
    "saturation knee",
    "test condition",
]
"""What a rating's number is, as its datasheet states it:

* ``absolute maximum``: a stress rating; past it the part may be damaged (a peak reading).
* ``repetitive peak``: the peak the part may see on every cycle (D1's VRRM).
* ``working peak``: the peak of the working voltage, spikes aside (D1's VRWM), compared
  with a reading averaged over a fraction of a microsecond.
* ``continuous``: what the part may carry or block all the time (D1's VR, a mean power,
  an rms current); compared with a sustained or averaged reading.
* ``operating range``: the supply range the part is specified to work in (the MCU's VDD);
  past it the part is not damaged but its behaviour is not guaranteed.
* ``saturation knee``: the current where the transformer's inductance has fallen 20 %;
  past it each pulse's current rises faster than the model's L0 says.
* ``test condition``: a datasheet test point, not a limit (D1's VBR is measured at 100 µA):
  shown for information, never judged.
"""

RATING_KINDS: tuple[str, ...] = get_args(RatingKind)


@dataclass(frozen=True)
class Rating:
    """A limit a part must stay within, with its source, its kind and what it means.

    Attributes
    ----------
    name : str
        What is measured (e.g. ``Q1 Vds``).
    limit : float
        The rating [``unit``].
    unit : str
        SI unit of ``limit`` and of the measured value.
    source : str
        Datasheet (or estimate) the number comes from.
    kind : RatingKind
        What the number is (:data:`RatingKind`).
    meaning : str
        One plain line: what a reading past the rating means for the board.
    """

    name: str
    limit: float
    unit: str
    source: str
    kind: RatingKind = "absolute maximum"
    meaning: str = ""


# Ratings used by the stress checks --------------------------------------------
Q1_VDS_MAX = Rating(
    "Q1 Vds peak",
    60.0,
    "V",
    "2N7002K VDS 60 V absolute maximum, V(BR)DSS >= 60 V (Vishay doc 71333)",
    "absolute maximum",
    "past it Q1 may avalanche; the leakage spike at turn-off sets it",
)
Q1_ID_PULSED = Rating(
    "Q1 Id peak",
    0.8,
    "A",
    "2N7002K IDM 0.8 A pulsed (Vishay doc 71333)",
    "absolute maximum",
    "the pulsed drain current Q1 may carry",
)
D1_VRRM = Rating(
    "D1 reverse voltage peak",
    300.0,
    "V",
    "2004 family VRRM 300 V (Comchip ACDST-2004S; no CMSD2004S sheet found)",
    "repetitive peak",
    "the model's D1 breaks down at 300 V: a reading at 300 V means it clamps each pulse",
)
D1_VRWM = Rating(
    "D1 reverse voltage, 0.3 us mean",
    240.0,
    "V",
    "2004 family VRWM 240 V, working peak (Comchip ACDST-2004S; no CMSD2004S sheet found)",
    "working peak",
    "the plateau D1 blocks while Q1 is on (V_out + n V_bus), on every pulse",
)
D1_WORKING_S = 0.3e-6
"""Averaging time of D1's working-peak reading [s]: longer than the leakage ring's spike at
turn-off (tens of ns), shorter than the 0.8 µs plateau while Q1 is on."""
D1_VR = Rating(
    "D1 reverse voltage, 100 us mean",
    240.0,
    "V",
    "2004 family VR 240 V, DC blocking (Comchip ACDST-2004S; no CMSD2004S sheet found)",
    "continuous",
    "the voltage D1 blocks between pulses, held for the whole charge window",
)
D1_SUSTAIN_S = 100e-6
"""Averaging time of D1's continuous reverse-voltage reading [s]: 25 PWM periods at
250 kHz, long against a pulse's spike, short against a 5.8 ms charge window."""
D1_AVALANCHE = Rating(
    "D1 reverse current at breakdown",
    100e-6,
    "A",
    "2004 family VBR >= 300 V measured at 100 uA (Comchip ACDST-2004S): a test point",
    "test condition",
    "current through the model's 300 V breakdown; a real D1 may break down higher",
)
T1_KNEE = Rating(
    "T1 primary current peak",
    0.6,
    "A",
    "ATB322515 L(I): -20 % of L at 0.6 A, = 0.6 A rms rating (TDK ATB3225 catalog)",
    "saturation knee",
    "past 0.6 A the core saturates and the current rises faster",
)
Q2_ID_PULSED = Rating(
    "Q2 Id peak",
    0.16,
    "A",
    "BSS127 IDM 0.16 A pulsed (Diodes DS35476)",
    "absolute maximum",
    "the pulsed drain current Q2 may carry (C1 and the DEA's dump)",
)
Q2_VDS_MAX = Rating(
    "Q2 Vds peak",
    600.0,
    "V",
    "BSS127 VDSS 600 V, BVDSS >= 600 V (Diodes DS35476)",
    "absolute maximum",
    "Q2 blocks the output voltage while off",
)
MCU_VDD_OPERATING = Rating(
    "MCU VDD (operating)",
    3.6,
    "V",
    "LPC1102 operating VDD 1.8-3.6 V: LPC11xx family value, not verified on the LPC1102 "
    "sheet (estimate)",
    "operating range",
    "above it the LPC1102's behaviour is not guaranteed (the paper runs it on the cell)",
)
MCU_VDD_ABSOLUTE = Rating(
    "MCU VDD (absolute max)",
    4.6,
    "V",
    "NXP Cortex-M0 limiting value VDD -0.5 to +4.6 V: family value, not verified on the "
    "LPC1102 sheet (estimate)",
    "absolute maximum",
    "above it the LPC1102 may be damaged",
)


# Transformer saturation ---------------------------------------------------------
@dataclass(frozen=True)
class SaturationFit:
    """Incremental inductance against DC bias, ``L(I) = L0[1 − a(1 − e^(−I/Ic))] / (1 + (I/Is)^n)``.

    A fit (max error 0.045 µH) to the ATB322515 DC-bias curve digitised from the
    TDK ATB3225 catalogue's DC-bias curve (e6813_atb3225, 2013; read from the PDF's vector data).

    Attributes
    ----------
    l0_H : float
        L at zero bias [H].
    a : float
        Depth of the soft roll-off [1].
    ic_A : float
        Current scale of the roll-off [A].
    is_A : float
        Current of the hard saturation [A].
    n : float
        Sharpness of the hard saturation [1].
    l_air_H : float
        Floor of the incremental inductance deep in saturation [H]. Estimate:
        the winding's air-core inductance, taken as 0.1 µH (1.4 % of L0, range
        0.05-0.3 µH); it keeps the current finite past the table.
    """

    l0_H: float = 7.03e-6
    a: float = 0.262
    ic_A: float = 0.391
    is_A: float = 1.031
    n: float = 7.85
    l_air_H: float = 0.1e-6

    def inductance(self, current_A: NDArray[np.float64] | float) -> NDArray[np.float64]:
        """Incremental inductance L(|I|) [H], floored at ``l_air_H``."""
        i = np.abs(np.asarray(current_A, dtype=float))
        fit = (
            self.l0_H
            * (1 - self.a * (1 - np.exp(-i / self.ic_A)))
            / (1 + (i / self.is_A) ** self.n)
        )
        return np.maximum(fit, self.l_air_H)

    def flux_table(
        self, i_max_A: float = 1.8, step_A: float = 0.02, far_A: float = 20.0
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Flux linkage λ(I) = ∫ L dI, odd in I, for a PWL inverse table.

        Returns
        -------
        (flux_Vs, current_A) : arrays
            λ [V·s] increasing, and I [A], from −``far_A`` to +``far_A``.
        """
        i = np.arange(0.0, i_max_A + step_A / 2, step_A)
        fine = np.linspace(0.0, i_max_A, 20001)
        lam_fine = cumulative_trapezoid(self.inductance(fine), fine)
        lam = np.interp(i, fine, lam_fine)
        # beyond the table the floor slope continues to far_A
        i = np.append(i, far_A)
        lam = np.append(lam, lam[-1] + float(self.inductance(i_max_A)) * (far_A - i_max_A))
        return np.concatenate([-lam[:0:-1], lam]), np.concatenate([-i[:0:-1], i])

    def energy(self, current_A: float) -> float:
        """Stored energy ∫ I L(I) dI at a current [J]."""
        fine = np.linspace(0.0, abs(current_A), 4001)
        return float(trapezoid(fine * self.inductance(fine), fine))

    def current_after(self, volt_seconds: float) -> float:
        """Current reached after applying a volt-second product from zero [A]."""
        lam, cur = self.flux_table()
        return float(np.interp(volt_seconds, lam, cur))


ATB322515 = SaturationFit()
"""The ATB322515-0110's saturation fit to the TDK ATB3225 catalogue's DC-bias curve."""


def atb322515_pwl_table(fit: SaturationFit = ATB322515) -> str:
    """The flux table of ``spice/atb322515.lib``: pairs of λ [V·µs] and I [A]."""
    lam, cur = fit.flux_table()
    pairs = [f"{x * 1e6:.6g},{y:.6g}" for x, y in zip(lam, cur, strict=True)]
    lines = []
    for k in range(0, len(pairs), 6):
        lines.append("+ " + ", ".join(pairs[k : k + 6]) + ("," if k + 6 < len(pairs) else ""))
    return "\n".join(lines)


def magnetizing_energy_check(fit: SaturationFit = ATB322515) -> dict[str, float]:
    """λ and stored energy at the DC-bias curve's tabulated currents (for tests)."""
    out: dict[str, float] = {}
    lam, cur = fit.flux_table()
    for amps in (0.3, 0.5, 0.6, 0.8, 1.0):
        out[f"lambda_Vus_{amps}"] = float(np.interp(amps, cur, lam)) * 1e6
        out[f"energy_uJ_{amps}"] = fit.energy(amps) * 1e6
    return out


if __name__ == "__main__":  # pragma: no cover
    print(atb322515_pwl_table())
    print({k: round(v, 3) for k, v in magnetizing_energy_check().items()})
    print("L0 check", math.isclose(float(ATB322515.inductance(0.0)), 7.03e-6))


def subckt_defaults(library: str, name: str) -> dict[str, float]:
    """A copy of :func:`_subckt_defaults` (parsed once per process)."""
    return dict(_subckt_defaults(library, name))


@functools.lru_cache(maxsize=64)
def _subckt_defaults(library: str, name: str) -> dict[str, float]:
    """Default parameters of a subcircuit in ``spice/<library>``, parsed from its
    ``.subckt ... params:`` line and continuation lines [SI units].

    The ``.lib`` file is the one source of these values; Python reads them back
    for the analysis (the energy audit) instead of keeping a second copy.
    """
    text = (SPICE_DIR / library).read_text()
    lines = text.splitlines()
    for k, line in enumerate(lines):
        words = line.split()
        if len(words) >= 2 and words[0].lower() == ".subckt" and words[1].lower() == name.lower():
            chunk = [line]
            for nxt in lines[k + 1 :]:
                if nxt.startswith("+"):
                    chunk.append(nxt[1:])
                else:
                    break
            joined = " ".join(chunk)
            if "params:" not in joined:
                return {}
            body = joined.split("params:", 1)[1]
            out: dict[str, float] = {}
            for token in body.split():
                key, _, value = token.partition("=")
                out[key.lower()] = spice_number(value)
            return out
    raise KeyError(f"no .subckt {name} in spice/{library}")


_SCALE = {
    "t": 1e12,
    "g": 1e9,
    "meg": 1e6,
    "k": 1e3,
    "m": 1e-3,
    "u": 1e-6,
    "n": 1e-9,
    "p": 1e-12,
    "f": 1e-15,
}


def spice_number(text: str) -> float:
    """A SPICE number with its scale suffix (``0.41meg``, ``10p``, ``2.5``) as a float."""
    match = re.fullmatch(
        r"([-+]?[0-9.]+(?:e[-+]?\d+)?)(meg|[tgkmunpf])?[a-z]*", text.strip().lower()
    )
    if match is None:
        raise ValueError(f"not a SPICE number: {text!r}")
    value = float(match.group(1))
    return value * _SCALE[match.group(2)] if match.group(2) else value
