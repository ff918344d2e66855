"""Stable-Baselines3 training on ``HalfQuadYaw-v1``: ``python train.py`` / ``halfquad train``.

Reads top to bottom: resolve the configuration, seed, build the batched environment,
build the agent, train with periodic spec evaluation, checkpoints and a progress bar,
then score the final agent with the benchmark protocol beside PD and LQI.

A run directory ``runs/HalfQuadYaw-v1__<algo>__<seed>__<time>/`` holds ``model.zip``,
``best_model.zip``, the resolved ``config.yaml``, ``scorecard.json`` / ``.md``,
``step_response.png``, ``evaluations.json``, checkpoints and TensorBoard logs.  Ctrl-C
saves the model, the replay buffer and the config before exiting; ``--resume RUN_DIR``
continues the step count.
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import json
import signal
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from halfquad_gym import ENV_ID
from halfquad_gym.fileio import atomic_path, atomic_write_text
from halfquad_gym.params import get_profile, is_profile_file
from halfquad_gym.task import REWARD_WEIGHTS

from .checkpoints import PolicyAverage, save_run
from .config import (
    ALGOS,
    LAG_RECIPE,
    LEARNERS,
    NON_MODEL_KEYS,
    TrainConfig,
    add_config_flags,
    add_shaping_args,
    algo_class,
    default_action_history,
    has_lag,
    load_hyperparams,
    reward_weights_arg,
    schedules,
)
from .device import add_deprecated_alias
from .training.evaluations import evaluation_line, selection_score, stop_line
from .training.grammar import SEEDS_HELP, parse_seeds
from .training.learners import LEARNERS_FILE, LearnerFailed, choose_learner, learner_log, learner_seed
from .training.runs import keep_final_as_best, run_dir_for, score_run

if TYPE_CHECKING:
    from .vec_adapter import HalfQuadSB3VecEnv

__all__ = ["TrainConfig", "load_hyperparams", "train", "add_parser", "ALGOS", "make_env", "make_model"]


# --------------------------------------------------------------------------- building blocks
def make_env(cfg: TrainConfig, seed: int | None = None) -> Any:
    """The batched training environment (SB3 ``VecEnv`` over the native vector env, with the action history
    of ``cfg.action_history``)."""
    from .vec_adapter import ActionHistoryVecEnv, HalfQuadSB3VecEnv

    env = HalfQuadSB3VecEnv(cfg.n_envs, seed=cfg.seed if seed is None else seed, profile=cfg.profile,
                            dt=cfg.dt, reference=cfg.reference, disturbance=cfg.disturbance,
                            reward_weights=cfg.reward_weights)  # fmt: skip
    return ActionHistoryVecEnv(env, cfg.action_history) if cfg.action_history else env


def make_model(cfg: TrainConfig, env: HalfQuadSB3VecEnv, run_dir: Path, algo: Any = None) -> Any:
    """A fresh SB3 model from the resolved hyperparameters (``algo``: another class with SB3's constructor, such
    as SBX's; default SB3's own for ``cfg.algo``)."""
    hp = schedules(copy.deepcopy(cfg.hyperparams))
    kwargs = {k: v for k, v in hp.items() if k not in NON_MODEL_KEYS}
    if cfg.algo == "td3" and hp.get("noise_type") == "normal":
        from stable_baselines3.common.noise import NormalActionNoise

        kwargs["action_noise"] = NormalActionNoise(np.zeros(1), np.full(1, float(hp.get("noise_std", 0.1))))
    Algo = algo_class(cfg.algo) if algo is None else algo
    return Algo(hp.get("policy", "MlpPolicy"), env, seed=cfg.seed, device=cfg.device, verbose=0,
                tensorboard_log=str(run_dir / "tb"), **kwargs)  # fmt: skip


def _load_init(model: Any, cfg: TrainConfig) -> None:
    """Start ``model`` from the policy weights of ``cfg.init`` (transfer learning), which must match the run.

    Same algorithm, observation (action history included) and network; only the
    policy's weights are taken (its optimizer starts afresh, as does an off-policy replay
    buffer), so the run trains on its own profile from there.
    """
    from .agent import load_agent
    from .policies import agent_path

    src = load_agent(agent_path(str(cfg.init)))
    mismatch = [f"{k} {getattr(src.config, k)!r} (this run: {getattr(cfg, k)!r})"
                for k in ("algo", "action_history", "dt") if getattr(src.config, k) != getattr(cfg, k)]  # fmt: skip
    if mismatch:
        raise ValueError(f"--init {cfg.init}: the agent differs from this run in " + "; ".join(mismatch)
                         + "; give the same --algo and --action-history")  # fmt: skip
    try:
        model.policy.load_state_dict(src.model.policy.state_dict())
    except RuntimeError as exc:
        raise ValueError(f"--init {cfg.init}: its network does not match this run's ({exc}); use its hyperparameter "
                         "file (net_arch)") from None  # fmt: skip


def _checked_model(cfg: TrainConfig, env: Any, run_dir: Path) -> Any:
    """The model, where SB3 takes the hyperparameters; else ``ValueError`` (the environment closed) before the
    run directory exists."""
    try:
        return make_model(cfg, env, run_dir)
    except (ValueError, TypeError, AssertionError) as exc:
        env.close()
        raise ValueError(f"{cfg.algo} rejects the hyperparameters {cfg.hyperparams}: {exc}") from None


def _callbacks(cfg: TrainConfig, run_dir: Path, t_start: float, on_eval: Any = None,
               average: PolicyAverage | None = None) -> tuple[Any, Any, Any, Any]:  # fmt: skip
    """The run's SB3 callbacks, in the order they act on a step (:mod:`agents.callbacks`)."""
    from .callbacks import Average, Checkpoint, Progress, SpecEval

    return (Average(average), SpecEval(cfg, run_dir, t_start, on_eval, average),
            Checkpoint(cfg, run_dir, t_start, average), Progress(cfg.timesteps))  # fmt: skip


