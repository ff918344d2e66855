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
import math
import signal
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from halfquad_gym import ENV_ID
from halfquad_gym.benchmark import run_protocol, run_validation
from halfquad_gym.fileio import atomic_path, atomic_write_text
from halfquad_gym.metrics import spec_text
from halfquad_gym.params import get_profile, is_profile_file
from halfquad_gym.task import REWARD_WEIGHTS

from .config import (
    ALGOS,
    LAG_RECIPE,
    NON_MODEL_KEYS,
    VALIDATIONS,
    TrainConfig,
    add_shaping_args,
    algo_class,
    default_action_history,
    has_lag,
    load_hyperparams,
    reward_weights_arg,
    schedules,
)
from .device import PROFILE_HELP, profile_arg, seed_arg

if TYPE_CHECKING:
    from .vec_adapter import HalfQuadSB3VecEnv

__all__ = ["TrainConfig", "load_hyperparams", "train", "add_parser", "ALGOS", "make_env", "make_model"]


# --------------------------------------------------------------------------- building blocks
def make_env(cfg: TrainConfig, seed: int | None = None) -> Any:
    """The batched training environment (SB3 ``VecEnv`` over the native vector env, with the action history
    of ``cfg.action_history``)."""
    from .history import ActionHistoryVecEnv
    from .vec_adapter import HalfQuadSB3VecEnv

    env = HalfQuadSB3VecEnv(cfg.n_envs, seed=cfg.seed if seed is None else seed, profile=cfg.profile,
                            dt=cfg.dt, reference=cfg.reference, disturbance=cfg.disturbance,
                            reward_weights=cfg.reward_weights)  # fmt: skip
    return ActionHistoryVecEnv(env, cfg.action_history) if cfg.action_history else env


def make_model(cfg: TrainConfig, env: HalfQuadSB3VecEnv, run_dir: Path) -> Any:
    """A fresh SB3 model from the resolved hyperparameters."""
    hp = schedules(copy.deepcopy(cfg.hyperparams))
    kwargs = {k: v for k, v in hp.items() if k not in NON_MODEL_KEYS}
    if cfg.algo == "td3" and hp.get("noise_type") == "normal":
        from stable_baselines3.common.noise import NormalActionNoise

        kwargs["action_noise"] = NormalActionNoise(np.zeros(1), np.full(1, float(hp.get("noise_std", 0.1))))
    Algo = algo_class(cfg.algo)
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


def save_model(model: Any, path: Path) -> None:
    """Save an SB3 model atomically (``model.save`` to a temporary file, then rename)."""
    with atomic_path(path, suffix=".zip") as tmp:
        model.save(tmp)


def save_replay_buffer(model: Any, path: Path) -> None:
    """Save an off-policy model's replay buffer atomically (PPO has none)."""
    if hasattr(model, "replay_buffer") and model.replay_buffer is not None:
        with atomic_path(path, suffix=".pkl") as tmp:
            model.save_replay_buffer(tmp)


def spec_score(summary: dict[str, Any]) -> tuple[int, float]:
    """Ranking of an evaluation summary: tests passing every spec, then lower mean IAE."""
    return summary["passed"], -summary["mean_iae"]


def selection_score(entry: dict[str, Any]) -> tuple[int, float]:
    """What ranks an ``evaluations.json`` entry for ``best_model.zip``: its validation score (its protocol
    score in runs from before the validation suite)."""
    return spec_score(entry.get("validation", entry))


