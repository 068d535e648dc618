"""Atomic writes: nothing half-written, nothing lost."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from drive import io


def test_atomic_directory_replaces_whole(tmp_path: Path) -> None:
    target = tmp_path / "report"
    target.mkdir()
    (target / "old.md").write_text("old")
    with io.atomic_directory(target) as tmp:
        io.write_text_atomic(tmp / "new.md", "new")
        assert (target / "old.md").exists()  # not touched until the end
    assert sorted(p.name for p in target.iterdir()) == ["new.md"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report"]


def test_interrupted_directory_keeps_the_old_one(tmp_path: Path) -> None:
    target = tmp_path / "report"
    target.mkdir()
    (target / "old.md").write_text("old")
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
    from drive import io as dio

    value = 0.1 + 0.2
    assert dio.csv_cell(value) == "0.3"
    assert float(dio.csv_cell(value, exact=True)) == value
    text = dio.csv_text([{"a": value, "b": None}], ["a", "b"], exact=True)
    assert text == f"a,b\n{value!r},\n"
