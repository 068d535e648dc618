"""The one deck writer: how every ngspice deck of drive-sim becomes text.

A deck is a PySpice :class:`~PySpice.Spice.Netlist.Circuit` (every element, subcircuits
included, is built through PySpice), the model files of ``spice/`` it uses inlined, and the
control cards of one analysis. :func:`render` joins them in one order::

    .title ...            (PySpice)
    * comment lines       (what the deck is, from the caller)
    * ---- lib ----       (the inlined model files, :func:`library_block`)
    .subckt ... .ends     (PySpice, the deck's own subcircuits)
    elements              (PySpice)
    .options .save        (:class:`Control`)
    .tran | .op  .ic
    .end

:func:`amend` is the one edit of a deck already written: the convergence recovery's extra
``.options`` and step cap on a retry (:mod:`drive.engine.recovery`). Two things PySpice 1.5
cannot say are written here as text, and only here:

- a PULSE with ngspice's pulse count (the eighth field, NP: the ngspice manual,
  "Pulse"), which PySpice's ``PulseVoltageSource`` writes as XSPICE's phase instead:
  :func:`pulse` gives the waveform, which a plain PySpice ``V`` element carries;
- the control cards, which PySpice writes only through its simulator objects (with their
  own number formats and a ``.end`` of their own): :class:`Control`.

Values reach this module as numbers, checked scene fields or names the package makes
(:mod:`drive.deckguard` decides what text may come from a scene).
"""

from __future__ import annotations

import itertools
import math
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

from PySpice.Spice.Netlist import Circuit

from drive.parts import SPICE_DIR, spice_number


def library_block(files: Iterable[str]) -> str:
    """The model files ``files`` (paths under ``spice/``) inlined, each under a banner line,
    so that the deck runs as it is, without ``spice/`` beside it."""
    return "\n".join(
        f"* ---- {name} (inlined from spice/) ----\n{(SPICE_DIR / name).read_text()}"
        for name in files
    )


def pulse(
    low: float,
    high: float,
    delay_s: float,
    rise_s: float,
    fall_s: float,
    width_s: float,
    period_s: float,
    count: int | None = None,
    *,
    grid_s: float | None = None,
) -> str:
    """The waveform ``PULSE(V1 V2 TD TR TF PW PER [NP])`` of a source, to be the value of a
    PySpice ``V`` element; ``count`` is ngspice's number of pulses (None: endless). Levels
    and times are written with 15 significant digits, which round-trip the edges of a
    cycle-long train of µs pulses.

    ``grid_s`` (a power of two [s], :data:`BREAKPOINT_GRID_S`): each time put on a multiple
    of it, written so that ngspice reads that multiple exactly (:func:`grid_text`), so that
    every edge ngspice computes from them, ``TD + n·PER + TR``..., is exact in binary."""
    times = [delay_s, rise_s, fall_s, width_s, period_s]
    if grid_s is None:
        text = " ".join(f"{v:.15g}" for v in [low, high, *times])
    else:
        text = " ".join([f"{low:.15g}", f"{high:.15g}", *(grid_text(t, grid_s) for t in times)])
    if count is not None:
        text += f" {count:d}"
    return f"PULSE({text})"


def ngspice_reads(text: str) -> float:
    """The double ngspice makes of a plain number ``[-]digits[.digits][e[-]digits]``: its
    reader (``INPevaluate``) builds the digits up one at a time in a double, ``m = 10·m + d``
    (with the character code added and ``'0'`` taken off, two roundings),
    and scales the result by ``pow(10, exponent)``, which is not correctly rounded (a
    decimal that Python reads as x may reach ngspice as the double next to x)."""
    sign = -1.0 if text.startswith("-") else 1.0
    body = text.lstrip("+-").lower()
    mantissa_text, _, exponent_text = body.partition("e")
    whole, _, fraction = mantissa_text.partition(".")
    mantissa = 0.0
    for digit in whole + fraction:
        # as C evaluates ``10 * mantis + *here - '0'``: the character's code added, then
        # '0''s taken off, each rounded (past 2^53 the two roundings differ from one)
        mantissa = (10.0 * mantissa + ord(digit)) - ord("0")
    exponent = (int(exponent_text) if exponent_text else 0) - len(fraction)
    return sign * mantissa * math.pow(10.0, exponent)


