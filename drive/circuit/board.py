"""DC facts of the board as its libraries define them, at a scene's parts and cell: the
channel's parameters, the MCU supply that is the gate drivers' high level, a gate pin's
current and the idle rail. The reduced and averaged models and the verdict take them from
here, each computed as ``spice/channel.lib`` and ``spice/lpc1102.lib`` compute it."""

from __future__ import annotations

from drive import parts
from drive.circuit import deck
from drive.scene.model import Scene

OUT_PARASITIC_F = 3.5e-12
"""Capacitance of the output node besides C1 [F] (estimate from the models at ~220 V: Q2's
Cgd floor 2 pF, its body-diode junction 0.3 pF and D1's junction 1.3 pF; uncertainty
±1.5 pF, it varies with the voltage). It adds to C1 in the jump of V_out per pulse charge
and in the output time constant."""


def channel_params(scene: Scene) -> dict[str, float]:
    """The ``flyback_channel`` parameters of the scene (defaults of channel.lib, with the
    scene's overrides), as :func:`drive.circuit.deck.build_circuit` passes them."""
    params = parts.subckt_defaults("channel.lib", "flyback_channel")
    params.update(deck.channel_parameters(scene))
    return params


def supply_params() -> dict[str, float]:
    """The regulated MCU supply's parameters (``lpc1102.lib``'s ``mcu_supply_regulated``)."""
    return parts.subckt_defaults("lpc1102.lib", "mcu_supply_regulated")


def gate_supply_V(scene: Scene, rail_V: float) -> float:
    """The MCU supply (the gate drivers' high level) at a rail voltage [V], as
    ``lpc1102.lib`` computes it: the regulator's output with its dropout, or the cell."""
    if scene.mcu.supply == "cell":
        return rail_V
    dropout = supply_params()["dropout"]
    return min(scene.mcu.regulator_voltage_V, max(rail_V - dropout, 0.0))


def pin_current_A(scene: Scene, vdd_V: float) -> float:
    """DC current of one gate pin held high into its gate resistors [A]."""
    p = channel_params(scene)
    return vdd_V / (p["rout"] + p["rgser"] + p["rgpd"])


def rail_idle_V(scene: Scene, discharging: bool) -> float:
    """Rail voltage with no flyback draw [V]: the EMF less the MCU's own current and, in
    the discharge window, the Q2 pin's current into its gate resistors."""
    cell = scene.cell
    v = cell.open_circuit_voltage_V - cell.internal_resistance_ohm * scene.mcu.supply_current_A
    if discharging:
        for _ in range(3):
            i = scene.mcu.supply_current_A + pin_current_A(scene, gate_supply_V(scene, v))
            v = cell.open_circuit_voltage_V - cell.internal_resistance_ohm * i
    return v
