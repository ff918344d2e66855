import numpy as np
import pytest

from halfquad_gym import excitation, recording
from halfquad_gym import identify as ident
from halfquad_gym.bootstrap import bootstrap
from halfquad_gym.params import get_profile


def traces(profile, kind, seed=0):
    p = get_profile(profile).nominal
    if kind == "free-decay":
        return [recording.simulate(excitation.free_decay_input(0.002), profile=profile, dt=0.002, seed=seed)]
    if kind == "step":
        return [
            recording.simulate(excitation.step_input(0.002, v), profile=profile, dt=0.002, seed=seed + i)
            for i, v in enumerate((20.0, 12.0, 6.0))
        ]
    u = excitation.friction_input(0.01)
    return [recording.simulate(s * u, params=p, profile=profile, dt=0.01, seed=seed + i) for i, s in enumerate((1, -1))]


@pytest.mark.parametrize("profile,tol", [("ideal", 0.02), ("lab", 0.05)])
def test_damping_and_thrust_gain(profile, tol):
    p = get_profile(profile).nominal
    fd = ident.identify_free_decay(traces(profile, "free-decay")[0], p.Jy)
    assert fd["Dy"] == pytest.approx(p.Dy, rel=tol)
    st = ident.identify_step(traces(profile, "step"), p.Jy, fd["Dy"])
    assert st["Kyp"] == pytest.approx(p.Kyp, rel=tol)


def test_guide_methods_recover_the_guide_numbers_on_the_ideal_plant():
    p = get_profile("ideal").nominal
    fd = ident.identify_free_decay(traces("ideal", "free-decay")[0], p.Jy)
    assert fd["tau_guide"] == pytest.approx(1.00, abs=0.01)  # guide: tau = 1.00 s (37 % is e^-1 rounded)
    st = ident.identify_step(traces("ideal", "step")[:1], p.Jy, p.Dy)
    assert st["Kyp_guide"] == pytest.approx(-0.0027, rel=0.02)


def test_friction_within_ten_percent_on_lab():
    p = get_profile("lab").nominal
    fr = ident.identify_friction(traces("lab", "friction"), p.Jy, p.Dy, p.Kyp)
    assert fr["static_friction"] == pytest.approx(p.static_friction, rel=0.10)
    assert fr["coulomb_friction"] == pytest.approx(p.coulomb_friction, rel=0.10)
    fd = ident.identify_free_decay(traces("lab", "free-decay")[0], p.Jy)
    assert fd["coulomb_friction"] == pytest.approx(p.coulomb_friction, rel=0.10)


def test_csv_round_trip(tmp_path):
    tr = traces("lab", "free-decay")[0]
    path = tmp_path / "decay.csv"
    ident.save_csv(tr, path)
    back = ident.load_csv(path)
    assert np.allclose(back.t, tr.t) and np.allclose(back.yaw, tr.yaw) and np.allclose(back.gyro, tr.gyro)
    assert ident.identify_free_decay(back, 0.0219921)["Dy"] == pytest.approx(
        ident.identify_free_decay(tr, 0.0219921)["Dy"], rel=1e-6
    )


def test_csv_round_trip_keeps_a_cards_encoder_velocity(tmp_path):
    tr = traces("lab", "free-decay")[0]
    tr = ident.Trace(tr.t, tr.voltage, tr.yaw, None, velocity=np.round(tr.gyro / 0.0767) * 0.0767)
    ident.save_csv(tr, tmp_path / "v.csv")
    back = ident.load_csv(tmp_path / "v.csv")
    assert back.gyro is None and back.reference is None
    np.testing.assert_array_equal(back.velocity, tr.velocity)  # 17 digits: exact
    np.testing.assert_array_equal(back.rate(), tr.rate())  # the fits' rate is the encoder's, not the card's


@pytest.mark.parametrize("window", [0.02, 0.004, 0.1])
def test_velocity_window_is_read_off_the_quantum_of_a_cards_readings(window):
    """Readings of whole counts per window give the window back, also when no reading was of one count."""
    q = get_profile("lab").nominal.encoder_resolution
    counts = np.random.default_rng(0).integers(-40, 40, 500)
    est = ident.velocity_window(
        [ident.Trace(np.arange(500.0), np.zeros(500), np.zeros(500), velocity=counts * q / window)], q
    )
    assert est["velocity_window"] == pytest.approx(window, rel=1e-9)
    assert est["quantum"] == pytest.approx(q / window, rel=1e-9)
    fast = np.random.default_rng(1).choice([2, 3, -5, 7], 500)  # never one count per window
    est = ident.velocity_window(
        [ident.Trace(np.arange(500.0), np.zeros(500), np.zeros(500), velocity=fast * q / window)], q
    )
    assert est["velocity_window"] == pytest.approx(window, rel=1e-9)


