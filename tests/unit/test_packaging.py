"""The device models ship inside the package: an installed wheel finds them as a checkout
does (``drive/spice`` is a link to the top-level ``spice/``, and package data lists it)."""

from __future__ import annotations

import tomllib
from pathlib import Path

import drive
from drive.parts import SPICE_DIR

ROOT = Path(__file__).resolve().parents[2]


def test_the_package_reaches_every_model_of_the_top_level_spice_folder() -> None:
    top = sorted(p.relative_to(ROOT / "spice") for p in (ROOT / "spice").rglob("*.lib"))
    assert len(top) >= 12
    inside = Path(drive.__file__).parent / "spice"
    assert sorted(p.relative_to(inside) for p in inside.rglob("*.lib")) == top
    assert SPICE_DIR == (ROOT / "spice").resolve()


def test_package_data_carries_the_models_into_a_wheel() -> None:
    data = tomllib.loads((ROOT / "pyproject.toml").read_text())
    globs = data["tool"]["setuptools"]["package-data"]["drive"]
    for pattern in ("spice/*.lib", "spice/switch/*.lib"):
        assert pattern in globs
        assert list((Path(drive.__file__).parent).glob(pattern))
