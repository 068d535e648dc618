"""What may reach an ngspice deck from an input: numbers, checked choices, one safe comment.

A deck is a program: ngspice runs the commands of a ``.control`` block, of any comment line
that starts with ``*#`` (measured on ngspice 39: ``*# shell touch x`` creates the file), and
reads any file an ``.include`` or ``.lib`` names. Scene files, sweep specs and golden case
files are shared like netlists, so nothing from them may become such a line.

Three layers keep it so:

* a scene's ``name`` is a :data:`SLUG` (it names the report folder too), refused otherwise;
* text for people (a scene's description, a file name) enters a deck only through
  :func:`comment_line`, one ``* `` comment of printable ASCII;
* :func:`check_deck` reads every deck before ngspice does and refuses any card outside
  :data:`ALLOWED_DOT_CARDS`, any ``*#`` or ``*ng_script`` line, and any character that is
  not printable ASCII, tab or newline. The engine calls it on every run, so a bug in a deck
  writer is caught as well as a hostile input.
"""

from __future__ import annotations

import re

from drive.errors import DriveError, InputError

SLUG_MAX = 64
"""Longest scene name [characters]: a folder name on every file system, with room."""

SLUG = re.compile(rf"[A-Za-z0-9._-]{{1,{SLUG_MAX}}}")
"""A scene name: letters, digits, ``.``, ``_`` and ``-``; not ``.`` or ``..``."""

COMMENT_MAX = 160
"""Longest text a deck's comment line carries from an input [characters]."""

ALLOWED_DOT_CARDS = frozenset(
    {
        ".title",
        ".subckt",
        ".ends",
        ".model",
        ".param",
        ".func",
        ".options",
        ".option",
        ".save",
        ".tran",
        ".op",
        ".dc",
        ".ac",
        ".ic",
        ".nodeset",
        ".temp",
        ".global",
        ".end",
    }
)
"""The dot cards drive-sim's decks, its tests' decks and the model files in ``spice/`` use
(elements, models, parameters, options, saved vectors, analyses). Not among them:
``.control``/``.endc`` (commands), ``.include``/``.inc``/``.lib`` (files), ``.exec``,
``.meas`` (which can run functions over the results), ``.csparam``."""


class UnsafeDeck(DriveError):
    """A deck holds a line that would make ngspice run a command or read a file. This is a
    bug in drive-sim, not a bad input: inputs are checked before a deck is written."""


def check_slug(field: str, value: object) -> str:
    """``value`` if it is a safe scene name, else an :class:`InputError` naming ``field``."""
    allowed = (
        f"a name of 1-{SLUG_MAX} letters, digits, '.', '_' or '-' (not '.' or '..'); it "
        "names the report folder"
    )
    if not isinstance(value, str) or not SLUG.fullmatch(value) or value in (".", ".."):
        raise InputError(field, value, allowed)
    return value


LABEL_MAX = 80
"""Longest label of a case's point or perturbation [characters]."""


def check_label(field: str, value: object) -> str:
    """``value`` if it is a label for people (1-:data:`LABEL_MAX` characters of printable
    ASCII, so one line wherever it is shown), else an :class:`InputError` naming ``field``."""
    if (
        not isinstance(value, str)
        or not 0 < len(value) <= LABEL_MAX
        or any(not (" " <= ch <= "~") for ch in value)
    ):
        raise InputError(
            field, value, f"a label of 1-{LABEL_MAX} printable ASCII characters on one line"
        )
    return value


def slug_of(text: str, fallback: str = "scene") -> str:
    """A safe scene name made from ``text`` (a file's stem): every run of other characters
    becomes one ``-``, cut to :data:`SLUG_MAX`; ``fallback`` when nothing is left."""
    slug = re.sub(r"[^A-Za-z0-9._-]+", "-", text).strip("-")[:SLUG_MAX].strip("-")
    if not slug or slug in (".", ".."):
        return fallback
    return slug


def comment_text(text: str) -> str:
    """``text`` as printable ASCII on one line: every other character (line breaks of every
    kind, control characters, non-ASCII) becomes a space, runs of spaces one space, cut to
    :data:`COMMENT_MAX` characters (an ellipsis marks the cut)."""
    flat = "".join(ch if " " <= ch <= "~" else " " for ch in str(text))
    flat = re.sub(r" +", " ", flat).strip()
    if len(flat) > COMMENT_MAX:
        flat = flat[: COMMENT_MAX - 3].rstrip() + "..."
    return flat


def comment_line(text: str) -> str:
    """One deck comment line ``* <text>`` carrying :func:`comment_text` of ``text``. It
    starts with ``* `` so it can never read as ``*#`` (a control command)."""
    return f"* {comment_text(text)}".rstrip()


_PRINTABLE = re.compile(r"[\t\x20-\x7e]*")


def check_deck(deck: str) -> None:
    """Refuse a deck that could make ngspice run a command or read a file.

    Raises
    ------
    UnsafeDeck
        Naming the line: a character other than printable ASCII, tab or newline (a carriage
        return or a Unicode line separator could start a new line for ngspice); a comment
        line starting ``*#`` or ``*ng_script``; a dot card not in
        :data:`ALLOWED_DOT_CARDS`.
    """
    for number, line in enumerate(deck.split("\n"), start=1):
        if not _PRINTABLE.fullmatch(line):
            bad = next(ch for ch in line if not (ch == "\t" or " " <= ch <= "~"))
            raise UnsafeDeck(f"deck line {number} holds the character {bad!r}: {line[:60]!r}")
        card = line.strip().lower()
        if card.startswith("*"):
            if card.startswith(("*#", "*ng_script")):
                raise UnsafeDeck(f"deck line {number} is an ngspice command: {line[:60]!r}")
            continue
        if card.startswith("."):
            name = re.split(r"[\s(]", card, maxsplit=1)[0]
            if name not in ALLOWED_DOT_CARDS:
                raise UnsafeDeck(
                    f"deck line {number} is a {name} card, which drive-sim never writes: "
                    f"{line[:60]!r}"
                )
