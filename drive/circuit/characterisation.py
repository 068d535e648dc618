"""The characterisation decks of the reduced and averaged levels: small ngspice decks of the
device models (``spice/``) that measure what one PWM pulse of a channel does, at the
scene's parts, drive and cell. A transient deck of isolated pulses and pulse pairs from
precharged outputs, at three rail voltages and shortened on-times, and a DC deck of Q2
(off and at the scene's discharge gate drive) and D1's reverse leakage against the output
voltage. :func:`drive.levels.tables.characterise` runs them and tabulates the results."""

from __future__ import annotations

from dataclasses import dataclass

from PySpice.Spice.Netlist import Circuit

from drive.circuit import board, netlist
from drive.circuit import deck as circuit
from drive.scene.model import Channel, Scene

GRID_TOP_FRACTION = 1.25
"""Highest output voltage of the pulse tables, as a fraction of the target [1]. Pulses fire
at V_out up to the target plus one pulse's jump (a few to ~25 V) and the sense lag; above
about 240 V D1's avalanche during the on-time makes the pulse's charge negative, which the
tables show. Beyond the top the last value is held."""


GRID_POINTS = 23
"""Output voltages of the pulse tables, uniform from 0 V to the top [1]: steps of 12.5 V at
a 220 V target. Linear interpolation on it errs by up to ~2 % of a pulse's charge where
the curve bends most (at 0-25 V and near the avalanche onset)."""


ON_TIME_FRACTIONS = (0.25, 0.5, 0.75)
"""Shortened on-times measured besides the full one, as fractions of it [1]: the comparator
can cut a pulse or start it inside its on-time. Measured for isolated pulses at the middle
rail voltage; linear interpolation in the on-time between them (and 0 at zero on-time)."""


RAIL_SPAN_CURRENT_A = 0.04
"""Flyback draw that sets the span of the rail voltages of the tables [A] (estimate: an
upper bound of the average primary current under continuous pulsing, V·t_on²/(2 L_p T)
= 42 mA at 3.7 V, 0.8 µs, 4 µs; the 2N7002K's current limit keeps it lower). The tables
are measured at V_idle and V_idle − {0.5, 1} × R_int × this current; outside, the rail
correction is extrapolated linearly."""


CHAR_MAX_STEP_PER_PWM = 1 / 100
"""TMAX of the pulse deck as a fraction of the PWM period [1]."""


CHAR_PRESET = circuit.AccuracyPreset(
    "characterisation", reltol=1e-3, max_step_per_pwm=CHAR_MAX_STEP_PER_PWM, method="gear"
)
"""ngspice settings of the characterisation decks, whatever the scene's preset: one table
per set of parts and drive (a reference run's warm start reuses it). Gear at reltol 1e-3
under a step cap of a 100th of the PWM period: a tighter reltol moves single pulses by a
few percent, which the bench's errors of the reduced model against the reference include;
changing these settings moves every table and every level calibrated from them."""


Q2_VDS_GRID_V = (
    0.0,
    1e-4,
    3e-4,
    1e-3,
    3e-3,
    0.01,
    0.03,
    0.1,
    0.3,
    1.0,
    2.0,
    5.0,
    10.0,
    20.0,
    40.0,
    60.0,
    80.0,
    100.0,
    125.0,
    150.0,
    175.0,
    200.0,
    225.0,
    250.0,
    275.0,
    300.0,
    350.0,
)
"""Drain voltages of the Q2 and D1 DC tables [V]: dense near 0, where the subthreshold
current of the BSS127S-7 model collapses within the first 10 mV, then every 20-25 V."""


def rail_voltages(scene: Scene) -> tuple[float, float, float]:
    top = board.rail_idle_V(scene, discharging=False)
    span = scene.cell.internal_resistance_ohm * RAIL_SPAN_CURRENT_A
    return (top - span, top - 0.5 * span, top)


def output_grid(scene: Scene) -> tuple[float, int]:
    top = GRID_TOP_FRACTION * scene.target_voltage_V
    return top / (GRID_POINTS - 1), GRID_POINTS


@dataclass(frozen=True)
class PulseInstance:
    name: str
    v0_V: float
    pwm: str
    pulses: int
    rail: int
    fraction: float


PULSE_DECK_PARTS = 2
"""Decks the pulse instances are split over, run at once [1]: the instances do not
interact, but in one deck every instance's switching edges hold the shared time step down for
all; two decks of half the instances each, on two cores, take about a third of the wall time
of one (the DC deck runs beside them). The split moves the tables by the solver's noise
(about 0.1 % of a pulse's charge), so a change of it goes with a new format version
(the cache key holds the version, :data:`drive.levels.tables.FORMAT_VERSION`, not this number)."""


