"""The study cache: every point that succeeds is stored on disk under a content hash of what
it depends on (:func:`point_key`: the scene as it will run, the stroke's quality factor,
the cache format, the tool, the device models and the ngspice version), so an interrupted
study resumes where it stopped and a repeated one costs nothing."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
from pathlib import Path
from typing import Any

from drive import io as dio
from drive import provenance
from drive.scene.model import Scene
from drive.studies.row import CHANNEL_METRICS

CACHE_FORMAT = 1
"""Version of the cached rows' layout; part of every cache key [1]."""


def default_cache_dir() -> Path:
    """Where points are cached by default: ``$DRIVE_SIM_STUDY_CACHE``, else
    ``$XDG_CACHE_HOME/drive-sim/study``, else ``~/.cache/drive-sim/study``."""
    explicit = os.environ.get("DRIVE_SIM_STUDY_CACHE")
    if explicit:
        return Path(explicit)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "drive-sim" / "study"


DEFAULT_CACHE: Any = object()
"""Marker of :func:`drive.studies.study_run.run_scenes`'s default ``cache_dir``
(:func:`default_cache_dir`)."""


def point_key(scene: Scene, quality_factor: float) -> str:
    """The cache key of a point [hex]: a SHA-256 of the resolved scene (every field but its
    ``name`` and ``description``, which no figure depends on), the fidelity and preset that
    run, the stroke's quality factor, the cache format, the tool (:func:`drive.provenance.code_digest`), the
    device models (:func:`drive.provenance.model_digest`) and the ngspice version (:func:`drive.provenance.engine_version`).

    ``scene`` must be resolved already (:func:`resolve`)."""
    data = dataclasses.asdict(scene)
    data.pop("name", None)
    data.pop("description", None)
    text = json.dumps(
        {
            "format": CACHE_FORMAT,
            "scene": data,
            "quality_factor": quality_factor,
            "tool": provenance.code_digest(),
            "models": provenance.model_digest(),
            "ngspice": provenance.engine_version(),
        },
        sort_keys=True,
        allow_nan=True,
    )
    return hashlib.sha256(text.encode()).hexdigest()


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} in a cache entry")


_FIGURE_COLUMNS = frozenset((*CHANNEL_METRICS, "cell_energy_per_cycle_J", "cycles", "wall_s"))


def _is_figure(value: Any) -> bool:
    if value is None:
        return True
    if isinstance(value, bool) or not isinstance(value, int | float):
        return False
    try:
        return math.isfinite(float(value))
    except OverflowError:  # a 400-digit integer
        return False


class Cache:
    """Rows of finished points on disk, one JSON file per key, written atomically
    (:mod:`drive.io`); only points without an error are stored."""

    def __init__(self, folder: Path) -> None:
        self.folder = Path(folder)

    def path(self, key: str) -> Path:
        """The file of a key."""
        return self.folder / key[:2] / f"{key}.json"

    def get(self, key: str) -> dict[str, Any] | None:
        """The cached row of a key, or None (absent, unreadable or of another format)."""
        try:
            data = json.loads(
                self.path(key).read_text(encoding="utf-8"), parse_constant=_no_constant
            )
        except (OSError, ValueError, RecursionError):
            return None  # absent, a folder, unreadable, not JSON, NaN or Infinity in it
        if not isinstance(data, dict) or data.get("format") != CACHE_FORMAT:
            return None
        if data.get("key") != key or not isinstance(data.get("row"), dict):
            return None
        row: dict[str, Any] = data["row"]
        scalar = (str, int, float, bool, type(None))
        if not all(isinstance(k, str) and isinstance(v, scalar) for k, v in row.items()):
            return None  # a row holds one value per column, never a table
        if not all(_is_figure(v) for k, v in row.items() if k in _FIGURE_COLUMNS):
            return None  # a figure is a number or absent, never a word
        return row

    def put(self, key: str, row: dict[str, Any]) -> None:
        """Store a successful point's row (a row with an error is not stored)."""
        if row.get("error"):
            return
        stored = {k: v for k, v in row.items() if k != "cached"}
        text = json.dumps({"format": CACHE_FORMAT, "key": key, "row": stored}, allow_nan=False)
        try:
            dio.write_text_atomic(self.path(key), text + "\n")
        except OSError:
            pass  # a folder in the way, a full or read-only cache: the point stays uncached
