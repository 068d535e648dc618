"""Plots of a failed golden case (matplotlib, Agg): the overlay of gold, new run and the
envelope, and the difference with its tolerance. Each function returns PNG bytes; the
command writes them (:mod:`drive.io`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import matplotlib

matplotlib.use("Agg")

import io
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from drive import io as dio
from drive.golden import compare
from drive.golden import compare as check
from drive.golden.gold import signal_time_tolerance_s
from drive.golden.run import CheckRun
from drive.report.plots import _png

if TYPE_CHECKING:
    from drive.golden.case import GoldenCase
    from drive.golden.gold import Gold
    from drive.golden.sample import Sample


def _axes(count: int) -> tuple[plt.Figure, list[plt.Axes]]:
    fig, axes = plt.subplots(
        count,
        1,
        figsize=(10, 2.6 * count + 0.6),
        sharex=True,
        constrained_layout=True,
        squeeze=False,
    )
    return fig, list(axes[:, 0])


def overlay_png(case: GoldenCase, gold: Gold, new: Sample, failed: set[str]) -> bytes:
    """Gold, new run and the envelope band of each signal against time."""
    signals = [s for s in case.signals if s.name in gold.sample.signals and s.name in new.signals]
    fig, axes = _axes(max(1, len(signals)))
    t_ms = gold.sample.time_s * 1e3
    for ax, s in zip(axes, signals, strict=False):
        g, n = gold.sample.signals[s.name], new.signals[s.name]
        tol = gold.tolerances.get(f"envelope {s.name}")
        if tol is not None:
            env = check.envelope(
                n,
                g,
                gold.sample.step_s,
                signal_time_tolerance_s(s, gold.sample.info.get("scene")),
                tol.reltol,
                tol.abstol,
            )
            ax.fill_between(
                t_ms,
                env.lower,
                env.upper,
                color="tab:orange",
                alpha=0.25,
                label="envelope",
                linewidth=0,
            )
        ax.plot(t_ms, g, color="k", linewidth=1.0, label="gold")
        ax.plot(t_ms, n, color="tab:blue", linewidth=0.8, label="new")
        mark = "FAILED" if s.name in failed else "passed"
        ax.set_title(f"{s.name} [{s.unit}]: {mark}", fontsize=9)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=7)
    axes[-1].set_xlabel("time from the window's start [ms]")
    fig.suptitle(f"drive-sim check {case.name}: gold against the new run", fontsize=10)
    return _png(fig)


def difference_png(case: GoldenCase, gold: Gold, new: Sample, failed: set[str]) -> bytes:
    """New run less gold of each signal, with the rms check's per-sample tolerance."""
    signals = [s for s in case.signals if s.name in gold.sample.signals and s.name in new.signals]
    fig, axes = _axes(max(1, len(signals)))
    t_ms = gold.sample.time_s * 1e3
    for ax, s in zip(axes, signals, strict=False):
        g, n = gold.sample.signals[s.name], new.signals[s.name]
        tol = gold.tolerances.get(f"rms {s.name}") or gold.tolerances.get(f"envelope {s.name}")
        if tol is not None:
            band = tol.reltol * np.abs(g) + tol.abstol
            ax.fill_between(
                t_ms,
                -band,
                band,
                color="tab:green",
                alpha=0.2,
                linewidth=0,
                label="tolerance per sample",
            )
        ax.plot(t_ms, n - g, color="tab:red", linewidth=0.8, label="new − gold")
        ax.axhline(0.0, color="k", linewidth=0.5)
        mark = "FAILED" if s.name in failed else "passed"
        ax.set_title(f"{s.name}: new − gold [{s.unit}]: {mark}", fontsize=9)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=7)
    axes[-1].set_xlabel("time from the window's start [ms]")
    fig.suptitle(f"drive-sim check {case.name}: difference from the gold", fontsize=10)
    return _png(fig)


def write(run: CheckRun, out: Path | None, junit: Path | None = None) -> None:
    """Write what a check run found: ``out`` replaced whole with ``summary.txt`` and, for
    each case with a failed check, ``overlay.png``, ``difference.png``, ``new.npz`` and
    ``checks.txt``; and JUnit XML of the checks at ``junit``. None writes nothing there.
    The paths written are added to ``run.written``."""
    if out is not None:
        run.written += _write_folder(out, run)
    if junit is not None:
        dio.write_text_atomic(junit, compare.junit_xml(run.outcomes, run.times_s))
        run.written.append(junit)


def _write_folder(out: Path, run: CheckRun) -> list[Path]:

    written = [out / "summary.txt"]
    with dio.atomic_directory(out) as tmp:
        dio.write_text_atomic(tmp / "summary.txt", "\n".join(run.lines) + "\n")
        for name, (case, gold, sample, failed) in run.failures.items():
            folder = tmp / name
            if case.signals:
                dio.write_bytes_atomic(
                    folder / "overlay.png", overlay_png(case, gold, sample, failed)
                )
                dio.write_bytes_atomic(
                    folder / "difference.png",
                    difference_png(case, gold, sample, failed),
                )
                buffer = io.BytesIO()
                np.savez_compressed(buffer, time_s=sample.time_s, **sample.signals)  # type: ignore[arg-type]
                dio.write_bytes_atomic(folder / "new.npz", buffer.getvalue())
                written += [out / name / f for f in ("overlay.png", "difference.png", "new.npz")]
            lines = [o.line() for o in run.outcomes if o.case == name]
            dio.write_text_atomic(folder / "checks.txt", "\n".join(lines) + "\n")
            written.append(out / name / "checks.txt")
    return written
