"""Copy the generated scorecards' tables into the pages that quote them, so that GitHub shows them too.

A page quotes lines A to B of a file under ``docs/`` between two markers, which neither
GitHub nor the site shows::

    <!-- quote lab/scorecard.md 1-8 -->

    | controller | lab specs | ...

    <!-- end quote -->

``python docs/quote_scorecards.py`` rewrites every quote from its file (``bash
docs/regenerate.sh`` runs it after the scorecards); ``--check`` only says which quotes
differ from their files, and exits 1 if any does (``tests/test_docs.py`` runs it).
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
QUOTE = re.compile(r"(<!-- quote (\S+) (\d+)-(\d+) -->\n)(.*?)(<!-- end quote -->)", re.S)


def quoted(source: str, first: int, last: int) -> str:
    """Lines ``first`` to ``last`` (from 1, both included) of ``docs/source``, with a blank line each side (so
    that Markdown reads the table apart from the markers)."""
    lines = (DOCS / source).read_text().split("\n")
    if not 1 <= first <= last <= len(lines):
        raise ValueError(f"{source} has {len(lines)} lines; a quote of lines {first}-{last} is out of range")
    return "\n" + "\n".join(lines[first - 1 : last]) + "\n\n"


def refresh(text: str) -> str:
    """``text`` with every quote made anew from its file."""
    return QUOTE.sub(lambda m: m[1] + quoted(m[2], int(m[3]), int(m[4])) + m[6], text)


def stale(pages: list[Path] | None = None) -> list[str]:
    """The quotes that differ from their files, as ``page: source A-B``."""
    out = []
    for page in pages or sorted(DOCS.glob("*.md")):
        for m in QUOTE.finditer(page.read_text()):
            if m[5] != quoted(m[2], int(m[3]), int(m[4])):
                out.append(f"{page.name}: {m[2]} {m[3]}-{m[4]}")
    return out


def main(argv: list[str]) -> int:
    if argv == ["--check"]:
        bad = stale()
        for line in bad:
            print(f"stale quote: {line} (run python docs/quote_scorecards.py)")
        return 1 if bad else 0
    if argv:
        print("usage: python docs/quote_scorecards.py [--check]", file=sys.stderr)
        return 2
    for page in sorted(DOCS.glob("*.md")):
        text = page.read_text()
        if (new := refresh(text)) != text:
            page.write_text(new)
            print(f"quoted anew: {page.name}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
