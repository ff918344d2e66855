"""``halfquad train`` (and ``python train.py``): the flags, the run's config from them, and the run."""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

from agents.commands.args import add_config_flags, add_deprecated_alias, add_shaping_args, reward_weights_arg
from agents.training.config import (
    LAG_RECIPE,
    LEARNERS,
    TrainConfig,
    default_action_history,
    has_lag,
    load_hyperparams,
)
from agents.training.grammar import SEEDS_HELP, parse_seeds
from agents.training.sb3 import train

__all__ = ["add_parser", "add_arguments", "config_from_args", "run", "RUN_FLAGS"]

#: the flags a run's config.yaml fixes: --resume continues the run as saved
RUN_FLAGS = (
    "algo",
    "seed",
    "seeds",
    "engine",
    "profile",
    "n_envs",
    "hyperparams",
    "set",
    "device",
    "eval_freq",
    "checkpoint_freq",
    "threads",
    "out",
    "select_on",
    "validation_plants",
    "disturbance",
    "reward_weights",
    "average_steps",
    "action_history",
    "init",
    "learners",
)

_DEFAULTS = TrainConfig()


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The ``train`` flags: the run's options from TrainConfig's fields
    (:func:`~agents.commands.args.add_config_flags`), and those of the command itself."""
    add_config_flags(p, ["engine"])
    p.add_argument(
        "--seeds",
        metavar="A-B|LIST",
        help=f"several seeds, {SEEDS_HELP}: one run directory each (SB3 trains them one after another, the JAX "
        "engine in one compiled program)",
    )
    add_config_flags(p, ["algo", "timesteps", "seed", "profile", "n_envs"])
    p.add_argument("--hyperparams", help="rl-zoo3-style YAML file (default: agents/hyperparams/<algo>.yml)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a hyperparameter")
    add_config_flags(p, ["device", "eval_freq", "checkpoint_freq", "threads", "select_on", "validation_plants"])
    add_config_flags(p, ["stop_after", "stop_share", "learners"])
    p.add_argument("--no-stop", action="store_true", help="train to the budget: no stop at spec (--stop-after 0)")
    add_deprecated_alias(
        p, "--validation", "--select-on", "select_on", values={"suite": "validation", "protocol": "protocol"}
    )
    p.add_argument(
        "--disturbance",
        metavar="JSON",
        help="disturbances of every training episode: a JSON list of their dict forms, or a .json file holding "
        'one, e.g. \'[{"kind": "torque_step", "torque": [-0.03, 0.03], "start": [2, 18]}]\' (ranges are drawn '
        "per episode; see halfquad_gym.disturbances)",
    )
    add_shaping_args(p)
    p.add_argument(
        "--init",
        metavar="AGENT",
        help="start from a trained agent's policy weights (transfer to your own Aero): pretrained, "
        "pretrained-aero2, or a .zip of the same algorithm and action history",
    )
    add_config_flags(p, ["out"])
    p.add_argument("--resume", metavar="RUN_DIR", help="continue a run from its model.zip and config.yaml")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar (shown only on a terminal)")


def config_from_args(args: argparse.Namespace) -> TrainConfig:
    """The run's config from the flags (each already checked as its field is)."""
    if args.seeds is not None and args.seed is not None:
        raise ValueError("give --seed S (one seed) or --seeds A-B (several), not both")
    if (args.engine or "sb3") == "jax":
        return _jax_config(args)
    lagged = has_lag(args.profile or _DEFAULTS.profile)
    algo = args.algo or (str(LAG_RECIPE["algo"]) if lagged else _DEFAULTS.algo)
    hp = load_hyperparams(algo, args.hyperparams, args.set or [])
    if lagged and args.timesteps is None and algo == LAG_RECIPE["algo"]:
        hp["n_timesteps"] = LAG_RECIPE["timesteps"]

    def given(name: str) -> Any:
        v = getattr(args, name)
        return getattr(_DEFAULTS, name) if v is None else v

    return TrainConfig(
        algo=algo,
        timesteps=int(args.timesteps if args.timesteps is not None else hp.get("n_timesteps", _DEFAULTS.timesteps)),
        seed=given("seed"),
        profile=given("profile"),
        n_envs=int(args.n_envs if args.n_envs is not None else hp.get("n_envs", _DEFAULTS.n_envs)),
        device=given("device"),
        eval_freq=given("eval_freq"),
        checkpoint_freq=given("checkpoint_freq"),
        threads=given("threads"),
        out=given("out"),
        select_on=given("select_on"),
        validation_plants=given("validation_plants"),
        **_stop_args(args),
        disturbance=_disturbance_arg(args.disturbance),
        reward_weights=reward_weights_arg(args.reward_weights),
        average_steps=given("average_steps"),
        action_history=_history_arg(args),
        init=args.init,
        learners=LEARNERS if args.learners is None else args.learners,
        hyperparams=hp,
    )


