"""The training core that both engines share.

:mod:`agents.training.grammar` reads ``--set`` and ``--seeds``; :mod:`agents.training.algos`
is the one table of algorithms with their facts; :mod:`agents.training.evaluations` keeps
a run's periodic evaluations, picks ``best_model`` on the validation suite and decides the
stop at spec.  An engine (SB3 in :mod:`agents.training.sb3`, JAX in :mod:`agents.training.jax_engine`)
supplies only what differs: building the learner, learning, and saving or exporting.
"""

from .algos import ALGORITHMS, ALGOS, Algorithm
from .evaluations import EvaluationLog, StopRule
from .grammar import apply_overrides, parse_seeds, parse_value

__all__ = [
    "ALGORITHMS",
    "ALGOS",
    "Algorithm",
    "EvaluationLog",
    "StopRule",
    "apply_overrides",
    "parse_seeds",
    "parse_value",
]