# --------------------------------------------------------------------------- weight averaging
class PolicyAverage:
    """An exponential moving average of the weights that ``predict`` uses (Polyak averaging).

    SAC and TD3 act with their actor, PPO with its whole policy.  :meth:`update` after every
    vector step folds the current weights in with ``1 - exp(-n_envs / horizon)``; inside
    :meth:`swapped` the model holds the average, and the training weights come back after.
    :meth:`state` and :meth:`load` keep both across ``--resume``.
    """

    def __init__(self, model: Any, horizon: int, n_envs: int) -> None:
        import torch

        self.module = model.actor if hasattr(model, "actor") else model.policy
        self.keep = math.exp(-n_envs / horizon)
        with torch.no_grad():
            self.average = [p.detach().clone() for p in self.module.parameters()]

    def update(self) -> None:
        import torch

        with torch.no_grad():
            params = [p.detach() for p in self.module.parameters()]
            torch._foreach_mul_(self.average, self.keep)
            torch._foreach_add_(self.average, params, alpha=1.0 - self.keep)

    @contextlib.contextmanager
    def swapped(self) -> Iterator[None]:
        """The model with the averaged weights inside the block, its training weights after it."""
        training = [p.detach().clone() for p in self.module.parameters()]
        self._assign(self.average)
        try:
            yield
        finally:
            self._assign(training)

    def _assign(self, values: list[Any]) -> None:
        """Copy ``values`` into the module's parameters, in place."""
        import torch

        with torch.no_grad():
            for p, v in zip(self.module.parameters(), values, strict=True):
                p.copy_(v)

    def state(self) -> dict[str, Any]:
        return {"training": [p.detach().clone() for p in self.module.parameters()], "average": self.average}

    def load(self, state: dict[str, Any]) -> None:
        """Restore the training weights and the average saved by :meth:`state`."""
        params = list(self.module.parameters())
        if len(state["average"]) != len(params) or any(
            a.shape != p.shape for a, p in zip(state["average"], params, strict=True)
        ):
            raise ValueError("average.pt does not match the model's policy: it belongs to another run")
        self._assign(state["training"])
        self.average = [a.clone() for a in state["average"]]


def averaged(average: PolicyAverage | None) -> contextlib.AbstractContextManager[None]:
    """The averaged weights inside the block where the run averages them; the model as it is otherwise."""
    return average.swapped() if average else contextlib.nullcontext()


def save_average(average: PolicyAverage, path: Path) -> None:
    """The training weights and their average, atomically (what ``--resume`` needs besides model.zip)."""
    import torch

    with atomic_path(path, suffix=".pt") as tmp:
        torch.save(average.state(), tmp)


