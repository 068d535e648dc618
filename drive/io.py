"""The only module that writes files: every write is atomic.

A file is written beside its target under a temporary name and renamed into
place; a folder is built under a temporary name and swapped in whole. An
interrupted write leaves what was there before, and no partial file.
"""

from __future__ import annotations

import contextlib
import csv
import ctypes
import errno
import fcntl
import io
import math
import os
import shutil
import signal
import stat
import tempfile
import threading
import tomllib
from collections.abc import Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

from drive.errors import InputError


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_bytes_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (temporary file, fsync, rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def write_text_atomic(path: Path, text: str) -> None:
    """Write UTF-8 ``text`` to ``path`` atomically."""
    write_bytes_atomic(path, text.encode("utf-8"))


@contextlib.contextmanager
def atomic_directory(target: Path) -> Iterator[Path]:
    """Yield an empty temporary folder; on success it replaces ``target`` whole.

    On any exception (Ctrl-C included) the temporary folder is removed and ``target`` is
    left as it was. The swap has no moment without a ``target``: a folder already there is
    exchanged with the new one in one step (Linux ``renameat2(RENAME_EXCHANGE)``), then the
    old one, now under the temporary name, is removed. Writers take turns under a lock on
    the parent folder: the last swap wins and none leaves anything behind. Where the
    exchange is not available, the swap is two renames (a reader may then see a moment
    without the folder), and a failed second rename puts the old folder back. A folder that
    :func:`is_report_folder` does not recognise is never replaced (``FileExistsError``).
    """
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent))
    try:
        os.chmod(tmp, 0o777 & ~_umask())
        yield tmp
        (tmp / MARKER).write_text(MARKER_TEXT)
        _swap_in(tmp, target)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _swap_in(tmp: Path, target: Path) -> None:
    """Put the folder ``tmp`` at ``target``; whatever was at ``target`` ends under ``tmp``'s
    name and is removed. Writers take turns under an exclusive lock on the parent folder,
    so the two-rename path (no exchange) never meets another writer in its gap. Ctrl-C,
    SIGTERM and SIGHUP wait until the swap is done (a stop between the two renames would
    leave the folder aside)."""
    held: list[int] = []
    try:
        with _parent_lock(target), _signals_held() as held:
            _swap_locked_in(tmp, target)
        _SWAPPED.add(Path(target).absolute())
    finally:
        for signum in dict.fromkeys(held):  # what came during the swap, now it is over
            signal.raise_signal(signum)


def _swap_locked_in(tmp: Path, target: Path) -> None:
    """The body of :func:`_swap_in`, under its lock with signals held."""
    try:
        os.rename(tmp, target)  # no target, or an empty folder: replaced at once
        return
    except OSError as err:
        if err.errno not in (errno.ENOTEMPTY, errno.EEXIST):
            raise
    if target.is_symlink() or not target.is_dir():
        raise FileExistsError(errno.EEXIST, "not a folder; refusing to replace it", str(target))
    if not is_report_folder(target):  # under the lock: no writer is removing it now
        raise FileExistsError(
            errno.EEXIST,
            "it holds files drive-sim did not write; refusing to replace it",
            str(target),
        )
    swapped = _exchange(tmp, target)
    if swapped is None:  # no exchange here: readers may see a moment without a target
        _swap_two_renames(tmp, target)
    elif swapped:
        shutil.rmtree(tmp, ignore_errors=True)  # the old folder, under the new one's name
    else:
        os.rename(tmp, target)  # the target went away meanwhile (a writer without the lock)


@contextlib.contextmanager
def _signals_held() -> Iterator[list[int]]:
    """Hold back SIGINT, SIGTERM and SIGHUP for the block: in the main thread their
    handlers are swapped for one that only records them (Python runs handlers in the main
    thread whichever thread the kernel hands a signal to, numpy's BLAS threads included);
    yields the list of those that came, for the caller to raise once its work is done."""
    got: list[int] = []
    if threading.current_thread() is not threading.main_thread():
        yield got
        return

    def record(signum: int, frame: Any) -> None:
        got.append(signum)

    sigs = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
    previous = {sig: signal.signal(sig, record) for sig in sigs}
    try:
        yield got
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


_SWAPPED: set[Path] = set()
"""Report folders this process has swapped in whole (:func:`swapped_in`)."""


def swapped_in(target: Path) -> bool:
    """True once :func:`atomic_directory` has put a new folder at ``target`` in this
    process (an interruption that came during the swap is raised after it, so the message
    can say the report is complete)."""
    return Path(target).absolute() in _SWAPPED


@contextlib.contextmanager
def _parent_lock(target: Path) -> Iterator[None]:
    """An exclusive ``flock`` on ``target``'s parent folder for the block; best effort where
    the file system has no locks (the block then runs unlocked)."""
    try:
        fd = os.open(target.parent, os.O_RDONLY)
    except OSError:
        yield
        return
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
        except OSError:
            pass
        yield
    finally:
        os.close(fd)  # closing the descriptor releases the lock


