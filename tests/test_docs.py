"""The docs site renders what its Markdown means: no list folded into a paragraph, no nesting lost.

The site is built with Python-Markdown (MkDocs), which, unlike GitHub, starts a list only
after a blank line and nests a list only when it is indented by four spaces.  A block that
breaks either rule renders as one paragraph full of dashes, and ``mkdocs build --strict``
does not notice.
"""

import re
from pathlib import Path

import pytest

DOCS = Path(__file__).resolve().parents[1] / "docs"
ITEM = re.compile(r"^( *)(?:[-*+]|\d+\.)\s+\S")


def list_problems(text: str) -> list[tuple[int, str]]:
    """(line, why) for every list item Python-Markdown would not render as the item it looks like."""
    out = []
    fence = False
    first = None  # the first line of the current block (lines since the last blank one)
    for n, line in enumerate(text.split("\n"), 1):
        if line.lstrip().startswith("```"):
            fence, first = not fence, None
            continue
        if fence:
            continue
        if not line.strip():
            first = None
            continue
        m = ITEM.match(line)
        if m and len(m.group(1)) % 4:
            out.append((n, f"a nested item indented by {len(m.group(1))} spaces (Python-Markdown needs 4)"))
        if first is None:
            first = line
        elif m and not ITEM.match(first) and not first.lstrip().startswith(("|", "!!!", "#")):
            out.append((n, "a list right after a paragraph (it needs a blank line before it)"))
    return out


def test_the_checker_finds_both_faults():
    folded = "a list right after a paragraph (it needs a blank line before it)"
    assert list_problems("Text:\n- a\n- b\n") == [(2, folded), (3, folded)]
    assert list_problems("Text:\n\n- a\n  - b\n")[0][0] == 4
    assert list_problems("Text:\n\n- a\n    - b\n\n```\n- not a list\n```\n") == []


@pytest.mark.parametrize("page", sorted(p.name for p in DOCS.glob("*.md")))
def test_every_list_renders_as_a_list(page):
    assert list_problems((DOCS / page).read_text()) == []