# --------------------------------------------------------------------------- callbacks
def _callbacks(cfg: TrainConfig, run_dir: Path, t_start: float, on_eval: Any = None,
               average: PolicyAverage | None = None) -> tuple[Any, Any, Any, Any]:  # fmt: skip
    from stable_baselines3.common.callbacks import BaseCallback

    from .agent import TrainedAgent

    class SpecEval(BaseCallback):
        """Every ``eval_freq`` environment steps: the validation suite and the benchmark protocol on the
        training profile; ``best_model.zip`` is the best on validation (``cfg.validation``)."""

        def __init__(self) -> None:
            super().__init__()
            self.best: tuple[int, float] | None = None
            self.history: list[dict[str, Any]] = []
            path = run_dir / "evaluations.json"
            if path.exists():
                self.history = json.loads(path.read_text())
                if self.history:
                    self.best = max(selection_score(h) for h in self.history)

        def _on_training_start(self) -> None:
            self.due = _next_multiple(self.num_timesteps, cfg.eval_freq)

        def _on_step(self) -> bool:
            if cfg.eval_freq and self.num_timesteps >= self.due:
                self.evaluate()
                self.due = _next_multiple(self.num_timesteps, cfg.eval_freq)
            return True

        def evaluate(self) -> None:
            with averaged(average):
                self._evaluate()

        def _evaluate(self) -> None:
            agent = TrainedAgent(self.model, cfg.dt, cfg)
            card = run_protocol(agent, profile=cfg.profile, dt=cfg.dt, record=False)
            lab = next(r for r in card.records if r["test"] == "lab_square")
            s = card.summary()
            val = run_validation(agent, profile=cfg.profile, dt=cfg.dt).summary() if cfg.validation == "suite" else s
            self.logger.record("eval/validation_passed", val["passed"])
            self.logger.record("eval/validation_mean_iae", val["mean_iae"])
            for k, key in (("t_p", "peak_time_s"), ("PO", "overshoot_pct"), ("e_ss", "steady_state_error_deg")):
                v = lab[key]
                self.logger.record(f"eval/lab_square_{k}", v if math.isfinite(v) else 1e3)
            self.logger.record("eval/tests_passed", s["passed"])
            self.logger.record("eval/mean_iae", s["mean_iae"])
            entry = {
                "timesteps": int(self.num_timesteps),
                "wall_s": time.time() - t_start,
                "passed": s["passed"],
                "tests": s["tests"],
                "mean_iae": s["mean_iae"],
                "lab_square_passed": bool(lab["passed"]),
                "lab_square": {k: lab[k] for k in ("peak_time_s", "overshoot_pct", "steady_state_error_deg")},
                "validation": {
                    "suite": cfg.validation,
                    "passed": val["passed"],
                    "tests": val["tests"],
                    "mean_iae": val["mean_iae"],
                },  # fmt: skip
            }
            self.history.append(entry)
            if on_eval is not None:
                on_eval(entry)
            atomic_write_text(run_dir / "evaluations.json", json.dumps(self.history, indent=1))
            score = selection_score(entry)
            better = self.best is None or score > self.best
            if better:
                self.best = score
                save_model(self.model, run_dir / "best_model.zip")
            print(
                f"[eval {self.num_timesteps:>7d} steps, {entry['wall_s']:6.0f} s] "
                f"lab_square t_p {lab['peak_time_s']:.2f} s"
                f"  PO {spec_text('overshoot_pct', lab['overshoot_pct'])} %"
                f"  e_ss {lab['steady_state_error_deg']:.2f} deg  "
                f"tests passed {s['passed']}/{s['tests']}  IAE {s['mean_iae']:.3f}  "
                f"validation {val['passed']}/{val['tests']}, IAE {val['mean_iae']:.3f}{'  (best)' if better else ''}",
                file=sys.stderr,
                flush=True,
            )

    class Checkpoint(BaseCallback):
        """Every ``checkpoint_freq`` environment steps: model, replay buffer, config (atomically)."""

        def _on_training_start(self) -> None:
            self.due = _next_multiple(self.num_timesteps, cfg.checkpoint_freq)

        def _on_step(self) -> bool:
            if cfg.checkpoint_freq and self.num_timesteps >= self.due:
                save_run(self.model, cfg, run_dir, t_start, average)
                self.due = _next_multiple(self.num_timesteps, cfg.checkpoint_freq)
            return True

    class Progress(BaseCallback):
        """A progress bar over the run's whole step count (a resumed run starts where it stopped)."""

        def _on_training_start(self) -> None:
            from tqdm.auto import tqdm

            self.bar = tqdm(total=cfg.timesteps, initial=self.num_timesteps, unit="steps", smoothing=0.05)
            self.last = self.num_timesteps

        def _on_step(self) -> bool:
            self.bar.update(self.num_timesteps - self.last)
            self.last = self.num_timesteps
            return True

        def _on_training_end(self) -> None:
            self.bar.close()

    class Average(BaseCallback):
        """Folds the weights into their average after every vector step (before the evaluations see it)."""

        def _on_step(self) -> bool:
            if average is not None:
                average.update()
            return True

    return Average(), SpecEval(), Checkpoint(), Progress()