_AT_FDCWD = -100
_RENAME_EXCHANGE = 2


def _exchange(a: Path, b: Path) -> bool | None:
    """Exchange two paths in one step: True when done, False when ``b`` went away meanwhile,
    None where the system cannot (no ``renameat2``, or a file system without it)."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return None
    renameat2.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p]
    renameat2.argtypes += [ctypes.c_uint]
    rc = renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE)
    if rc == 0:
        return True
    code = ctypes.get_errno()
    if code == errno.ENOENT:
        return False
    if code in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP):
        return None
    raise OSError(code, os.strerror(code), str(b))


def _swap_two_renames(tmp: Path, target: Path) -> None:
    """The swap where the exchange is not available (under :func:`_parent_lock`): the old
    folder aside under a name of its own, the new one into place; a failed second rename
    puts the old folder back."""
    old = Path(tempfile.mkdtemp(prefix=f".{target.name}.old-", dir=target.parent))
    os.rmdir(old)  # a name no other writer holds
    os.replace(target, old)
    try:
        os.replace(tmp, target)
    except BaseException:
        os.replace(old, target)  # the old folder back where it was
        raise
    shutil.rmtree(old, ignore_errors=True)


MARKER = ".drive-sim-report"
"""The file every folder :func:`atomic_directory` writes carries: the next write may replace
the folder whole. A folder without it is replaced only when empty or when it holds a report
of an older drive-sim (:data:`LEGACY_REPORT_FILES`)."""

MARKER_TEXT = "A drive-sim report folder: the next run that writes here replaces it whole.\n"

LEGACY_REPORT_FILES = (
    "summary.md",
    "result.json",
    "results.csv",
    "summary.txt",
    "voltage-sweep.csv",
)
"""Files at the top of a report folder written before :data:`MARKER` existed."""


REPORT_SUFFIXES = (".md", ".csv", ".png", ".json", ".npz", ".cir", ".txt", ".xml", ".log")
"""What the files of a report are (an older report is recognised by them, see
:func:`is_report_folder`)."""


def is_report_folder(folder: Path) -> bool:
    """True for a folder that a report may replace whole: empty; marked by :data:`MARKER`
    (and no ``.git`` or ``pyproject.toml`` in it); or a report of an older drive-sim: one of
    :data:`LEGACY_REPORT_FILES` at its top, every file a :data:`REPORT_SUFFIXES` file and
    every subfolder (a failed check case's) holding only such files. A folder with any
    other file, a link or a deeper folder is never replaced."""
    folder = Path(folder)
    try:
        entries = list(folder.iterdir())
    except OSError:
        return False
    names = {p.name for p in entries}
    if not names:
        return True
    if ".git" in names or "pyproject.toml" in names:
        return False
    if MARKER in names:
        return True
    if not any(name in names for name in LEGACY_REPORT_FILES):
        return False
    for entry in entries:
        if entry.is_symlink():
            return False
        try:
            inner = list(entry.iterdir()) if entry.is_dir() else [entry]
        except OSError:  # a subfolder we may not read: not ours to judge, so not replaced
            return False
        for item in inner:
            if item.is_symlink() or item.is_dir() or item.suffix not in REPORT_SUFFIXES:
                return False
    return True


def project_root(start: Path) -> Path | None:
    """The nearest folder at or above ``start`` that holds ``.git`` or ``pyproject.toml``."""
    for folder in (start, *start.parents):
        if (folder / ".git").exists() or (folder / "pyproject.toml").exists():
            return folder
    return None


def check_out_folder(out: Path, option: str = "--out") -> Path:
    """``out`` if a report folder may be written there (replaced whole), else an
    :class:`~drive.errors.InputError` naming ``option``.

    Refused: an existing file (or a link to one); the working folder, one of its parents,
    or the file system's root; a project's root (a folder holding ``.git`` or
    ``pyproject.toml``, e.g. this repository's). Nothing is changed either way."""
    path = Path(out)
    here = Path.cwd().resolve()
    full = (here / path).resolve()
    shown = str(out)
    if ".." in path.parts:
        raise InputError(option, shown, "a folder path without '..' (it is replaced whole)")
    if path.is_symlink():
        raise InputError(option, shown, "a folder, not a symbolic link; nothing changed")
    if ".git" in full.parts:
        raise InputError(option, shown, "a folder outside any .git folder; nothing changed")
    if path.exists() and not path.is_dir():
        raise InputError(option, shown, "a folder (this is an existing file); nothing changed")
    if full == here or full in here.parents:
        raise InputError(
            option,
            shown,
            "a folder that is not the working folder or one of its parents (it is replaced "
            "whole); e.g. reports/mine",
        )
    if full.is_dir() and ((full / ".git").exists() or (full / "pyproject.toml").exists()):
        raise InputError(
            option, shown, "not a project's root folder (it holds .git or pyproject.toml)"
        )
    if full.is_dir() and not is_report_folder(full):
        held = ", ".join(sorted(p.name for p in full.iterdir())[:4])
        raise InputError(
            option,
            shown,
            f"a new or empty folder, or one drive-sim wrote (this one holds {held}, ...: it "
            "would be replaced whole); nothing changed",
        )
    return path


def default_report_folder(*parts: str) -> Path:
    """``reports/<part>/...`` under the working folder, checked to lie inside ``reports/``
    (the parts are scene names, slugs by construction; this is the second lock), and as
    :func:`check_default_folder` checks it."""
    base = Path("reports")
    target = base.joinpath(*parts)
    check_default_folder(target)
    inside = (Path.cwd() / target).resolve()
    if (Path.cwd() / base).resolve() not in inside.parents:
        raise InputError("name", "/".join(parts), "a name whose report folder lies in reports/")
    return target


def check_default_folder(target: Path) -> Path:
    """``target``, a command's default report folder (relative to the working folder), if
    no symbolic link on the way leads it elsewhere (a cloned repository could carry a
    ``reports`` link) and any folder there is one drive-sim may replace; else an
    :class:`~drive.errors.InputError` that asks for ``--out``."""
    step = Path.cwd()
    for part in Path(target).parts:
        step = step / part
        if step.is_symlink():
            raise InputError(
                "--out",
                str(target),
                f"a report folder reached without links ({step} is a symbolic link): give --out",
            )
    if Path(target).is_dir() and not is_report_folder(Path(target)):
        raise InputError(
            "--out",
            str(target),
            "a folder drive-sim wrote (this one holds other files): give --out",
        )
    return Path(target)


def csv_cell(value: Any, *, exact: bool = False) -> str:
    """One value as a CSV cell: empty for None, floats to 6 significant digits (``nan``,
    ``inf``, ``-inf`` spelled so), or with ``exact`` the shortest text that reads back to
    the same float; anything else as ``str``."""
    if value is None:
        return ""
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value) if exact else f"{value:.6g}"
    return str(value)


def csv_text(
    rows: Iterable[Mapping[str, Any]], columns: Sequence[str], *, exact: bool = False
) -> str:
    """CSV text of ``rows`` with a header of ``columns`` (keys not in ``columns`` are left
    out, missing ones are empty), cells as :func:`csv_cell` writes them (``exact``: floats
    in full, as a study's results.csv, whose rows are reproducible bit for bit)."""
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=list(columns), lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: csv_cell(row.get(k), exact=exact) for k in columns})
    return text.getvalue()


