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


def test_pretrained_agent_beats_lqi_iae_on_lab():
    from baselines import make_baseline

    agent = load_agent(PRETRAINED)
    ours = run_protocol(agent, profile="lab", dt=agent.dt, record=False).summary()["mean_iae"]
    lqi = run_protocol(make_baseline("lqi"), profile="lab", dt=agent.dt, record=False).summary()["mean_iae"]
    assert ours < lqi


def test_pretrained_agent_passes_95_percent_of_randomized():
    agent = load_agent(PRETRAINED)
    s = run_protocol(agent, profile="randomized", dt=agent.dt, record=False).summary()
    assert s["tests"] == 140 and s["passed"] >= 133


def test_pretrained_agent_passes_every_step_lqi_passes_from_any_yaw():
    """Steps the protocol does not hold (5, 20 and 75 deg) from yaws far from zero: every one
    that LQI meets the specs on (the feasible ones) the shipped agent meets too."""
    from baselines import make_baseline

    kw = dict(profile="lab", dt=0.02, record=False, steps_deg=(5, 20, 75), start_yaws_deg=(0, 90, -180))
    lqi = {r["test"]: r["passed"] for r in run_protocol(make_baseline("lqi"), **kw).records}
    agent = {r["test"]: r for r in run_protocol(load_agent(PRETRAINED), **kw).records}
    assert len(lqi) == 19 and sum(lqi.values()) >= 18  # nearly all are feasible
    failing = [(t, agent[t]["peak_time_s"], agent[t]["overshoot_pct"]) for t, ok in lqi.items()
               if ok and not agent[t]["passed"]]  # fmt: skip
    assert failing == []


def test_missing_agent_is_reported():
    with pytest.raises(FileNotFoundError, match="no trained agent"):
        load_agent(PRETRAINED.parent / "nope.zip")


def test_policy_pretrained_names_the_shipped_agent(capsys):
    """``--policy pretrained`` is the zip inside the installed package: nobody has to find it in site-packages."""
    from agents.cli import main
    from agents.policies import PRETRAINED as SHIPPED
    from agents.policies import load_policy

    assert SHIPPED.resolve() == PRETRAINED.resolve()
    agent, dt = load_policy("pretrained")
    assert dt == 0.02 and agent.config.algo == "td3"
    assert main(["eval", "--policy", "pretrained", "--profile", "lab"]) == 0
    assert "7/7 tests pass every spec" in capsys.readouterr().out
