"""The subcommands of ``halfquad``, one module each, with its parser and its run.

Each module has ``add_parser(sub)``, which adds its subparser to ``halfquad``'s and sets
``func`` to the function that runs it; :data:`COMMANDS` lists them in the order
``halfquad --help`` shows them.  :mod:`agents.commands.args` holds the arguments that
several commands share (``--profile``, ``--seed``, the output checks, ``--hardware``).
"""

from __future__ import annotations

#: the subcommands, each a module of this package, in the order of ``halfquad --help``
COMMANDS = (
    "design",
    "evaluate",
    "train",
    "compare",
    "identify",
    "run",
    "check",
    "autotune",
    "report",
    "sweep",
    "animate",
    "bench",
)

__all__ = ["COMMANDS"]
