"""The start-up times ``drive-sim bench`` reports: the whole-process wall and CPU time of a few
CLI commands (:data:`STARTUP_COMMANDS`) against their targets, measured apart from the
bench's runs (first, alone on the cores) since what they time is Python's imports and the
CLI's own start, not a simulation.
"""

from __future__ import annotations

import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from typing import Any

Progress = Callable[[str], None]

STARTUP_COMMANDS: dict[str, tuple[str, ...]] = {
    "drive-sim --help": ("--help",),
    "drive-sim run --fidelity reduced --no-report": ("run", "--fidelity", "reduced", "--no-report"),
}
"""The commands whose whole-process time the bench measures (the default scene)."""

STARTUP_TARGETS_S = {
    "drive-sim --help": 0.3,
    "drive-sim run --fidelity reduced --no-report": 1.0,
}
"""Targets of those commands on an idle machine, the minimum wall time over the runs [s]."""

STARTUP_RUNS = 5
"""Runs of each start-up command [1]; the minimum is the figure (the least disturbed)."""

STARTUP_TIMEOUT_S = 120.0
"""Longest a start-up command may take before its row records it as hung [s]."""

_CLI = "import sys; from drive.cli import main; sys.argv[0] = 'drive-sim'; main()"
"""What the ``drive-sim`` console script runs."""


def startup_times(
    runs: int = STARTUP_RUNS, progress: Progress | None = None
) -> list[dict[str, Any]]:
    """Each of :data:`STARTUP_COMMANDS` run ``runs`` times as a whole process, one at a time,
    in an empty folder: its wall time and CPU time (user + system of the process and its
    children) [s], with the minimum, median and maximum, and whether the minimum meets
    :data:`STARTUP_TARGETS_S`. A command that fails or hangs gives a row with its ``error``
    (a measurement never stops the bench)."""
    out = []
    with tempfile.TemporaryDirectory(prefix="drive-sim-startup-") as here:
        for label, args in STARTUP_COMMANDS.items():
            walls, cpus, error = [], [], ""
            for _ in range(runs):
                before = resource.getrusage(resource.RUSAGE_CHILDREN)
                start = time.perf_counter()
                try:
                    done = subprocess.run(
                        [sys.executable, "-c", _CLI, *args],
                        capture_output=True,
                        text=True,
                        timeout=STARTUP_TIMEOUT_S,
                        check=False,
                        cwd=here,
                    )
                except subprocess.TimeoutExpired:
                    error = f"did not end within {STARTUP_TIMEOUT_S:g} s"
                    break
                walls.append(time.perf_counter() - start)
                after = resource.getrusage(resource.RUSAGE_CHILDREN)
                cpus.append((after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime))
                if done.returncode != 0:
                    error = f"exit {done.returncode}: {_last_line(done.stderr)}"
                    break
            row: dict[str, Any] = {"command": label, "runs": len(walls), "error": error}
            row["target_s"] = STARTUP_TARGETS_S[label]
            if walls and not error:
                row.update(
                    wall_min_s=min(walls),
                    wall_median_s=statistics.median(walls),
                    wall_max_s=max(walls),
                    cpu_min_s=min(cpus),
                    met=min(walls) <= STARTUP_TARGETS_S[label],
                )
            else:
                row["met"] = False
            out.append(row)
            if progress is not None:
                shown = f"{row['wall_min_s']:.3f} s (min of {runs})" if not error else error
                progress(f"start-up: {label}: {shown}")
    return out


def _last_line(text: str) -> str:
    """The last non-empty line of a command's stderr (its error; the lines before are its
    progress), at most 200 characters, with no ``|`` to break a Markdown table."""
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    return (lines[-1] if lines else "no message")[-200:].replace("|", "/")
