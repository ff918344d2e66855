"""The docs site renders what its Markdown means: no list folded into a paragraph, no nesting lost.

The site is built with Python-Markdown (MkDocs), which, unlike GitHub, starts a list only
after a blank line and nests a list only when it is indented by four spaces.  A block that
breaks either rule renders as one paragraph full of dashes, and ``mkdocs build --strict``
does not notice.
"""

import logging
import logging.handlers
import re
import sys
from pathlib import Path

import pytest

DOCS = Path(__file__).resolve().parents[1] / "docs"
ITEM = re.compile(r"^( *)(?:[-*+]|\d+\.)\s+\S")


def list_problems(text: str) -> list[tuple[int, str]]:
    """(line, why) for every list item Python-Markdown would not render as the item it looks like."""
    out = []
    fence = False
    first = None  # the first line of the current block (lines since the last blank one)
    loose = False  # the current top-level item had a blank line, then a nested list
    blank_in_item = False
    for n, line in enumerate(text.split("\n"), 1):
        if line.lstrip().startswith("```"):
            fence, first = not fence, None
            continue
        if fence:
            continue
        if not line.strip():
            first, blank_in_item = None, True
            continue
        m = ITEM.match(line)
        if m and len(m.group(1)) % 4:
            out.append((n, f"a nested item indented by {len(m.group(1))} spaces (Python-Markdown needs 4)"))
        if m and not m.group(1):  # a top-level item
            if loose and first is not None:
                out.append(
                    (
                        n,
                        "an item right after a nested list that follows a blank line (Python-Markdown "
                        "nests it: put a blank line before it)",
                    )
                )
            loose = blank_in_item = False
        elif m and blank_in_item:
            loose = True
        elif not line.startswith(" "):
            loose = blank_in_item = False
        if first is None:
            first = line
        elif m and not ITEM.match(first) and not first.lstrip().startswith(("|", "!!!", "#")):
            out.append((n, "a list right after a paragraph (it needs a blank line before it)"))
    return out


def test_the_checker_finds_both_faults():
    swallowed = (
        "an item right after a nested list that follows a blank line (Python-Markdown nests it: put a "
        "blank line before it)"
    )
    assert list_problems("- A\n  more\n\n    - n1\n    - n2\n- B\n") == [(6, swallowed)]
    assert list_problems("- A\n  more\n\n    - n1\n    - n2\n\n- B\n") == []
    assert list_problems("- A\n    - n1\n- B\n") == []
    folded = "a list right after a paragraph (it needs a blank line before it)"
    assert list_problems("Text:\n- a\n- b\n") == [(2, folded), (3, folded)]
    assert list_problems("Text:\n\n- a\n  - b\n")[0][0] == 4
    assert list_problems("Text:\n\n- a\n    - b\n\n```\n- not a list\n```\n") == []


@pytest.mark.parametrize("page", sorted(p.name for p in DOCS.glob("*.md")))
def test_every_list_renders_as_a_list(page):
    assert list_problems((DOCS / page).read_text()) == []


# ---- what a reader sees at a laptop's width: code lines and tables that fit the page's column

#: the longest line of a code block that the site shows whole at 1280 px (the README is read in a terminal too)
CODE_WIDTH = 90
#: the most columns of a table that the site shows whole at 1280 px
TABLE_COLUMNS = 9
ROOT = DOCS.parent


def width_problems(text: str) -> list[tuple[int, str]]:
    """(line, why) for each code-block line over CODE_WIDTH characters, each table row over TABLE_COLUMNS, and
    each figure that does not link to its full-size image."""
    out = []
    fence = False
    for n, line in enumerate(text.split("\n"), 1):
        if line.lstrip().startswith("```"):
            fence = not fence
            continue
        if fence and len(line) > CODE_WIDTH:
            out.append((n, f"a code line of {len(line)} characters (at most {CODE_WIDTH}; break it with \\)"))
        elif not fence and line.startswith("|") and (cells := line.strip().count("|") - 1) > TABLE_COLUMNS:
            out.append((n, f"a table of {cells} columns (at most {TABLE_COLUMNS}; split it)"))
        elif not fence and line.startswith("!["):
            out.append((n, "a figure that is no link to its full-size image (write [![alt](f.png)](f.png))"))
    return out


def test_the_width_checker_finds_long_code_lines_and_wide_tables():
    wide = "| " + " | ".join("abcdefghij") + " |"
    assert width_problems("```\n" + "x" * 91 + "\n" + "y" * 90 + "\n```\n" + "z" * 200) == [
        (2, "a code line of 91 characters (at most 90; break it with \\)")
    ]
    why = "a table of 10 columns (at most 9; split it)"
    assert width_problems(wide + "\n|" + "---|" * 10) == [(1, why), (2, why)]
    assert width_problems("```\n" + wide + "\n```") == []
    assert width_problems("![a](f.png)\n[![a](f.png)](f.png)") == [
        (1, "a figure that is no link to its full-size image (write [![alt](f.png)](f.png))")
    ]