INPUT_MAX_BYTES = 1_000_000
"""Largest scene, sweep spec or case file [bytes]; the project's are a few kB."""


def _open_input(path: Path) -> int:
    """A descriptor of ``path`` for reading; non-blocking, so that a FIFO does not wait for
    a writer before it can be refused."""
    return os.open(path, os.O_RDONLY | os.O_NONBLOCK)


def read_input_text(path: Path, what: str) -> str:
    """The UTF-8 text of an input file (a scene, a sweep spec, a case), or an
    :class:`~drive.errors.InputError` naming ``what`` and the file: missing, a folder, not a
    regular file (``/dev/zero``, a FIFO that would block), larger than
    :data:`INPUT_MAX_BYTES`, unreadable, or not UTF-8."""
    path = Path(path)
    try:
        fd = _open_input(path)
        with os.fdopen(fd, "rb") as handle:  # buffered: read(n) loops to n bytes or EOF
            info = os.fstat(handle.fileno())  # the file opened, not a name looked up again
            if stat.S_ISDIR(info.st_mode):
                raise IsADirectoryError(errno.EISDIR, "a folder", str(path))
            if not stat.S_ISREG(info.st_mode):
                raise InputError(what, str(path), "a regular file (not a device, pipe or socket)")
            data = handle.read(INPUT_MAX_BYTES + 1) or b""
        if len(data) > INPUT_MAX_BYTES:
            raise InputError(what, str(path), f"a file of at most {INPUT_MAX_BYTES // 1000} kB")
    except FileNotFoundError:
        raise InputError(what, str(path), "an existing file (there is none)") from None
    except IsADirectoryError:
        raise InputError(what, str(path), "a file (this is a folder)") from None
    except PermissionError:
        raise InputError(what, str(path), "a file you may read (permission denied)") from None
    except OSError as err:
        raise InputError(what, str(path), f"a readable file ({err.strerror or err})") from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise InputError(
            what, str(path), f"a UTF-8 text file (byte {err.start} is not UTF-8)"
        ) from None


def read_input_toml(path: Path, what: str) -> dict[str, Any]:
    """The TOML table of an input file (:func:`read_input_text`'s checks, then the parse),
    or an :class:`~drive.errors.InputError` naming ``what`` and the file."""
    text = read_input_text(path, what)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise InputError(what, str(path), f"valid TOML ({err})") from None
    except RecursionError:
        raise InputError(what, str(path), "TOML nested less deeply") from None
