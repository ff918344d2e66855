import dataclasses
import math
import re
from dataclasses import replace

import pytest

from halfquad_gym import AeroParams
from halfquad_gym.params import PROFILES, get_profile, inertia_from_geometry, sample_params, validate_dt


def test_inertia_from_geometry_matches_quanser():
    assert inertia_from_geometry() == pytest.approx(0.0219921, abs=5e-8)
    assert AeroParams().Jy == pytest.approx(0.0219921, abs=5e-8)


def test_defaults_and_derived():
    p = AeroParams()
    assert (p.Dy, p.Kyp, p.voltage_limit) == (0.0220, -0.0027, 24.0)
    assert p.K == pytest.approx(-2 * p.Kyp / p.Dy)
    assert p.tau == pytest.approx(p.Jy / p.Dy)
    assert p.tau == pytest.approx(1.0, abs=0.001)


@pytest.mark.parametrize(
    "field,value,needle",
    [
        ("Jy", 0.0, "Jy"),
        ("Jy", -1.0, "Jy"),
        ("Dy", -0.1, "Dy"),
        ("Kyp", 0.0, "Kyp"),
        ("voltage_limit", 0.0, "voltage_limit"),
        ("coulomb_friction", -1e-3, "coulomb_friction"),
        ("thrust_lag", -0.1, "thrust_lag"),
        ("thrust_lag", 1e-9, "thrust_lag"),
        ("Jy", math.nan, "Jy"),
        ("Dy", "fast", "Dy"),
    ],
)
def test_invalid_values_name_the_field(field, value, needle):
    with pytest.raises(ValueError, match=needle):
        replace(AeroParams(), **{field: value})


def test_static_below_coulomb_rejected():
    with pytest.raises(ValueError, match="static_friction"):
        AeroParams(coulomb_friction=0.02, static_friction=0.01)


def test_range_in_message():
    with pytest.raises(ValueError, match=r"allowed \(0.0, 100.0\]"):
        AeroParams(Jy=-1)


def test_profiles():
    assert set(PROFILES) == {"ideal", "lab", "aero2", "randomized", "aero2-randomized"}
    ideal = get_profile("ideal").nominal
    assert ideal.coulomb_friction == ideal.static_friction == ideal.thrust_lag == 0.0
    assert ideal.encoder_counts == 0 and ideal.gyro_noise_std == 0.0
    lab = get_profile("lab").nominal
    assert lab.encoder_counts == 4096
    assert lab.encoder_resolution == pytest.approx(math.radians(0.087890625))
    assert lab.coulomb_friction > 0 and lab.gyro_noise_std > 0 and lab.gyro_bias_std > 0
    with pytest.raises(ValueError, match="unknown profile 'real'.*ideal"):
        get_profile("real")


def test_dt_validation():
    assert validate_dt(0.02) == 0.02
    for bad in (0.0, -0.01, 0.5, "x", None):
        with pytest.raises(ValueError, match="dt"):
            validate_dt(bad)


def test_round_trip_and_unknown_keys():
    lab = get_profile("lab").nominal
    assert AeroParams.from_dict(lab.to_dict()) == lab
    with pytest.raises(ValueError, match="unknown AeroParams field.*'mass'"):
        AeroParams.from_dict({"mass": 1.0})


def test_sample_params_is_seeded_and_bounded():
    import numpy as np

    lab = get_profile("lab").nominal
    a = sample_params(lab, np.random.default_rng(3))
    b = sample_params(lab, np.random.default_rng(3))
    c = sample_params(lab, np.random.default_rng(4))
    assert a == b and a != c
    assert 0.9 * lab.Jy <= a.Jy <= 1.1 * lab.Jy
    assert a.static_friction >= a.coulomb_friction


