"""Invariance to a global yaw offset: the yaw axis has no end stop, so a step from 500 deg to
545 deg is the task of one from 0 to 45 deg, and every policy must answer it the same way."""

import math
from pathlib import Path

import numpy as np
import pytest

from baselines import BASELINES, make_baseline
from halfquad_gym.benchmark import run_episode
from halfquad_gym.env import HalfQuadYawEnv
from halfquad_gym.references import Step

DEG = math.pi / 180
PRETRAINED = Path(__file__).resolve().parents[1] / "agents" / "pretrained" / "best_model.zip"


def response(policy, start_deg, size_deg=45.0):
    env = HalfQuadYawEnv(profile="ideal", schedule="step", episode_seconds=6.0)
    ref = Step(final=(start_deg + size_deg) * DEG, initial=start_deg * DEG)
    card = run_episode(policy, env, options={"schedule": ref, "initial_yaw": start_deg * DEG})
    return card.series["yaw"][0] - start_deg * DEG, card.series["voltage"][0]


def policy_named(name):
    if name == "pretrained":
        from agents.policies.agent import load_agent

        return load_agent(PRETRAINED)
    return make_baseline(name)


@pytest.mark.parametrize("name", [*sorted(BASELINES), "pretrained"])
@pytest.mark.parametrize("offset", [90.0, -180.0, 500.0])
def test_policies_answer_a_shifted_step_the_same_way(name, offset):
    """The observation holds no absolute angle, so every policy, the shipped agent included,
    gives the same true-yaw response to the same step from any yaw."""
    y0, u0 = response(policy_named(name), 0.0)
    y1, u1 = response(policy_named(name), offset)
    assert np.max(np.abs(y1 - y0)) < 1e-6  # rad
    assert np.max(np.abs(u1 - u0)) < 1e-6 * 24
    assert y0[-1] > 40 * DEG  # it did step


def test_protocol_start_yaws_are_shifted_copies_on_ideal():
    """``run_protocol(start_yaws_deg=...)``: the same tests from another start, named ``step_+45@500``."""
    from halfquad_gym.benchmark import protocol_tests, run_protocol

    names = [t.name for t in protocol_tests((45.0,), (0.0, 500.0))]
    assert names == ["lab_square", "step_+45", "step_-45", "step_+45@500", "step_-45@500"]
    card = run_protocol(make_baseline("lqi"), profile="ideal", steps_deg=(45.0,), start_yaws_deg=(0.0, 500.0))
    by = {r["test"]: r for r in card.records}
    for k in ("peak_time_s", "overshoot_pct", "steady_state_error_deg", "iae"):
        assert by["step_+45@500"][k] == pytest.approx(by["step_+45"][k], abs=1e-6)
    with pytest.raises(ValueError, match="start yaws must be finite"):
        protocol_tests((45.0,), (float("nan"),))
