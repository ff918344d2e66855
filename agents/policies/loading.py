"""Policies by name or path: the classical baselines, the shipped agents and trained agents (an SB3 ``.zip``, a
JAX engine's ``.npz``, or a run directory, whose ``best_model`` is taken)."""

from __future__ import annotations

import sys
from pathlib import Path

from baselines import BASELINES, make_baseline
from halfquad_gym.benchmark import Policy
from halfquad_gym.params import AeroParams

__all__ = ["load_policy", "policy_names", "agent_path", "PRETRAINED", "PRETRAINED_AERO2", "SHIPPED", "POLICY_HELP"]


#: the shipped agent (SAC on ``lab``, see ``agents/pretrained/README.md``), installed with the package
PRETRAINED = Path(__file__).parents[1] / "pretrained" / "best_model.zip"
#: the shipped Aero 2 agent (PPO with an action history on ``aero2-randomized``, ``agents/pretrained_aero2/README.md``)
PRETRAINED_AERO2 = Path(__file__).parents[1] / "pretrained_aero2" / "best_model.zip"
#: the shipped agents by policy name
SHIPPED = {"pretrained": PRETRAINED, "pretrained-aero2": PRETRAINED_AERO2}
#: what ``--policy``'s help says of each shipped agent
_SHIPPED_HELP = {"pretrained": "the shipped agent, trained on lab", "pretrained-aero2": "the shipped Aero 2 agent"}


def policy_names() -> list[str]:
    """The names ``--policy`` accepts: the baselines and the shipped agents (a path to a trained agent's .zip works
    too)."""
    return [*sorted(BASELINES), *SHIPPED]


def agent_path(spec: str | Path) -> Path:
    """A trained agent's file: a shipped agent by name (:data:`SHIPPED`), or the path as given."""
    return SHIPPED.get(str(spec), Path(spec))


#: the ``--policy`` help of every command: the names :func:`load_policy` takes, from :data:`baselines.BASELINES`
#: and :data:`SHIPPED`
POLICY_HELP = (
    ", ".join(
        [
            *(f"{name} ({entry.help})" for name, entry in BASELINES.items()),
            *(f"{name} ({_SHIPPED_HELP[name]})" for name in SHIPPED),
        ]
    )
    + ", or a trained agent's .zip (or a JAX run's .npz)"
)


#: the baselines' default control period, s
DEFAULT_DT = 0.02


def load_policy(spec: str, dt: float | None = None, params: AeroParams | None = None) -> tuple[Policy, float]:
    """A policy with ``predict`` from a baseline name or a trained agent (``.zip``, ``.npz`` or run directory).

    Parameters
    ----------
    spec : str
        ``pd``, ``lqr``, ``lqi``, ``kalman-lqi``, ``mpc``, ``pretrained`` (the shipped agent,
        :data:`PRETRAINED`), ``pretrained-aero2`` (the shipped Aero 2 agent,
        :data:`PRETRAINED_AERO2`), or a path to a trained agent: ``model`` or ``best_model``
        (``.zip`` from SB3, ``.npz`` from the JAX engine) inside a run directory, or the
        run directory itself (its ``best_model``).
    dt : float, optional
        Control period for the baselines' integrators and observers, s (0.02 by
        default).  A trained agent runs at the period it was trained at; another
        ``dt`` for it raises ``ValueError``.
    params : AeroParams, optional
        Nominal plant the baselines are designed on.

    Returns
    -------
    tuple
        ``(policy, dt)``: a trained agent brings the control period it was trained at.
    """
    if spec in BASELINES:
        step = DEFAULT_DT if dt is None else dt
        return make_baseline(spec, step, params), step
    path = agent_path(spec)
    if path.suffix in (".zip", ".npz") or path.is_dir():
        from agents.policies.agent import load_agent

        agent = load_agent(path, dt=dt)
        if agent.source != "config.yaml":  # said once, on stderr, so that the scorecard on stdout stays clean
            said = {
                "rl-zoo3": f"rl-zoo3's args.yml beside it (env_kwargs; dt {agent.dt:g} s)",
                "defaults": f"no settings beside it: the task's defaults, dt {agent.dt:g} s (--dt to change)",
            }
            print(f"{spec}: a {agent.config.algo} agent; its environment from {said[agent.source]}", file=sys.stderr)
        if dt is not None and abs(dt - agent.dt) > 1e-12:
            raise ValueError(
                f"{spec} runs at the control period it was trained at ({agent.dt:g} s); --dt {dt:g} is for the "
                "baselines (leave it out for an agent)"
            )
        return agent, agent.dt
    raise ValueError(
        f"unknown policy {spec!r}; valid names: {policy_names()}, or a path to a trained agent's .zip "
        "or .npz, or its run directory"
    )
