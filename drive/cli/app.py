"""The ``drive-sim`` command group: how every command fails (one line, its exit code,
never a traceback), stops (Ctrl-C and SIGTERM) and takes its shared options."""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
import warnings
from collections.abc import Callable, Iterator
from importlib import metadata
from pathlib import Path
from typing import Any, TypeVar

import click

from drive import io as dio
from drive.errors import DriveError, InputError, Terminated

F = TypeVar("F", bound=Callable[..., Any])

PRESET_CHOICES = ("reference", "stress", "accurate", "fast")
"""The ``--preset`` choices: :data:`drive.scene.model.PRESET_NAMES`, written out so that
``--help`` loads no scene model (a test checks the two agree)."""

MULTICHANNEL_CHOICES = ("split", "monolithic")
"""``--multichannel``'s choices: :data:`drive.engine.relaxation.METHODS`, written out so that
``--help`` imports no solver (a test checks they agree)."""

try:
    VERSION = metadata.version("drive-sim")
except metadata.PackageNotFoundError:  # a source tree that is not installed
    VERSION = "0.0.0+unknown"
"""The installed version, read without importing the package's layers (as
:data:`drive.provenance.__version__`)."""


def fail(err: DriveError) -> None:
    kind = "input error" if isinstance(err, InputError) else "error"
    click.echo(f"drive-sim: {kind}: {err}", err=True)
    sys.exit(err.exit_code)


def interrupted(message: str) -> None:
    """Report an interruption once and exit: 128 + the signal after SIGTERM (143) or SIGHUP
    (129), 130 after Ctrl-C."""
    err = sys.exc_info()[1]
    if isinstance(err, Terminated):
        name = signal.Signals(err.signum).name
        click.echo(f"drive-sim: terminated ({name}): {message}", err=True)
        sys.exit(128 + err.signum)
    click.echo(f"drive-sim: interrupted: {message}", err=True)
    sys.exit(130)


_MAIN_PID = os.getpid()
"""The process the CLI's handlers were installed in; a worker forked from it keeps them
until its own start-up replaces them, and is ended quietly meanwhile."""

_STOPPING = (signal.SIGTERM, signal.SIGHUP)


def _raise_terminated(signum: int, frame: Any) -> None:
    if os.getpid() != _MAIN_PID:  # a worker not yet started: end it without a word
        os._exit(128 + signum)
    raise Terminated(signum)


def _raise_interrupt(signum: int, frame: Any) -> None:
    if os.getpid() != _MAIN_PID:
        os._exit(130)
    raise KeyboardInterrupt


def os_error(err: OSError) -> DriveError:
    """A file system failure (disk full, permission denied, a closed pipe) as a run
    failure, naming the path; every write is atomic, so what was there before is still
    there."""
    where = f" ({err.filename})" if err.filename else ""
    return DriveError(
        f"{err.strerror or err}{where}; nothing on disk was left half-written (every file "
        "and report folder is written whole or not at all)"
    )


class _OutFolder(click.ParamType):
    """A report folder, refused at parse time (exit 2, nothing changed) where replacing it
    whole would lose what is not ours: see :func:`drive.io.check_out_folder`."""

    name = "folder"

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Path:
        option = "--out" if param is None else param.opts[0]
        try:
            path = dio.check_out_folder(Path(value), option)
            if ctx is not None and param is not None and param.name is not None:
                source = ctx.get_parameter_source(param.name)
                if source == click.core.ParameterSource.DEFAULT:
                    dio.check_default_folder(path)  # no link on the way: a default's lock
            return path
        except InputError as err:
            self.fail(err.allowed, param, ctx)


OUT_FOLDER = _OutFolder()


class _Main(click.Group):
    """The command group: SIGTERM handled as Ctrl-C is, and any documented failure or
    file system error turned into one line and its exit code, never a traceback."""

    def invoke(self, ctx: click.Context) -> Any:
        global _MAIN_PID
        _MAIN_PID = os.getpid()
        main_thread = threading.current_thread() is threading.main_thread()
        previous = (
            {sig: signal.signal(sig, _raise_terminated) for sig in _STOPPING} if main_thread else {}
        )
        if main_thread and signal.getsignal(signal.SIGINT) is signal.default_int_handler:
            previous[signal.SIGINT] = signal.signal(signal.SIGINT, _raise_interrupt)
        try:
            return super().invoke(ctx)
        except KeyboardInterrupt:
            interrupted("stopped before the end; nothing written")
        except DriveError as err:
            fail(err)
        except OSError as err:
            fail(os_error(err))
        except (click.exceptions.ClickException, click.exceptions.Exit, click.exceptions.Abort):
            raise  # click's own: usage errors (exit 2), --help, --version
        except Exception as err:
            if os.environ.get("DRIVE_SIM_DEBUG", "") not in ("", "0"):
                raise
            fail(
                DriveError(
                    f"internal error ({type(err).__name__}: {err}); this is a bug in "
                    "drive-sim: rerun with DRIVE_SIM_DEBUG=1 for the traceback and report it"
                )
            )
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)
        return None


@contextlib.contextmanager
def model_failures(overrides: tuple[str, ...]) -> Iterator[None]:
    """The TS-DEA model's numerical failures (no root in a bracket, a division by zero, an
    overflow, a RuntimeWarning of numpy) for parameters given with ``--set``, as a run
    failure naming them: such values lie outside what the model can solve."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        try:
            yield
        except (
            ValueError,
            ZeroDivisionError,
            OverflowError,
            FloatingPointError,
            RuntimeWarning,
        ) as err:
            given = ", ".join(overrides) or "the paper's parameters"
            raise DriveError(
                f"the TS-DEA model has no solution for {given} ({type(err).__name__}: {err}); "
                "choose values nearer the paper's (drive-sim dea lists them)"
            ) from None


def parse_overrides(pairs: tuple[str, ...]) -> dict[str, float]:
    overrides: dict[str, float] = {}
    for pair in pairs:
        name, sep, text = pair.partition("=")
        name = name.strip()
        if not sep or not name:
            raise InputError("--set", pair, "NAME=VALUE, e.g. --set mass_kg=1.0e-3")
        try:
            value = float(text)
        except ValueError:
            raise InputError(name, text, "a number in SI units (no unit suffix)") from None
        overrides[name] = value
    return overrides


@click.group(cls=_Main, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(VERSION, prog_name="drive-sim")
def main() -> None:
    """drive-sim: can a 2-gram flyback charge a DEA at resonance?

    Simulates the UTS-Robot's onboard driver and the paper's TS-DEA model.
    """
