"""Atomic writes: nothing half-written, nothing lost."""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import pytest

from drive import io


def _old_report(target: Path) -> None:
    target.mkdir()
    (target / "old.md").write_text("old")
    (target / io.MARKER).write_text(io.MARKER_TEXT)


def test_atomic_directory_replaces_whole(tmp_path: Path) -> None:
    target = tmp_path / "report"
    _old_report(target)
    with io.atomic_directory(target) as tmp:
        io.write_text_atomic(tmp / "new.md", "new")
        assert (target / "old.md").exists()  # not touched until the end
    assert sorted(p.name for p in target.iterdir()) == [io.MARKER, "new.md"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report"]


@pytest.mark.parametrize(
    "held",
    [
        ["notes.txt"],
        [".git"],
        ["pyproject.toml", "summary.md"],
        ["sub/summary.md"],
        ["results.csv", "thesis.tex"],  # found in review: one report-like name was enough
        ["data/raw.bin", "summary.md"],
        ["a/b/c.png", "summary.md"],
    ],
)
def test_a_folder_drive_sim_did_not_write_is_never_replaced(
    tmp_path: Path, held: list[str]
) -> None:
    target = tmp_path / "mine"
    for name in held:
        (target / name).parent.mkdir(parents=True, exist_ok=True)
        (target / name).write_text("a user's file\n")
    with pytest.raises(FileExistsError), io.atomic_directory(target) as tmp:
        (tmp / "summary.md").write_text("new\n")
    assert sorted(str(p.relative_to(target)) for p in target.rglob("*") if p.is_file()) == held
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine"]


def test_empty_marked_and_older_report_folders_are_replaced(tmp_path: Path) -> None:
    older_check = ["summary.txt", "case/overlay.png", "case/new.npz"]
    for name, files in (
        ("empty", []),
        ("marked", [io.MARKER]),
        ("older", ["summary.md"]),
        ("older-check", older_check),
    ):
        target = tmp_path / name
        target.mkdir()
        for f in files:
            (target / f).parent.mkdir(parents=True, exist_ok=True)
            (target / f).write_text("x")
        with io.atomic_directory(target) as tmp:
            (tmp / "summary.md").write_text("new\n")
        assert (target / "summary.md").read_text() == "new\n"


def test_interrupted_directory_keeps_the_old_one(tmp_path: Path) -> None:
    target = tmp_path / "report"
    _old_report(target)
    with pytest.raises(KeyboardInterrupt), io.atomic_directory(target) as tmp:
        io.write_text_atomic(tmp / "half.md", "half")
        raise KeyboardInterrupt
    assert (target / "old.md").read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report"]


def test_atomic_file_write_leaves_no_temporary(tmp_path: Path) -> None:
    path = tmp_path / "a.txt"
    io.write_text_atomic(path, "one")
    io.write_text_atomic(path, "two")
    assert path.read_text() == "two"
    assert [p.name for p in tmp_path.iterdir()] == ["a.txt"]


def test_csv_text_spells_missing_and_special_values_and_keeps_column_order() -> None:
    from drive.io import csv_text

    rows = [
        {"b": 1.23456789e-9, "a": None, "extra": 1},
        {"a": math.nan, "b": -math.inf},
        {"a": "x,y", "b": math.inf},
    ]
    lines = csv_text(rows, ["a", "b"]).splitlines()
    assert lines == ["a,b", ",1.23457e-09", "nan,-inf", '"x,y",inf']


def test_exact_csv_cells_read_back_to_the_same_float() -> None:

    value = 0.1 + 0.2
    assert io.csv_cell(value) == "0.3"
    assert float(io.csv_cell(value, exact=True)) == value
    text = io.csv_text([{"a": value, "b": None}], ["a", "b"], exact=True)
    assert text == f"a,b\n{value!r},\n"


def _write_version(target: Path, version: int) -> None:
    with io.atomic_directory(target) as tmp:
        for k in range(5):
            (tmp / f"part{k}.txt").write_text(f"{version}\n")


def _versions(target: Path) -> set[str]:
    return {p.read_text() for p in target.iterdir() if p.name != io.MARKER}


def test_two_writers_at_once_leave_one_whole_report_and_nothing_else(tmp_path: Path) -> None:
    """Four threads swap 25 reports each into one folder: at every moment it exists, and
    at the end it holds one writer's files whole, with no temporary or old folder beside."""
    import threading

    target = tmp_path / "report"
    _write_version(target, 0)
    seen_missing = []
    stop = threading.Event()

    def watch() -> None:
        while not stop.is_set():
            if not target.is_dir():
                seen_missing.append(True)

    def writer(w: int) -> None:
        for k in range(25):
            _write_version(target, 100 * w + k)

    watcher = threading.Thread(target=watch)
    watcher.start()
    threads = [threading.Thread(target=writer, args=(w,)) for w in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    stop.set()
    watcher.join()
    assert seen_missing == []
    assert len(_versions(target)) == 1 and len(list(target.iterdir())) == 6
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report"]


@pytest.fixture
def no_exchange(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A report folder written once, on a system without renameat2's exchange."""
    monkeypatch.setattr(io, "_exchange", lambda a, b: None)
    target = tmp_path / "report"
    _write_version(target, 1)
    return target


def test_without_the_exchange_the_locked_swap_replaces_whole(no_exchange: Path) -> None:
    _write_version(no_exchange, 2)
    assert _versions(no_exchange) == {"2\n"}
    assert sorted(p.name for p in no_exchange.parent.iterdir()) == ["report"]


def test_a_failed_second_rename_puts_the_old_report_back(
    no_exchange: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    target, tmp_path = no_exchange, no_exchange.parent
    real = os.replace
    calls = []

    def replace(src: Any, dst: Any) -> None:
        calls.append((src, dst))
        if len(calls) == 2:  # the new folder into place
            raise OSError(28, "No space left on device", str(dst))
        real(src, dst)

    monkeypatch.setattr(io.os, "replace", replace)
    with pytest.raises(OSError, match="No space"):
        _write_version(target, 2)
    assert _versions(target) == {"1\n"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report"]


def test_an_existing_file_is_never_replaced_by_a_folder(tmp_path: Path) -> None:
    target = tmp_path / "report"
    target.write_text("a user's file\n")
    with pytest.raises(OSError):
        _write_version(target, 1)
    assert target.read_text() == "a user's file\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report"]


def _writes(target: str, w: int) -> None:
    for k in range(20):
        _write_version(Path(target), 100 * w + k)


def test_writer_processes_without_the_exchange_take_turns_and_leave_nothing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Found in review: the two-rename path outside the lock let four processes meet in
    its gap (ENOTEMPTY, .old folders left). Under the lock they take turns."""
    import multiprocessing

    monkeypatch.setattr(io, "_exchange", lambda a, b: None)
    target = tmp_path / "report"
    _write_version(target, 0)
    ctx = multiprocessing.get_context("fork")  # the children keep the stand-in
    procs = [ctx.Process(target=_writes, args=(str(target), w)) for w in range(4)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(timeout=120)
    assert [p.exitcode for p in procs] == [0, 0, 0, 0]
    assert len(_versions(target)) == 1 and len(list(target.iterdir())) == 6
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report"]


@pytest.mark.parametrize("exchange", [True, False])
def test_ctrl_c_during_the_swap_comes_after_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, exchange: bool
) -> None:
    """Found in review: a Ctrl-C between the two renames left the folder aside (the signal
    mask did not hold once numpy's threads ran). Now it is raised once the swap is done."""
    import signal

    target = tmp_path / "report"
    _write_version(target, 1)
    real_exchange, real_replace = io._exchange, os.replace

    def exchange_then_signal(a: Path, b: Path) -> bool | None:
        os.kill(os.getpid(), signal.SIGINT)
        return real_exchange(a, b) if exchange else None

    calls = []

    def replace(src: Any, dst: Any) -> None:
        calls.append(src)
        real_replace(src, dst)
        if len(calls) == 1:  # between the two renames of the fallback
            os.kill(os.getpid(), signal.SIGINT)

    monkeypatch.setattr(io, "_exchange", exchange_then_signal)
    monkeypatch.setattr(io.os, "replace", replace)
    with pytest.raises(KeyboardInterrupt):
        _write_version(target, 2)
    assert _versions(target) == {"2\n"} and io.swapped_in(target)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report"]
