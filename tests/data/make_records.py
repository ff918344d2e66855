"""Regenerate ``scorecards.json``: every baseline and the shipped agent on ``ideal``, ``lab`` and ``randomized``.

    OMP_NUM_THREADS=1 python tests/data/make_records.py

The records pin the protocol: a change of the physics, the sensors, the random streams or
the scoring shows as a difference.  Regenerate them only when the protocol's version changes
(``halfquad_gym.benchmark.PROTOCOL_VERSION``), and say why in the changelog.
"""

import json
import math
from pathlib import Path

import torch

from agents.policies.loading import load_policy
from halfquad_gym.benchmark import PROTOCOL_VERSION, run_protocol
from halfquad_gym.fileio import atomic_write_text
from halfquad_gym.params import get_profile

FIELDS = (
    "test",
    "profile",
    "draw",
    "step_time_s",
    "setpoint_deg",
    "peak_time_s",
    "overshoot_pct",
    "steady_state_error_deg",
    "rise_time_s",
    "settling_time_s",
    "saturated_time_s",
    "final_value_deg",
    "peak_value_deg",
    "iae",
    "max_abs_voltage",
    "pass_e_ss",
    "pass_t_p",
    "pass_PO",
    "pass_voltage",
    "passed",
)


def _plain(v):
    return None if isinstance(v, float) and math.isnan(v) else v


def main() -> None:
    torch.set_num_threads(1)
    out: dict = {"protocol_version": PROTOCOL_VERSION}
    for profile in ("ideal", "lab", "randomized"):
        for name in ("pd", "lqr", "lqi", "kalman-lqi", "pretrained"):
            policy, dt = load_policy(name, params=get_profile(profile).nominal)
            card = run_protocol(policy, profile=profile, dt=dt, name=name, record=False)
            out[f"{profile}/{name}"] = [{k: _plain(r[k]) for k in FIELDS} for r in card.records]
    path = Path(__file__).with_name("scorecards.json")
    atomic_write_text(path, json.dumps(out, indent=1) + "\n")
    print(f"wrote {path.name}: protocol version {PROTOCOL_VERSION}, {len(out) - 1} scorecards")


if __name__ == "__main__":
    main()
