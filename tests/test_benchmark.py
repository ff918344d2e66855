import json
import math

import numpy as np
import pytest
from close import assert_records_agree

from baselines import make_baseline
from halfquad_gym.benchmark import protocol_tests, randomized_params, run_protocol
from halfquad_gym.env import HalfQuadYawEnv
from halfquad_gym.metrics import step_metrics
from halfquad_gym.params import get_profile

FIELDS = (
    "test",
    "profile",
    "peak_time_s",
    "overshoot_pct",
    "steady_state_error_deg",
    "rise_time_s",
    "settling_time_s",
    "saturated_time_s",
    "iae",
    "max_abs_voltage",
    "passed",
)


def test_protocol_tests():
    names = [t.name for t in protocol_tests()]
    assert names == ["lab_square", "step_+10", "step_-10", "step_+45", "step_-45", "step_+90", "step_-90"]
    with pytest.raises(ValueError, match="step sizes"):
        protocol_tests((0.0,))


def test_batched_protocol_equals_a_single_env_run():
    """The batched pass scores lab_square exactly like a single env driven by hand."""
    card = run_protocol(make_baseline("pd"), profile="ideal")
    env = HalfQuadYawEnv(profile="ideal", schedule="lab_square")
    pd = make_baseline("pd")
    obs, info = env.reset(seed=0)
    t, y, u = [0.0], [info["yaw"]], []
    for _ in range(env.n_steps):
        a, _ = pd.predict(obs)
        obs, _, _, _, info = env.step(a)
        t.append(info["time"])
        y.append(info["yaw"])
        u.append(info["voltage"])
    t, y, u = np.array(t), np.array(y), np.array(u + [u[-1]])
    m = t >= 10 - 1e-9
    ref = step_metrics(t[m] - 10.0, y[m], -math.pi / 4, math.pi / 4, u=u[m])
    rec = card.records[0]
    assert rec["test"] == "lab_square"
    for f in ("peak_time_s", "overshoot_pct", "steady_state_error_deg", "saturated_time_s", "iae"):
        assert rec[f] == pytest.approx(getattr(ref, f), abs=1e-9)


def test_scorecard_records_and_files(tmp_path):
    card = run_protocol(make_baseline("lqi"), profile="lab", name="lqi")
    for r in card.records:
        assert all(k in r for k in FIELDS)
    card.save_json(tmp_path / "c.json")
    data = json.loads((tmp_path / "c.json").read_text())
    assert data["summary"]["tests"] == 7 and data["policy"] == "lqi"
    card.save_csv(tmp_path / "c.csv")
    lines = (tmp_path / "c.csv").read_text().splitlines()
    assert len(lines) == 1 + 7 * 1001
    assert "| lab_square |" in card.to_markdown()


def test_guide_pd_on_ideal_and_lab():
    ideal = run_protocol(make_baseline("pd"), profile="ideal").records[0]
    assert ideal["peak_time_s"] == pytest.approx(1.4, abs=0.1) and ideal["overshoot_pct"] < 7.5
    lab = run_protocol(make_baseline("pd"), profile="lab").records[0]
    assert lab["steady_state_error_deg"] > 2.0 and not lab["passed"]  # the hardware's failure mode


@pytest.mark.parametrize("name", ["lqi", "kalman-lqi"])
def test_integral_baselines_pass_every_spec_on_lab(name):
    card = run_protocol(make_baseline(name), profile="lab", name=name)
    assert [r["test"] for r in card.records if not r["passed"]] == []


def test_randomized_uses_fixed_seeded_plants():
    rnd = get_profile("randomized")
    a, b = randomized_params(rnd), randomized_params(rnd)
    assert a == b and len(a) == 20 and len(set(a)) == 20
    card = run_protocol(make_baseline("pd"), profile="randomized", record=False)
    assert len(card.records) == 140 and {r["draw"] for r in card.records} == set(range(20))
    again = run_protocol(make_baseline("pd"), profile="randomized", record=False)
    assert [r["iae"] for r in card.records] == [r["iae"] for r in again.records]


