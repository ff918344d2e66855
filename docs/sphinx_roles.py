"""A Griffe extension for the API reference: the docstrings' Sphinx roles as links.

The docstrings are numpydoc, and name other objects with Sphinx roles
(``:func:`~halfquad_gym.metrics.step_metrics```, ``:class:`AeroParams```), which read well
in ``help()``.  mkdocstrings renders docstrings as Markdown, where such a role stays as
literal text.  This extension rewrites every role, once each package is loaded, into the
cross-reference that mkdocstrings' own signatures use: an optional autoref
(``<autoref identifier="..." optional>``), a link where the object is rendered on the site
and plain code where it is not (a private helper).  Names are resolved as Sphinx resolves
them: a dotted path of this project as written, a short name in the scope of the object
that names it (its class, then its module, then the packages above).  A name outside the
project (``control.lqr``) becomes plain code.

Sphinx's display rules hold: ``~`` shows the last component only, a function or method is
shown with ``()``, and ``:func:`title <target>` `` shows its title.  ``mkdocs.yml`` loads
this file (``extensions: [docs/sphinx_roles.py]``); ``tests/test_docs.py`` checks that every
role names an object that exists.
"""

from __future__ import annotations

import html
import re
from typing import Any

import griffe

#: a Sphinx cross-reference role, as the docstrings write them: ``:func:`~a.b` ``, ``:py:class:`C` ``
ROLE = re.compile(r":(?:py:)?(?P<role>class|func|meth|mod|data|attr|exc|obj|const):`(?P<tilde>~?)(?P<target>[^`]+)`")
#: a role's explicit title: ``:func:`dynamics.step <halfquad_gym.dynamics.step>` ``
TITLED = re.compile(r"(?P<title>.*?)\s*<(?P<target>[^<>]+)>$", re.DOTALL)
#: the packages of this project: a dotted name in them must exist
PROJECT = ("halfquad_gym", "agents", "baselines")
#: roles Sphinx shows with parentheses
CALLS = ("func", "meth")


def _lookup(collection: Any, path: str) -> Any | None:
    """The object at the dotted ``path`` among the loaded packages, through the imports that
    re-export a name (an alias, followed to its target), or None: also for an import from
    outside them (``halfquad_gym.params.dataclasses``)."""
    head, *rest = path.split(".")
    obj = _follow(collection.members.get(head))
    for part in rest:
        if obj is None:
            return None
        obj = _follow(obj.members.get(part))
    return obj


def _follow(obj: Any) -> Any | None:
    """``obj``, or where it points if it is an import (None if that is outside the loaded packages)."""
    if obj is None or not obj.is_alias:
        return obj
    try:
        return obj.final_target
    except (griffe.AliasResolutionError, griffe.CyclicAliasError):
        return None


def resolve(collection: Any, scope: Any, target: str) -> str | None:
    """The full path of the object that ``target`` names from ``scope`` (an object of the tree),
    where it is documented, or None when it names nothing that the loaded packages hold."""
    target = target.lstrip(".")
    if target.split(".")[0] in collection.members:
        found = _lookup(collection, target)
        return None if found is None else found.path
    while scope is not None:
        found = _lookup(collection, f"{scope.path}.{target}")
        if found is not None:
            return found.path
        scope = scope.parent
    return None


def title_and_target(m: re.Match[str]) -> tuple[str, str]:
    """What a :data:`ROLE` match shows and what it names, by Sphinx's display rules."""
    target = m["target"].strip()
    if titled := TITLED.match(target):  # shown as written
        return " ".join(titled["title"].split()), titled["target"]
    title = target.split(".")[-1] if m["tilde"] else target
    return title + ("()" if m["role"] in CALLS else ""), target


def rewrite(text: str, collection: Any, scope: Any) -> str:
    """``text`` with each Sphinx role replaced by an optional autoref to the object it names
    (:func:`resolve`), or by plain code where it names nothing in the loaded packages.  A dotted
    name in a package of this project that is not loaded yet stays an autoref as written."""

    def one(m: re.Match[str]) -> str:
        title, target = title_and_target(m)
        path = resolve(collection, scope, target)
        package = target.split(".")[0]
        if path is None and package in PROJECT and package not in collection.members:
            path = target
        if path is None:
            return f"`{title}`"
        return f'<code><autoref identifier="{html.escape(path)}" optional>{html.escape(title)}</autoref></code>'

    return ROLE.sub(one, text)


def objects(obj: Any) -> Any:
    """``obj`` and every object declared below it (aliases, which are rendered at their target, left out)."""
    yield obj
    for member in obj.members.values():
        if not member.is_alias:
            yield from objects(member)


class SphinxRoles(griffe.Extension):
    """Rewrite the Sphinx roles of every docstring of a package once it is loaded (:func:`rewrite`)."""

    def on_package(self, *, pkg: griffe.Module, loader: griffe.GriffeLoader, **kwargs: Any) -> None:
        for obj in objects(pkg):
            if obj.docstring is not None:
                obj.docstring.value = rewrite(obj.docstring.value, loader.modules_collection, obj)
