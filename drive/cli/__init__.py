"""The ``drive-sim`` command line. It parses, calls the library once, and reports.

Exit codes: 0 success, 1 a documented run failure (:class:`drive.errors.DriveError`), 2 bad
input (:class:`drive.errors.InputError`, or a usage error caught by click). The group and
its failure handling are :mod:`.app`'s; each command module registers its commands on it.
"""

from __future__ import annotations

from drive.cli import bench, check, run, studies
from drive.cli.app import main

__all__ = ["bench", "check", "main", "run", "studies"]
