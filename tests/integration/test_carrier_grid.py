"""The PWM carriers' times on their binary grid, as ngspice reads them (real ngspice, an
operating point of 0 V sources; about a second): every time :func:`netlist.grid_text`
writes reaches ngspice as the grid multiple it stands for, where Python's shortest decimal
(``repr``) reached it one bit off for about a third of such values."""

from __future__ import annotations

import random
import struct
import subprocess
from pathlib import Path

import pytest

from drive.circuit import netlist

pytestmark = pytest.mark.ngspice

GRID = netlist.BREAKPOINT_GRID_S


def _read_by_ngspice(texts: list[str], folder: Path) -> list[float]:
    lines = ["grid probe"]
    for i, text in enumerate(texts):
        lines += [f"R{i} n{i} 0 1", f"V{i} n{i} 0 DC {text}"]
    lines += [".control", "op", "write out.raw", "quit", ".endc", ".end"]
    (folder / "probe.cir").write_text("\n".join(lines) + "\n")
    subprocess.run(
        ["ngspice", "-b", "probe.cir"], cwd=folder, capture_output=True, timeout=60, check=True
    )
    raw = (folder / "out.raw").read_bytes()
    start = raw.index(b"Binary:\n") + len(b"Binary:\n")
    names = [
        row.split()[1]
        for row in raw[:start].decode().split("Variables:\n")[1].split("Binary:")[0].splitlines()
        if row.strip()
    ]
    values = dict(zip(names, struct.unpack(f"<{len(names)}d", raw[start : start + 8 * len(names)])))
    return [values[f"v(n{i})"] for i in range(len(texts))]


def test_ngspice_reads_every_carrier_time_on_the_grid(tmp_path: Path) -> None:
    rng = random.Random(1)
    # PWM edges, widths and periods, window starts of ms to s, and the 0.1 Hz scene's
    times = [rng.uniform(1.0, 10.0) * 10 ** rng.uniform(-9, 1) for _ in range(200)]
    times += [3e-8, 1e-8, 7.9e-7, 4e-6, 0.007751967984404473, 0.015503905969126208, 5.000001]
    texts = [netlist.grid_text(t, GRID) for t in times]
    read = _read_by_ngspice(texts, tmp_path)
    for t, text, got in zip(times, texts, read, strict=True):
        assert got == netlist.ngspice_reads(text), text
        assert got / GRID == round(got / GRID), text  # a whole multiple of the grid
        assert abs(got - t) <= 3 * GRID, text  # the nearest multiple or one beside it
    # what Python's shortest decimal gives: ngspice's reader moves some of them off it
    shortest = [repr(round(t / GRID) * GRID) for t in times]
    off = sum(g / GRID != round(g / GRID) for g in _read_by_ngspice(shortest, tmp_path))
    assert off > 0