def _next_multiple(steps: int, every: int) -> int:
    """The first multiple of ``every`` after ``steps`` (never, for ``every = 0``)."""
    return (steps // every + 1) * every if every else 2**62


def save_run(model: Any, cfg: TrainConfig, run_dir: Path, t_start: float, average: PolicyAverage | None = None) -> None:
    """Checkpoint: model, replay buffer, and the config with the wall time so far (each atomically).

    With weight averaging, ``model.zip`` holds the averaged weights (the final model) and
    ``average.pt`` the training weights with their average, for ``--resume``.
    """
    if average is not None:
        save_average(average, run_dir / "average.pt")
    with averaged(average):
        save_model(model, run_dir / "model.zip")
    save_replay_buffer(model, run_dir / "replay_buffer.pkl")
    cfg.wall_s = time.time() - t_start
    cfg.save(run_dir / "config.yaml")


# --------------------------------------------------------------------------- main flow
def _average(model: Any, cfg: TrainConfig) -> PolicyAverage | None:
    return PolicyAverage(model, cfg.average_steps, cfg.n_envs) if cfg.average_steps else None


def _run_dir(cfg: TrainConfig) -> Path:
    stamp = time.strftime("%Y%m%d-%H%M%S")
    return Path(cfg.out) / f"{ENV_ID}__{cfg.algo}__{cfg.seed}__{stamp}"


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
) -> Path:
    """Train (or resume) and score; returns the run directory.  Ctrl-C saves everything and re-raises.

    ``on_eval(entry)`` is called after every periodic evaluation with its record (as in
    ``evaluations.json``), e.g. to report it to a sweep; ``baselines=False`` skips the
    final printout beside PD and LQI (the scorecard files are still written).
    """
    import torch
    from stable_baselines3.common.callbacks import CallbackList
    from stable_baselines3.common.utils import set_random_seed

    if resume:
        run_dir = Path(resume)
        if not (run_dir / "config.yaml").exists() or not (run_dir / "model.zip").exists():
            raise FileNotFoundError(f"{run_dir} holds no checkpoint (needs config.yaml and model.zip) to resume")
        saved = TrainConfig.load(run_dir / "config.yaml")
        if cfg.timesteps:  # a new total for the resumed run
            saved.timesteps = cfg.timesteps
        cfg = saved
    else:
        cfg.validate()
        cfg.check_device()
        cfg.check_hyperparams()
        run_dir = _run_dir(cfg)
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
        try:  # SB3 checks the values; fail before the run directory exists
            model = make_model(cfg, env, run_dir)
        except (ValueError, TypeError, AssertionError) as exc:
            env.close()
            raise ValueError(f"{cfg.algo} rejects the hyperparameters {cfg.hyperparams}: {exc}") from None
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
    if not (run_dir / "best_model.zip").exists():
        with averaged(average):
            save_model(model, run_dir / "best_model.zip")
    score_run(run_dir, cfg, baselines)
    return run_dir


def score_run(run_dir: Path, cfg: TrainConfig, baselines: bool = True) -> None:
    """Score ``best_model.zip`` with the protocol; write the scorecard and plot; print it beside PD and LQI."""
    from baselines import make_baseline
    from halfquad_gym.plots import plot_step_response

    from .agent import load_agent
    from .evaluate import summary_table

    agent = load_agent(run_dir / "best_model.zip")
    nominal = get_profile(cfg.profile).nominal
    if not cfg.eval_freq:  # no evaluation ran: the best model is the final one
        picked = "the final model, no evaluations"
    else:
        picked = "best on validation" if cfg.validation == "suite" else "best on the protocol"
    card = run_protocol(agent, profile=cfg.profile, dt=cfg.dt, name=f"{cfg.algo} (best_model: {picked})")
    card.save_json(run_dir / "scorecard.json")
    card.save_markdown(run_dir / "scorecard.md")
    plot_step_response(card, run_dir / "step_response.png")
    final = run_protocol(load_agent(run_dir / "model.zip"), profile=cfg.profile, dt=cfg.dt,
                         name=f"{cfg.algo} (final model)", record=False)  # fmt: skip
    final.save_json(run_dir / "scorecard_final.json")
    if not baselines:
        return
    cards = [card, final] + [
        run_protocol(make_baseline(b, cfg.dt, nominal), profile=cfg.profile, dt=cfg.dt, name=b) for b in ("pd", "lqi")
    ]
    print()
    print(card.to_markdown())
    print()
    print(summary_table(cards))
    print(f"\nrun directory: {run_dir}")


# --------------------------------------------------------------------------- command line
#: the flags a run's config.yaml fixes: --resume continues the run as saved
RUN_FLAGS = ("algo", "seed", "profile", "n_envs", "hyperparams", "set", "device", "eval_freq", "checkpoint_freq",
             "threads", "out", "validation", "disturbance", "reward_weights", "average_steps",
             "action_history", "init")  # fmt: skip