def test_the_validation_suite_shares_no_case_with_the_protocol():
    """Validation picks checkpoints: none of its (start, setpoint) steps, and none of its plants, is the protocol's."""
    from halfquad_gym.benchmark import (
        protocol_tests,
        randomized_params,
        run_validation,
        validation_params,
        validation_tests,
    )

    def case(t):
        return (round(t.r0, 9), round(t.r1, 9), t.kind)

    val, proto = validation_tests(), protocol_tests()
    assert not {case(t) for t in val} & {case(t) for t in proto}
    assert [t.name for t in val if t.kind == "track"] == ["sine"] and len(val) == 13
    rand = get_profile("randomized")
    assert not set(validation_params(rand)[1:]) & set(randomized_params(rand))
    lab = validation_params("lab")
    assert lab[0] == get_profile("lab").nominal and len(set(lab)) == 4  # the nominal and 3 drawn around it
    card = run_validation(make_baseline("lqi"), "lab")
    assert card.summary()["tests"] == 52 and {r["draw"] for r in card.records} == {0, 1, 2, 3}
    sine = [r for r in card.records if r["test"] == "sine"]
    assert all(r["rms_error_deg"] > 0 and math.isnan(r["peak_time_s"]) for r in sine)
    again = run_validation(make_baseline("lqi"), "lab")
    assert again.summary() == card.summary()  # seeded: the same ranking every time
    assert "rms " in card.to_markdown()


def test_a_wider_validation_keeps_the_narrower_one_s_plants_and_shares_none_with_the_protocol():
    from halfquad_gym.benchmark import randomized_params, run_validation, validation_params
    from halfquad_gym.suites import MAX_VALIDATION_PLANTS

    rand = get_profile("aero2-randomized")
    wide = validation_params(rand, n=MAX_VALIDATION_PLANTS)
    assert wide[:4] == validation_params(rand) and len(set(wide)) == MAX_VALIDATION_PLANTS + 1
    assert not set(wide[1:]) & set(randomized_params(rand))
    assert validation_params(rand, n=0) == [rand.nominal]
    for bad in (-1, MAX_VALIDATION_PLANTS + 1, 2.0, True):
        with pytest.raises(ValueError, match=r"the validation's drawn plants must be an integer in \[0, 100\]"):
            validation_params(rand, n=bad)
    narrow = run_validation(make_baseline("lqi"), "aero2-randomized").records
    more = run_validation(make_baseline("lqi"), "aero2-randomized", n_plants=6).records
    assert len(more) == 7 * 13 and {r["draw"] for r in more} == set(range(7))
    # a record is a function of (policy, profile, test, plant, seed): the shared plants score the same, to the
    # ulp-level rounding that numpy's kernels give a batch of another length (tests/close.py)
    assert assert_records_agree([r for r in more if r["draw"] < 4], narrow) == 52


@pytest.mark.parametrize(
    "profile, policy", [("lab", "lqi"), ("randomized", "lqi"), ("aero2", "pd"), ("lab", "pretrained")]
)
def test_protocol_and_validation_in_one_pass_score_as_each_suite_alone(profile, policy):
    """Training's evaluation runs both suites' rows in one vector env, the policy acting on each suite's rows
    apart: every record equals the one the suite's own pass gives, to a few ulp, for a numpy policy and for
    the shipped SAC agent (torch in float32, whose rounding depends on its batch's size)."""
    from agents.policies.loading import load_policy
    from halfquad_gym.benchmark import run_protocol_and_validation, run_validation
    from halfquad_gym.suites import N_RANDOM_PLANTS

    agent = load_policy(policy)[0]
    protocol, validation = run_protocol_and_validation(agent, profile=profile, n_plants=2)
    alone = run_protocol(agent, profile=profile, record=False), run_validation(agent, profile=profile, n_plants=2)
    for together, own in zip((protocol, validation), alone, strict=True):
        assert len(together.records) == len(own.records) > 0
        assert_records_agree(together.records, own.records)
        assert together.summary()["passed"] == own.summary()["passed"]
    assert len(protocol.records) == 7 * (N_RANDOM_PLANTS if profile == "randomized" else 1)
    assert len(validation.records) == 13 * 3