# --------------------------------------------------------------------------- main flow
def _average(model: Any, cfg: TrainConfig) -> PolicyAverage | None:
    return PolicyAverage(model, cfg.average_steps, cfg.n_envs) if cfg.average_steps else None


@contextlib.contextmanager
def _interrupts_raise() -> Iterator[None]:
    """SIGINT and SIGTERM raise ``KeyboardInterrupt`` (so both save the run), whatever
    the process inherited: a job started in the background has SIGINT ignored."""

    def handler(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt(signal.Signals(signum).name)

    if threading.current_thread() is not threading.main_thread():  # e.g. a Ray Tune trial: its runner handles them
        yield
        return
    previous = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


def _print_randomization(profile: str) -> None:
    """Say what every episode draws, for a profile file with the identification's intervals."""
    prof = get_profile(profile)
    if not prof.randomized or not is_profile_file(profile):
        return
    units = {k: d["unit"] for k, d in prof.nominal.describe().items()}
    drawn = ", ".join(f"{k} in [{a:.4g}, {b:.4g}] {units[k]}" for k, (a, b) in prof.ranges().items())
    print(f"every episode draws a plant within the intervals of {profile}: {drawn or 'none (all empty)'}",
          file=sys.stderr)  # fmt: skip


def train(
    cfg: TrainConfig,
    resume: str | None = None,
    progress_bar: bool = True,
    on_eval: Any = None,
    baselines: bool = True,
    stop: dict[str, Any] | None = None,
    run_dir: Path | None = None,
    score: bool = True,
) -> Path:
    """Train (or resume) and score; returns the run directory.  Ctrl-C saves everything and re-raises.

    ``on_eval(entry)`` is called after every periodic evaluation with its record (as in
    ``evaluations.json``), e.g. to report it to a sweep; ``baselines=False`` skips the
    final printout beside PD and LQI (the scorecard files are still written).  ``stop``
    (``stop_after``, ``stop_share``) changes a resumed run's stop at spec: a run that
    stopped trains on to its budget with ``stop_after=0`` (``--resume DIR --no-stop``).
    ``run_dir`` names a new run's directory (default: :func:`run_dir_for`); ``score=False``
    leaves the final scoring to the caller (a learner of :func:`train_learners`).
    A config of ``learners > 1`` trains them with :func:`train_learners`.
    """
    if cfg.learners > 1 and not resume:
        return train_learners(cfg, baselines=baselines)
    import torch
    from stable_baselines3.common.callbacks import CallbackList
    from stable_baselines3.common.utils import set_random_seed

    if resume:
        run_dir = Path(resume)
        if (run_dir / "config.yaml").exists() and TrainConfig.load(run_dir / "config.yaml").engine != "sb3":
            raise ValueError(f"{run_dir} was trained by the JAX engine, whose training state lives in its compiled "
                             "program: it cannot be resumed; train again (its model.npz is kept)")  # fmt: skip
        if (run_dir / LEARNERS_FILE).exists():
            raise ValueError(f"{run_dir} kept one of several learners; resume one of them: --resume "
                             f"{run_dir / 'learner-1'} (each learner-K folder is a run of its own)")  # fmt: skip
        if not (run_dir / "config.yaml").exists() or not (run_dir / "model.zip").exists():
            raise FileNotFoundError(f"{run_dir} holds no checkpoint (needs config.yaml and model.zip) to resume")
        saved = TrainConfig.load(run_dir / "config.yaml")
        if cfg.timesteps:  # a new total for the resumed run
            saved.timesteps = cfg.timesteps
        cfg = replace(saved, **(stop or {}))
        cfg.validate()
    else:
        cfg.validate()
        cfg.check_device()
        cfg.check_hyperparams()
        run_dir = run_dir or run_dir_for(cfg)
        cfg.run_dir = str(run_dir)
        if cfg.eval_freq == 0 or cfg.eval_freq > cfg.timesteps:
            print(f"warning: no evaluation runs within {cfg.timesteps} steps (--eval-freq {cfg.eval_freq}); "
                  "best_model.zip will be the final model", file=sys.stderr)  # fmt: skip

    # one seeding block
    set_random_seed(cfg.seed)
    torch.set_num_threads(cfg.threads)

    env = make_env(cfg)
    if resume:
        model = algo_class(cfg.algo).load(run_dir / "model.zip", env=env, device=cfg.device)
        if (run_dir / "replay_buffer.pkl").exists() and hasattr(model, "load_replay_buffer"):
            model.load_replay_buffer(run_dir / "replay_buffer.pkl")
        average = _average(model, cfg)
        if average is not None:
            if not (run_dir / "average.pt").exists():
                env.close()
                raise FileNotFoundError(f"{run_dir} averages its weights but holds no average.pt to resume from")
            average.load(torch.load(run_dir / "average.pt", weights_only=True))
        print(f"resuming {run_dir} at {model.num_timesteps} of {cfg.timesteps} steps", file=sys.stderr)
    else:
        model = _checked_model(cfg, env, run_dir)
        if cfg.init:
            try:
                _load_init(model, cfg)
            except BaseException:
                env.close()
                raise
        average = _average(model, cfg)
        run_dir.mkdir(parents=True, exist_ok=False)
        print(f"training {cfg.algo} on {ENV_ID} ({cfg.profile}) for {cfg.timesteps} steps -> {run_dir}",
              file=sys.stderr)  # fmt: skip
        _print_randomization(cfg.profile)
        if cfg.disturbance:
            from halfquad_gym.disturbances import describe, make_disturbances

            print(f"every training episode meets: {describe(make_disturbances(cfg.disturbance))}", file=sys.stderr)
        if cfg.reward_weights:
            print(f"reward shaped for training: {cfg.reward_weights} (the task's: {REWARD_WEIGHTS})", file=sys.stderr)
        if cfg.action_history:
            print(f"the policy sees its last {cfg.action_history} commands before prev_action (--action-history)",
                  file=sys.stderr)  # fmt: skip
        if cfg.init:
            print(f"starting from the policy of {cfg.init} (--init)", file=sys.stderr)
    cfg.save(run_dir / "config.yaml")
    remaining = cfg.timesteps - model.num_timesteps
    t_start = time.time() - cfg.wall_s  # wall time continues across --resume
    averager, evaluator, checkpointer, bar = _callbacks(cfg, run_dir, t_start, on_eval, average)
    # the bar redraws in place: only on a terminal (redirected to a file, every redraw would be a line);
    # the evaluations are plain lines everywhere
    callbacks = [averager, evaluator, checkpointer] + ([bar] if progress_bar and sys.stderr.isatty() else [])
    try:
        with _interrupts_raise():
            if remaining > 0:
                model.learn(remaining, callback=CallbackList(callbacks), reset_num_timesteps=not resume,
                            tb_log_name="tb")  # fmt: skip
    except KeyboardInterrupt:
        save_run(model, cfg, run_dir, t_start, average)
        print(f"\ninterrupted at {model.num_timesteps} steps; saved model, replay buffer and config in {run_dir}"
              f"\nresume with: python train.py --resume {run_dir}", file=sys.stderr)  # fmt: skip
        raise
    finally:
        env.close()
    save_run(model, cfg, run_dir, t_start, average)
    keep_final_as_best(run_dir)
    if score:
        score_run(run_dir, cfg, baselines)
    return run_dir


# --------------------------------------------------------------------------- several learners
#: the files of the kept learner that its run's directory holds (the learner's folder keeps everything)
KEPT_FILES = ("model.zip", "best_model.zip", "evaluations.json")


def _learner_process(cfg: TrainConfig, run_dir: Path) -> None:
    """One learner, in a process of its own: its output goes to ``learner-K.log`` beside its folder.

    It leaves the terminal's process group, so that Ctrl-C reaches the run that started
    it, which passes it on once: a second signal while the learner saves would cut the save.
    """
    import os

    if hasattr(os, "setpgrp"):
        os.setpgrp()
    with open(learner_log(run_dir), "w") as log, contextlib.redirect_stdout(log), contextlib.redirect_stderr(log):
        try:
            train(cfg, progress_bar=False, run_dir=run_dir, score=False)
        except KeyboardInterrupt:
            sys.exit(130)  # its model is saved; the run that started it says so


def _history(run_dir: Path) -> list[dict[str, Any]]:
    path = run_dir / "evaluations.json"
    try:
        return json.loads(path.read_text()) if path.exists() else []
    except json.JSONDecodeError:  # written atomically; a partial read is only possible on an odd file system
        return []


def _watch(procs: list[Any], dirs: list[Path], seeds: list[int], poll_s: float) -> Any:
    """Print the learners' evaluations as they come, until their histories decide the one kept."""
    histories: list[list[dict[str, Any]]] = [[] for _ in procs]
    best: list[tuple[int, float] | None] = [None] * len(procs)
    while True:
        finished = []
        for i, p in enumerate(procs):
            code = p.exitcode  # read before the history: a learner that ended has written all of it
            if code not in (None, 0):
                raise LearnerFailed(i + 1, seeds[i], code, learner_log(dirs[i]))
            finished.append(code == 0)
            new = _history(dirs[i])
            for entry in new[len(histories[i]) :]:
                score = selection_score(entry)
                better = best[i] is None or score > best[i]  # type: ignore[operator]
                best[i] = score if better else best[i]
                print(evaluation_line(entry, better, label=f"learner {i + 1}"), file=sys.stderr, flush=True)
                if "stopped" in entry:
                    print(stop_line(entry, f"learner {i + 1} "), file=sys.stderr, flush=True)
            histories[i] = new
        choice = choose_learner(histories, finished)
        if choice is not None:
            return choice
        time.sleep(poll_s)


def train_learners(cfg: TrainConfig, baselines: bool = True, poll_s: float = 0.5) -> Path:
    """Train ``cfg.learners`` learners side by side (one process each) and keep one; returns the run directory.

    Learner k trains from :func:`~agents.training.learners.learner_seed` in ``learner-k/``,
    a run directory of its own; :func:`~agents.training.learners.choose_learner` decides
    which one the run keeps, on validation alone, and the others end (saved, as on
    Ctrl-C) as soon as it is decided.  The run's directory then holds the kept learner's
    models and evaluations, ``learners.json`` (every learner, and why the one was kept)
    and the scorecards.  Ctrl-C saves every learner.
    """
    import multiprocessing as mp
    import os
    import shutil

    cfg.validate()
    cfg.check_device()
    cfg.check_hyperparams()
    run_dir = run_dir_for(cfg)
    env = make_env(cfg)
    _checked_model(cfg, env, run_dir)  # what SB3 refuses fails here, once, before anything is written
    env.close()
    cfg.run_dir = str(run_dir)
    run_dir.mkdir(parents=True, exist_ok=False)
    cfg.save(run_dir / "config.yaml")
    n = cfg.learners
    seeds = [learner_seed(cfg.seed, k) for k in range(1, n + 1)]
    dirs = [run_dir / f"learner-{k}" for k in range(1, n + 1)]
    print(f"training {n} {cfg.algo} learners on {ENV_ID} ({cfg.profile}) for {cfg.timesteps} steps -> {run_dir}\n"
          f"side by side, from seeds {', '.join(map(str, seeds))}; the first at spec on validation is kept",
          file=sys.stderr)  # fmt: skip
    t0 = time.time()
    ctx = mp.get_context("spawn")  # a fresh interpreter each: torch and the envs start clean
    procs = [ctx.Process(target=_learner_process, args=(replace(cfg, learners=1, seed=s, run_dir=""), d))
             for s, d in zip(seeds, dirs, strict=True)]  # fmt: skip

    def end(alive: list[Any]) -> None:
        for p in alive:
            if p.pid is not None and p.is_alive():
                os.kill(p.pid, signal.SIGINT)  # the learner saves its model and ends, as on Ctrl-C
        for p in alive:
            if p.pid is not None:
                p.join()

    try:
        with _interrupts_raise():
            for p in procs:
                p.start()
            choice = _watch(procs, dirs, seeds, poll_s)
    except KeyboardInterrupt:
        end(procs)
        print(f"\ninterrupted; every learner saved its model in its folder {run_dir}/learner-K, a run directory "
              "of its own (resume one with python train.py --resume DIR)", file=sys.stderr)  # fmt: skip
        raise
    except BaseException:
        end(procs)
        raise
    end(procs)
    kept = choice.index
    for name in KEPT_FILES:
        if not (dirs[kept] / name).exists():  # evaluations.json, where no evaluation ran
            continue
        with atomic_path(run_dir / name, suffix=Path(name).suffix) as tmp:
            shutil.copyfile(dirs[kept] / name, tmp)
    record = {
        "kept": kept + 1,
        "reason": choice.reason,
        "learners": [
            {
                "learner": i + 1,
                "seed": seeds[i],
                "run_dir": dirs[i].name,
                "evaluations": len(h),
                "timesteps": h[-1]["timesteps"] if h else 0,
                "stopped": "stopped" in (h[-1] if h else {}),
                "last_validation": h[-1].get("validation", h[-1])["passed"] if h else None,
            }
            for i, h in enumerate(_history(d) for d in dirs)
        ],
    }
    atomic_write_text(run_dir / LEARNERS_FILE, json.dumps(record, indent=1))
    cfg.wall_s = time.time() - t0
    cfg.save(run_dir / "config.yaml")
    score_run(run_dir, cfg, baselines)
    return run_dir


# --------------------------------------------------------------------------- command line
#: the flags a run's config.yaml fixes: --resume continues the run as saved
RUN_FLAGS = ("algo", "seed", "seeds", "engine", "profile", "n_envs", "hyperparams", "set", "device", "eval_freq",
             "checkpoint_freq", "threads", "out", "select_on", "validation_plants", "disturbance", "reward_weights",
             "average_steps", "action_history", "init", "learners")  # fmt: skip

_DEFAULTS = TrainConfig()


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The ``train`` flags: the run's options from TrainConfig's fields (:func:`~agents.config.add_config_flags`),
    and those of the command itself."""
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
        p, "--validation", "--select-on", "select_on", values={"suite": "validation", "protocol": "lab"}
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
    from .jax_train import load_jax_hyperparams

    if args.learners not in (None, 1):
        raise ValueError(f"--learners {args.learners} is for --engine sb3; the JAX engine trains one learner per "
                         "seed (several in one program with --seeds)")  # fmt: skip
    for flag in ("hyperparams", "device", "checkpoint_freq", "threads", "init", "select_on"):
        if getattr(args, flag, None) is not None:
            raise ValueError(f"--{flag.replace('_', '-')} is for --engine sb3; the JAX engine takes its recipe from "
                             "agents/hyperparams/jax.yml (change it with --set key=value)")  # fmt: skip
    algo = args.algo or "ppo"
    hp = load_jax_hyperparams(algo, args.set or [])
    if args.timesteps is not None:
        hp["n_timesteps"] = int(args.timesteps)
    if args.eval_freq is not None:
        if args.eval_freq <= 0:
            raise ValueError(f"--eval-freq must be a positive number of steps with --engine jax (it scores and "
                             f"picks between compiled chunks), got {args.eval_freq}")  # fmt: skip
        hp["eval_freq"] = int(args.eval_freq)
    if args.n_envs is not None:
        hp["num_envs"] = int(args.n_envs)
    if args.average_steps is not None:
        hp["average_steps"] = int(args.average_steps)
    profile = args.profile or _DEFAULTS.profile
    history = (default_action_history(profile, _DEFAULTS.dt) if args.action_history is None
               else int(args.action_history))  # fmt: skip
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
        validation_plants=(
            _DEFAULTS.validation_plants if args.validation_plants is None else args.validation_plants
        ),  # fmt: skip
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
        from .agent import load_agent
        from .policies import agent_path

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
            raise ValueError(f"--resume continues {args.resume} as its config.yaml says; {', '.join(fixed)} cannot "
                             "change it (only --timesteps, --no-stop, --stop-after, --stop-share and --no-progress "
                             "can be given)")  # fmt: skip
        cfg = TrainConfig(timesteps=args.timesteps or 0)
        if args.no_stop or args.stop_after is not None or args.stop_share is not None:
            stop = {k: v for k, v in _stop_args(args).items() if k != "stop_share" or args.stop_share is not None}
    else:
        cfg = config_from_args(args)
    seeds = parse_seeds(args.seeds) if getattr(args, "seeds", None) is not None else [cfg.seed]
    try:
        if cfg.engine == "jax":
            from .jax_train import train_jax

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