def test_velocity_window_is_none_off_a_grid_or_without_readings():
    q = get_profile("lab").nominal.encoder_resolution
    t = np.arange(300.0)
    smooth = ident.Trace(t, np.zeros(300), np.zeros(300), velocity=np.sin(t / 30.0))  # a card timing edges
    assert ident.velocity_window([smooth], q) is None
    assert ident.velocity_window([ident.Trace(t, np.zeros(300), np.zeros(300), np.zeros(300))], q) is None
    few = ident.Trace(t, np.zeros(300), np.zeros(300), velocity=np.where(t < 5, q / 0.02, 0.0))
    assert ident.velocity_window([few], q) is None  # 5 nonzero readings: too few to tell


@pytest.mark.parametrize(
    "text,needle",
    [
        ("t,yaw\n" + "".join(f"{k},0\n" for k in range(20)), r"missing column\(s\) \['voltage'\]"),
        ("t,voltage,yaw\n" + "".join(f"{k % 5},0,0\n" for k in range(20)), "increase strictly"),
        ("t,voltage,yaw\n" + "".join(f"{k},{'nan' if k == 7 else 0},0\n" for k in range(20)), "'voltage' has NaN"),
        ("t,voltage,yaw\n" + "".join(f"{k},x,0\n" for k in range(20)), "not a number"),
        ("", "empty file"),
    ],
)
def test_malformed_csv_is_refused(tmp_path, text, needle):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(ValueError, match=needle):
        ident.load_csv(path)


def test_lag_step_response_is_the_lagged_first_order_system():
    """Against solve_ivp of w' = (u - w)/tau, u' = (1 - u)/lag: the closed form, to 1e-8."""
    from scipy.integrate import solve_ivp

    tau, lag = 1.0, 0.05
    s = np.linspace(0.0, 2.0, 201)
    sol = solve_ivp(
        lambda t, x: [(x[1] - x[0]) / tau, (1.0 - x[1]) / lag], (0, 2), [0.0, 0.0], t_eval=s, rtol=1e-11, atol=1e-12
    )
    np.testing.assert_allclose(ident.lag_step_response(s, lag, tau), sol.y[0], atol=1e-8)
    np.testing.assert_allclose(ident.lag_step_response(s, 0.0, tau), 1.0 - np.exp(-s / tau), atol=1e-15)


@pytest.mark.parametrize("lag", [0.0, 0.02, 0.05, 0.15])
def test_thrust_lag_from_the_step_tests(lag):
    from dataclasses import replace

    p = replace(get_profile("lab").nominal, thrust_lag=lag)
    trs = [
        recording.simulate(excitation.step_input(0.002, v), params=p, dt=0.002, seed=i)
        for i, v in enumerate((20, 12, 6))
    ]
    st = ident.identify_step(trs, p.Jy, p.Dy)
    assert st["thrust_lag"] == pytest.approx(lag, rel=0.05, abs=1e-3)
    assert st["Kyp"] == pytest.approx(p.Kyp, rel=0.02)


# -- the chain of fits and its bootstrap ------------------------------------------------
def _recordings(params, seed):
    """Every experiment of ``halfquad identify --experiment all`` on ``params``, as the CLI runs them."""
    from agents.commands.identify import programs

    return {
        kind: [
            recording.simulate(u, params=params, dt=dt, seed=seed + 10 * i)
            for i, (_, u, dt) in enumerate(programs(kind))
        ]
        for kind in ident.EXPERIMENTS
    }