def pulse_deck(
    scene: Scene, channel: Channel, part: int = 0, parts: int = 1
) -> tuple[str, list[PulseInstance], float]:
    """The transient deck of isolated pulses and pulse pairs from precharged outputs: every
    instance (``parts`` 1, the deck the cache key is the digest of), or every ``parts``-th
    from the ``part``-th (the decks that run)."""
    ch = channel.charge
    period = 1.0 / ch.pwm_frequency_Hz
    step, n = output_grid(scene)
    rails = rail_voltages(scene)
    edge = circuit.EDGE_TIME_S
    offset = circuit.PWM_OFFSET_S
    params = board.channel_params(scene)
    keep: tuple[str, ...] = ("rout", "rgser", "rgpd", "r_dea", "c_dea", "rleak", "q1_vto")
    keep += ("q2_vto", "q2_ksub", "lp", "llk", "cw", "c1", "rp", "rs")
    channel_params = {k: f"{params[k]:.9g}" for k in keep}
    # no scene or channel name: scenes with the same parts and drive share the entry
    c = Circuit("drive-sim reduced model: pulse characterisation of one flyback channel")
    c.V("one", "one", c.gnd, 1)
    c.V("zero", "zero", c.gnd, 0)
    for r, v in enumerate(rails):
        c.V(f"bus{r}", f"vbus{r}", c.gnd, f"{v:.9g}")
        c.V(f"dd{r}", f"vdd{r}", c.gnd, f"{board.gate_supply_V(scene, v):.9g}")
    fractions = (*ON_TIME_FRACTIONS, 1.0)
    for f in fractions:
        width = max(f * ch.on_time_s - edge, edge)
        tag = f"{round(f * 1000)}"
        c.V(
            f"pw1_{tag}",
            f"pw1_{tag}",
            c.gnd,
            netlist.pulse(0, 1, offset, edge, edge, width, period, 1),
        )
    width = max(ch.on_time_s - edge, edge)
    c.V("pw2", "pw2", c.gnd, netlist.pulse(0, 1, offset, edge, edge, width, period, 2))
    instances: list[PulseInstance] = []
    for k in range(n):
        v0 = k * step
        instances.append(PulseInstance(f"p{k}", v0, "pw2", 2, 1, 1.0))
        for r in (0, 2):
            instances.append(PulseInstance(f"r{r}_{k}", v0, "pw1_1000", 1, r, 1.0))
        for f in ON_TIME_FRACTIONS:
            tag = f"{round(f * 1000)}"
            instances.append(PulseInstance(f"f{tag}_{k}", v0, f"pw1_{tag}", 1, 1, f))
    instances = instances[part::parts]
    saves = []
    ic = {}
    for inst in instances:
        i = inst.name
        nets = (f"vbus{inst.rail}", c.gnd, f"vdd{inst.rail}", inst.pwm, "one", "zero")
        c.X(i, "flyback_channel", *nets, f"o{i}", f"c{i}", regulate=0, **channel_params)
        ic[f"o{i}"] = ic[f"c{i}"] = inst.v0_V
        saves += [f"v(o{i})", f"i(v.x{i}.vid)", f"i(v.x{i}.vip)", f"v(x{i}.s2)"]
    preset = CHAR_PRESET
    assert preset.max_step_per_pwm is not None
    tmax = period * preset.max_step_per_pwm
    stop = 2 * period + offset
    tran = netlist.Tran(tmax, stop, tmax)
    cards = netlist.Control(tran, circuit.options_of(preset), save=saves, ic=ic)
    libraries = netlist.library_block(
        circuit.LIBRARIES[k] for k in ("q1", "q2", "t1", "d1", "mcu", "dea", "channel")
    )
    return netlist.render(c, cards, libraries=libraries), instances, stop


def dc_deck(scene: Scene) -> tuple[str, float]:
    """The operating-point deck of Q2 (on at the discharge gate drive, and off) and of D1's
    reverse leakage, one instance per drain voltage."""
    p = board.channel_params(scene)
    vdd = board.gate_supply_V(scene, board.rail_idle_V(scene, discharging=True))
    c = Circuit("drive-sim reduced model: Q2 and D1 DC characterisation")
    c.V("dd", "vdd", c.gnd, f"{vdd:.9g}")
    c.V("hi", "hi", c.gnd, 1)
    c.V("lo", "lo", c.gnd, 0)
    for j, v in enumerate(Q2_VDS_GRID_V):
        for state, logic in (("on", "hi"), ("off", "lo")):
            i = f"{state}{j}"
            c.V(f"q{i}", f"q{i}", c.gnd, f"{v:.9g}")
            c.X(f"pin{i}", "lpc1102_pin", logic, "vdd", f"pin{i}", c.gnd, rout=f"{p['rout']:.9g}")
            c.R(f"gs{i}", f"pin{i}", f"g{i}", f"{p['rgser']:.9g}")
            c.R(f"gp{i}", f"g{i}", c.gnd, f"{p['rgpd']:.9g}")
            q2 = {"vto": f"{p['q2_vto']:.9g}", "ksub": f"{p['q2_ksub']:.9g}"}
            c.X(f"Q{i}", "bss127s", f"q{i}", f"g{i}", c.gnd, **q2)
        c.V(f"d{j}", f"d{j}", c.gnd, f"{v:.9g}")
        c.X(f"D{j}", "cmsd2004s", c.gnd, f"d{j}")
    saves = ["v(gon0)"]
    for j in range(len(Q2_VDS_GRID_V)):
        saves += [f"i(vqon{j})", f"i(vqoff{j})", f"i(vd{j})"]
    libraries = netlist.library_block(circuit.LIBRARIES[k] for k in ("q2", "d1", "mcu"))
    return netlist.render(c, netlist.Control("op", save=saves), libraries=libraries), vdd