def grid_text(time_s: float, grid_s: float) -> str:
    """``time_s`` put on a multiple of ``grid_s`` (a power of two) that ngspice reads back
    exactly (:func:`ngspice_reads`), written as ngspice is to read it: the multiple nearest
    ``time_s``, else the next nearest, each in 17, 16 or 15 significant digits, whichever
    comes first (about a third of 17-digit texts reach ngspice a bit off)."""
    if grid_s <= 0 or math.frexp(grid_s)[0] != 0.5:
        raise ValueError("grid_s must be a power of two")
    n = round(time_s / grid_s)
    for step in range(64):
        for k in (n + step, n - step) if step else (n,):
            target = k * grid_s
            for digits in (17, 16, 15):
                text = f"{target:.{digits - 1}e}"
                if ngspice_reads(text) == target:
                    return text
    raise ValueError(f"no text of {time_s!r} s near its grid that ngspice reads exactly")


BREAKPOINT_GRID_S = 2.0**-40
"""The grid a PWM carrier's times are put on [s] (0.91 ps): a power of two, so that
``TD + n·PER`` and each edge after it are exact in binary for every pulse of a train
(n·PER/grid stays below 2^53 up to 8192 s; :func:`grid_text` writes each time as
ngspice's reader turns it into that multiple), and ngspice's source, which sets each next edge
as a breakpoint when a step lands on the one before, always finds it landed. With the times
as written in decimal (4e-06, 3e-08) that chain broke 0.508 s into a 0.1 Hz charge window
(measured; a step passed the next rise edge by 0.88 ns and no further edge was set, so no
pulse fired for 4.4 s); on the grid it held through the 0.7 s run that checked it. Moving an
edge by at most half of 0.91 ps, and the 4 µs period by 2.3e-7 of itself, changes nothing
the models resolve."""


def pwl(times_s: Iterable[float], values: Iterable[float]) -> str:
    """The waveform ``PWL(T1 V1 T2 V2 ...)`` of a source (the ngspice manual,
    "Piece-Wise Linear"), to be the value of a PySpice ``V`` or ``I`` element; times with
    12 significant digits (a cycle of ms in ps), values with 9."""
    times_s, values = [float(t) for t in times_s], [float(v) for v in values]
    if len(times_s) != len(values) or len(times_s) < 1:
        raise ValueError("a PWL needs as many times as values, at least one")
    if any(b < a for a, b in itertools.pairwise(times_s)):
        raise ValueError("PWL times must not decrease")
    pairs = " ".join(f"{t:.12g} {v:.9g}" for t, v in zip(times_s, values, strict=True))
    return f"PWL({pairs})"


def continued(head: str, expression: str, width: int = 100) -> str:
    """``expression`` broken after its commas into SPICE continuation lines (``+``) so that
    no line, counting the element's ``head`` before it, runs much past ``width``
    characters; for the long table expressions of behavioural sources."""
    lines = [""]
    start = len(head)
    for word in expression.split(", "):
        piece = word + ", "
        if start + len(lines[-1]) + len(piece) > width and lines[-1]:
            lines.append("+ ")
            start = 0
        lines[-1] += piece
    lines[-1] = lines[-1][:-2]
    return "\n".join(lines)


@dataclass(frozen=True)
class Tran:
    """A transient analysis: ``.tran TSTEP TSTOP [0 TMAX]`` [s] (TMAX None: ngspice's own,
    which is TSTEP)."""

    step_s: float
    stop_s: float
    max_step_s: float | None = None

    def line(self) -> str:
        head = f".tran {self.step_s:.6g} {self.stop_s:.9g}"
        if self.max_step_s is None:
            return head
        return f"{head} 0 {self.max_step_s:.6g}"


