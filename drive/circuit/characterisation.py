"""The characterisation decks of the reduced and averaged levels: small ngspice decks of the
device models (``spice/``) that measure what one PWM pulse of a channel does, at the
scene's parts, drive and cell. A transient deck of isolated pulses and pulse pairs from
precharged outputs, at three rail voltages and shortened on-times, and a DC deck of Q2
(off and at the scene's discharge gate drive) and D1's reverse leakage against the output
voltage. :func:`drive.levels.tables.characterise` runs them and tabulates the results."""

from __future__ import annotations

from dataclasses import dataclass

from drive import parts
from drive.circuit import board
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


def inlined_libraries(*keys: str) -> str:
    return "\n".join(
        f"* ---- {circuit.LIBRARIES[k]} ----\n{(parts.SPICE_DIR / circuit.LIBRARIES[k]).read_text()}"
        for k in keys
    )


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
    plist = " ".join(f"{k}={params[k]:.9g}" for k in keep)
    lines = [
        # no scene or channel name: scenes with the same parts and drive share the entry
        "* drive-sim reduced model: pulse characterisation of one flyback channel",
        inlined_libraries("q1", "q2", "t1", "d1", "mcu", "dea", "channel"),
        "Vone one 0 1",
        "Vzero zero 0 0",
    ]
    for r, v in enumerate(rails):
        lines.append(f"Vbus{r} vbus{r} 0 {v:.9g}")
        lines.append(f"Vdd{r} vdd{r} 0 {board.gate_supply_V(scene, v):.9g}")
    fractions = (*ON_TIME_FRACTIONS, 1.0)
    for f in fractions:
        width = max(f * ch.on_time_s - edge, edge)
        tag = f"{round(f * 1000)}"
        lines.append(
            f"Vpw1_{tag} pw1_{tag} 0 PULSE(0 1 {offset:.9g} {edge:g} {edge:g} {width:.9g} "
            f"{period:.9g} 1)"
        )
    width = max(ch.on_time_s - edge, edge)
    lines.append(f"Vpw2 pw2 0 PULSE(0 1 {offset:.9g} {edge:g} {edge:g} {width:.9g} {period:.9g} 2)")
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
    ics = []
    for inst in instances:
        i = inst.name
        lines.append(
            f"X{i} vbus{inst.rail} 0 vdd{inst.rail} {inst.pwm} one zero o{i} c{i} "
            f"flyback_channel regulate=0 {plist}"
        )
        ics.append(f"v(o{i})={inst.v0_V:.9g} v(c{i})={inst.v0_V:.9g}")
        saves += [f"v(o{i})", f"i(v.x{i}.vid)", f"i(v.x{i}.vip)", f"v(x{i}.s2)"]
    preset = CHAR_PRESET
    assert preset.max_step_per_pwm is not None
    tmax = period * preset.max_step_per_pwm
    stop = 2 * period + offset
    lines += [
        (
            f".options reltol={preset.reltol:g} abstol={preset.abstol_A:g} "
            f"vntol={preset.vntol_V:g} method={preset.method}"
        ),
        ".save " + " ".join(saves),
        f".tran {tmax:.6g} {stop:.9g} 0 {tmax:.6g}",
        ".ic " + " ".join(ics),
        ".end",
    ]
    return "\n".join(lines) + "\n", instances, stop


def dc_deck(scene: Scene) -> tuple[str, float]:
    """The operating-point deck of Q2 (on at the discharge gate drive, and off) and of D1's
    reverse leakage, one instance per drain voltage."""
    p = board.channel_params(scene)
    vdd = board.gate_supply_V(scene, board.rail_idle_V(scene, discharging=True))
    lines = [
        "* drive-sim reduced model: Q2 and D1 DC characterisation",
        inlined_libraries("q2", "d1", "mcu"),
        f"Vdd vdd 0 {vdd:.9g}",
        "Vhi hi 0 1",
        "Vlo lo 0 0",
    ]
    for j, v in enumerate(Q2_VDS_GRID_V):
        for state, logic in (("on", "hi"), ("off", "lo")):
            i = f"{state}{j}"
            lines += [
                f"Vq{i} q{i} 0 {v:.9g}",
                f"Xpin{i} {logic} vdd pin{i} 0 lpc1102_pin rout={p['rout']:.9g}",
                f"Rgs{i} pin{i} g{i} {p['rgser']:.9g}",
                f"Rgp{i} g{i} 0 {p['rgpd']:.9g}",
                f"XQ{i} q{i} g{i} 0 bss127s vto={p['q2_vto']:.9g} ksub={p['q2_ksub']:.9g}",
            ]
        lines += [f"Vd{j} d{j} 0 {v:.9g}", f"XD{j} 0 d{j} cmsd2004s"]
    saves = ["v(gon0)"]
    for j in range(len(Q2_VDS_GRID_V)):
        saves += [f"i(vqon{j})", f"i(vqoff{j})", f"i(vd{j})"]
    lines += [".save " + " ".join(saves), ".op", ".end"]
    return "\n".join(lines) + "\n", vdd