PAGES = ["README.md", *sorted(str(p.relative_to(ROOT)) for p in DOCS.rglob("*.md"))]


@pytest.mark.parametrize("page", PAGES)
def test_nothing_on_a_page_is_wider_than_its_column(page):
    assert width_problems((ROOT / page).read_text()) == []


def test_the_readme_is_a_front_door():
    """At most about 120 lines; its first sentence says what the project is; the two commands come early."""
    lines = (ROOT / "README.md").read_text().split("\n")
    assert len(lines) <= 125
    first = next(line for line in lines[1:] if line.strip())
    assert first.startswith("Reinforcement learning and classical control for the **Quanser Aero**")
    head = "\n".join(lines[:25])
    assert "python train.py" in head and "python -m pytest" in head
    # a user without a GPU is told how to keep pip from the multi-GB CUDA build
    assert "--index-url https://download.pytorch.org/whl/cpu" in "\n".join(lines)


def test_the_pages_quote_the_scorecards_as_they_are():
    """Each table a page quotes from a generated scorecard (docs/quote_scorecards.py) equals the file's lines."""
    sys.path.insert(0, str(DOCS))
    import quote_scorecards

    assert quote_scorecards.stale() == []
    assert sum(len(quote_scorecards.QUOTE.findall(p.read_text())) for p in DOCS.glob("*.md")) >= 9


def test_the_cli_reference_is_every_commands_help_and_fits_the_column():
    """docs/hooks.py (a MkDocs hook) writes each subcommand's ``--help`` into cli.md at build time."""
    import argparse

    sys.path.insert(0, str(DOCS))
    import hooks

    from agents.cli import build_parser

    text = hooks.commands_help()
    (sub,) = [a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction)]
    assert [line[len("## `halfquad ") : -1] for line in text.split("\n") if line.startswith("## ")] == list(sub.choices)
    assert "--stop-share" in text and "--simulated-card" in text
    assert width_problems(text) == []
    assert hooks.MARKER in (DOCS / "cli.md").read_text()


def test_the_home_page_is_the_readme_with_the_sites_links():
    sys.path.insert(0, str(DOCS))
    import hooks

    home = hooks.home_from_readme()
    assert hooks.README_MARKER in (DOCS / "index.md").read_text()
    assert "](docs/" not in home and "](results.md)" in home and "](compare/lab/compare.png)" in home
    for target in re.findall(r"\]\(([^)#]+)", home):  # every link of the home page is a page of the site
        assert (DOCS / target).exists(), target


# ---- the API reference: docstrings rendered by mkdocstrings, through docs/sphinx_roles.py

griffe = pytest.importorskip("griffe", reason="the docs extra (mkdocstrings) brings griffe")
sys.path.insert(0, str(DOCS))
import sphinx_roles  # noqa: E402

API_MODULES = [
    line.split(":::")[1].strip()
    for page in sorted((DOCS / "api").glob("*.md"))
    for line in page.read_text().split("\n")
    if line.startswith(":::")
]
#: what Markdown shows as it stands: a reStructuredText table rule, a literal block's ``::``
RST_ONLY = [
    (re.compile(r"^=+ +=+", re.M), "a reStructuredText table (use a list or a Markdown table)"),
    (re.compile(r"::\s*$", re.M), "a reStructuredText literal block's '::' (end the line with ':')"),
]


def prose_problems(text: str) -> list[tuple[int, str]]:
    """``list_problems`` and what else Markdown would not render as the reStructuredText it looks like:
    a definition list's indented body, which folds into its term's paragraph.  Code (fenced, or
    indented by four spaces after a blank line) is left out, as Markdown leaves it."""
    text = "\n".join(_without_code(text.split("\n")))
    out = list_problems(text)
    prev = ""
    for n, line in enumerate(text.split("\n"), 1):
        indent, before = len(line) - len(line.lstrip()), len(prev) - len(prev.lstrip())
        if line.strip() and prev.strip() and indent > before and not ITEM.match(prev) and not ITEM.match(line):
            if not prev.lstrip().startswith((">>>", "...", "|")):
                out.append((n, "an indented line under a line of prose (a definition list; use a list item)"))
        prev = line
    for pattern, why in RST_ONLY:
        out += [(text.count("\n", 0, m.start()) + 1, why) for m in pattern.finditer(text)]
    return sorted(out)


def _without_code(lines: list[str]) -> list[str]:
    """``lines`` with every line of a code block blank (so the line numbers stay)."""
    out, fence, code, prev = [], False, False, ""
    for line in lines:
        indent = len(line) - len(line.lstrip())
        if line.lstrip().startswith("```"):
            fence = not fence
            out.append("")
        elif fence:
            out.append("")
        elif code and (not line.strip() or indent >= 4):
            out.append("")
        elif not prev.strip() and indent >= 4 and not ITEM.match(line):
            code = True
            out.append("")
        else:
            code = False
            out.append(line)
        prev = line
    return out