def test_sample_params_batch_has_the_law_of_sample_params():
    import numpy as np
    from scipy import stats

    from halfquad_gym.params import RANDOMIZATION, ZERO_NOMINAL_RANGES, sample_params_batch

    lab = get_profile("lab").nominal
    n = 2000
    batch = sample_params_batch(lab, np.random.default_rng(0), n)
    rng = np.random.default_rng(1)
    singles = [sample_params(lab, rng) for _ in range(n)]
    assert sample_params_batch(lab, np.random.default_rng(0), 3) == batch[:3]  # seeded
    for p in batch:
        assert p.static_friction >= p.coulomb_friction
        assert p.encoder_counts == lab.encoder_counts  # not randomised
    for name, (lo, hi) in RANDOMIZATION.items():
        x = np.array([getattr(p, name) for p in batch])
        nominal = getattr(lab, name)
        if nominal == 0.0 and name in ZERO_NOMINAL_RANGES:  # absolute range, where a factor would keep 0
            a, b = ZERO_NOMINAL_RANGES[name]
            assert np.all((x >= a) & (x <= b)) and x.std() > 0.2 * (b - a), name
            pval = stats.ks_2samp(x, [getattr(p, name) for p in singles]).pvalue
            assert pval > 1e-3, f"{name}: KS p = {pval}"
            if name != "thrust_lag":  # (lags below MIN_LAG become 0)
                assert stats.kstest(x, stats.uniform(a, b - a).cdf).pvalue > 1e-3, name
            continue
        if nominal == 0.0:
            assert np.all(x == 0.0)
            continue
        if name != "static_friction":  # raised to the Coulomb value where it falls below
            a, b = sorted((lo * nominal, hi * nominal))  # Kyp is negative
            assert np.all((x >= a) & (x <= b)), name
        pval = stats.ks_2samp(x, [getattr(p, name) for p in singles]).pvalue
        assert pval > 1e-3, f"{name}: KS p = {pval}"


def test_profile_objects():
    import numpy as np

    from halfquad_gym.params import Profile

    lab, rnd = get_profile("lab"), get_profile("randomized")
    assert not lab.randomized and rnd.randomized and rnd.nominal == lab.nominal
    assert get_profile(lab) is lab
    rng = np.random.default_rng(0)
    assert lab.sample(rng) is lab.nominal and lab.sample_batch(rng, 3) == [lab.nominal] * 3
    assert rnd.sample(np.random.default_rng(1)) == sample_params(lab.nominal, np.random.default_rng(1))
    other = rnd.with_nominal(get_profile("ideal").nominal)
    assert other.randomized and other.nominal == get_profile("ideal").nominal
    with pytest.raises(ValueError, match="unknown field 'mass'"):
        Profile("x", lab.nominal, {"mass": (0.9, 1.1)})
    with pytest.raises(ValueError, match="0 < lo <= hi"):
        Profile("x", lab.nominal, {"Jy": (1.1, 0.9)})
    with pytest.raises(ValueError, match="must be an AeroParams"):
        Profile("x", "lab")  # type: ignore[arg-type]
    # a randomisation without the friction fields still keeps static >= Coulomb
    only_jy = Profile("x", lab.nominal, {"Jy": (0.5, 2.0)})
    p = only_jy.sample(np.random.default_rng(2))
    assert p.static_friction == lab.nominal.static_friction and p.Jy != lab.nominal.Jy
    assert only_jy.sample_batch(np.random.default_rng(2), 4)[0].coulomb_friction == lab.nominal.coulomb_friction


# -- profile files ---------------------------------------------------------------------
def test_profile_file_round_trip(tmp_path):
    import json
    import math

    import gymnasium as gym

    from halfquad_gym.params import AeroParams

    p = dataclasses.replace(get_profile("lab").nominal, Dy=0.0251, thrust_lag=0.03, gyro_range=math.inf)
    path = tmp_path / "my_aero.json"
    p.save(path, sources={"Dy": "identified: free-decay"})
    assert AeroParams.load(path) == p
    data = json.loads(path.read_text())
    assert data["fields"]["Dy"] == {"value": 0.0251, "unit": "N m s/rad", "source": "identified: free-decay"}
    assert data["fields"]["Jy"]["unit"] == "kg m^2" and data["fields"]["gyro_range"]["value"] == "inf"
    prof = get_profile(str(path))
    assert prof.name == "my_aero.json" and prof.nominal == p and not prof.randomized
    env = gym.make("HalfQuadYaw-v1", profile=str(path))
    assert env.unwrapped.plant_params == p
    env.close()


