"""The only module that talks to ngspice.

A deck is run as a batch subprocess, ``ngspice -b -r out.raw deck.cir``, in a
private temporary folder: isolation, parallel runs in separate processes, no
memory growth (the shared-library mode of PySpice 1.5 grows per run and cannot
run in parallel; see the project's ngspice notes). The binary raw file is read
into named arrays; ngspice's own statistics (accepted and rejected time points,
analysis time) are read from ``rusage`` printed at the end of the run.

Failures become typed errors: :class:`NgspiceMissing` when the binary is not on
the PATH, :class:`ConvergenceError` for "timestep too small" and failed
operating points, :class:`NgspiceError` for anything else.
"""

from __future__ import annotations

import contextlib
import functools
import os
import re
import shutil
import signal
import subprocess
import tempfile
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from drive import deckguard
from drive.errors import DriveError

NGSPICE = "ngspice"

POLL_S = 0.25
"""How often a waiting run wakes to let Python act on signals [s]."""

_BUDGETS: list[tuple[float, float]] = []
"""The time budgets open in this process, as (deadline on the monotonic clock [s], the
budget [s]); every ngspice run, in any thread, ends by the earliest deadline."""

_LIVE: dict[Path, int | None] = {}
"""The ngspice runs of this process: temporary folder -> process group id (None until
ngspice has started)."""
_LIVE_LOCK = threading.RLock()
"""Reentrant: the SIGTERM handler of a worker (:func:`abort_all`) may run in a thread that
holds it already."""


class NgspiceError(DriveError):
    """ngspice failed; the message carries its own words."""


class NgspiceMissing(NgspiceError):
    """The ngspice binary is not installed or not on the PATH."""


class ConvergenceError(NgspiceError):
    """ngspice stopped: timestep too small, or no operating point."""


class NgspiceTimeout(NgspiceError):
    """The run exceeded its time budget and was ended."""


class RawFileError(NgspiceError):
    """ngspice's raw file is cut short or malformed (a full disk or TMPDIR, a killed run)."""


@dataclass(frozen=True)
class RawData:
    """One analysis of a raw file: the scale vector and named vectors."""

    title: str
    plotname: str
    names: tuple[str, ...]
    units: tuple[str, ...]
    data: dict[str, NDArray[np.float64]]

    @property
    def points(self) -> int:
        """Number of (accepted, written) time points."""
        first = next(iter(self.data.values()))
        return int(first.size)


@dataclass(frozen=True)
class RunStats:
    """What a run cost, as ngspice and the clock report it."""

    wall_s: float
    accepted_points: int | None = None
    rejected_points: int | None = None
    analysis_s: float | None = None
    raw_bytes: int = 0
    ngspice_version: str = ""


@dataclass(frozen=True)
class RunOutput:
    """Result of :func:`run_deck`."""

    raw: RawData
    stats: RunStats
    log: str = field(repr=False)


def read_raw(path: Path) -> RawData:
    """Read an ngspice raw file (binary or ASCII, real data) into arrays.

    Vector names are lower-cased, as ngspice prints them (``v(out)``,
    ``i(v.x1.vip)``, ``time``).

    Raises
    ------
    RawFileError
        When the file cannot be read, or is cut short or malformed anywhere.
    """
    try:
        blob = Path(path).read_bytes()
    except OSError as err:
        raise RawFileError(f"cannot read ngspice's raw file {path}: {err.strerror}") from None
    try:
        return _parse_raw(blob, path)
    except RawFileError:
        raise
    except (ValueError, KeyError, IndexError, TypeError) as err:
        raise RawFileError(
            f"ngspice's raw file {path} ({len(blob)} bytes) is cut short or malformed "
            f"({err}); a full disk or TMPDIR does this: free some space and rerun"
        ) from None


def _parse_raw(blob: bytes, path: Path) -> RawData:
    """The body of :func:`read_raw`: any lookup or conversion that fails raises."""
    header: dict[str, str] = {}
    names: list[str] = []
    units: list[str] = []
    pos = 0
    in_vars = False
    n_vars = n_points = 0
    while True:
        end = blob.index(b"\n", pos)
        line = blob[pos:end].decode("ascii", errors="replace")
        pos = end + 1
        if in_vars:
            parts = line.split()
            if len(parts) >= 3 and parts[0].isdigit():
                names.append(parts[1].lower())
                units.append(parts[2])
                if len(names) == n_vars:
                    in_vars = False
                continue
        key, _, value = line.partition(":")
        key = key.strip()
        if key == "Variables":
            n_vars = int(header["No. Variables"])
            n_points = int(header["No. Points"])
            in_vars = True
        elif key in ("Binary", "Values"):
            if "complex" in header.get("Flags", ""):
                raise RawFileError(f"{path}: complex data is not supported here")
            if n_vars < 1 or n_points < 0 or len(names) != n_vars:
                raise RawFileError(
                    f"{path}: the header names {len(names)} of {n_vars} vectors, {n_points} points"
                )
            if key == "Binary":
                values = np.frombuffer(blob, dtype="<f8", count=n_vars * n_points, offset=pos)
            else:
                tokens = blob[pos:].split()
                values = np.array(
                    [float(t) for k, t in enumerate(tokens) if k % (n_vars + 1) != 0], dtype=float
                )
            if values.size != n_vars * n_points:
                raise RawFileError(
                    f"{path}: raw file holds {values.size} values, header says "
                    f"{n_vars} x {n_points}"
                )
            table = values.reshape(n_points, n_vars)
            data = {name: np.array(table[:, k]) for k, name in enumerate(names)}
            return RawData(
                title=header.get("Title", ""),
                plotname=header.get("Plotname", ""),
                names=tuple(names),
                units=tuple(units),
                data=data,
            )
        else:
            header[key] = value.strip()