@pytest.fixture(scope="module")
def api_tree():
    """The packages as mkdocstrings loads them (numpydoc), without the roles extension; and what Griffe
    warned while parsing their docstrings."""
    loader = griffe.GriffeLoader(docstring_parser=griffe.Parser.numpy, search_paths=[str(DOCS.parent)])
    for package in sphinx_roles.PROJECT:
        loader.load(package)
    handler = logging.handlers.BufferingHandler(capacity=10_000)
    log = logging.getLogger("griffe")
    log.addHandler(handler)
    try:
        documented = {}
        for module in API_MODULES:
            for obj in sphinx_roles.objects(loader.modules_collection[module]):
                if obj.docstring is not None and not obj.name.startswith("_"):
                    obj.docstring.parsed  # noqa: B018 - parse now, under the handler
                    documented[obj.path] = obj
    finally:
        log.removeHandler(handler)
    return loader.modules_collection, documented, [record.getMessage() for record in handler.buffer]


def test_the_prose_checker_finds_what_markdown_folds():
    assert prose_problems("Kinds:\n\n``a``\n    the first\n``b``\n    the second\n") == [
        (4, "an indented line under a line of prose (a definition list; use a list item)"),
        (6, "an indented line under a line of prose (a definition list; use a list item)"),
    ]
    assert [why for _, why in prose_problems("=====  ===\na      b\n=====  ===\nMade by::\n")] == [
        RST_ONLY[0][1],
        RST_ONLY[0][1],
        RST_ONLY[1][1],
    ]
    assert prose_problems("Kinds:\n\n* ``a``: the first,\n  wrapped\n* ``b``: the second\n\n>>> f(\n...     1)\n") == []
    # code is code: an indented block after a blank line, and a fenced one
    assert prose_problems("The reward:\n\n    r = -|e|\n      + 0.25 exp(-e^2)\n\n```\nf(a,\n  b)\n```\n") == []


def test_every_docstring_in_the_api_reference_renders_as_it_reads(api_tree):
    """Each documented docstring's prose (text and titled sections) has no list folded into a
    paragraph, no definition list, no reStructuredText table or literal marker, and Griffe parses
    it without a warning (a numpydoc section it misreads, a parameter not in the signature)."""
    _, documented, warned = api_tree
    assert len(documented) > 300  # the whole reference was read
    problems = []
    for path, obj in documented.items():
        for section in obj.docstring.parsed:
            text = section.value if section.kind.value == "text" else getattr(section.value, "contents", None)
            if isinstance(text, str):
                problems += [
                    f"{path}: line {n} of a {section.kind.value} section: {why}" for n, why in prose_problems(text)
                ]
    assert problems == [] and warned == []


def test_every_sphinx_role_names_an_object_that_exists(api_tree):
    """A role naming this project's objects resolves (so the site links it), from the scope of the
    docstring that holds it, as Sphinx resolves it."""
    collection, documented, _ = api_tree
    dangling, linked = [], 0
    for path, obj in documented.items():
        for m in sphinx_roles.ROLE.finditer(obj.docstring.value):
            _, target = sphinx_roles.title_and_target(m)
            found = sphinx_roles.resolve(collection, obj, target)
            linked += found is not None
            if found is None and target.split(".")[0] in sphinx_roles.PROJECT:
                dangling.append(f"{path}: {m[0]}")
    assert dangling == [] and linked > 300


def test_the_roles_become_the_links_mkdocstrings_draws(api_tree):
    """Absolute, ``~``-shortened, relative (class, then module scope), titled and outside names."""
    collection, _, _ = api_tree
    env = collection["halfquad_gym.env.HalfQuadYawEnv"]

    def link(role: str) -> str:
        return sphinx_roles.rewrite(role, collection, env)

    ref = '<code><autoref identifier="{}" optional>{}</autoref></code>'.format
    assert link(":func:`~halfquad_gym.metrics.step_metrics`") == ref(
        "halfquad_gym.metrics.step_metrics", "step_metrics()"
    )
    assert link(":mod:`halfquad_gym.streams`") == ref("halfquad_gym.streams", "halfquad_gym.streams")
    assert link(":meth:`reset`") == ref("halfquad_gym.env.HalfQuadYawEnv.reset", "reset()")
    # a name the module imports is linked where it is documented
    assert link(":class:`AeroParams`") == ref("halfquad_gym.params.AeroParams", "AeroParams")
    assert link(":func:`dynamics.step <halfquad_gym.dynamics.step>`") == ref(
        "halfquad_gym.dynamics.step", "dynamics.step"
    )
    assert link("see :func:`control.lqr` and :class:`numpy.random.Generator`") == (
        "see `control.lqr()` and `numpy.random.Generator`"
    )
    assert link(":py:class:`nothing_here`") == "`nothing_here`"