@pytest.mark.parametrize(
    "edit, needle",
    [
        (lambda d: d["fields"]["Dy"].update(unit="N m s/deg"), "field 'Dy' is in 'N m s/deg'; this version expects"),
        (lambda d: d["fields"].update(mass={"value": 1.0}), "unknown AeroParams field 'mass'"),
        (lambda d: d["fields"]["Dy"].update(value=-1.0), "AeroParams.Dy=-1.0 is out of range"),
        (lambda d: d.update(format="other"), "not a profile file"),
    ],
)
def test_bad_profile_files_fail_naming_the_problem(tmp_path, edit, needle):
    import json

    from halfquad_gym.params import AeroParams

    path = tmp_path / "p.json"
    get_profile("lab").nominal.save(path)
    data = json.loads(path.read_text())
    edit(data)
    path.write_text(json.dumps(data))
    with pytest.raises(ValueError, match=re.escape(needle)):
        AeroParams.load(path)
    with pytest.raises(ValueError, match="sources: unknown AeroParams field"):
        AeroParams().save(tmp_path / "q.json", sources={"mass": "x"})
    with pytest.raises(FileNotFoundError, match="no such profile file"):
        get_profile(str(tmp_path / "missing.json"))


def test_cli_profile_file_everywhere(tmp_path, capsys):
    from agents.cli import main

    path = tmp_path / "aero.json"
    dataclasses.replace(get_profile("lab").nominal, Dy=0.03).save(path)
    assert main(["design", "lqi", "--profile", str(path)]) == 0
    assert main(["eval", "--policy", "lqi", "--profile", str(path)]) == 0
    out = capsys.readouterr().out
    assert "nominal model of 'aero.json'" in out and "### lqi on `aero.json`" in out
    with pytest.raises(SystemExit):
        main(["eval", "--policy", "lqi", "--profile", str(tmp_path / "nope.json")])
    assert "no such profile file" in capsys.readouterr().err


def test_randomized_plants_have_a_rotor_lag_and_every_range_a_source():
    """Issue: the randomisation of thrust_lag was a no-op on lab (a factor times 0)."""
    import numpy as np
    from scipy import stats

    from halfquad_gym.params import MIN_LAG, RANDOMIZATION, RANDOMIZATION_SOURCES, ZERO_NOMINAL_RANGES

    rnd = get_profile("randomized")
    lags = np.array([rnd.sample(np.random.default_rng(i)).thrust_lag for i in range(1000)])
    assert 0.0 <= lags.min() and lags.max() <= 0.05 and np.mean(lags > 0.025) == pytest.approx(0.5, abs=0.06)
    assert stats.kstest(lags[lags >= MIN_LAG], stats.uniform(0.0, 0.05).cdf).pvalue > 1e-3
    assert ZERO_NOMINAL_RANGES["thrust_lag"] == (0.0, 0.05)
    assert set(RANDOMIZATION_SOURCES) == set(RANDOMIZATION) and all(RANDOMIZATION_SOURCES.values())
    # a nonzero nominal keeps the factor range
    lagged = rnd.with_nominal(replace(rnd.nominal, thrust_lag=0.1)).sample(np.random.default_rng(0))
    assert 0.07 <= lagged.thrust_lag <= 0.13


def test_aero2_profile_is_quanser_published_aero2_with_every_source():
    """Quanser's Aero 2 figures (aero2_parameters.m, aero2_parameters_id.m) and the public
    friction and rotor-lag figures; every field says where it comes from."""
    from halfquad_gym.params import AERO2_SOURCES

    prof = get_profile("aero2")
    p = prof.nominal
    assert (p.Jy, p.Dy, p.Kyp) == (0.02381, 0.00192, -0.00319)
    assert (p.coulomb_friction, p.static_friction, p.thrust_lag) == (0.0045, 0.0088, 0.16)
    assert p.Dy / get_profile("lab").nominal.Dy == pytest.approx(0.087, abs=0.001)  # a tenth of the guide's damping
    desc = prof.describe()
    assert set(AERO2_SOURCES) == set(desc)  # every field
    assert desc["Dy"]["source"].startswith("Quanser Aero 2, identified: 5_research/aero2")
    assert "aero2_parameters.m" in desc["Jy"]["source"]
    assert p.tau == pytest.approx(0.02381 / 0.00192)  # 12.4 s, against the guide's 1.00 s


