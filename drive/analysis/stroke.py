"""The stroke of a run: the TS-DEA of a scene (the paper's, or its ``[geometry]``'s, with the
scene's electrical load) driven by the run's V_C, and the reference drive's stroke (paper
eq. 6-8: the first mode's oscillator at the actuation frequency, :mod:`drive.dea.dynamics`).
Every level's stroke comes from :func:`strokes`."""

from __future__ import annotations

import threading
from typing import Any

import numpy as np

from drive.analysis.metrics import Waveforms
from drive.dea import dynamics, geometry
from drive.dea.params import PAPER, TSDEAParameters, with_overrides
from drive.scene.model import Scene

_LOCK = threading.Lock()


def dea_parameters(scene: Scene) -> TSDEAParameters:
    """The TS-DEA parameter set with the scene's electrical load: the paper's TS-DEA, or
    the one the scene's ``[geometry]`` gives (:func:`drive.dea.geometry.parameters`, whose
    R and C the scene's load already holds)."""
    base = PAPER
    if scene.geometry is not None:
        base = geometry.parameters(scene.geometry)
    return with_overrides(
        base,
        {
            "electrode_resistance_ohm": scene.load.resistance_ohm,
            "capacitance_F": scene.load.capacitance_F,
        },
    )


MEMO_KEPT = 32
"""Entries kept by each of the memos of :func:`strokes` [1]."""

_DEA_PARAMETERS: dict[Scene, Any] = {}
_REFERENCE_STROKES: dict[tuple[Any, ...], float] = {}


def _remember(memo: dict[Any, Any], key: Any, value: Any) -> Any:
    with _LOCK:
        memo[key] = value
        while len(memo) > MEMO_KEPT:
            del memo[next(iter(memo))]
    return value


def strokes(
    scene: Scene, quality_factor: float, time_s: np.ndarray, v_c: np.ndarray, start_s: float
) -> tuple[float, float]:
    """Peak-to-peak stroke of the cycle from ``start_s`` and of the reference drive [m].

    The TS-DEA parameters of a scene and its reference stroke depend on the scene alone, so
    they are remembered (they cost ~0.2 ms a run, when the rest of a run costs ~2 ms); only
    V_C is cut to the cycle (the same samples as the window of the whole waveform).
    """
    params = _DEA_PARAMETERS.get(scene)
    if params is None:
        params = _remember(_DEA_PARAMETERS, scene, dea_parameters(scene))
    vmax = max(1.5 * scene.target_voltage_V, float(v_c.max()) * 1.01)
    osc = dynamics.oscillator(params, quality_factor=quality_factor, max_voltage_V=vmax)
    w = Waveforms(time_s, {"vc": v_c}).window(start_s, start_s + scene.period_s)
    stroke = osc.steady_stroke(w.time_s, w["vc"], scene.actuation_frequency_Hz)
    key = (params, quality_factor, vmax, scene.target_voltage_V, scene.actuation_frequency_Hz)
    reference = _REFERENCE_STROKES.get(key)
    if reference is None:
        reference = _remember(
            _REFERENCE_STROKES,
            key,
            dynamics.reference_stroke(
                params, osc, scene.target_voltage_V, scene.actuation_frequency_Hz
            ),
        )
    return stroke, reference
