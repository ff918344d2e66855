"""The optional extras (``pip install "halfquad_gym[EXTRA]"``), and the error that names the one to install.

The core install is ``pyproject.toml``'s ``dependencies`` (gymnasium, numpy, scipy,
python-control, matplotlib, PyYAML); the rest is in its extras, and a command that needs
one and finds it missing says which.
"""

from __future__ import annotations

__all__ = ["EXTRA_OF_MODULE", "missing_extra", "missing_extra_text"]

#: the extra that brings each optional top-level module
EXTRA_OF_MODULE = {
    "stable_baselines3": "train",
    "torch": "train",
    "tensorboard": "train",
    "tqdm": "train",
    "rich": "train",
    "pygame": "render",
    "ray": "sweep",
    "osqp": "mpc",
    "mkdocs": "docs",
    "jax": "jax",
    "jaxlib": "jax",
    "rejax": "jax-train",
    "gymnax": "jax-train",
    "flax": "jax-train",
    "optax": "jax-train",
    "distrax": "jax-train",
    "rl_zoo3": "dev",
}


def missing_extra(exc: ImportError) -> str | None:
    """The extra whose module ``exc`` failed to import, or None for a module of no extra."""
    name = (exc.name or "").split(".")[0]
    return EXTRA_OF_MODULE.get(name)


def missing_extra_text(exc: ImportError, needed_by: str | None = None) -> str:
    """``exc``'s message with the extra to install, in one line; unchanged where it already says how.

    ``needed_by`` names what needed it (``"--engine jax"``): the JAX engine asks for
    ``jax-train``, not just ``jax``.
    """
    text = str(exc)
    if "pip install" in text:
        return text
    extra = missing_extra(exc)
    if extra is None:
        return text
    if needed_by == "--engine jax" and extra == "jax":
        extra = "jax-train"
    who = f"{needed_by} needs" if needed_by else "this needs"
    clone = f'pip install -e ".[{extra}]"'
    return f'{text}: {who} the {extra} extra: pip install "halfquad_gym[{extra}]" (in a clone: {clone})'
