"""The what-if study's specification and the points it makes.

:class:`Spec` is a whole study, validated (:func:`drive.studies.whatif.make_spec` checks the
options): the area or layer fractions, what is scaled, the drive policies
(:data:`POLICIES`), the level and preset of the points, the base scene and geometry.
:func:`plan` turns it into one :class:`WhatifPoint` per (policy, area): the scaled geometry,
what follows from it (:func:`drive.dea.geometry.derive`), and the point's scene, at the
paper's 86 Hz under ``fixed`` and at the new natural frequency under ``resonance``. The rows,
the spot check and the runner all read a spec and its points, so these sit below them.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Literal

from drive.dea import geometry as geo
from drive.dea.dynamics import QUALITY_FACTOR
from drive.dea.geometry import Geometry, ScaleBy, TensionerScaling
from drive.errors import DriveError, InputError
from drive.scene import model as scene_mod
from drive.scene import paths as scenepath
from drive.scene.model import Scene

Policy = Literal["fixed", "resonance"]

POLICIES: tuple[Policy, ...] = ("fixed", "resonance")

DEFAULT_FIDELITY = "averaged"
"""Level of the sweep's points: ngspice with the flyback averaged over its PWM period, ~30 ms
a run once the tables of a capacitance are made (~35 s each, the same tables the reduced
level needs). Chosen over ``reduced``, which costs the same tables: on this sweep's first
run the reduced level overshot the regulation at small capacitance (V_C peak 238.8 V at
0.18 nF where the device models give 219.8 V; 8.6 pp of charge deficit, 4 % of stroke),
while ``averaged``/``fast`` stayed within 0.03 pp and 0.13 % of them there."""

DEFAULT_PRESET = "fast"
"""Preset of the sweep's points: the bench's fastest ngspice rung (averaged/fast)."""

SCENE = "paper-demo"
"""The base scene: the paper's onboard driver, channel 1."""


# Specification -------------------------------------------------------------------------------
@dataclass(frozen=True)
class Spec:
    """A whole study, validated: what to sweep, how to drive and how to run.

    Attributes
    ----------
    fractions : tuple of float
        Areas (``by = "width"``) or layer counts (``by = "layers"``) as fractions of the
        base geometry's, largest first; 1.0 (the paper's design) is always among them [1].
    by : {"width", "layers"}
        What is scaled (:func:`drive.dea.geometry.scaled`).
    policies : tuple of {"fixed", "resonance"}
        The drive policies.
    fidelity, preset : str
        The level and preset of the sweep's points.
    base : Scene
        The scene every point starts from (its outputs trimmed to what the study reads).
    geometry : Geometry
        The geometry the fractions scale (the paper's unless ``--set`` changed it).
    quality_factor : float
        Q of the TS-DEA's first mode [1].
    check : bool
        Whether to run the device-model spot check.
    tensioner : {"fixed", "scaled"}
        The tensioning mechanism stays the paper's (default), or is narrowed with the
        layers (:func:`drive.dea.geometry.scaled`).
    """

    fractions: tuple[float, ...]
    by: ScaleBy = "width"
    policies: tuple[Policy, ...] = POLICIES
    fidelity: str = DEFAULT_FIDELITY
    preset: str = DEFAULT_PRESET
    base: Scene = field(default_factory=lambda: _base_scene(None))
    geometry: Geometry = geo.PAPER_GEOMETRY
    quality_factor: float = QUALITY_FACTOR
    check: bool = True
    tensioner: TensionerScaling = "fixed"

    @property
    def fixed_frequency_Hz(self) -> float:
        """The ``fixed`` policy's actuation frequency: the base scene's (86 Hz) [Hz]."""
        return self.base.actuation_frequency_Hz


def _base_scene(name: str | None) -> Scene:
    sc = scene_mod.resolve(name or SCENE)
    outputs = dataclasses.replace(
        sc.outputs, stroke=True, stress=False, plots=False, waveforms=False, energy_audit=False
    )
    return dataclasses.replace(sc, outputs=outputs)


# Plan ----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class WhatifPoint:
    """One (policy, area) of the study, with what its geometry gives."""

    policy: Policy
    fraction: float
    geometry: Geometry
    derived: geo.Derived
    scene: Scene

    @property
    def label(self) -> str:
        """E.g. ``fixed 0.5`` [text]."""
        return f"{self.policy} {self.fraction:g}"


def _point_scene(spec: Spec, policy: Policy, fraction: float, geometry: Geometry) -> Scene:
    sc = scene_mod.with_geometry(spec.base, geometry)
    frequency = (
        spec.fixed_frequency_Hz
        if policy == "fixed"
        else geo.derive(geometry, spec.base.target_voltage_V).natural_frequency_Hz
    )
    data = dataclasses.asdict(
        dataclasses.replace(
            sc,
            name=f"whatif-{policy}-{fraction:g}",
            actuation_frequency_Hz=frequency,
            fidelity=spec.fidelity,  # type: ignore[arg-type]
            preset=spec.preset,  # type: ignore[arg-type]
        )
    )

    return scene_mod.from_dict(scenepath.strip_none(data))  # timing checked at the frequency


def plan(spec: Spec) -> list[WhatifPoint]:
    """Every point of the study, ``fixed`` ones first, each area largest first.

    Raises
    ------
    InputError
        When an area's geometry has no free state (named by its fraction) or its scene is
        refused (e.g. a resonance the charge window cannot follow).
    """
    option = "--areas"
    points = []
    for policy in spec.policies:
        for fraction in spec.fractions:
            try:
                g = geo.scaled(spec.geometry, fraction, spec.by, spec.tensioner)
            except InputError as err:
                raise InputError(option, fraction, err.allowed) from None
            try:
                derived = geo.derive(g, spec.base.target_voltage_V)
            except DriveError as err:
                raise InputError(
                    option,
                    fraction,
                    f"an area whose TS-DEA has a free state ({geo.describe_changes(g)}): {err}",
                ) from None
            try:
                sc = _point_scene(spec, policy, fraction, g)
            except InputError as err:
                raise InputError(option, fraction, f"an area whose scene is valid: {err}") from None
            points.append(WhatifPoint(policy, fraction, g, derived, sc))
    return points
