"""``halfquad run``: one episode of a policy on the simulator or on the Aero, recorded and scored.

Without ``--hardware`` the episode runs on the simulator (``--profile``); with it, on
the device (or on ``--simulated-card``).  Either way the CSV is in ``halfquad identify``'s
format (``t, voltage, yaw, gyro, reference``), the scorecard uses the protocol's
``step_metrics`` and verdicts, and ``--compare-sim`` overlays the simulator's answer to
the same reference and policy.  On the device the CSV is written even when the run
ends early (a safety trip, Ctrl-C, SIGTERM), and the outputs are left at 0 V with the
amplifiers off.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

import numpy as np

from agents.commands.args import (
    add_hardware_args,
    add_profile_arg,
    add_schedule_arg,
    check_outputs,
    hardware_config,
    make_card,
    profile_arg,
    seed_arg,
)
from agents.policies.loading import POLICY_HELP

__all__ = ["add_parser", "run"]


def add_parser(sub: Any) -> None:
    """Add the ``run`` subcommand to the ``halfquad`` parser."""
    p = sub.add_parser("run", help="one episode of a policy on the simulator or the Aero (--hardware), scored")
    p.add_argument("--policy", required=True, help=POLICY_HELP)
    add_profile_arg(p, ": the nominal model the baselines are designed on, and the simulator without --hardware")
    add_schedule_arg(p)
    p.add_argument("--seconds", type=float, default=20.0, help="episode length, s (default 20)")
    p.add_argument(
        "--dt", type=float, help="control period of the baselines, s (default 0.02; an agent runs at its training dt)"
    )
    p.add_argument("--voltage-limit", type=float, default=None, help="largest |u|, V (default 24)")
    p.add_argument(
        "--seed",
        type=seed_arg,
        default=0,
        help="seed of the episode: the simulated plant and its noise, on the simulator or a simulated card (default 0)",
    )
    p.add_argument("--csv", help="write the episode (t, voltage, yaw, gyro, reference); required with --hardware")
    p.add_argument("--json", help="write the scorecard as JSON")
    p.add_argument("--plot", help="write the step response as PNG")
    p.add_argument(
        "--compare-sim",
        type=profile_arg,
        metavar="PROFILE",
        help="also run the simulator with this profile and overlay it",
    )
    add_hardware_args(p)
    p.set_defaults(func=run)


def _env(args: argparse.Namespace, dt: float, cfg: Any, card: Any) -> Any:
    """The episode's environment: the simulator, or the device behind the hardware env."""
    from dataclasses import replace

    from halfquad_gym.env import HalfQuadYawEnv
    from halfquad_gym.params import get_profile

    kw: dict[str, Any] = {"dt": dt, "schedule": args.schedule, "episode_seconds": args.seconds}
    if not args.hardware:
        prof = get_profile(args.profile)
        if args.voltage_limit is not None:
            prof = prof.with_nominal(replace(prof.nominal, voltage_limit=args.voltage_limit))
        return HalfQuadYawEnv(profile=prof, **kw)
    from halfquad_gym.hardware import HalfQuadYawHardwareEnv

    # the reset homes with the built-in servo (HomingServo), designed on the same nominal model
    return HalfQuadYawHardwareEnv(
        card=card if card is not None else cfg.card,
        board=cfg.board,
        config=cfg,
        profile=args.profile,
        **kw,
    )


def rate_sensor_note(profile: str, nominal: Any, cfg: Any) -> str:
    """A note where the profile's rate sensor is not the device's: a policy trained or designed on the profile
    then meets a rate it was not made for ('' where they agree)."""
    window = nominal.velocity_window
    if cfg.rate_source == "encoder_velocity" and window == 0.0:
        return (
            f"note: the profile '{profile}' models the yaw rate as a gyro's, and this device reads its encoder "
            f"velocity (other input {cfg.velocity_channel}): a profile identified on it "
            "(halfquad identify --hardware --save-profile) models that"
        )
    if cfg.rate_source == "gyro" and window > 0.0:
        return (
            f"note: the profile '{profile}' models the yaw rate as an encoder velocity over "
            f"{1000 * window:g} ms, and this device reads its gyro (other input {cfg.gyro_channel})"
        )
    return ""


