"""The answer of a run in words: per channel, one sentence and what limits the stroke.

The question a run answers is the paper's: can this board swing the DEA between the target
and zero at the actuation frequency, as the bench amplifier does? :func:`judge` reads the
figures of one channel (charge deficit, discharge residual, stroke ratio, rail, part
ratings) and returns a :class:`Verdict`: a short answer, one sentence that names what
limits the stroke and the change the models say would lift it, the conditions the answer
depends on, and ``limited_by``, a list from :data:`LIMITS`.

``limited_by`` is empty when neither the charge nor the discharge falls short and every
judged rating holds (the answer itself follows the stroke ratio). Its words:

* ``charge``: V_C peaks more than :data:`SHORT` of the target below it (the flyback does
  not lift the DEA to the target in its charge window).
* ``discharge``: V_C stays more than :data:`SHORT` of the target above zero at the end of
  the discharge (Q2 does not empty the DEA).
* ``cell``: the rail sags more than :data:`RAIL_SAG` below the cell's EMF while charging,
  with ``charge`` also short (the cell's internal resistance caps the pulse energy).
* ``ratings``: a part passes a judged stress rating (:mod:`drive.parts`, and the mean-power
  ratings of :mod:`drive.analysis.validity` where an energy audit ran), as ``drive-sim stress``
  counts them. Test conditions are never judged; the MCU's operating range is a condition,
  not a limit (past it the part is not stressed, only out of its specified conditions).

Conditions come from the datasheet spread of the estimates the answer turns on: Q2's
gate voltage against the BSS127S-7's threshold range (DS35476: VGS(th) 3.0-4.5 V at
250 µA), and, with the MCU on the cell, the cell's state of charge (3.0-4.2 V), which the
gate follows. Where the gate voltage lies inside that threshold range the verdict says the
answer is within the spread of Q2's threshold.
"""

from __future__ import annotations

from drive import parts
from drive.analysis import validity
from drive.analysis.result import ChannelResult, Result, Verdict
from drive.circuit import board

LIMITS: tuple[str, ...] = ("charge", "discharge", "cell", "ratings")
"""The words of ``limited_by`` (see the module's docstring)."""

SHORT = 0.05
"""Charge deficit or discharge residual past which that side of the swing is short, as a
fraction of the target [1]: 5 % of 220 V is 11 V. The stroke follows V², so a 5 % deficit
costs about 10 % of it and a 5 % residual about 0.25 %: the answer comes from the stroke
ratio, ``limited_by`` names the side that falls short."""

FULL_STROKE = 0.9
"""Stroke ratio at or above which the answer is "yes" [1] (against the bench drive's)."""

NO_STROKE = 0.5
"""Stroke ratio below which the answer is "no" [1]; between the two, "partly"."""

RAIL_SAG = 0.1
"""Rail sag during the charge, as a fraction of the cell's EMF, past which the cell is named
as a limit (with a short charge) [1]."""

Q2_VTH_RANGE_V = (3.0, 4.5)
"""BSS127S-7 VGS(th) at 250 µA, min and max [V] (Diodes DS35476)."""

Q2_VTO_OFFSET_V = 0.04
"""The BSS127S-7 model's Vth(250 µA) lies this far below its VDMOS Vto [V]
(``spice/bss127s.lib``: Vto 3.52 V gives 3.48 V)."""

Q2_HEADROOM_V = 0.07
"""How far above Q2's gate voltage its threshold (at 250 µA) may lie and still empty the
paper's DEA in the 5.8 ms discharge half [V], an estimate: the discharge needs about
C·ΔV/t = 1.79 nF × 209 V / 5.8 ms ≈ 65 µA on average, and on the model's subthreshold slope
(about 120 mV/decade) a gate 70 mV below the threshold still passes 250 µA / 10^(70/120)
≈ 65 µA. The findings' grid (``python -m drive.report.findings``, 0.25 V steps) brackets it."""

CELL_RANGE_V = (3.0, 4.2)
"""The LiPo cell's state of charge, empty to full [V] (generic LiPo chemistry, estimate)."""


def q2_gate_V(result: Result) -> float:
    """The high level of Q2's gate in the discharge window [V]: the MCU's supply at the
    idle rail (``spice/lpc1102.lib``: the cell, or the regulator's output) through the pin's
    output resistance into the gate resistors (``spice/channel.lib``)."""
    scene = result.scene
    vdd = board.gate_supply_V(scene, board.rail_idle_V(scene, discharging=True))
    p = board.channel_params(scene)
    return vdd * p["rgpd"] / (p["rout"] + p["rgser"] + p["rgpd"])


def q2_threshold_V(result: Result) -> float:
    """The model's Q2 threshold at 250 µA [V]: the scene's Vto (or the model's) less the
    model's offset (the offset holds at the model's subthreshold swing)."""
    vto = result.scene.parts.q2_vto_V
    if vto is None:
        vto = parts.subckt_defaults("bss127s.lib", "bss127s")["vto"]
    return float(vto) - Q2_VTO_OFFSET_V


def _percent(x: float) -> str:
    return f"{x * 100:.0f} %" if abs(x) >= 0.1 else f"{x * 100:.1f} %"


