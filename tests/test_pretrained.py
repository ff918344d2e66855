from pathlib import Path

import pytest

from agents.policies.agent import load_agent
from halfquad_gym.benchmark import run_protocol

PRETRAINED = Path(__file__).resolve().parents[1] / "agents" / "pretrained" / "best_model.zip"


def test_pretrained_agent_is_small():
    assert PRETRAINED.stat().st_size <= 5 * 2**20


def test_pretrained_agent_passes_every_spec_on_lab():
    agent = load_agent(PRETRAINED)
    card = run_protocol(agent, profile="lab", dt=agent.dt, name="pretrained")
    failing = [
        (r["test"], r["peak_time_s"], r["overshoot_pct"], r["steady_state_error_deg"], r["saturated_time_s"])
        for r in card.records
        if not r["passed"]
    ]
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
    failing = [
        (t, agent[t]["peak_time_s"], agent[t]["overshoot_pct"])
        for t, ok in lqi.items()
        if ok and not agent[t]["passed"]
    ]
    assert failing == []


def test_missing_agent_is_reported():
    with pytest.raises(FileNotFoundError, match="no trained agent"):
        load_agent(PRETRAINED.parent / "nope.zip")


def test_policy_pretrained_names_the_shipped_agent(capsys):
    """``--policy pretrained`` is the zip inside the installed package: nobody has to find it in site-packages."""
    from agents.cli import main
    from agents.policies.loading import PRETRAINED as SHIPPED
    from agents.policies.loading import load_policy

    assert SHIPPED.resolve() == PRETRAINED.resolve()
    agent, dt = load_policy("pretrained")
    assert dt == 0.02 and agent.config.algo == "sac"
    assert main(["eval", "--policy", "pretrained", "--profile", "lab"]) == 0
    assert "7/7 tests pass every spec" in capsys.readouterr().out


def test_the_shipped_agent_carries_no_optimizer_state_and_an_export_predicts_the_same(tmp_path):
    """The shipped zip is what predict needs (agents.policies.agent.export_for_inference): the optimizers keep
    their settings but no moment estimates; exporting a trained run's zip changes no prediction."""
    import json
    import shutil
    import zipfile

    import numpy as np
    import torch

    from agents.policies.agent import export_for_inference, load_agent
    from agents.policies.loading import PRETRAINED

    with zipfile.ZipFile(PRETRAINED) as z:
        for name in ("actor.optimizer.pth", "critic.optimizer.pth", "ent_coef_optimizer.pth"):
            with z.open(name) as f:
                assert torch.load(f, weights_only=False)["state"] == {}
    assert PRETRAINED.stat().st_size < 2_000_000
    # a run with optimizer state: the shipped agent after one Adam step on each of its optimizers
    run = tmp_path / "run"
    run.mkdir()
    shutil.copy(PRETRAINED.parent / "config.yaml", run / "config.yaml")
    model = load_agent(PRETRAINED).model
    steps = [
        (model.actor.optimizer, list(model.actor.parameters())),
        (model.critic.optimizer, list(model.critic.parameters())),
        (model.ent_coef_optimizer, [model.log_ent_coef]),
    ]
    for opt, params in steps:
        opt.zero_grad()
        sum((p**2).sum() for p in params).backward()
        opt.step()
        assert opt.state  # Adam's moment estimates, one pair per weight
    model.save(run / "model.zip")
    full = zipfile.ZipFile(run / "model.zip").getinfo("critic.optimizer.pth").file_size
    out = export_for_inference(run / "model.zip", run / "slim.zip")
    slim = zipfile.ZipFile(out).getinfo("critic.optimizer.pth").file_size
    moments = 2 * 4 * sum(p.numel() for p in model.critic.parameters())  # two float32 estimates per weight
    assert full - slim >= moments and slim < 4096
    with zipfile.ZipFile(out) as z, z.open("ent_coef_optimizer.pth") as f:
        assert torch.load(f, weights_only=False)["state"] == {}
    # it names no folder of the machine that trained it
    for path in (out, PRETRAINED):
        assert json.loads(zipfile.ZipFile(path).read("data"))["tensorboard_log"] is None
    obs = np.random.default_rng(0).uniform(-1, 1, size=(64, 5)).astype(np.float32)
    a, _ = load_agent(run / "model.zip").predict(obs)
    b, _ = load_agent(out).predict(obs)
    np.testing.assert_array_equal(a, b)


PRETRAINED_AERO2 = PRETRAINED.parents[1] / "pretrained_aero2" / "best_model.zip"


def test_the_aero2_agent_passes_every_spec_on_the_aero2_keeping_its_history():
    from agents.policies.loading import load_policy

    agent, dt = load_policy("pretrained-aero2")
    assert PRETRAINED_AERO2.stat().st_size <= 5 * 2**20 and agent.config.action_history == 8
    card = run_protocol(agent, profile="aero2", dt=dt, name="pretrained-aero2")
    assert [r["test"] for r in card.records if not r["passed"]] == [] and card.summary()["tests"] == 7
    import numpy as np

    _, state = agent.predict(np.zeros((3, 5), np.float32), None, np.ones(3, bool))
    assert state.shape == (3, 8)  # its last commands, kept as SB3's state


@pytest.fixture(scope="module")
def aero2_spread_card():
    from agents.policies.loading import load_policy

    agent, dt = load_policy("pretrained-aero2")
    return run_protocol(agent, profile="aero2-randomized", dt=dt), dt


def test_the_aero2_agent_passes_95_percent_of_the_aero2_spread(aero2_spread_card):
    """Issue 28's bar on ``aero2-randomized``: at least 95 % of the 140 tests, each on every spec."""
    card, _ = aero2_spread_card
    s = card.summary()
    assert s["tests"] == 140 and s["passed"] >= 0.95 * s["tests"], [r["test"] for r in card.records if not r["passed"]]


def test_the_aero2_agent_never_bangs_between_the_limits(aero2_spread_card):
    """On ``aero2-randomized`` no test reverses between 90 % of the limits more than once in 3 s (the banging
    stop's count; the lab agent reverses up to 10 times there)."""
    import numpy as np

    card, dt = aero2_spread_card
    v = card.series["voltage"]
    for row in v:
        strong = np.flatnonzero(np.abs(row) >= 0.9 * 24.0)
        flips = strong[1:][np.diff(np.sign(row[strong])) != 0] * dt
        assert all(np.count_nonzero((flips > t - 3.0) & (flips <= t)) <= 1 for t in flips)
