"""Each device model of spice/ against its datasheet points, with real ngspice.

Datasheet values are quoted, with their documents, in the header of each
.lib file. Tolerances: a datasheet limit is asserted as the limit;
a typical value within the stated percentage (the model was fitted to it).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import cumulative_trapezoid, trapezoid

from drive.parts import ATB322515, subckt_defaults

pytestmark = pytest.mark.ngspice

Q1 = "2n7002k.lib"
Q2 = "bss127s.lib"


def sweep(d: dict) -> np.ndarray:
    """The swept source's values of a .dc run."""
    return d["v(v-sweep)"] if "v(v-sweep)" in d else d["v-sweep"]


def threshold(ngspice, lib: str, sub: str, params: str = "") -> float:  # type: ignore[no-untyped-def]
    """VGS at which ID = 250 uA with VDS = VGS [V]."""
    d = ngspice(f"Vg g 0 DC 2\nVm g d 0\nX1 d g 0 {sub} {params}", ".dc Vg 0.5 6 0.002", lib)
    vg, i = sweep(d), d["i(vm)"]
    return float(np.interp(250e-6, i, vg))


def drain_current(ngspice, lib: str, sub: str, vgs: float, vds: float) -> float:  # type: ignore[no-untyped-def]
    d = ngspice(f"Vg g 0 DC {vgs}\nVd d 0 DC {vds}\nX1 d g 0 {sub}", ".op", lib)
    return float(-d["i(vd)"][0])


def on_resistance(ngspice, lib: str, sub: str, vgs: float, amps: float) -> float:  # type: ignore[no-untyped-def]
    d = ngspice(f"Vg g 0 DC {vgs}\nId 0 d DC {amps}\nX1 d g 0 {sub}", ".op", lib)
    return float(d["v(d)"][0]) / amps