def judge(result: Result, ch: ChannelResult) -> Verdict:
    """The verdict of channel ``ch`` of ``result`` (see the module's docstring)."""
    scene = result.scene
    target = scene.target_voltage_V
    f = ch.final
    deficit = f.charge_deficit(target)
    residual = f.discharge_residual(target)
    ratio = ch.stroke_ratio
    checks = [*ch.stress, *validity.power_checks(result)] if ch.stress else []
    over = [s for s in checks if s.measured and not s.ok and s.kind != "operating range"]
    outside = [s for s in checks if s.measured and not s.ok and s.kind == "operating range"]
    unmeasured = [s for s in checks if s.judged and not s.measured]
    gate = q2_gate_V(result)
    vth = q2_threshold_V(result)
    lo, hi = Q2_VTH_RANGE_V
    emf = scene.cell.open_circuit_voltage_V

    limited: list[str] = []
    reasons: list[str] = []
    lifts: list[str] = []
    if deficit > SHORT:
        limited.append("charge")
        reasons.append(f"the flyback lifts V_C to {f.v_c_peak_V:.0f} V of the {target:g} V target")
        if f.rail_min_V < (1 - RAIL_SAG) * emf:
            limited.append("cell")
            reasons.append(f"the rail sags to {f.rail_min_V:.2f} V from the cell's {emf:g} V")
            lifts.append("a cell of lower internal resistance or more bus capacitance")
        lifts.append("more energy per pulse (on-time, PWM frequency) within T1's 0.6 A knee")
    if residual > SHORT:
        limited.append("discharge")
        reasons.append(
            f"Q2 leaves {f.v_c_min_V:.0f} V ({_percent(residual)} of the target) on the DEA: "
            f"its gate sees {gate:.2f} V against the model's {vth:.2f} V threshold"
        )
        lift = f"a Q2 of lower threshold (the BSS127S-7's datasheet allows {lo:g} V)"
        if scene.mcu.supply == "regulator" and emf > gate + 0.2:
            lift += f", the MCU on the cell as the paper has it (a gate near {emf:g} V here)"
        lifts.append(lift + " or a discharge switch that a 3.3-4.2 V pin turns fully on")
    if over:
        limited.append("ratings")
        if any(s.name.startswith("D1 reverse voltage") for s in over):
            lifts.append("a rectifier for D1 rated above the reverse voltage it blocks")
        if any(s.name.startswith(("Q1", "T1")) for s in over):
            lifts.append("a shorter on-time, or a Q1 or T1 of higher rating")

    if ratio is None:
        if deficit <= SHORT and residual <= SHORT:
            answer = "yes"
        elif deficit > 0.5 or residual > 0.5:
            answer = "no"
        else:
            answer = "partly"
        stroke_text = "no stroke computed"
    else:
        answer = "yes" if ratio >= FULL_STROKE else ("partly" if ratio >= NO_STROKE else "no")
        stroke_text = f"{ratio * 100:.0f} % of the bench drive's stroke at {scene.actuation_frequency_Hz:g} Hz"
    if answer == "yes" and over:
        answer = "yes, out of rating"

    head = {
        "yes": "Yes",
        "yes, out of rating": "Yes, but out of rating",
        "partly": "Partly",
        "no": "No",
    }[answer]
    sentence = f"{head}: {stroke_text}"
    if reasons:
        sentence += "; " + "; ".join(reasons)
    if over:
        names = ", ".join(
            f"{s.name} {s.value:.4g} {s.unit} ({s.kind} {s.limit:g} {s.unit})" for s in over
        )
        sentence += f"; past its rating: {names}"
    if lifts:
        sentence += ". What would lift it: " + "; or ".join(lifts)
    sentence += "."

    conditions: list[str] = []
    if lo <= gate <= hi:
        if residual > SHORT:
            conditions.append(
                f"the discharge is within the spread of Q2's threshold: the gate's {gate:.2f} V "
                f"lies inside the BSS127S-7's {lo:g}-{hi:g} V, so a board whose Q2 has its "
                f"threshold below about {gate + Q2_HEADROOM_V:.2f} V discharges fully"
            )
        else:
            conditions.append(
                f"the discharge holds for a Q2 threshold below about "
                f"{gate + Q2_HEADROOM_V:.2f} V: the gate's {gate:.2f} V lies inside the "
                f"BSS127S-7's {lo:g}-{hi:g} V, so a high-threshold Q2 leaves charge on the DEA "
                "(within the spread of that estimate)"
            )
    elif gate < lo:
        conditions.append(
            f"the gate's {gate:.2f} V is below every BSS127S-7 threshold the datasheet allows "
            f"({lo:g} V minimum): the discharge rests on Q2's subthreshold current"
        )
    c_lo, c_hi = CELL_RANGE_V
    if scene.mcu.supply == "cell":
        conditions.append(
            f"the MCU runs on the cell, so Q2's gate follows the state of charge "
            f"({c_lo:g}-{c_hi:g} V; this run: {emf:g} V)"
        )
    else:
        vreg = scene.mcu.regulator_voltage_V
        dropout = parts.subckt_defaults("lpc1102.lib", "mcu_supply_regulated")["dropout"]
        conditions.append(
            f"the regulator holds Q2's gate near {vreg:g} V while the cell stays above about "
            f"{vreg + dropout:.1f} V; below that the gate follows the cell "
            f"(state of charge {c_lo:g}-{c_hi:g} V; this run: {emf:g} V)"
        )
    for s in outside:
        conditions.append(
            f"{s.name} is {s.value:.4g} {s.unit}, past the {s.limit:g} {s.unit} {s.kind}: "
            f"{s.meaning}"
        )
    if unmeasured:
        conditions.append(
            "not measured: " + ", ".join(s.name for s in unmeasured) + " (judged as unknown)"
        )
    if not ch.stress:
        why = (
            "not asked for (outputs.stress)"
            if scene.fidelity in ("device", "auto")
            else f"not checked at the {scene.fidelity} level"
        )
        conditions.append(f"part ratings {why}: run at device level for them")
    elif scene.fidelity == "switch":
        conditions.append(
            "part ratings at the switch level read D1's breakdown and Q1's spike low: "
            "run at device level for them"
        )
    return Verdict(answer, sentence, limited, conditions)
