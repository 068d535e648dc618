"""The README's figures, copied from the committed reference reports by a program, never by hand.

Every run figure the README quotes sits in a block between ``<!-- from: KEY -->`` and
``<!-- end: KEY -->``; :func:`blocks` makes each block's text from a committed report under
``reports/`` (what ``make reports`` regenerates), and

* ``python -m drive.report.readme`` rewrites the blocks of ``README.md`` and
  ``docs/findings.md`` in place;
* ``python -m drive.report.readme --check`` exits 1 naming each block that differs
  (``tests/unit/test_readme.py`` runs the same check, so a report regenerated without the
  README, or a README edited by hand, fails the suite).

Keys: ``run:<scene>`` (the figures of ``reports/<scene>/summary.md``: its verdict and the
text block), ``verdict:<scene>`` (its verdict alone), ``findings`` (the tables of
``reports/findings/summary.md``).
"""

from __future__ import annotations

import re
import sys
from collections.abc import Sequence
from pathlib import Path

from drive import io as dio

ROOT = Path(__file__).resolve().parents[2]
"""The repository (README.md and reports/ beside pyproject.toml)."""

BLOCK = re.compile(
    r"(<!-- from: (?P<key>[\w:.-]+) -->\n)(?P<body>.*?)(<!-- end: (?P=key) -->)", re.DOTALL
)


def _report(root: Path, *parts: str) -> str:
    path = root.joinpath("reports", *parts)
    try:
        return path.read_text(encoding="utf-8")
    except OSError as err:
        raise SystemExit(f"drive.report.readme: cannot read {path}: {err.strerror}") from None


def _between(text: str, start: str, end: str, where: str) -> str:
    """The text between the first ``start`` and the next ``end`` of ``text``."""
    _, found, rest = text.partition(start)
    body, found_end, _ = rest.partition(end)
    if not found or not found_end:
        raise SystemExit(f"drive.report.readme: {where} has no {start!r} ... {end!r}: made by an older "
                         "drive-sim? Run make reports")  # fmt: skip
    return body


def run_block(root: Path, scene: str) -> str:
    """The verdict and the text figures of ``reports/<scene>/summary.md``, as a fenced block."""
    md = _report(root, scene, "summary.md")
    where = f"reports/{scene}/summary.md"
    verdict = _between(md, "## Verdict", "## Figures", where).strip()
    figures = _between(md, "## Figures\n\n```\n", "```", where).strip("\n")
    return f"{verdict}\n\n```\n$ drive-sim run {scene}\n{figures}\n```\n"


def verdict_block(root: Path, scene: str) -> str:
    """The verdict section of ``reports/<scene>/summary.md``."""
    md = _report(root, scene, "summary.md")
    return _between(md, "## Verdict", "## Figures", f"reports/{scene}/summary.md").strip() + "\n"


def findings_block(root: Path) -> str:
    """The sensitivity tables of ``reports/findings/summary.md`` (its sections from the first
    table up to "What the paper does and does not show"), headings one level down."""
    md = _report(root, "findings", "summary.md")
    body = "## " + _between(
        md, "\n## ", "## What the paper does and does not show", "reports/findings/summary.md"
    ).strip("\n")
    return re.sub(r"^## ", "#### ", body, flags=re.MULTILINE) + "\n"


def blocks(root: Path = ROOT) -> dict[str, str]:
    """Each block key and its text, from the committed reports under ``root``."""
    return {
        "run:paper-demo": run_block(root, "paper-demo"),
        "verdict:paper-demo-regulated": verdict_block(root, "paper-demo-regulated"),
        "findings": findings_block(root),
    }


def render(text: str, made: dict[str, str]) -> tuple[str, list[str]]:
    """``text`` with every block replaced by its made text, and the keys it has no text
    for."""
    unknown: list[str] = []

    def one(m: re.Match[str]) -> str:
        key = m.group("key")
        if key not in made:
            unknown.append(key)
            return m.group(0)
        return f"{m.group(1)}{made[key]}{m.group(4)}"

    return BLOCK.sub(one, text), unknown


FILES = ("README.md", "docs/findings.md")
"""The files with blocks, relative to the repository."""


def stale(root: Path = ROOT) -> list[str]:
    """What keeps the files of :data:`FILES` from being their blocks as the reports make
    them: each block whose text differs (every copy of a key is compared, named with its
    file), each made key with no block in any file, each block key nothing makes; empty
    when every file is current."""
    made = blocks(root)
    found: set[str] = set()
    out: list[str] = []
    for name in FILES:
        text = (root / name).read_text(encoding="utf-8")
        _, unknown = render(text, made)
        found |= {m.group("key") for m in BLOCK.finditer(text)}
        differ = sorted(
            {
                m.group("key")
                for m in BLOCK.finditer(text)
                if m.group("key") in made and m.group("body") != made[m.group("key")]
            }
        )
        out += [f"{name}: block {k} differs from the committed report" for k in differ]
        out += [f"{name}: block {k} is one nothing makes" for k in unknown]
    out += [f"no file has a block {k} ({', '.join(FILES)})" for k in made if k not in found]
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """Rewrite the blocks of :data:`FILES`, or with ``--check`` report the stale ones
    (exit 1)."""
    args = list(sys.argv[1:] if argv is None else argv)
    if args == ["--check"]:
        bad = stale()
        for line in bad:
            print(line, file=sys.stderr)
        return 1 if bad else 0
    if args:
        print("usage: python -m drive.report.readme [--check]", file=sys.stderr)
        return 2
    made = blocks()
    rendered = {}
    for name in FILES:  # every file rendered and checked before any is written
        new, unknown = render((ROOT / name).read_text(encoding="utf-8"), made)
        if unknown:
            print(f"{name}: unknown block(s) {', '.join(unknown)}", file=sys.stderr)
            return 1
        rendered[name] = new
    for name, new in rendered.items():
        dio.write_text_atomic(ROOT / name, new)
    print(f"{', '.join(FILES)}: blocks rewritten from reports/")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
