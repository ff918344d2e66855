from pathlib import Path

import pytest

from agents.agent import load_agent
from halfquad_gym.benchmark import run_protocol

PRETRAINED = Path(__file__).resolve().parents[1] / "agents" / "pretrained" / "best_model.zip"


def test_pretrained_agent_is_small():
    assert PRETRAINED.stat().st_size <= 5 * 2**20


def test_pretrained_agent_passes_every_spec_on_lab():
    agent = load_agent(PRETRAINED)
    card = run_protocol(agent, profile="lab", dt=agent.dt, name="pretrained")
    failing = [(r["test"], r["peak_time_s"], r["overshoot_pct"], r["steady_state_error_deg"], r["saturated_time_s"])
               for r in card.records if not r["passed"]]  # fmt: skip
    assert failing == []
    assert card.summary()["tests"] == 7


def test_missing_agent_is_reported():
    with pytest.raises(FileNotFoundError, match="no trained agent"):
        load_agent(PRETRAINED.parent / "nope.zip")