def run(args: argparse.Namespace) -> int:
    """``halfquad run``."""
    from agents.policies.loading import load_policy
    from halfquad_gym.benchmark import MIN_SCORED_S, run_episode
    from halfquad_gym.hardware import HardwareUnavailable, HomingError, SafetyTrip, card_error_text
    from halfquad_gym.params import get_profile

    if not (args.seconds > 0):
        raise ValueError(f"--seconds must be positive, got {args.seconds}")
    if args.hardware and not args.csv:
        raise ValueError("--hardware needs --csv FILE: a run on the device is always recorded")
    check_outputs({"--csv": args.csv, "--json": args.json, "--plot": args.plot, "--card-log": args.card_log})
    cfg = hardware_config(args, args.voltage_limit)
    card_obj = make_card(args, cfg)  # also rejects card flags without --hardware
    nominal = get_profile(args.profile).nominal
    policy, dt = load_policy(args.policy, dt=args.dt, params=nominal)
    if args.hardware:
        note = rate_sensor_note(args.profile, nominal, cfg)
        if note:
            print(note, file=sys.stderr)
    where = ("the simulated card" if args.simulated_card else "the Aero") if args.hardware else f"'{args.profile}'"
    rows: list[tuple[float, float, float, float]] = []
    voltages: list[float] = []

    def on_step(k: int, obs: np.ndarray, info: dict) -> None:
        rows.append((k * dt, float(info["measured_yaw"]), float(obs[1]), float(info["reference"])))
        if k == 0 and args.hardware:
            print(f"  at rest at {np.degrees(info['yaw']):.2f} deg: episode started", flush=True)
        if k > 0:
            voltages.append(float(info["voltage"]))
            if args.hardware and k % int(round(5.0 / dt)) == 0:
                print(
                    f"  t = {k * dt:5.1f} s  yaw {np.degrees(info['yaw']):8.2f} deg  u {info['voltage']:6.2f} V",
                    flush=True,
                )

    score = None
    code = 0
    try:
        env = _env(args, dt, cfg, card_obj)
        try:
            print(
                f"running {args.policy} on {where} for {args.seconds:g} s at dt = {dt:g} s"
                + (" (Ctrl-C stops safely)" if args.hardware else ""),
                flush=True,
            )
            score = run_episode(policy, env, seed=args.seed, name=args.policy, on_step=on_step)
            summary = getattr(getattr(env, "hardware", None), "summary", None)
            if summary is not None:
                s = summary()
                late = f"{s['missed_deadlines']} of {s['periods']} periods late (deadline {s['deadline_s']:g} s)"
                print(f"timing: {late}, largest lateness {1e3 * s['max_lateness_s']:.2f} ms")
        finally:
            env.close()
    except HardwareUnavailable as exc:
        print(f"halfquad run: error: {exc}", file=sys.stderr)
        return 2
    except (SafetyTrip, HomingError) as exc:
        print(f"halfquad run: stopped: {exc}", file=sys.stderr)
        code = 3
    except Exception as exc:
        if not args.hardware or isinstance(exc, ValueError):
            raise
        # a device error (HILError, with Quanser's message) or a failing policy: the outputs are already at 0 V
        print(f"halfquad run: stopped by {card_error_text(exc)}; outputs at 0 V, amplifiers off", file=sys.stderr)
        code = 3
    finally:
        if args.csv and rows:
            _save_csv(args.csv, rows, voltages)
            print(f"wrote {args.csv} ({len(rows)} samples)")
    if score is None:
        return code
    if score.records:
        print(score.to_markdown())
    else:
        print(f"nothing to score: no setpoint change with at least {MIN_SCORED_S:g} s after it in this episode")
    sim = None
    if args.compare_sim:
        from halfquad_gym.env import HalfQuadYawEnv

        sim_policy, _ = load_policy(args.policy, dt=args.dt, params=nominal)
        sim_env = HalfQuadYawEnv(profile=args.compare_sim, dt=dt, schedule=args.schedule, episode_seconds=args.seconds)
        sim = run_episode(
            sim_policy, sim_env, seed=args.seed, name=f"{args.policy} (simulator)", options={"initial_yaw": rows[0][1]}
        )
        if sim.records:
            print(sim.to_markdown())
    if args.json:
        score.save_json(args.json)
        print(f"wrote {args.json}")
    if args.plot and score.records:
        from halfquad_gym.plots import plot_step_response

        plot_step_response(score, args.plot, overlay=sim)
        print(f"wrote {args.plot}")
    return code


def _save_csv(path: str, rows: list[tuple[float, float, float, float]], voltages: list[float]) -> None:
    """The episode in ``halfquad identify``'s CSV format; voltage k is held over [t_k, t_k+1)."""
    from halfquad_gym.identify import Trace, save_csv

    a = np.array(rows)
    v = np.array([*voltages, voltages[-1] if voltages else 0.0])[: len(a)]
    save_csv(Trace(a[:, 0], v, a[:, 1], a[:, 2], a[:, 3]), path)
