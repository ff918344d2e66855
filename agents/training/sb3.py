"""The SB3 engine: Stable-Baselines3 training on ``HalfQuadYaw-v1`` (``python train.py``, ``halfquad train``,
whose flags are :mod:`agents.commands.train`).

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

from agents.training.algos import algorithm
from agents.training.config import (
    ALGOS,
    NON_MODEL_KEYS,
    TrainConfig,
    algo_class,
    load_hyperparams,
    schedules,
)
from agents.training.evaluations import evaluation_line, selection_score, stop_line
from agents.training.learners import LEARNERS_FILE, LearnerFailed, choose_learner, learner_log, learner_seed
from agents.training.runs import keep_final_as_best, print_randomization, run_dir_for, score_run
from agents.training.saving import PolicyAverage, save_run
from halfquad_gym import ENV_ID
from halfquad_gym.fileio import atomic_path, atomic_write_text
from halfquad_gym.task import REWARD_WEIGHTS

if TYPE_CHECKING:
    from agents.training.vec_adapter import HalfQuadSB3VecEnv

__all__ = ["TrainConfig", "load_hyperparams", "train", "train_learners", "ALGOS", "make_env", "make_model"]


# --------------------------------------------------------------------------- building blocks
def make_env(cfg: TrainConfig, seed: int | None = None) -> Any:
    """The batched training environment (SB3 ``VecEnv`` over the native vector env, with the action history
    of ``cfg.action_history``)."""
    from agents.training.vec_adapter import ActionHistoryVecEnv, HalfQuadSB3VecEnv

    env = HalfQuadSB3VecEnv(
        cfg.n_envs,
        seed=cfg.seed if seed is None else seed,
        profile=cfg.profile,
        dt=cfg.dt,
        schedule=cfg.schedule,
        disturbance=cfg.disturbance,
        reward_weights=cfg.reward_weights,
    )
    return ActionHistoryVecEnv(env, cfg.action_history) if cfg.action_history else env


def make_model(cfg: TrainConfig, env: HalfQuadSB3VecEnv, run_dir: Path, algo: Any = None) -> Any:
    """A fresh SB3 model from the resolved hyperparameters (``algo``: another class with SB3's constructor, such
    as SBX's; default SB3's own for ``cfg.algo``)."""
    hp = schedules(copy.deepcopy(cfg.hyperparams))
    kwargs = {k: v for k, v in hp.items() if k not in NON_MODEL_KEYS}
    if algorithm(cfg.algo).action_noise and hp.get("noise_type") == "normal":
        from stable_baselines3.common.noise import NormalActionNoise

        kwargs["action_noise"] = NormalActionNoise(np.zeros(1), np.full(1, float(hp.get("noise_std", 0.1))))
    Algo = algo_class(cfg.algo) if algo is None else algo
    return Algo(
        hp.get("policy", "MlpPolicy"),
        env,
        seed=cfg.seed,
        device=cfg.device,
        verbose=0,
        tensorboard_log=str(run_dir / "tb"),
        **kwargs,
    )


def _load_init(model: Any, cfg: TrainConfig) -> None:
    """Start ``model`` from the policy weights of ``cfg.init`` (transfer learning), which must match the run.

    Same algorithm, observation (action history included) and network; only the
    policy's weights are taken (its optimizer starts afresh, as does an off-policy replay
    buffer), so the run trains on its own profile from there.
    """
    from agents.policies.agent import load_agent
    from agents.policies.loading import agent_path

    src = load_agent(agent_path(str(cfg.init)))
    mismatch = [
        f"{k} {getattr(src.config, k)!r} (this run: {getattr(cfg, k)!r})"
        for k in ("algo", "action_history", "dt")
        if getattr(src.config, k) != getattr(cfg, k)
    ]
    if mismatch:
        raise ValueError(
            f"--init {cfg.init}: the agent differs from this run in "
            + "; ".join(mismatch)
            + "; give the same --algo and --action-history"
        )
    try:
        model.policy.load_state_dict(src.model.policy.state_dict())
    except RuntimeError as exc:
        raise ValueError(
            f"--init {cfg.init}: its network does not match this run's ({exc}); use its hyperparameter file (net_arch)"
        ) from None


def checked_model(cfg: TrainConfig, env: Any, run_dir: Path) -> Any:
    """The model, where SB3 takes the hyperparameters; else ``ValueError`` (the environment closed) before the
    run directory exists."""
    try:
        return make_model(cfg, env, run_dir)
    except (ValueError, TypeError, AssertionError) as exc:
        env.close()
        raise ValueError(f"{cfg.algo} rejects the hyperparameters {cfg.hyperparams}: {exc}") from None


def _callbacks(
    cfg: TrainConfig, run_dir: Path, t_start: float, on_eval: Any = None, average: PolicyAverage | None = None
) -> tuple[Any, Any, Any, Any]:
    """The run's SB3 callbacks, in the order they act on a step (:mod:`agents.training.callbacks`)."""
    from agents.training.callbacks import Average, Checkpoint, Progress, SpecEval

    return (
        Average(average),
        SpecEval(cfg, run_dir, t_start, on_eval, average),
        Checkpoint(cfg, run_dir, t_start, average),
        Progress(cfg.timesteps),
    )


