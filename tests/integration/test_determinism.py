"""Determinism: the same scene and version give bit-identical metrics on repeat runs, in
one process and in parallel worker processes alike (issue 5).

ngspice is run for real (device models, preset fast, one fixed cycle from rest of a short
scene) and the reduced model beside it; every per-cycle figure and the stroke must be
equal to the last bit, not merely close."""

from __future__ import annotations

import dataclasses
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import pytest

from drive.scene import model as scene
from drive.simulation import Simulation

pytestmark = pytest.mark.ngspice

SCENE = {
    "name": "determinism",
    "actuation_frequency_Hz": 250.0,
    "channels": [{"id": 1, "charge": {"on_time_s": 0.8e-6, "sense_delay_s": 2.5e-6}}],
    "load": {"capacitance_F": 0.5e-9},
    "duration": {"mode": "fixed", "cycles": 1},
    "outputs": {"stress": False, "plots": False, "waveforms": False},
    "preset": "fast",
}


def figures(fidelity: str) -> tuple[Any, ...]:
    """Every metric of one run, as exact floats (module level: a worker process runs it)."""
    sc = scene.from_dict({**SCENE, "fidelity": fidelity})
    result = Simulation(sc).run()
    out: list[Any] = []
    for ch in result.channels:
        out += [dataclasses.astuple(m) for m in ch.cycles]
        out += [ch.stroke_pp_m, ch.energy_per_cycle_J]
    out.append(result.cell_energy_per_cycle_J)
    return tuple(out)


@pytest.mark.parametrize("fidelity", ["device", "reduced"])
def test_repeat_runs_serial_and_parallel_are_bit_identical(fidelity: str) -> None:
    first = figures(fidelity)
    again = figures(fidelity)
    with ProcessPoolExecutor(max_workers=2) as pool:
        parallel = list(pool.map(figures, [fidelity, fidelity]))
    assert first == again
    assert parallel[0] == first and parallel[1] == first
    # the figures are real numbers: a run that produced nothing would compare equal too
    peak = first[0][3]
    assert 150.0 < peak < 230.0