@dataclass(frozen=True)
class Control:
    """The control cards of a deck.

    Attributes
    ----------
    analysis : Tran or ``"op"``
        The analysis: a transient, or the operating point.
    options : mapping of str to float or str
        ``.options`` values (numbers written with ``%g``), in order; empty with no
        ``flags`` writes no ``.options`` line.
    flags : sequence of str
        Valueless options after them (``acct``: ngspice's statistics, which the run reads).
    save : sequence of str or None
        The vectors to keep (``.save``); None keeps every node and branch.
    ic : mapping of str to float
        Initial node voltages [V] by node name (``.ic``), in order.
    """

    analysis: Tran | str
    options: Mapping[str, float | str] = field(default_factory=dict)
    flags: Sequence[str] = ()
    save: Sequence[str] | None = None
    ic: Mapping[str, float] = field(default_factory=dict)

    def lines(self) -> list[str]:
        out = []
        if self.options or self.flags:
            values = [
                f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}"
                for k, v in self.options.items()
            ]
            out.append(".options " + " ".join([*values, *self.flags]))
        if self.save is not None:
            out.append(".save " + " ".join(self.save))
        if isinstance(self.analysis, Tran):
            out.append(self.analysis.line())
        elif self.analysis == "op":
            out.append(".op")
        else:
            raise ValueError(f"unknown analysis {self.analysis!r}")
        if self.ic:
            out.append(".ic " + " ".join(f"v({n})={v:.9g}" for n, v in self.ic.items()))
        return out


def render(
    circuit: Circuit,
    control: Control,
    *,
    comments: Sequence[str] = (),
    libraries: str = "",
) -> str:
    """The complete deck text: ``circuit``'s title, the ``comments`` (whole ``*`` lines), the
    inlined ``libraries`` (:func:`library_block`), ``circuit``'s subcircuits and elements, the
    ``control`` cards and ``.end``."""
    title, *body = str(circuit).splitlines()
    lines = [title, *comments]
    if libraries:
        lines.append(libraries)
    lines += body
    lines += control.lines()
    lines.append(".end")
    return "\n".join(lines) + "\n"


_TRAN = re.compile(r"^\s*\.tran\s+(.*)$", re.IGNORECASE | re.MULTILINE)
_OPTIONS = re.compile(r"^\s*\.options\b.*$", re.IGNORECASE | re.MULTILINE)
_END = re.compile(r"^\s*\.end\s*$", re.IGNORECASE | re.MULTILINE)


def _scaled_tran(line_args: str, factor: float) -> str:
    """``.tran`` arguments with the maximum step scaled by ``factor`` (ngspice's own TMAX,
    min(TSTEP, span/50), where the deck sets none)."""
    tokens = line_args.split()
    flags = [t for t in tokens if t.lower() == "uic"]
    numbers = [t for t in tokens if t.lower() != "uic"]
    if len(numbers) < 2:
        raise ValueError(f".tran needs a step and a stop time: '.tran {line_args}'")
    tstep, tstop = spice_number(numbers[0]), spice_number(numbers[1])
    tstart = spice_number(numbers[2]) if len(numbers) > 2 else 0.0
    tmax = spice_number(numbers[3]) if len(numbers) > 3 else min(tstep, (tstop - tstart) / 50)
    new = tmax * factor
    return " ".join([f"{min(tstep, new):.6g}", numbers[1], f"{tstart:.9g}", f"{new:.6g}", *flags])


def amend(deck: str, options: Sequence[str], max_step_factor: float = 1.0, note: str = "") -> str:
    """``deck`` with ``options`` (``name=value`` or flags) in one more ``.options`` line after
    its last (later settings win in ngspice), ``note`` as its ``$`` comment, and the
    ``.tran`` line's TMAX times ``max_step_factor``; the rest of the text as it was."""
    out = deck
    if max_step_factor != 1.0:
        match = _TRAN.search(out)
        if match is None:
            raise ValueError("the deck has no .tran line to scale the step of")
        scaled = _scaled_tran(match.group(1), max_step_factor)
        out = out[: match.start(1)] + scaled + out[match.end(1) :]
    if options:
        line = ".options " + " ".join(options) + (f"  $ {note}" if note else "")
        last = None
        for last in _OPTIONS.finditer(out):
            pass
        end = _END.search(out)
        if last is not None:
            at = last.end()
        elif end is not None:
            at = end.start() - 1
        else:
            raise ValueError("the deck has no .end line")
        out = out[:at] + "\n" + line + out[at:]
    return out