# -- profile files with the identification's intervals -----------------------------------
def test_a_profile_file_with_intervals_draws_each_field_within_its_interval(tmp_path):
    import json

    import gymnasium as gym
    import numpy as np

    from halfquad_gym.params import MIN_LAG, ROLLOFF_OPEN_FACTOR

    lab = get_profile("lab").nominal
    p = replace(lab, Dy=0.025, thrust_rolloff=30.0)
    fs = lab.static_friction
    iv = {
        "Dy": (0.022, 0.03),
        "Kyp": (1.05 * lab.Kyp, 0.95 * lab.Kyp),
        "thrust_lag": (0.0, 0.04),
        "thrust_rolloff": (20.0, math.inf),
        "static_friction": (fs, fs),
    }
    path = tmp_path / "my_aero.json"
    p.save(path, sources={"Dy": "identified"}, intervals=iv, interval_note="95 % bootstrap")
    data = json.loads(path.read_text())
    assert data["fields"]["Dy"]["interval"] == [0.022, 0.03] and data["intervals"] == "95 % bootstrap"
    assert data["fields"]["thrust_rolloff"]["interval"] == [20.0, "inf"] and "interval" not in data["fields"]["Jy"]
    assert AeroParams.load(path) == p  # the nominal plant
    prof = get_profile(str(path))
    assert prof.randomized and prof.nominal == p
    assert "static_friction" not in prof.randomization  # an empty interval: not drawn
    draws = prof.sample_batch(np.random.default_rng(0), 2000)
    for name, lo, hi in (
        ("Dy", 0.022, 0.03),
        ("Kyp", 1.05 * lab.Kyp, 0.95 * lab.Kyp),
        ("thrust_lag", 0.0, 0.04),
        ("thrust_rolloff", 20.0, ROLLOFF_OPEN_FACTOR * 30.0),
    ):
        x = np.array([getattr(d, name) for d in draws])
        assert lo - 1e-15 <= x.min() and x.max() <= hi + 1e-15, name
        assert x.min() < lo + 0.02 * (hi - lo) and x.max() > hi - 0.02 * (hi - lo), name  # the whole interval
    lags = np.array([d.thrust_lag for d in draws])
    assert np.all((lags == 0.0) | (lags >= MIN_LAG))
    assert {d.static_friction for d in draws} == {fs} and {d.Jy for d in draws} == {lab.Jy}
    assert prof.ranges()["Dy"] == pytest.approx((0.022, 0.03)) and prof.ranges()["thrust_lag"] == (0.0, 0.04)
    env = gym.make("HalfQuadYaw-v1", profile=str(path))
    seen = {env.reset(seed=s)[0].size and env.unwrapped.plant_params.Dy for s in range(5)}
    assert len(seen) == 5 and all(0.022 <= d <= 0.03 for d in seen)
    env.close()
    p.save(tmp_path / "fixed.json")  # no intervals: a fixed plant
    assert not get_profile(str(tmp_path / "fixed.json")).randomized


@pytest.mark.parametrize(
    "interval, needle",
    [
        ([0.03, 0.04], "the interval of 'Dy' must satisfy lo <= value <= hi, got [0.03, 0.04] for the value 0.022"),
        ([0.01], "the interval of 'Dy' must be [lo, hi] (two numbers), got [0.01]"),
        (["a", 0.03], "the interval of 'Dy' must be [lo, hi] (two numbers)"),
        ([0.03, 0.01], "must satisfy lo <= value <= hi"),
    ],
)
def test_bad_intervals_are_refused_naming_the_field_and_the_file(tmp_path, interval, needle):
    import json

    p = get_profile("lab").nominal
    path = tmp_path / "p.json"
    p.save(path, intervals={"Dy": (0.02, 0.025)})
    data = json.loads(path.read_text())
    data["fields"]["Dy"]["interval"] = interval
    path.write_text(json.dumps(data))
    with pytest.raises(ValueError, match=re.escape(needle)) as err:
        get_profile(str(path))
    assert str(path) in str(err.value)
    with pytest.raises(ValueError, match=re.escape(needle)):
        p.save(tmp_path / "q.json", intervals={"Dy": tuple(interval)})
    assert not (tmp_path / "q.json").exists()
    with pytest.raises(ValueError, match="intervals: unknown AeroParams field"):
        p.save(tmp_path / "q.json", intervals={"mass": (1.0, 2.0)})


def test_velocity_window_is_zero_or_at_least_a_millisecond():
    lab = get_profile("lab").nominal
    assert lab.velocity_window == 0.0  # the named profiles read a gyro
    assert dataclasses.replace(lab, velocity_window=0.02).velocity_window == 0.02
    with pytest.raises(ValueError, match=r"velocity_window=0.0005 s is too small; allowed 0 \(the gyro\) or"):
        dataclasses.replace(lab, velocity_window=0.0005)
    with pytest.raises(ValueError, match=r"velocity_window=2.0 is out of range; allowed \[0.0, 1.0\] s"):
        dataclasses.replace(lab, velocity_window=2.0)