def test_simulate_batch_is_simulate_on_each_plant():
    """Without sensor noise the batched plant and the single env give the same traces (the env's
    gyro is its float32 observation: to 1e-7)."""
    from dataclasses import replace

    lab = replace(get_profile("lab").nominal, gyro_noise_std=0.0, gyro_bias_std=0.0)
    plants = [lab, replace(lab, Dy=0.5 * lab.Dy, thrust_lag=0.05), replace(lab, static_friction=0.03)]
    u = np.concatenate([excitation.step_input(0.002, 9.0, T=2.0), -excitation.step_input(0.002, 4.0, T=2.0)])
    for tr, p in zip(recording.simulate_batch(u, plants, dt=0.002, seed=3), plants, strict=True):
        ref = recording.simulate(u, params=p, dt=0.002)
        np.testing.assert_allclose(tr.t, ref.t, rtol=1e-12)
        np.testing.assert_allclose(tr.voltage, ref.voltage, rtol=1e-12)
        np.testing.assert_allclose(tr.gyro, ref.gyro, rtol=1e-7, atol=1e-9)
        assert np.abs(tr.yaw - ref.yaw).max() <= 2 * np.pi / 4096 + 1e-12  # the same count, but at an edge


def test_fit_all_is_the_chain_of_experiments():
    """fit_all = free-decay, then step with its Dy, then friction with both; fitted_plant takes those fields."""
    lab = get_profile("lab").nominal
    rec = _recordings(lab, 0)
    res = ident.fit_all(rec, lab)
    fd = ident.identify_free_decay(rec["free-decay"][0], lab.Jy)
    st = ident.identify_step(rec["step"], lab.Jy, fd["Dy"])
    fr = ident.identify_friction(rec["friction"], lab.Jy, fd["Dy"], st["Kyp"])
    assert res == {"free-decay": fd, "step": st, "friction": fr}
    p = ident.fitted_plant(lab, res)
    assert (p.Dy, p.Kyp, p.coulomb_friction) == (fd["Dy"], st["Kyp"], fr["coulomb_friction"])
    assert p.static_friction == max(fr["static_friction"], fr["coulomb_friction"]) and p.Jy == lab.Jy
    only_step = ident.fit_all({"step": rec["step"]}, lab)  # no free-decay: the base's Dy
    assert only_step["step"] == ident.identify_step(rec["step"], lab.Jy, lab.Dy)
    with pytest.raises(ValueError, match=r"unknown experiment\(s\) \['sweep'\]"):
        ident.fit_all({"sweep": []}, lab)


# both slow (about a minute and two): .ci/run's slow step runs the 9 recordings
@pytest.mark.parametrize("n_rec", [pytest.param(9, marks=pytest.mark.slow), pytest.param(18, marks=pytest.mark.slow)])
def test_bootstrap_matches_the_spread_of_independent_recordings_and_covers_the_plant(n_rec):
    """The bootstrap's claim, checked on plants whose truth is known: from one recording it
    predicts the spread that estimates show over independent recordings (within a factor of
    2), and its 95 % intervals hold the true value in at least 2/3 of the recordings of each
    field.  Over 18 recordings (the slow run) they hold it in at least 80 of the 90 in all
    (95 % expects 85.5, standard deviation 2.1).  Over 9 there is no total: one recording's
    step experiments miss Dy, Kyp and the lag together, so a sum over fields is no binomial
    count (recordings 4, 6 and 8 miss those three together: the first 9 hold 36 of 45, the next 9 hold 44)."""
    from dataclasses import replace

    lab = get_profile("lab").nominal
    true = replace(lab, Dy=0.8 * lab.Dy, Kyp=1.1 * lab.Kyp, thrust_lag=0.04, gyro_noise_std=0.03)
    est, sd, cover = [], [], []
    for seed in range(n_rec):
        rec = _recordings(true, 100 * seed)
        boot = bootstrap(rec, lab, n=30, seed=seed)
        f = boot["fields"]
        est.append([f[k]["value"] for k in sorted(f)])
        sd.append([f[k]["std"] for k in sorted(f)])
        cover.append([f[k]["lo"] <= getattr(true, k) <= f[k]["hi"] for k in sorted(f)])
        assert boot["replicates"] == 30 and not boot["model_mismatch"], boot
        assert boot["gyro_noise_std"] == pytest.approx(true.gyro_noise_std, rel=0.05)  # measured, not assumed
    names = sorted(f)
    spread = np.std(est, axis=0, ddof=1)
    predicted = np.median(sd, axis=0)
    for k, s, pr, c in zip(names, spread, predicted, np.sum(cover, axis=0), strict=True):
        print(
            f"{k:18s} spread over recordings {s:.3g}, bootstrap std {pr:.3g} (x{pr / s if s else 1:.2f}), "
            f"true value inside {c}/{n_rec}"
        )  # pytest -s shows the figures docs/results/identification-and-hardware.md quotes
        if k == "thrust_rolloff":  # linear thrust on every recording: an empty interval at 0
            assert s == pr == 0.0 and c == n_rec
            continue
        if k != "static_friction":  # its spread is the staircase's step, which the interval adds
            assert 0.5 <= pr / s <= 2.0, (k, pr, s)
        assert 3 * c >= 2 * n_rec, (k, c)
    if n_rec == 18:
        assert np.sum([c for k, c in zip(names, np.sum(cover, axis=0), strict=True) if k != "thrust_rolloff"]) >= 80


