"""Nothing lost, nothing half-written (issue 5): a `drive-sim run` interrupted while ngspice
runs (Ctrl-C, or ngspice killed under it) leaves the previous report folder exactly as it
was, no temporary folder beside it, and no ngspice process behind."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.ngspice

SCENE = """
name = "interrupt"
actuation_frequency_Hz = 86.0
fidelity = "device"
preset = "reference"
[[channels]]
id = 1
[duration]
mode = "fixed"
cycles = 3
warm_start = false
[outputs]
stress = false
"""


def _ngspice_under(temp: Path) -> list[int]:
    """ngspice batch runs working in a folder under ``temp`` (whoever started them: the
    run itself or a study's worker)."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmd = (entry / "cmdline").read_bytes()
            cwd = os.readlink(entry / "cwd")
        except OSError:
            continue
        if b"ngspice" in cmd and b"-b" in cmd.split(b"\0") and cwd.startswith(str(temp)):
            found.append(int(entry.name))
    return found


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    stat = Path(f"/proc/{pid}/stat")
    return stat.exists() and stat.read_text().rsplit(")", 1)[1].split()[0] != "Z"


def _start(
    tmp_path: Path, *extra: str, command: tuple[str, ...] = ()
) -> tuple[subprocess.Popen[bytes], Path, int]:
    scene = tmp_path / "interrupt.toml"
    scene.write_text(SCENE)
    out = tmp_path / "report"
    out.mkdir()
    (out / "summary.md").write_text("the previous report\n")
    exe = Path(sys.executable).with_name("drive-sim")
    args = [str(exe), *(command or ("run", str(scene))), "--out", str(out), *extra]
    temp = tmp_path.parent / f"{tmp_path.name}-tmp"
    temp.mkdir()
    # a CI job started in the background (no job control) runs with SIGINT ignored, and a
    # child inherits that across exec: restore the default first, as a user's terminal has it
    launcher = (
        "import os, signal, sys; signal.signal(signal.SIGINT, signal.SIG_DFL); "
        "os.execv(sys.argv[1], sys.argv[1:])"
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", launcher, *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        env={**os.environ, "TMPDIR": str(temp)},
    )
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        kids = _ngspice_under(temp)
        if kids:
            time.sleep(0.5)  # well inside the run: 3 cycles at reference take over 30 s
            return proc, out, kids[0]
        if proc.poll() is not None:
            break
        time.sleep(0.05)
    proc.kill()
    pytest.fail(f"ngspice never started: {proc.communicate()[0].decode()[-2000:]}")


def _check_untouched(out: Path, ngspice_pid: int) -> None:
    assert sorted(p.name for p in out.iterdir()) == ["summary.md"]
    assert (out / "summary.md").read_text() == "the previous report\n"
    assert sorted(p.name for p in out.parent.iterdir()) == ["interrupt.toml", "report"]
    for _ in range(100):
        if not _alive(ngspice_pid):
            break
        time.sleep(0.05)
    assert not _alive(ngspice_pid), "ngspice outlived the interrupted run"
    temp = out.parent.parent / f"{out.parent.name}-tmp"
    assert _ngspice_under(temp) == []
    assert list(temp.iterdir()) == [], "a temporary folder was left behind"


def _finish(proc: subprocess.Popen[bytes]) -> str:
    """The run's output once it has ended (killed after 60 s, so no test leaks it)."""
    try:
        return proc.communicate(timeout=60)[0].decode()
    except subprocess.TimeoutExpired:
        proc.kill()
        log = proc.communicate()[0].decode()
        pytest.fail(f"drive-sim did not end within 60 s of the signal:\n{log[-2000:]}")


def test_ctrl_c_leaves_the_previous_report_and_no_ngspice(tmp_path: Path) -> None:
    proc, out, ngspice_pid = _start(tmp_path)
    proc.send_signal(signal.SIGINT)
    log = _finish(proc)
    assert proc.returncode == 130, log
    assert f"interrupted: ngspice ended, nothing written; {out} is as it was before" in log
    assert "Traceback" not in log
    _check_untouched(out, ngspice_pid)


def test_ngspice_killed_under_the_run_fails_cleanly(tmp_path: Path) -> None:
    proc, out, ngspice_pid = _start(tmp_path)
    os.kill(ngspice_pid, signal.SIGKILL)
    log = _finish(proc)
    assert proc.returncode not in (0, None), log
    assert "ngspice was ended by SIGKILL" in log and "Traceback" not in log, log
    _check_untouched(out, ngspice_pid)


def test_a_run_past_its_time_budget_is_ended_with_the_reason(tmp_path: Path) -> None:
    proc, out, ngspice_pid = _start(tmp_path, "--time-budget", "3")
    log = _finish(proc)
    assert proc.returncode == 1, log
    # --time-budget covers the whole run, so the run is bound by what is left of it
    assert "time budget of 3 s" in log and "and was ended" in log, log
    _check_untouched(out, ngspice_pid)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP])