# --------------------------------------------------------------------------- main flow
def _average(model: Any, cfg: TrainConfig) -> PolicyAverage | None:
    return PolicyAverage(model, cfg.average_steps, cfg.n_envs) if cfg.average_steps else None


@contextlib.contextmanager
def interrupts_raise() -> Iterator[None]:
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
            raise ValueError(
                f"{run_dir} was trained by the JAX engine, whose training state lives in its compiled "
                "program: it cannot be resumed; train again (its model.npz is kept)"
            )
        if (run_dir / LEARNERS_FILE).exists():
            raise ValueError(
                f"{run_dir} kept one of several learners; resume one of them: --resume "
                f"{run_dir / 'learner-1'} (each learner-K folder is a run of its own)"
            )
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
            print(
                f"warning: no evaluation runs within {cfg.timesteps} steps (--eval-freq {cfg.eval_freq}); "
                "best_model.zip will be the final model",
                file=sys.stderr,
            )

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
        model = checked_model(cfg, env, run_dir)
        if cfg.init:
            try:
                _load_init(model, cfg)
            except BaseException:
                env.close()
                raise
        average = _average(model, cfg)
        run_dir.mkdir(parents=True, exist_ok=False)
        print(
            f"training {cfg.algo} on {ENV_ID} ({cfg.profile}) for {cfg.timesteps} steps -> {run_dir}", file=sys.stderr
        )
        print_randomization(cfg.profile)
        if cfg.disturbance:
            from halfquad_gym.disturbances import describe, make_disturbances

            print(f"every training episode meets: {describe(make_disturbances(cfg.disturbance))}", file=sys.stderr)
        if cfg.reward_weights:
            print(f"reward shaped for training: {cfg.reward_weights} (the task's: {REWARD_WEIGHTS})", file=sys.stderr)
        if cfg.action_history:
            print(
                f"the policy sees its last {cfg.action_history} commands before prev_action (--action-history)",
                file=sys.stderr,
            )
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
        with interrupts_raise():
            if remaining > 0:
                model.learn(
                    remaining, callback=CallbackList(callbacks), reset_num_timesteps=not resume, tb_log_name="tb"
                )
    except KeyboardInterrupt:
        save_run(model, cfg, run_dir, t_start, average)
        print(
            f"\ninterrupted at {model.num_timesteps} steps; saved model, replay buffer and config in {run_dir}"
            f"\nresume with: python train.py --resume {run_dir}",
            file=sys.stderr,
        )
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
    checked_model(cfg, env, run_dir)  # what SB3 refuses fails here, once, before anything is written
    env.close()
    cfg.run_dir = str(run_dir)
    run_dir.mkdir(parents=True, exist_ok=False)
    cfg.save(run_dir / "config.yaml")
    n = cfg.learners
    seeds = [learner_seed(cfg.seed, k) for k in range(1, n + 1)]
    dirs = [run_dir / f"learner-{k}" for k in range(1, n + 1)]
    print(
        f"training {n} {cfg.algo} learners on {ENV_ID} ({cfg.profile}) for {cfg.timesteps} steps -> {run_dir}\n"
        f"side by side, from seeds {', '.join(map(str, seeds))}; the first at spec on validation is kept",
        file=sys.stderr,
    )
    t0 = time.time()
    ctx = mp.get_context("spawn")  # a fresh interpreter each: torch and the envs start clean
    procs = [
        ctx.Process(target=_learner_process, args=(replace(cfg, learners=1, seed=s, run_dir=""), d))
        for s, d in zip(seeds, dirs, strict=True)
    ]

    def end(alive: list[Any]) -> None:
        for p in alive:
            if p.pid is not None and p.is_alive():
                os.kill(p.pid, signal.SIGINT)  # the learner saves its model and ends, as on Ctrl-C
        for p in alive:
            if p.pid is not None:
                p.join()

    try:
        with interrupts_raise():
            for p in procs:
                p.start()
            choice = _watch(procs, dirs, seeds, poll_s)
    except KeyboardInterrupt:
        end(procs)
        print(
            f"\ninterrupted; every learner saved its model in its folder {run_dir}/learner-K, a run directory "
            "of its own (resume one with python train.py --resume DIR)",
            file=sys.stderr,
        )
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