def test_bootstrap_flags_recordings_that_the_model_cannot_describe():
    """A 2 V dead zone, which no experiment fits, leaves a free decay several times further from
    the identified plant than noise leaves a replicate: the intervals are then called too narrow."""
    from dataclasses import replace

    lab = get_profile("lab").nominal
    fine = bootstrap(_recordings(lab, 0), lab, n=12)
    assert not fine["model_mismatch"] and all(0.8 < r < 1.25 for r in fine["residual_ratio"].values()), fine
    odd = bootstrap(_recordings(replace(lab, voltage_deadzone=2.0), 0), lab, n=12)
    assert "free-decay" in odd["model_mismatch"] and odd["residual_ratio"]["free-decay"] > 4, odd


def test_identify_cli_reports_and_saves_the_intervals(tmp_path, capsys):
    import json

    from agents.cli import main

    prof, out_json = tmp_path / "p.json", tmp_path / "r.json"
    assert (
        main(
            [
                "identify",
                "--experiment",
                "step",
                "--bootstrap",
                "20",
                "--json",
                str(out_json),
                "--save-profile",
                str(prof),
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert "bootstrap (20 replicates" in out and "20/20 replicates fitted" in out and "half width" in out
    boot = json.loads(out_json.read_text())["bootstrap"]
    assert set(boot["fields"]) == {"Kyp", "thrust_rolloff", "thrust_lag"} and boot["replicates"] == 20
    data = json.loads(prof.read_text())
    kyp = data["fields"]["Kyp"]
    assert kyp["interval"] == [boot["fields"]["Kyp"]["lo"], boot["fields"]["Kyp"]["hi"]]
    assert kyp["interval"][0] < kyp["value"] < kyp["interval"][1]
    assert "interval" not in data["fields"]["Dy"]  # the step test does not identify it
    assert "95 % basic bootstrap intervals, 20 replicates" in data["intervals"]
    prof_obj = get_profile(str(prof))
    assert prof_obj.randomized and set(prof_obj.randomization) == {"Kyp"}  # no lag, no roll-off on lab: empty
    assert (
        main(["identify", "--experiment", "step", "--bootstrap", "0", "--save-profile", str(tmp_path / "q.json")]) == 0
    )
    assert not get_profile(str(tmp_path / "q.json")).randomized and "bootstrap" not in capsys.readouterr().out
    for bad, needle in (
        (["--bootstrap", "5"], "give at least 10 replicates"),
        (["--level", "1.5"], "must lie in (0, 1)"),
    ):
        assert main(["identify", "--experiment", "step", *bad]) == 2
        assert needle in capsys.readouterr().err


def test_the_names_that_moved_out_of_identify_warn_and_are_the_new_ones():
    import importlib

    for name, module in ident.MOVED.items():
        with pytest.warns(DeprecationWarning, match=f"halfquad_gym.{module}.{name}"):
            old = getattr(ident, name)
        assert old is getattr(importlib.import_module(f"halfquad_gym.{module}"), name)


def test_the_recorder_keeps_the_sensors_readings_in_float64():
    """One recorder for the simulator and the device: the rate as the plant read it, not the observation's float32."""
    from halfquad_gym.plant import SimulatedPlant

    u = excitation.step_input(0.002, 12.0, T=0.6)
    tr = recording.simulate(u, profile="lab", dt=0.002, seed=5)
    plant = SimulatedPlant("lab", 0.002)
    plant.reset(0.0, 5)
    gyro = [plant.measure()[1]] + [(plant.apply(float(v)), plant.measure()[1])[1] for v in u]
    assert np.array_equal(tr.gyro, gyro)  # the same episode, read in float64
    assert np.any(tr.gyro != tr.gyro.astype(np.float32))
