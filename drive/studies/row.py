"""The columns of a study's rows: what one point of a sweep, a Monte Carlo or a what-if
gives, in SI units or as named."""

from __future__ import annotations

CHANNEL_METRICS = (
    "v_c_peak_V",
    "charge_deficit_pp",
    "discharge_residual_pp",
    "t95_s",
    "stroke_um",
    "reference_stroke_um",
    "stroke_ratio",
    "energy_per_cycle_J",
    "efficiency",
)
"""Figures of one channel in a row (the first active channel's under these names, the
others' as ``ch<id>_<name>``): V_C peak [V]; charge deficit 1 − V_C peak/target and
discharge residual min V_C/target of the last cycle, in percentage points of the target
[pp]; t95 [s]; stroke and the reference drive's stroke [µm]; their ratio [1]; the
flyback's input from the rail per cycle [J]; energy into the DEA over that [1]."""

METRICS = (
    "channel",
    *CHANNEL_METRICS,
    "cell_energy_per_cycle_J",
    "fidelity",
    "preset",
    "cycles",
    "steady_state",
    "recovered",
    "flags",
    "error",
)
"""The columns of a row that depend only on the scene (deterministic): the figures, the
cell's energy per cycle [J], the fidelity level and preset that ran (``--fidelity auto``
resolved), the cycles simulated, whether the last cycle was periodic, whether ngspice's
recovery ladder was needed, the guards' flags (check names, ``;``-separated) and the error
of a point that failed ("" otherwise; its figures are then None)."""

ROW_COLUMNS = (*METRICS, "wall_s", "cached")
"""Every column of a row: :data:`METRICS`, then the point's wall time when it was computed
[s] and whether this row came from the cache."""
