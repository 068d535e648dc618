"""What a result was made of and on: the tool's version, the commit, ngspice, the machine,
and content digests of the code and the device models (for cache keys and report headers)."""

from __future__ import annotations

import functools
import hashlib
import os
import platform
import subprocess
import time
from collections.abc import Sequence
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

from drive.engine import ngspice as engine
from drive.errors import DriveError
from drive.parts import SPICE_DIR

PACKAGE_DIR = Path(__file__).resolve().parent
"""The installed package's folder."""

try:
    __version__ = version("drive-sim")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"


def git(*args: str) -> str:
    """Output of a git command in the package's folder ("" without git)."""
    try:
        return subprocess.run(
            ["git", *args],
            capture_output=True,
            text=True,
            check=False,
            cwd=PACKAGE_DIR,
        ).stdout.strip()
    except OSError:
        return ""


def machine(*paths: str) -> dict[str, str]:
    """What a study ran on: the commit (marked when tracked files under ``paths``, or
    anywhere without them, have uncommitted changes), versions, CPU and date."""
    commit = git("rev-parse", "--short", "HEAD")
    dirty = git("status", "--porcelain", "-uno", *(("--", *paths) if paths else ()))
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "commit": (commit or "unknown") + (" (with uncommitted changes)" if dirty else ""),
        "tool_version": __version__,
        "ngspice": engine.ngspice_version(),
        "python": platform.python_version(),
        "cpu": cpu,
        "cores": str(os.cpu_count()),
        "os": platform.platform(),
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
    }


def tree_digest(root: Path, patterns: Sequence[str], skip: Sequence[str] = ()) -> str:
    digest = hashlib.sha256()
    files = sorted({p for pattern in patterns for p in root.rglob(pattern) if p.is_file()})
    for path in files:
        if "__pycache__" in path.parts or any(path.name.endswith(s) for s in skip):
            continue
        digest.update(path.relative_to(root).as_posix().encode() + b"\0")
        digest.update(path.read_bytes() + b"\0")
    return digest.hexdigest()


@functools.lru_cache(maxsize=1)
def model_digest() -> str:
    """Hash of every file under ``spice/`` (the device models and the channel): a change of
    a model invalidates every cached point."""
    return tree_digest(SPICE_DIR, ["*"])


@functools.lru_cache(maxsize=1)
def code_digest() -> str:
    """Hash of the tool: its version and the content of the package's Python files and
    data (the ladder, the shipped reduced-model tables). A version number alone would not
    change when the code does; this does, for every change that could move a number."""
    package = PACKAGE_DIR
    # the golden cases and their gold (drive-sim check) change no figure of a point
    tree = tree_digest(package, ["*.py", "*.json", "*.toml"], skip=(".gold.json", ".check.toml"))
    return hashlib.sha256(f"{__version__}\n{tree}".encode()).hexdigest()


@functools.lru_cache(maxsize=1)
def engine_version() -> str:
    """The ngspice version the points run on ("none" without ngspice): an upgrade can move
    a figure, so it is part of every key."""
    try:
        return engine.ngspice_version()
    except DriveError:
        return "none"