_DEFAULTS = TrainConfig()


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--algo",
        choices=ALGOS,
        help="algorithm (default sac; ppo on a profile with a rotor lag, for "
        f"{LAG_RECIPE['timesteps']} steps: agents.config.LAG_RECIPE)",
    )
    p.add_argument("--timesteps", type=int, help="total environment steps (default: the hyperparameter file's)")
    p.add_argument("--seed", type=seed_arg, help="seed (default 0)")
    p.add_argument("--profile", type=profile_arg, help=f"{PROFILE_HELP}: the plant to train on (default lab)")
    p.add_argument("--n-envs", type=int, help="parallel plants (default: the hyperparameter file's)")
    p.add_argument("--hyperparams", help="rl-zoo3-style YAML file (default: agents/hyperparams/<algo>.yml)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a hyperparameter")
    p.add_argument("--device", help="cpu (default), cuda, cuda:N or auto")
    p.add_argument(
        "--eval-freq",
        type=int,
        help=f"environment steps between spec evaluations (default {_DEFAULTS.eval_freq}; 0: off)",
    )
    p.add_argument(
        "--checkpoint-freq",
        type=int,
        help=f"environment steps between checkpoints (default {_DEFAULTS.checkpoint_freq}; 0: off)",
    )
    p.add_argument(
        "--threads",
        type=int,
        help="torch threads (default 1: these networks are small, and two "
        "trainings side by side on 2 cores slow each other down with more)",
    )
    p.add_argument(
        "--validation",
        choices=VALIDATIONS,
        help="what picks best_model.zip: suite (default), the validation suite, which shares no case with the "
        "protocol that scores it; or protocol, the scored tests themselves",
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
    p.add_argument("--out", help="parent directory of the run directory (default runs)")
    p.add_argument("--resume", metavar="RUN_DIR", help="continue a run from its model.zip and config.yaml")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar (shown only on a terminal)")


def config_from_args(args: argparse.Namespace) -> TrainConfig:
    if args.timesteps is not None and args.timesteps <= 0:
        raise ValueError(f"--timesteps must be a positive integer, got {args.timesteps}")
    if args.n_envs is not None and args.n_envs <= 0:
        raise ValueError(f"--n-envs must be a positive integer, got {args.n_envs}")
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
        timesteps=int(args.timesteps if args.timesteps is not None else hp.get("n_timesteps", 60000)),
        seed=given("seed"),
        profile=given("profile"),
        n_envs=int(args.n_envs if args.n_envs is not None else hp.get("n_envs", 1)),
        device=given("device"),
        eval_freq=given("eval_freq"),
        checkpoint_freq=given("checkpoint_freq"),
        threads=given("threads"),
        out=given("out"),
        validation=given("validation"),
        disturbance=_disturbance_arg(args.disturbance),
        reward_weights=reward_weights_arg(args.reward_weights),
        average_steps=given("average_steps"),
        action_history=_history_arg(args),
        init=args.init,
        hyperparams=hp,
    )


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
    import json

    from halfquad_gym.disturbances import make_disturbances

    source = Path(text).read_text() if text.endswith(".json") else text
    try:
        spec = json.loads(source)
    except json.JSONDecodeError as exc:
        raise ValueError(f"--disturbance must be JSON (or a .json file): {exc}") from None
    parsed = make_disturbances(spec)
    return None if parsed is None else [d.to_dict() for d in parsed]


def run_cli(args: argparse.Namespace) -> int:
    if args.resume:
        fixed = [f"--{k.replace('_', '-')}" for k in RUN_FLAGS if getattr(args, k) not in (None, [])]
        if fixed:
            raise ValueError(f"--resume continues {args.resume} as its config.yaml says; {', '.join(fixed)} cannot "
                             "change it (only --timesteps and --no-progress can be given)")  # fmt: skip
        if args.timesteps is not None and args.timesteps <= 0:
            raise ValueError(f"--timesteps must be a positive integer, got {args.timesteps}")
        cfg = TrainConfig(timesteps=args.timesteps or 0)
    else:
        cfg = config_from_args(args)
    try:
        train(cfg, resume=args.resume, progress_bar=not args.no_progress)
    except KeyboardInterrupt:
        return 130
    return 0


def add_parser(sub: Any) -> None:
    """Add the ``train`` subcommand to the ``halfquad`` parser."""
    p = sub.add_parser("train", help="train an SB3 agent and score it (same as python train.py)")
    add_arguments(p)
    p.set_defaults(func=run_cli)
