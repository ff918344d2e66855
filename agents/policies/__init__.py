"""Policies: loading them by name or path, and the pieces a trained agent runs with, free of SB3.

* :mod:`agents.policies.loading`: every policy by name (the baselines, the shipped agents)
  or path (an SB3 ``.zip``, a JAX engine's ``.npz``, a run directory);
* :mod:`agents.policies.agent`: a trained agent, its config and its export for inference;
* :mod:`agents.policies.mlp`: the numpy MLP of an exported model;
* :mod:`agents.policies.action_history`: the observation's action history (numpy or JAX).
"""

from agents.policies.loading import POLICY_HELP, PRETRAINED, PRETRAINED_AERO2, SHIPPED, agent_path, load_policy

__all__ = ["load_policy", "agent_path", "POLICY_HELP", "PRETRAINED", "PRETRAINED_AERO2", "SHIPPED"]