def test_sigterm_and_sighup_are_handled_as_ctrl_c_with_their_own_exit_codes(
    tmp_path: Path, sig: signal.Signals
) -> None:
    proc, out, ngspice_pid = _start(tmp_path)
    proc.send_signal(sig)
    log = _finish(proc)
    assert proc.returncode == 128 + sig, log
    assert f"terminated ({sig.name}): ngspice ended, nothing written; {out} is as it was" in log
    assert log.count("drive-sim:") == 1 and "Traceback" not in log, log
    _check_untouched(out, ngspice_pid)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_study_ends_within_seconds_of_one_signal(tmp_path: Path, sig: signal.Signals) -> None:
    """Two workers each running ngspice: one signal to the main process ends the study in
    seconds (no second one needed), the workers' ngspice runs and temporary folders
    included."""
    sweep = (
        "sweep",
        str(tmp_path / "interrupt.toml"),
        "--param",
        "load.capacitance_F=1n,1.5n,2n,2.5n",
        "--jobs",
        "2",
        "--no-cache",
    )
    proc, out, ngspice_pid = _start(tmp_path, command=sweep)
    start = time.monotonic()
    proc.send_signal(sig)
    log = _finish(proc)
    took = time.monotonic() - start
    assert proc.returncode == (130 if sig == signal.SIGINT else 143), log
    assert took < 15.0, f"{took:.1f} s after the signal"  # about 1 s measured; CI may be loaded
    assert log.count("drive-sim: ") == 1 and "Traceback" not in log, log
    _check_untouched(out, ngspice_pid)


def test_the_time_budget_covers_the_reduced_models_characterisation(tmp_path: Path) -> None:
    """New reduced-model tables take about 35 s of ngspice; a 2 s budget ends them (it ran
    129 s when the budget bound only the run's own ngspice)."""
    scene = tmp_path / "interrupt.toml"
    scene.write_text(SCENE.replace('fidelity = "device"', 'fidelity = "reduced"'))
    temp = tmp_path / "tmp"
    temp.mkdir()
    exe = Path(sys.executable).with_name("drive-sim")
    start = time.monotonic()
    run = subprocess.run(
        [str(exe), "run", str(scene), "--time-budget", "2", "--out", str(tmp_path / "r")],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
        env={**os.environ, "XDG_CACHE_HOME": str(tmp_path / "cache"), "TMPDIR": str(temp)},
    )
    took = time.monotonic() - start
    assert run.returncode == 1, run.stderr
    assert "time budget of 2 s" in run.stderr and "Traceback" not in run.stderr, run.stderr
    assert took < 20.0, f"{took:.1f} s"
    assert not (tmp_path / "r").exists() and list(temp.iterdir()) == []
    assert _ngspice_under(temp) == []


def _long_ngspice_run() -> None:
    """A worker deaf to SIGTERM (as one stuck in the kernel would be) running ngspice."""
    from drive.engine import ngspice as engine

    signal.signal(signal.SIGTERM, signal.SIG_IGN)

    deck = "long\nR1 1 0 1k\nC1 1 0 1u\nV1 1 0 PULSE(0 1 0 1n 1n 1u 2u)\n"
    deck += ".tran 1n 10 0 1n\n.end\n"
    engine.run_deck(deck, timeout_s=120)


def test_workers_killed_without_grace_leave_no_ngspice_and_no_folder(tmp_path: Path) -> None:
    """A worker killed before it could end its ngspice (deaf to SIGTERM, the grace spent):
    no ngspice is left working in the pool's folder (ended by the pool, or by the pipe its
    worker held) and the folder is removed (the CI failure this answers: under load a
    worker outlived its 3 s grace and its run's folder stayed)."""
    import tempfile

    from drive.studies import pool as workers

    old = tempfile.tempdir
    tempfile.tempdir = str(tmp_path)
    try:
        with pytest.raises(KeyboardInterrupt), workers.process_pool(1, warm_up=None) as pool:
            pool.submit(_long_ngspice_run)
            deadline = time.monotonic() + 60
            while not _ngspice_under(tmp_path) and time.monotonic() < deadline:
                time.sleep(0.05)
            assert _ngspice_under(tmp_path), "ngspice never started"
            workers.STOP_GRACE_S, grace = 0.0, workers.STOP_GRACE_S
            try:
                raise KeyboardInterrupt
            finally:
                workers.STOP_GRACE_S = grace
    finally:
        tempfile.tempdir = old
    for _ in range(100):
        if not _ngspice_under(tmp_path):
            break
        time.sleep(0.05)
    assert _ngspice_under(tmp_path) == []
    assert list(tmp_path.iterdir()) == []