def capacitances(ngspice, lib: str, sub: str, vds: float) -> tuple[float, float, float]:  # type: ignore[no-untyped-def]
    """Ciss, Crss, Coss at VDS from slow ramps (C = I / (dV/dt)) [F]."""
    slope = 1e6  # V/s
    # Ciss: gate ramp 0 -> 0.5 V with the drain held at vds
    d = ngspice(
        f"Vg g 0 PWL(0 0 0.5u 0.5)\nVd d 0 DC {vds}\nX1 d g 0 {sub}",
        ".tran 1n 0.5u 0 1n",
        lib,
    )
    ciss = float(np.median(-d["i(vg)"][len(d["i(vg)"]) // 2 :])) / slope
    # Crss and Coss: drain ramp around vds, gate held at 0 V
    d = ngspice(
        f"Vg g 0 DC 0\nVd d 0 PWL(0 {vds} 0.5u {vds + 0.5})\nX1 d g 0 {sub}",
        ".tran 1n 0.5u 0 1n",
        lib,
    )
    half = len(d["i(vg)"]) // 2
    crss = float(np.median(d["i(vg)"][half:])) / slope
    coss = float(np.median(-d["i(vd)"][half:])) / slope
    return ciss, crss, coss


def gate_charge(ngspice, lib: str, sub: str, vgs: float) -> float:  # type: ignore[no-untyped-def]
    """Qg to VGS [C]: the JEDEC test, 1 mA into the gate from 0 V, 250 mA into the
    drain from a clamp at 10 V (VDS sits at 10 V until the channel takes it all)."""
    d = ngspice(
        "Ig 0 gi PWL(0 0 1n 1m)\nVm gi g 0\nRgl g 0 1G\n"
        "Id 0 d DC 0.25\nDcl d cl dclamp\nVcl cl 0 DC 10\n.model dclamp D(Is=1e-9 N=0.05)\n"
        f"X1 d g 0 {sub}",
        ".tran 0.2n 1u 0 0.2n",
        lib,
    )
    vg = d["v(g)"]
    q = cumulative_trapezoid(d["i(vm)"], d["time"], initial=0.0)
    k = int(np.argmax(vg >= vgs))
    assert k > 0, "the gate never reached vgs"
    return float(np.interp(vgs, vg[k - 1 : k + 1], q[k - 1 : k + 1]))


# 2N7002K ---------------------------------------------------------------------------
def test_2n7002k_threshold_in_datasheet_range(ngspice) -> None:  # type: ignore[no-untyped-def]
    vth = threshold(ngspice, Q1, "q2n7002k")
    assert 1.0 <= vth <= 2.5
    assert vth == pytest.approx(1.94, abs=0.05)  # the fitted value


def test_2n7002k_on_resistance_and_on_current(ngspice) -> None:  # type: ignore[no-untyped-def]
    assert on_resistance(ngspice, Q1, "q2n7002k", 4.5, 0.2) <= 4.0
    assert on_resistance(ngspice, Q1, "q2n7002k", 10.0, 0.5) <= 2.0
    assert drain_current(ngspice, Q1, "q2n7002k", 4.5, 10.0) >= 0.5
    assert drain_current(ngspice, Q1, "q2n7002k", 10.0, 7.5) >= 0.8


def test_2n7002k_transconductance(ngspice) -> None:  # type: ignore[no-untyped-def]
    d = ngspice("Vg g 0 DC 2.5\nVd d 0 DC 10\nX1 d g 0 q2n7002k", ".dc Vg 2 5 0.001", Q1)
    vg, i = sweep(d), -d["i(vd)"]
    gfs = np.gradient(i, vg)
    assert float(np.interp(0.2, i, gfs)) >= 0.1  # >= 100 mS at 200 mA


def test_2n7002k_at_a_3v3_gate(ngspice) -> None:  # type: ignore[no-untyped-def]
    # not specified by any vendor: the model's choice, ~0.37 A (see the .lib header)
    assert drain_current(ngspice, Q1, "q2n7002k", 3.3, 5.0) == pytest.approx(0.37, rel=0.1)


def test_2n7002k_capacitances(ngspice) -> None:  # type: ignore[no-untyped-def]
    ciss, crss, coss = capacitances(ngspice, Q1, "q2n7002k", 25.0)
    # 15 %: the datasheet gives typical values only; the fit lands within 8 %
    assert ciss == pytest.approx(30e-12, rel=0.15)
    assert crss == pytest.approx(2.5e-12, rel=0.15)
    assert coss == pytest.approx(6e-12, rel=0.15)


def test_2n7002k_gate_charge(ngspice) -> None:  # type: ignore[no-untyped-def]
    # datasheet: Qg 0.4 nC typ, 0.6 nC max at VDS 10 V, VGS 4.5 V, ID 250 mA
    qg = gate_charge(ngspice, Q1, "q2n7002k", 4.5)
    # lower bound 0.3 nC: the typical 0.4 less 25 %, the tolerance a hand-fitted
    # typical value carries here (no minimum is specified); the fit gives 0.40
    assert 0.3e-9 <= qg <= 0.6e-9
    assert qg == pytest.approx(0.40e-9, rel=0.05)  # the fitted value


def test_2n7002k_breakdown_and_body_diode(ngspice) -> None:  # type: ignore[no-untyped-def]
    assert drain_current(ngspice, Q1, "q2n7002k", 0.0, 60.0) <= 10e-6  # BV >= 60 V @ 10 uA
    assert drain_current(ngspice, Q1, "q2n7002k", 0.0, 75.0) > 1e-3  # avalanches by 75 V
    d = ngspice("Vg g 0 DC 0\nIs 0 s DC 0.2\nX1 0 g s q2n7002k", ".op", Q1)
    assert float(d["v(s)"][0]) <= 1.3  # VSD <= 1.3 V @ 200 mA


# BSS127S-7 -------------------------------------------------------------------------
def test_bss127s_threshold_nominal_and_corners(ngspice) -> None:  # type: ignore[no-untyped-def]
    vth = threshold(ngspice, Q2, "bss127s")
    assert 3.0 <= vth <= 4.5
    assert vth == pytest.approx(3.48, abs=0.05)
    assert threshold(ngspice, Q2, "bss127s", "vto=3.04") == pytest.approx(3.0, abs=0.05)
    assert threshold(ngspice, Q2, "bss127s", "vto=4.54") == pytest.approx(4.5, abs=0.05)


def test_bss127s_on_resistance(ngspice) -> None:  # type: ignore[no-untyped-def]
    r10 = on_resistance(ngspice, Q2, "bss127s", 10.0, 16e-3)
    r5 = on_resistance(ngspice, Q2, "bss127s", 5.0, 16e-3)
    assert r10 <= 160 and r10 == pytest.approx(80, rel=0.1)
    assert r5 <= 190 and r5 == pytest.approx(95, rel=0.15)


def test_bss127s_transfer_admittance(ngspice) -> None:  # type: ignore[no-untyped-def]
    d = ngspice("Vg g 0 DC 4\nVd d 0 DC 10\nX1 d g 0 bss127s", ".dc Vg 3 8 0.001", Q2)
    vg, i = sweep(d), -d["i(vd)"]
    yfs = float(np.interp(16e-3, i, np.gradient(i, vg)))
    # 25 %: |Yfs| is a typical figure of the datasheet, without limits
    assert yfs == pytest.approx(76e-3, rel=0.25)


def test_bss127s_barely_conducts_at_a_3v3_gate(ngspice) -> None:  # type: ignore[no-untyped-def]
    # a 220 V DEA behind 0.41 Mohm asks for 0.54 mA
    i33 = drain_current(ngspice, Q2, "bss127s", 3.3, 200.0)
    i42 = drain_current(ngspice, Q2, "bss127s", 4.2, 200.0)
    assert i33 < 0.1 * 0.54e-3
    assert i42 > 10 * 0.54e-3


def test_bss127s_blocks_600_v(ngspice) -> None:  # type: ignore[no-untyped-def]
    assert drain_current(ngspice, Q2, "bss127s", 0.0, 600.0) <= 0.1e-6  # IDSS @ 600 V
    assert drain_current(ngspice, Q2, "bss127s", 0.0, 700.0) > 250e-6  # avalanches by 700 V


# CMSD2004S -------------------------------------------------------------------------
def diode_voltage(ngspice, amps: float) -> float:  # type: ignore[no-untyped-def]
    d = ngspice(f"If 0 a DC {amps}\nX1 a 0 cmsd2004s", ".op", "cmsd2004s.lib")
    return float(d["v(a)"][0])


def test_cmsd2004s_forward_voltage(ngspice) -> None:  # type: ignore[no-untyped-def]
    assert diode_voltage(ngspice, 20e-3) <= 0.87
    assert diode_voltage(ngspice, 100e-3) <= 1.0
    assert diode_voltage(ngspice, 225e-3) <= 1.25


def test_cmsd2004s_reverse_leakage_and_breakdown(ngspice) -> None:  # type: ignore[no-untyped-def]
    d = ngspice("Vr k 0 DC 240\nX1 0 k cmsd2004s", ".dc Vr 200 320 0.1", "cmsd2004s.lib")
    v, i = sweep(d), -d["i(vr)"]
    assert float(np.interp(240.0, v, i)) <= 100e-9
    vbr = float(np.interp(100e-6, i, v))
    assert 300.0 <= vbr <= 305.0


def test_cmsd2004s_capacitance(ngspice) -> None:  # type: ignore[no-untyped-def]
    d = ngspice("Vr k 0 PWL(0 0 1u 0.05)\nX1 0 k cmsd2004s", ".tran 1n 1u 0 1n", "cmsd2004s.lib")
    c = float(np.median(-d["i(vr)"][len(d["i(vr)"]) // 2 :])) / 0.05e6
    assert 1e-12 < c <= 5e-12


def test_cmsd2004s_reverse_recovery(ngspice) -> None:  # type: ignore[no-untyped-def]
    # datasheet condition: IF = IR = 30 mA, recovery to Irr = 3 mA, RL = 100 ohm
    vf = diode_voltage(ngspice, 30e-3)
    d = ngspice(
        f"Vs s 0 PWL(0 {3.0 + vf} 1u {3.0 + vf} 1.001u -3 2u -3)\nRl s a 100\nX1 a 0 cmsd2004s",
        ".tran 0.1n 1.5u 0 0.2n",
        "cmsd2004s.lib",
    )
    t, i = d["time"], -d["i(vs)"]
    assert float(np.interp(0.9e-6, t, i)) == pytest.approx(30e-3, rel=0.05)
    cross = t[np.nonzero((t > 1e-6) & (i < 0))[0][0]]
    late = (t > cross) & (i > -3e-3)
    recovered = t[np.nonzero(late)[0][0]]
    trr = recovered - cross
    assert 10e-9 < trr <= 50e-9


# ATB322515-0110 --------------------------------------------------------------------
T1 = "atb322515.lib"
LLK = subckt_defaults(T1, "atb322515")["llk"]


def test_atb322515_dcr(ngspice) -> None:  # type: ignore[no-untyped-def]
    d = ngspice("Ip 0 p1 DC 0.1\nXT p1 0 0 s2 atb322515\nRl s2 0 1e9", ".op", T1)
    assert float(d["v(p1)"][0]) / 0.1 == pytest.approx(0.5, rel=1e-3)
    d = ngspice("Is 0 s2 DC 1e-3\nXT p1 0 0 s2 atb322515\nRl p1 0 1e9", ".op", T1)
    assert float(d["v(s2)"][0]) / 1e-3 == pytest.approx(60.0, rel=1e-3)


def lock_in(t: np.ndarray, x: np.ndarray, f: float) -> complex:
    """Complex amplitude of x at frequency f over the last 4 periods."""
    sel = t >= t[-1] - 4 / f
    tt, xx = t[sel], x[sel]
    w = 2 * np.pi * f
    span = tt[-1] - tt[0]
    a = 2 / span * trapezoid(xx * np.sin(w * tt), tt)
    b = 2 / span * trapezoid(xx * np.cos(w * tt), tt)
    return complex(a, b)  # x ~ a sin + b cos  ->  phasor a + jb relative to sin


def test_atb322515_inductance_ratio_and_leakage(ngspice) -> None:  # type: ignore[no-untyped-def]
    # 100 kHz, 20 mV: the catalog's measurement frequency, far below saturation
    f = 100e3
    w = 2 * np.pi * f
    opts = ".options method=gear reltol=1e-5"
    d = ngspice(
        "Vp p1 0 SIN(0 0.02 100k)\nXT p1 0 0 s2 atb322515\nRl s2 0 1e9",
        ".tran 5n 80u 0 5n",
        T1,
        options=opts,
    )
    z = lock_in(d["time"], d["v(p1)"], f) / lock_in(d["time"], -d["i(vp)"], f)
    lp = z.imag / w
    assert lp == pytest.approx(7.0e-6, rel=0.2)  # datasheet 7.0 uH +-20 % (Lm + leakage)
    assert lp == pytest.approx(7.03e-6 + LLK, rel=0.02)
    assert z.real == pytest.approx(0.5, rel=0.05)  # the primary DCR
    ratio = abs(lock_in(d["time"], d["v(s2)"], f)) / 0.02
    assert ratio == pytest.approx(10.0, rel=0.05)  # 1:10 (less the leakage division)
    # secondary shorted: the series inductance seen at the primary is the leakage
    d = ngspice(
        "Vp p1 0 SIN(0 0.02 100k)\nXT p1 0 0 s2 atb322515\nRsc s2 0 1e-3",
        ".tran 5n 80u 0 5n",
        T1,
        options=opts,
    )
    z = lock_in(d["time"], d["v(p1)"], f) / lock_in(d["time"], -d["i(vp)"], f)
    assert z.imag / w <= 0.4e-6  # datasheet max 0.4 uH
    # the model's 0.25 uH plus what the referred 0.6 ohm in parallel with Lm adds
    referred = 1 / (1 / 0.6 + 1 / (1j * w * 7.03e-6))
    # within 10 %: the lock-in of a gear-integrated transient reads ~7 % high here
    assert z.imag / w == pytest.approx(LLK + referred.imag / w, rel=0.10)
    assert z.real == pytest.approx(0.5 + 60 / 100, rel=0.05)  # both DCRs, referred


def test_atb322515_saturates_as_the_datasheet_curve(ngspice) -> None:  # type: ignore[no-untyped-def]
    # 3.7 V on the primary for 2 us, secondary open: I against flux linkage
    # (the model's leakage, LLK = 0.2 uH, is taken off the terminal flux)
    d = ngspice(
        "Vp p1 0 PWL(0 0 1n 3.7)\nXT p1 0 0 s2 atb322515\nRl s2 0 1e9",
        ".tran 1n 2u 0 2n",
        T1,
        options=".options method=gear reltol=1e-5",
    )
    t, v, i = d["time"], d["v(p1)"], -d["i(vp)"]
    from scipy.integrate import cumulative_trapezoid

    core_flux = cumulative_trapezoid(v - 0.5 * i, t, initial=0.0) - LLK * i
    assert i.max() > 1.0  # driven well past the 0.6 A knee
    # the first ~0.3 us ring the leakage against the referred winding capacitance
    for amps in (0.4, 0.6, 0.8, 1.0):
        k = int(np.argmax((i >= amps) & (t > 0.3e-6)))
        assert i[k] == pytest.approx(ATB322515.current_after(core_flux[k]), rel=0.03, abs=0.01)


# LP311013, LPC1102, DEA ---------------------------------------------------------
def test_cell_internal_resistance(ngspice) -> None:  # type: ignore[no-untyped-def]
    d = ngspice("XB p 0 lp311013\nIl p 0 DC 0.1", ".op", "lp311013.lib")
    assert float(d["v(p)"][0]) == pytest.approx(3.7 - 0.1 * 2.5, abs=1e-9)


def test_mcu_pin_and_regulator(ngspice) -> None:  # type: ignore[no-untyped-def]
    body = (
        "Vcell cell 0 DC 3.7\nXs cell vdd 0 mcu_supply_regulated imcu=0\n"
        "Vl l 0 DC 1\nXp l vdd o 0 lpc1102_pin\nIl o 0 DC 4m"
    )
    d = ngspice(body, ".op", "lpc1102.lib")
    assert float(d["v(vdd)"][0]) == pytest.approx(3.3, abs=1e-9)
    assert float(d["v(o)"][0]) == pytest.approx(3.3 - 4e-3 * 75, abs=1e-6)
    # the cell supplies the pin's current: the regulator and pin create no energy
    assert float(-d["i(vcell)"][0]) == pytest.approx(4e-3, rel=1e-6)
    sink = ngspice(
        body.replace("Il o 0 DC 4m", "Il vdd o DC 4m").replace("DC 1\n", "DC 0\n"),
        ".op",
        "lpc1102.lib",
    )
    assert float(-sink["i(vcell)"][0]) == pytest.approx(4e-3, rel=1e-6)  # sinks to ground
    low = ngspice(body.replace("DC 3.7", "DC 3.0"), ".op", "lpc1102.lib")
    assert float(low["v(vdd)"][0]) == pytest.approx(2.9, abs=1e-9)  # 0.1 V dropout


def test_dea_rc_charging_matches_analytic_within_half_percent(ngspice) -> None:  # type: ignore[no-untyped-def]
    # an ideal stiff 220 V square wave at the terminals, 86 Hz, from rest
    period = 1 / 86.0
    d = ngspice(
        f"Vs t 0 PULSE(0 220 0 1n 1n {period / 2} {period})\nXD t vc 0 dea_load",
        f".tran 1u {2 * period} 0 2u",
        "dea.lib",
        options=".options reltol=1e-5",
    )
    t, vc = d["time"], d["v(vc)"]
    tau = 0.41e6 * 1.69e-9
    first = t < period / 2
    analytic = 220.0 * (1 - np.exp(-t[first] / tau))
    assert np.max(np.abs(vc[first] - analytic)) <= 0.005 * 220.0
    # and the discharge half
    half = (t > period / 2 + 5e-6) & (t < period)
    v_half = 220.0 * (1 - np.exp(-(period / 2) / tau))
    analytic = v_half * np.exp(-(t[half] - period / 2) / tau)
    assert np.max(np.abs(vc[half] - analytic)) <= 0.005 * 220.0
