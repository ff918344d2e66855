"""The lab's closed-loop specifications: the one home of the numbers every side reads.

The environment (its saturation term), the limits, the controllers (MPC's saturation
budget) and the scorer (:mod:`~halfquad_gym.metrics`) all take the specs from here, so
none of them depends on another to know them.  From the lab guide, section 3.2:
e_ss <= 2 deg, t_p <= 2 s, PO <= 7.5 %, and the 24 V limit reached only for a short
instant.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Specs", "LAB_SPECS", "SATURATION_FRACTION"]

#: a voltage counts as "at the limit" from this fraction of it on (99 %), so that a
#: policy hugging the limit (23.9 V of 24 V) is not scored as unsaturated
SATURATION_FRACTION = 0.99


@dataclass(frozen=True)
class Specs:
    """Bounds of the lab's closed-loop specifications (guide, section 3.2)."""

    steady_state_error_deg: float = 2.0
    peak_time_s: float = 2.0
    overshoot_pct: float = 7.5
    voltage_limit: float = 24.0
    #: the guide accepts saturation "only for a short instant"
    saturated_time_s: float = 0.5


#: the lab's specs
LAB_SPECS = Specs()
