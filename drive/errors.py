"""Typed errors of drive-sim.

The CLI turns an :class:`InputError` into its message and exit code 2 (the input
is wrong: fix it and rerun), and any other :class:`DriveError` into its message
and exit code 1 (the input was fine, the run could not be done).
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable


class DriveError(Exception):
    """A documented failure of a drive-sim run (exit code 1 on the CLI)."""

    exit_code = 1


class InputError(DriveError):
    """Bad input: names the field, the value given and what is allowed (exit code 2)."""

    exit_code = 2

    def __init__(self, field: str, value: object, allowed: str) -> None:
        self.field = field
        self.value = value
        self.allowed = allowed
        super().__init__(f"{field} = {value!r} is not allowed: {allowed}")


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP (the terminal closed), raised where the main process is, so that
    the clean-up of Ctrl-C runs (temporary folders removed, ngspice's process group ended,
    the old report kept); the CLI exits with 128 + the signal's number (143, 129) instead
    of Ctrl-C's 130."""

    def __init__(self, signum: int = 15) -> None:
        super().__init__(signum)
        self.signum = signum


def unknown_name_error(field_kind: str, name: str, known: Iterable[str]) -> InputError:
    """An :class:`InputError` for an unknown key, suggesting the closest valid one."""
    known = sorted(known)
    close = difflib.get_close_matches(name, known, n=1)
    hint = f"did you mean {close[0]!r}? " if close else ""
    return InputError(field_kind, name, f"unknown name; {hint}valid names: {', '.join(known)}")