def _jax_config(args: argparse.Namespace) -> TrainConfig:
    """The config of ``--engine jax``: the recipe of agents/hyperparams/jax.yml, with the flags that apply."""
    from agents.training.jax_recipe import load_jax_hyperparams

    if args.learners not in (None, 1):
        raise ValueError(
            f"--learners {args.learners} is for --engine sb3; the JAX engine trains one learner per "
            "seed (several in one program with --seeds)"
        )
    for flag in ("hyperparams", "device", "checkpoint_freq", "threads", "init", "select_on"):
        if getattr(args, flag, None) is not None:
            raise ValueError(
                f"--{flag.replace('_', '-')} is for --engine sb3; the JAX engine takes its recipe from "
                "agents/hyperparams/jax.yml (change it with --set key=value)"
            )
    algo = args.algo or "ppo"
    hp = load_jax_hyperparams(algo, args.set or [])
    if args.timesteps is not None:
        hp["n_timesteps"] = int(args.timesteps)
    if args.eval_freq is not None:
        if args.eval_freq <= 0:
            raise ValueError(
                f"--eval-freq must be a positive number of steps with --engine jax (it scores and "
                f"picks between compiled chunks), got {args.eval_freq}"
            )
        hp["eval_freq"] = int(args.eval_freq)
    if args.n_envs is not None:
        hp["num_envs"] = int(args.n_envs)
    if args.average_steps is not None:
        hp["average_steps"] = int(args.average_steps)
    profile = args.profile or _DEFAULTS.profile
    history = default_action_history(profile, _DEFAULTS.dt) if args.action_history is None else int(args.action_history)
    return TrainConfig(
        algo=algo,
        engine="jax",
        timesteps=int(hp["n_timesteps"]),
        seed=_DEFAULTS.seed if args.seed is None else args.seed,
        profile=profile,
        n_envs=int(hp.get("num_envs", 1)),
        eval_freq=int(hp["eval_freq"]),
        checkpoint_freq=0,
        out=args.out or _DEFAULTS.out,
        validation_plants=(_DEFAULTS.validation_plants if args.validation_plants is None else args.validation_plants),
        **_stop_args(args),
        disturbance=_disturbance_arg(args.disturbance),
        reward_weights=reward_weights_arg(args.reward_weights),
        average_steps=int(hp.get("average_steps", 0)),
        action_history=history,
        hyperparams=hp,
    )


def _stop_args(args: argparse.Namespace) -> dict[str, Any]:
    """The stop at spec of ``--stop-after``, ``--stop-share`` and ``--no-stop`` (the defaults where not given)."""
    if args.no_stop and args.stop_after not in (None, 0):
        raise ValueError(f"give --no-stop or --stop-after {args.stop_after}, not both")
    after = 0 if args.no_stop else (_DEFAULTS.stop_after if args.stop_after is None else args.stop_after)
    return {"stop_after": after, "stop_share": _DEFAULTS.stop_share if args.stop_share is None else args.stop_share}


def _history_arg(args: argparse.Namespace) -> int:
    """``--action-history``: as given; else the ``--init`` agent's (they must match); else the profile's lag's."""
    if args.action_history is not None:
        return int(args.action_history)
    if args.init:
        from agents.policies.agent import load_agent
        from agents.policies.loading import agent_path

        return load_agent(agent_path(args.init)).config.action_history
    return default_action_history(args.profile or _DEFAULTS.profile, _DEFAULTS.dt)


def _disturbance_arg(text: str | None) -> list[dict[str, Any]] | None:
    """``--disturbance``: JSON text or a ``.json`` file, checked, in the dict form that config.yaml keeps."""
    if text is None:
        return None

    from halfquad_gym.disturbances import make_disturbances

    source = Path(text).read_text() if text.endswith(".json") else text
    try:
        spec = json.loads(source)
    except json.JSONDecodeError as exc:
        raise ValueError(f"--disturbance must be JSON (or a .json file): {exc}") from None
    parsed = make_disturbances(spec)
    return None if parsed is None else [d.to_dict() for d in parsed]


def run(args: argparse.Namespace) -> int:
    stop = None
    if args.resume:
        fixed = [f"--{k.replace('_', '-')}" for k in RUN_FLAGS if getattr(args, k) not in (None, [])]
        if fixed:
            raise ValueError(
                f"--resume continues {args.resume} as its config.yaml says; {', '.join(fixed)} cannot "
                "change it (only --timesteps, --no-stop, --stop-after, --stop-share and --no-progress "
                "can be given)"
            )
        cfg = TrainConfig(timesteps=args.timesteps or 0)
        if args.no_stop or args.stop_after is not None or args.stop_share is not None:
            stop = {k: v for k, v in _stop_args(args).items() if k != "stop_share" or args.stop_share is not None}
    else:
        cfg = config_from_args(args)
    seeds = parse_seeds(args.seeds) if getattr(args, "seeds", None) is not None else [cfg.seed]
    try:
        if cfg.engine == "jax":
            from agents.training.jax_engine import train_jax

            cfg.validate()
            train_jax(cfg, seeds)
        else:
            for i, seed in enumerate(seeds):  # one run after another, each its own run directory
                try:
                    train(replace(cfg, seed=seed), resume=args.resume, progress_bar=not args.no_progress, stop=stop)
                except KeyboardInterrupt:
                    if seeds[i + 1 :]:
                        print(f"not trained: seeds {seeds[i + 1 :]}", file=sys.stderr)
                    raise
    except KeyboardInterrupt:
        return 130
    return 0


def add_parser(sub: Any) -> None:
    """Add the ``train`` subcommand to the ``halfquad`` parser."""
    p = sub.add_parser("train", help="train an SB3 agent and score it (same as python train.py)")
    add_arguments(p)
    p.set_defaults(func=run)