_VERSION_RE = re.compile(r"ngspice-(\d+[\w.+-]*)")


def ngspice_version() -> str:
    """The installed ngspice version (``"39"`` on Debian 12), or raise NgspiceMissing."""
    exe = shutil.which(NGSPICE)
    if exe is None:
        raise NgspiceMissing(
            "ngspice is not installed or not on the PATH: install it with "
            "'apt-get install -y ngspice libngspice0' (or run 'make run', which does)"
        )
    return _version_of(exe)


@functools.lru_cache(maxsize=4)
def _version_of(exe: str) -> str:
    """``ngspice -v`` of one executable, asked once per process."""
    out = subprocess.run([exe, "-v"], capture_output=True, text=True, timeout=30, check=False)
    match = _VERSION_RE.search(out.stdout + out.stderr)
    return match.group(1) if match else "unknown"


def _stat(log: str, name: str) -> float | None:
    match = re.search(rf"^\s*{re.escape(name)}\s*=\s*([0-9.eE+-]+)", log, re.MULTILINE)
    return float(match.group(1)) if match else None


def _failure(log: str, returncode: int) -> NgspiceError:
    if returncode < 0:
        try:
            name = signal.Signals(-returncode).name
        except ValueError:
            name = f"signal {-returncode}"
        return NgspiceError(
            f"ngspice was ended by {name} (exit {returncode}) before it finished: killed "
            "from outside (out of memory, a user, a job scheduler); nothing was read from it"
        )
    lines = [ln.strip() for ln in log.splitlines() if ln.strip()]
    keys = ("error", "too small", "singular", "no convergence", "failed", "aborted")
    found = [ln for ln in lines if any(k in ln.lower() for k in keys)]
    detail = "; ".join(dict.fromkeys(found[:6])) or (lines[-1] if lines else "no output")
    text = log.lower()
    if (
        "timestep too small" in text
        or "gmin stepping failed" in text
        or ("source stepping failed" in text)
    ):
        return ConvergenceError(f"ngspice did not converge (exit {returncode}): {detail}")
    return NgspiceError(f"ngspice failed (exit {returncode}): {detail}")


def run_deck(deck: str, *, timeout_s: float = 600.0, keep_dir: Path | None = None) -> RunOutput:
    """Run a deck in ``ngspice -b`` and return its transient data.

    Parameters
    ----------
    deck : str
        A complete, self-contained netlist ending in ``.end``, the model files inlined:
        :func:`drive.deckguard.check_deck` refuses ``.include``, ``.control`` and the rest
        before ngspice starts.
    timeout_s : float
        Wall-time budget [s]; past it the process group is killed and
        :class:`NgspiceTimeout` raised.
    keep_dir : Path, optional
        When given, the deck and the log are copied there (the raw file is not).
    """
    deckguard.check_deck(deck)  # no command, no file read: before anything starts
    version = ngspice_version()  # raises NgspiceMissing with the install hint
    exe = shutil.which(NGSPICE)
    assert exe is not None
    timeout_s, budget_words = _within_budget(timeout_s)
    try:
        return _run(exe, version, deck, timeout_s, budget_words, keep_dir)
    except OSError as err:
        where = f" ({err.filename})" if err.filename else ""
        raise NgspiceError(
            f"cannot run ngspice: {err.strerror or err}{where}; the temporary folder is "
            f"{tempfile.gettempdir()} (set TMPDIR to a folder with free space)"
        ) from None


def _run(
    exe: str, version: str, deck: str, timeout_s: float, budget_words: str, keep_dir: Path | None
) -> RunOutput:
    """:func:`run_deck` once its checks have passed."""
    with _LIVE_LOCK:  # made and registered in one step, so abort_all never misses it
        work = Path(tempfile.mkdtemp(prefix="drive-sim-"))
        _LIVE[work] = None
    try:
        return _run_in(work, exe, version, deck, timeout_s, budget_words, keep_dir)
    finally:
        with _LIVE_LOCK:
            _LIVE.pop(work, None)
        shutil.rmtree(work, ignore_errors=True)


