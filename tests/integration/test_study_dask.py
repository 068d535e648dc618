"""The same study on the local process pool and on a dask.distributed LocalCluster: the
same rows, bit for bit, and one cache for both (real runs: the reduced model and the
averaged level in ngspice, on paper-demo's parts, whose tables ship with the package)."""

from __future__ import annotations

import csv
import dataclasses
import io
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner

from drive.cli import main
from drive.scene import model as scene_mod
from drive.scene import paths as scenepath
from drive.studies import row as row_mod
from drive.studies import study, study_run

distributed = pytest.importorskip("distributed")  # in the test extra; skipped without it

pytestmark = pytest.mark.ngspice


@pytest.fixture(scope="module")
def scheduler() -> Iterator[str]:
    """A two-worker LocalCluster (worker processes, no dashboard) on this machine."""
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        yield cluster.scheduler_address


def points() -> list[Any]:
    base = scene_mod.resolve("paper-demo")
    out = []
    for fidelity, preset in (("reduced", "accurate"), ("averaged", "fast")):
        sc = dataclasses.replace(base, fidelity=fidelity, preset=preset)
        for f in (60.0, 86.0, 120.0):
            out.append(scenepath.with_changes(sc, {"actuation_frequency_Hz": f}))
    out.append(scenepath.with_changes(out[1], {"channels.0.discharge.delay_s": 2e-4}))
    return out


def metrics(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [{k: r.get(k) for k in row_mod.METRICS} for r in rows]


def test_dask_gives_the_local_pools_rows_bit_for_bit(scheduler: str) -> None:
    scenes = points()
    local = study_run.run_scenes(scenes, jobs=2, cache_dir=None)
    remote = study_run.run_scenes(scenes, scheduler=scheduler, cache_dir=None)
    assert not [r["error"] for r in local if r["error"]]
    assert metrics(remote) == metrics(local)  # floats compared with ==
    assert [r["fidelity"] for r in local] == ["reduced"] * 3 + ["averaged"] * 3 + ["reduced"]
    # the points differ, so the comparison is not trivially of equal rows
    assert len({r["stroke_um"] for r in local}) == len(scenes)
    assert not any(r["cached"] for r in local + remote)


def test_one_cache_serves_dask_and_the_pool(scheduler: str, tmp_path: Path) -> None:
    scenes = points()
    remote = study_run.run_scenes(scenes[:4], scheduler=scheduler, cache_dir=tmp_path)
    lines: list[str] = []
    local = study_run.run_scenes(scenes, jobs=2, cache_dir=tmp_path, progress=lines.append)
    assert [r["cached"] for r in local] == [True] * 4 + [False] * 3
    assert metrics(local[:4]) == metrics(remote)
    assert "4 from the cache, 3 to run" in lines[0]
    again = study_run.run_scenes(scenes, scheduler=scheduler, cache_dir=tmp_path)
    assert all(r["cached"] for r in again)
    assert metrics(again) == metrics(local)


def _csv_metrics(path: Path) -> list[dict[str, str]]:
    rows = list(csv.DictReader(io.StringIO(path.read_text())))
    return [{k: v for k, v in r.items() if k not in ("wall_s", "cached")} for r in rows]


def test_the_cli_on_dask_writes_the_local_results(scheduler: str, tmp_path: Path) -> None:
    common = [
        "sweep",
        "--param",
        "actuation_frequency_Hz=60:120:4",
        "--param",
        "channels.0.discharge.delay_s=0,200u",
        "--fidelity",
        "averaged",
        "--preset",
        "fast",
        "--no-cache",
    ]
    local = CliRunner().invoke(main, [*common, "--jobs", "2", "--out", str(tmp_path / "local")])
    assert local.exit_code == 0, local.output
    remote = CliRunner().invoke(
        main, [*common, "--scheduler", scheduler, "--out", str(tmp_path / "dask")]
    )
    assert remote.exit_code == 0, remote.output
    assert f"on Dask at {scheduler}" in remote.stderr
    a, b = (
        _csv_metrics(tmp_path / "local" / "results.csv"),
        _csv_metrics(tmp_path / "dask" / "results.csv"),
    )
    assert len(a) == 8 and a == b
    assert all(r["error"] == "" and r["fidelity"] == "averaged" for r in a)


def test_a_real_montecarlo_is_reproducible(tmp_path: Path) -> None:
    from drive.studies import tolerances

    clock = tolerances.PartTolerance(
        "mcu_clock", "actuation_frequency_Hz", 0.99, 1.0, 1.01, True, "test: ±1 % clock"
    )
    base = dataclasses.replace(scene_mod.resolve("paper-demo"), fidelity="reduced")
    runs = [
        study.montecarlo(base, samples=6, seed=11, tolerances=[clock], jobs=2, cache_dir=None)
        for _ in range(2)
    ]
    assert runs[0].inputs == runs[1].inputs
    assert metrics(runs[0].rows) == metrics(runs[1].rows)
    assert len({r["stroke_um"] for r in runs[0].rows}) == 6
    other = study.montecarlo(base, samples=6, seed=12, tolerances=[clock], jobs=2, cache_dir=None)
    assert other.inputs != runs[0].inputs
