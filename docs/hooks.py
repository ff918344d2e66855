"""MkDocs hooks: the pages written at build time, so that they cannot drift from their source.

- ``cli.md`` holds ``<!-- the commands' help -->``; the hook puts there every ``halfquad``
  subcommand's ``--help``, at 88 columns: the page is what the program says.
- ``index.md`` holds ``<!-- the README -->``; the hook puts there the README, its links
  made the site's: the home page and the repository's front door are one text.
"""

from __future__ import annotations

import argparse
import os
import re
from pathlib import Path
from typing import Any

MARKER = "<!-- the commands' help -->"
README_MARKER = "<!-- the README -->"
ROOT = Path(__file__).resolve().parents[1]


def commands_help(width: int = 88) -> str:
    """Markdown: each subcommand's help text in a code block, under a heading of its own."""
    os.environ["COLUMNS"] = str(width)  # argparse wraps at the terminal's width
    from agents.cli import build_parser

    parser = build_parser()
    (sub,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    helps = {a.dest: a.help for a in sub._choices_actions}
    parts = []
    for name, p in sub.choices.items():
        parts += [
            f"## `halfquad {name}`",
            "",
            helps.get(name) or "",
            "",
            "```text",
            p.format_help().rstrip(),
            "```",
            "",
        ]
    return "\n".join(parts)


def home_from_readme(readme: str | None = None) -> str:
    """The README as the site's home page: links into ``docs/`` made relative to the site, the licence's file
    link dropped (the site has no ``LICENSE`` page), and the line about building the site left out."""
    text = (ROOT / "README.md").read_text() if readme is None else readme
    text = re.sub(r"\]\(docs/", "](", text)
    text = text.replace(" (see `LICENSE`)", "")
    return "\n".join(line for line in text.split("\n") if not line.startswith("The documentation is a MkDocs site"))


def on_page_markdown(markdown: str, page: Any, **kwargs: Any) -> str:
    if page.file.src_uri == "cli.md" and MARKER in markdown:
        return markdown.replace(MARKER, commands_help())
    if page.file.src_uri == "index.md" and README_MARKER in markdown:
        return markdown.replace(README_MARKER, home_from_readme())
    return markdown