def _run_in(
    work: Path,
    exe: str,
    version: str,
    deck: str,
    timeout_s: float,
    budget_words: str,
    keep_dir: Path | None,
) -> RunOutput:
    """:func:`_run` in its temporary folder ``work``."""
    (work / "deck.cir").write_text(deck if deck.endswith("\n") else deck + "\n")
    start = time.perf_counter()
    proc = subprocess.Popen(
        # -n: no .spiceinit from the working or the home folder, so a run depends on
        # the deck alone
        [str(exe), "-n", "-b", "-r", "out.raw", "deck.cir"],
        cwd=work,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )
    with _LIVE_LOCK:
        _LIVE[work] = proc.pid
    deadline = time.monotonic() + timeout_s
    try:
        while True:
            # short waits, so a Ctrl-C that the kernel hands to another thread of this
            # process (the progress heartbeat) is acted on within a quarter second, not
            # when ngspice ends: Python runs signal handlers in the main thread only
            left = deadline - time.monotonic()
            try:
                log, _ = proc.communicate(timeout=max(0.0, min(POLL_S, left)))
                break
            except subprocess.TimeoutExpired:
                if time.monotonic() >= deadline:
                    raise
    except subprocess.TimeoutExpired:
        _kill(proc)
        raise NgspiceTimeout(f"ngspice ran past {budget_words} and was ended") from None
    except BaseException:
        _kill(proc)
        raise
    wall = time.perf_counter() - start
    if keep_dir is not None:
        keep_dir.mkdir(parents=True, exist_ok=True)
        shutil.copy(work / "deck.cir", keep_dir / "deck.cir")
        (keep_dir / "ngspice.log").write_text(log)
    raw_path = work / "out.raw"
    failed = proc.returncode != 0 or not raw_path.exists() or "run simulation(s) aborted" in log
    if failed or re.search(r"timestep too small|doAnalyses: .*abort", log, re.IGNORECASE):
        raise _failure(log, proc.returncode)
    raw = read_raw(raw_path)
    stats = RunStats(
        wall_s=wall,
        accepted_points=_int(_stat(log, "Accepted timepoints")),
        rejected_points=_int(_stat(log, "Rejected timepoints")),
        analysis_s=_stat(log, "Total analysis time (seconds)"),
        raw_bytes=raw_path.stat().st_size,
        ngspice_version=version,
    )
    return RunOutput(raw=raw, stats=stats, log=log)


def _int(value: float | None) -> int | None:
    return None if value is None else int(value)


@contextlib.contextmanager
def time_budget(seconds: float) -> Iterator[None]:
    """Bound every ngspice run inside the block, in every thread, by ``seconds`` of wall
    time from now in all: the reduced model's characterisation, warm starts, the runs and
    their recovery retries (a command's ``--time-budget``)."""
    entry = (time.monotonic() + seconds, seconds)
    _BUDGETS.append(entry)
    try:
        yield
    finally:
        _BUDGETS.remove(entry)


def _within_budget(timeout_s: float) -> tuple[float, str]:
    """The wall time a run may take [s], and the words that say which budget binds it."""
    if not _BUDGETS:
        return timeout_s, f"its time budget of {timeout_s:g} s"
    deadline, budget = min(_BUDGETS)
    left = deadline - time.monotonic()
    if left <= 0:
        raise NgspiceTimeout(
            f"the time budget of {budget:g} s was spent before this ngspice run could start"
        )
    if left < timeout_s:
        return left, f"the time budget of {budget:g} s ({left:.3g} s of it left for this run)"
    return timeout_s, f"its time budget of {timeout_s:g} s"


def abort_all() -> None:
    """End every ngspice run of this process and remove its temporary folder, at once.

    For a signal handler that is about to end the process (a worker told to stop): no
    exception has to travel up through the run for its clean-up to happen."""
    with _LIVE_LOCK:
        live = list(_LIVE.items())
        _LIVE.clear()
    for work, pid in live:
        if pid is not None:
            try:
                os.killpg(pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
        shutil.rmtree(work, ignore_errors=True)


KILL_WAIT_S = 10.0
"""How long to wait for a killed ngspice to be reaped [s]; SIGKILL cannot be caught, so
only a process stuck in the kernel (a hung disk) takes longer."""


def _kill(proc: subprocess.Popen[str]) -> None:
    """End ngspice's whole process group and close its pipe (never waiting unbounded)."""
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    try:
        proc.communicate(timeout=KILL_WAIT_S)
    except subprocess.TimeoutExpired:
        if proc.stdout is not None:
            proc.stdout.close()
