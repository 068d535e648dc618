"""``drive-sim check``: the golden waveform checks."""

from __future__ import annotations

import sys
from pathlib import Path

import click

from drive.cli.app import (
    OUT_FOLDER,
    main,
)


# check ---------------------------------------------------------------------------
@main.command()
@click.argument("cases", nargs=-1)
@click.option(
    "--update",
    is_flag=True,
    help="Regenerate the gold and its tolerances (the case and its perturbed runs) and "
    "print what changed, old against new, per item.",
)
@click.option(
    "--junit",
    type=click.Path(path_type=Path, dir_okay=False),
    default=None,
    help="Also write JUnit XML of the checks here (for CI systems).",
)
@click.option(
    "--out",
    type=OUT_FOLDER,
    default=Path("reports/check"),
    show_default=True,
    help="Folder replaced whole with summary.txt and, per failed case, overlay.png, "
    "difference.png and new.npz.",
)
def check(cases: tuple[str, ...], update: bool, junit: Path | None, out: Path) -> None:
    """Golden waveform checks: run each case, one line per check (pass or fail, the
    error, its tolerance).

    CASES are case names of the project (default: all of them, drive/scenes/*.check.toml),
    .check.toml files or folders of them. Exit 0 when every check passes, 1 when one fails
    (or a case cannot run or has no gold), 2 on a bad case file.
    """
    # heavy: numpy, scipy and PySpice load with these; --help needs none of them
    from drive.golden import run as checkrun
    from drive.report import check as check_report

    def progress(message: str) -> None:
        click.echo(message, err=True)

    # a DriveError or a file system error ends the command through the group (drive.cli.app)
    done = checkrun.run_checks(cases, update=update, echo=click.echo, progress=progress)
    check_report.write(done, out=out, junit=junit)
    for path in done.written:
        if path.name in ("summary.txt",) or path.suffix == ".xml" or path == junit:
            click.echo(f"wrote {path}", err=True)
    if done.failed:
        click.echo(f"failed: plots and the new signals in {out}/", err=True)
    sys.exit(done.exit_code)
