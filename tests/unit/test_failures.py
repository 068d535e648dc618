"""Failures of the machine, not of the input: each is one message and exit 1, never a
traceback, and what was there before stays (a full disk, a raw file cut short)."""

from __future__ import annotations

import errno
import struct
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from drive import io as dio
from drive.cli import main
from drive.engine import ngspice as engine


def test_a_full_disk_while_writing_the_report_keeps_the_old_one(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    old = tmp_path / "reports" / "paper-demo"
    old.mkdir(parents=True)
    (old / "summary.md").write_text("the previous report\n")
    real = dio.write_bytes_atomic

    def full(path: Path, data: bytes) -> None:
        if Path(path).suffix == ".png":
            raise OSError(errno.ENOSPC, "No space left on device", str(path))
        real(path, data)

    monkeypatch.setattr(dio, "write_bytes_atomic", full)
    result = CliRunner().invoke(main, ["run", "--fidelity", "reduced"])
    assert result.exit_code == 1, result.output
    assert "No space left on device" in result.output and ".png" in result.output
    assert "Traceback" not in result.output
    assert isinstance(result.exception, SystemExit)
    assert (old / "summary.md").read_text() == "the previous report\n"
    assert sorted(p.name for p in old.parent.iterdir()) == ["paper-demo"]


def _raw(names: list[str], points: int, values: np.ndarray | None = None) -> bytes:
    header = [
        "Title: test",
        "Plotname: Transient Analysis",
        "Flags: real",
        f"No. Variables: {len(names)}",
        f"No. Points: {points}",
        "Variables:",
        *[f"\t{k}\t{n}\tvoltage" for k, n in enumerate(names)],
        "Binary:",
    ]
    if values is None:
        values = np.arange(len(names) * points, dtype="<f8")
    return ("\n".join(header) + "\n").encode() + values.astype("<f8").tobytes()


def test_a_whole_raw_file_reads(tmp_path: Path) -> None:
    path = tmp_path / "out.raw"
    path.write_bytes(_raw(["time", "v(a)"], 4))
    raw = engine.read_raw(path)
    assert raw.points == 4 and list(raw.data["v(a)"]) == [1.0, 3.0, 5.0, 7.0]


@pytest.mark.parametrize(
    "cut",
    [
        lambda b: b[: len(b) - 8],  # the last value cut off
        lambda b: b[: b.index(b"Binary:")],  # the header only
        lambda b: b[:20],  # inside the header
        lambda b: b"",  # empty
        lambda b: b.replace(b"No. Points: 4", b"No. Points: x"),
        lambda b: b.replace(b"No. Variables: 2", b"No. Variables: 3"),
        lambda b: b.replace(b"\t1\tv(a)\tvoltage\n", b""),
        lambda b: b + struct.pack("<d", 1.0),  # more values than the header says
    ],
)
def test_a_raw_file_cut_short_or_malformed_is_a_typed_engine_error(cut, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    path = tmp_path / "out.raw"
    path.write_bytes(cut(_raw(["time", "v(a)"], 4)))
    try:
        engine.read_raw(path)
    except engine.RawFileError as err:
        assert str(path) in str(err)
    else:  # trailing bytes past the data are the one case a reader may ignore
        assert path.stat().st_size > len(_raw(["time", "v(a)"], 4))


def test_an_unreadable_raw_file_is_a_typed_engine_error(tmp_path: Path) -> None:
    with pytest.raises(engine.RawFileError, match="cannot read"):
        engine.read_raw(tmp_path / "missing.raw")


def test_a_ctrl_c_during_the_report_swap_says_the_report_is_complete(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import os
    import signal

    monkeypatch.chdir(tmp_path)
    real = dio._exchange

    def exchange(a: Path, b: Path) -> bool | None:
        os.kill(os.getpid(), signal.SIGINT)
        return real(a, b)

    monkeypatch.setattr(dio, "_exchange", exchange)
    assert CliRunner().invoke(main, ["run", "--fidelity", "reduced"]).exit_code == 0
    result = CliRunner().invoke(main, ["run", "--fidelity", "reduced"])  # swaps the first out
    assert result.exit_code == 130, result.output
    assert "after the report was written: reports/paper-demo is complete" in result.output
    assert (tmp_path / "reports" / "paper-demo" / "summary.md").exists()
    assert sorted(p.name for p in (tmp_path / "reports").iterdir()) == ["paper-demo"]
