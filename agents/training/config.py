"""Training configuration: the algorithm table, hyperparameter files and ``TrainConfig``.

Everything that loading a trained agent needs as well as training it, so that
:mod:`agents.policies.agent` does not depend on :mod:`agents.training.sb3`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import yaml

from agents.training.algos import ALGOS, algorithm
from agents.training.evaluations import STOP_AFTER, STOP_SHARE, StopRule, check_share
from agents.training.grammar import apply_overrides
from halfquad_gym import ENV_ID
from halfquad_gym.disturbances import make_disturbances
from halfquad_gym.fileio import atomic_write_text
from halfquad_gym.params import PROFILES, get_profile, is_profile_file
from halfquad_gym.suites import N_VALIDATION_PLANTS, check_validation_plants
from halfquad_gym.task import RewardWeights

__all__ = [
    "ALGOS",
    "SELECT_ON",
    "check_seed",
    "TRAINING_REWARD_WEIGHTS",
    "HYPERPARAMS_DIR",
    "TrainConfig",
    "ENGINES",
    "default_action_history",
    "LAG_RECIPE",
    "load_hyperparams",
    "algo_class",
]

#: what trains: SB3 in PyTorch, or rejax under jit (agents.training.jax_engine)
ENGINES = ("sb3", "jax")
#: the suites that can rank the evaluations for best_model.zip (see TrainConfig.select_on)
SELECT_ON = ("validation", "protocol")
HYPERPARAMS_DIR = Path(__file__).parents[1] / "hyperparams"
#: the reward weights that training uses unless told otherwise (``--reward-weights``): effort is paid again
#: where the precision bonus is, so that the policy lets go of the voltage once it has arrived instead of
#: creeping on through the static friction, which moves its peak to the end of the record; and the yaw past
#: the setpoint is paid for, which the PO spec counts and the task's symmetric terms hardly do
TRAINING_REWARD_WEIGHTS = {"hold": 0.25, "overshoot": 0.1}
#: the horizon of the policy-weight average that training evaluates and hands back unless told otherwise
#: (``--average-steps``), environment steps: about 4 evaluations
AVERAGE_STEPS = 20000
#: keys of the zoo files that are not constructor arguments of the algorithm
NON_MODEL_KEYS = {"n_timesteps", "policy", "n_envs", "noise_type", "noise_std", "normalize"}


#: training's defaults on a plant with a rotor lag (an Aero 2) where ``--algo`` and ``--timesteps`` are not
#: given: PPO for 800 000 steps, with the action history of :func:`default_action_history`.  Measured on
#: ``aero2`` over seeds 0 to 4 (docs/results/training-studies.md): best models 7/7 on every seed, final models
#: on 4 of 5; SAC with the same history reached 4/7 in its 300 000 steps, and PPO's 400 000 left 5/7
LAG_RECIPE = {"algo": "ppo", "timesteps": 800_000}

#: the learners that ``python train.py`` (the SB3 engine) trains side by side, the one that validation prefers
#: kept (agents.training.learners): chosen on the tuning seeds 100 to 119, where one learner reached 7/7 on 16
#: of 20 seeds and the pairs of them on 168 of 190 (docs/results/training-studies.md, "Two learners: how they
#: were chosen")
LEARNERS = 2


def has_lag(profile: str) -> bool:
    """True when the profile's nominal plant has a rotor lag."""
    return get_profile(profile).nominal.thrust_lag > 0


def default_action_history(profile: str, dt: float) -> int:
    """Training's action history on a profile: the periods its nominal rotor lag spans (0 without a lag).

    An Aero 2's 0.16 s at 50 Hz is 8 periods; ``lab``, ``randomized`` and ``ideal`` have no
    nominal lag, so their training is unchanged.
    """
    from agents.policies.action_history import MAX_HISTORY

    lag = get_profile(profile).nominal.thrust_lag
    return min(MAX_HISTORY, math.ceil(lag / dt - 1e-9)) if lag > 0 else 0


def load_hyperparams(algo: str, path: str | Path | None = None, overrides: list[str] | None = None) -> dict:
    """Hyperparameters for ``algo`` from an rl-zoo3-style YAML file, with ``key=value`` overrides.

    Values of overrides are read as :func:`~agents.training.grammar.parse_value` reads them
    (``learning_rate=3e-4``, ``policy_kwargs={net_arch: [32, 32]}``).
    """
    algorithm(algo)  # names the valid ones
    path = Path(path) if path else HYPERPARAMS_DIR / f"{algo}.yml"
    if not path.exists():
        raise FileNotFoundError(f"no hyperparameter file {path}")
    data = yaml.safe_load(path.read_text()) or {}
    if ENV_ID not in data:
        raise ValueError(f"{path} has no entry for {ENV_ID}; top-level keys must be env ids (rl-zoo3 layout)")
    return apply_overrides(dict(data[ENV_ID]), overrides)


# --------------------------------------------------------------------------- one source for the options
# Each option of a run is a TrainConfig field whose metadata holds its check and its command-line flag:
# TrainConfig.validate runs the checks, and agents.commands.args.add_config_flags makes train's and sweep's
# flags from them.
def _positive_int(v: Any) -> None:
    if isinstance(v, bool) or not isinstance(v, int) or v < 1:
        raise ValueError(f"must be a positive integer, got {v!r}")


def _steps_or_off(v: Any) -> None:
    if isinstance(v, bool) or not isinstance(v, int) or v < 0:
        raise ValueError(f"must be an integer >= 0 (0: off), got {v!r}")


def check_seed(v: Any) -> None:
    """A Gymnasium and numpy seed: an integer in [0, 2**32); ``ValueError`` says so."""
    if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v < 2**32:
        raise ValueError(f"must be an integer in [0, 2**32), got {v!r}")


def _one_of(allowed: tuple[str, ...]) -> Callable[[Any], None]:
    def check(v: Any) -> None:
        if v not in allowed:
            raise ValueError(f"must be one of {list(allowed)}, got {v!r}")

    return check


def _profile(v: Any) -> None:
    if not isinstance(v, str) or (v not in PROFILES and not is_profile_file(v)):
        raise ValueError(f"must be one of {sorted(PROFILES)} or a *.json profile file, got {v!r}")
    if is_profile_file(v):
        if not Path(v).is_file():
            raise ValueError(f"must name an existing profile file: no such file {v!r}")
        get_profile(v)  # the file holds a valid plant (its own error says what is wrong)


def _device(v: Any) -> None:
    if not isinstance(v, str) or (v not in ("cpu", "cuda", "auto") and not v.startswith("cuda:")):
        raise ValueError(f"must be cpu, cuda, cuda:N or auto, got {v!r}")


def _history(v: Any) -> None:
    from agents.policies.action_history import MAX_HISTORY

    if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= MAX_HISTORY:
        raise ValueError(f"must be an integer in [0, {MAX_HISTORY}] periods (0: none), got {v!r}")


def _option(
    default: Any, check: Callable[[Any], None] | None = None, flag: str | None = None, **argparse_kw: Any
) -> Any:
    """A TrainConfig field: its default, its check (``ValueError`` saying what is allowed) and, where ``flag``
    is its help (``{default}`` in it reads the default), the command-line flag ``--field-name`` (with
    ``argparse_kw``: ``type``, ``metavar``)."""
    meta = {"check": check, "help": flag and flag.replace("{default}", str(default)), "argparse": argparse_kw}
    return field(default=default, metadata=meta)


@dataclass
class TrainConfig:
    """Everything needed to reproduce a run (saved as ``config.yaml``)."""

    algo: str = _option(
        "sac",
        _one_of(ALGOS),
        "algorithm (default sac; ppo on a profile with a rotor lag, for "
        f"{LAG_RECIPE['timesteps']} steps: agents.training.config.LAG_RECIPE)",
        choices=ALGOS,
    )
    timesteps: int = _option(
        60000, _positive_int, "total environment steps (default: the hyperparameter file's)", type=int
    )
    seed: int = _option(0, check_seed, "seed (default 0)", type=int)
    profile: str = _option(
        "lab",
        _profile,
        f"plant profile to train on: a profile name or a *.json profile file (default lab; names: {sorted(PROFILES)})",
    )
    n_envs: int = _option(4, _positive_int, "parallel plants (default: the hyperparameter file's)", type=int)
    dt: float = 0.02
    #: the schedule of the training episodes' references (``reference`` before version 13)
    schedule: str = "random_steps"
    device: str = _option("cpu", _device, "cpu (default), cuda, cuda:N or auto")
    eval_freq: int = _option(
        5000, _steps_or_off, "environment steps between spec evaluations (default {default}; 0: off)", type=int
    )
    checkpoint_freq: int = _option(
        40000, _steps_or_off, "environment steps between checkpoints (default {default}; 0: off)", type=int
    )
    threads: int = _option(
        1,
        _positive_int,
        "torch threads (default 1: these networks are small, and two trainings "
        "side by side on 2 cores slow each other down with more)",
        type=int,
    )
    wall_s: float = 0.0  # training wall time so far, s (continues across --resume)
    out: str = _option("runs", None, "parent directory of the run directory (default runs)")
    run_dir: str = ""
    hyperparams: dict[str, Any] = field(default_factory=dict)
    #: the environment the run trains on (configs before version 3 trained on HalfQuadYaw-v0)
    env_id: str = ENV_ID
    #: the suite that ranks the periodic evaluations for best_model.zip: "validation", which shares no case
    #: with the scored protocol (halfquad_gym.benchmark.run_validation); or "protocol", the protocol itself
    #: (runs before version 4; versions 9 to 12 named it "lab", the name of a profile)
    select_on: str = _option(
        "validation",
        _one_of(SELECT_ON),
        "the suite that picks best_model.zip: validation "
        "(default), which shares no case with the protocol that scores it; or protocol, the "
        "protocol's scored tests themselves",
        choices=SELECT_ON,
        old_values={"lab": "protocol"},
    )
    #: plants the validation suite draws beside the nominal (halfquad_gym.suites.validation_plants): more
    #: see more of a randomised profile's spread, at the cost of each evaluation's time
    validation_plants: int = _option(
        N_VALIDATION_PLANTS,
        check_validation_plants,
        "plants the validation suite draws from the profile's spread beside its nominal "
        "(default {default}; each adds 13 tests to every evaluation): more of them rank "
        "the checkpoints on more of a randomised profile",
        type=int,
        metavar="N",
    )
    #: disturbances of every training episode, in their dict form (halfquad_gym.disturbances), or None
    disturbance: list[dict[str, Any]] | None = None
    #: reward weights of the training environment that differ from the task's (halfquad_gym.task.RewardWeights),
    #: or None: the task's own.  The default pays effort again near the setpoint and the yaw past it
    #: (TRAINING_REWARD_WEIGHTS).
    #: Scores never use the reward, so they stay comparable.
    reward_weights: dict[str, float] | None = field(default_factory=lambda: dict(TRAINING_REWARD_WEIGHTS))
    #: horizon, in environment steps, of an exponential moving average of the policy's weights (Polyak
    #: averaging), which the evaluations, best_model.zip and the final model.zip then hold; 0: off
    average_steps: int = _option(
        AVERAGE_STEPS,
        _steps_or_off,
        "evaluate, pick and hand back an exponential moving "
        "average of the policy's weights over about N environment steps (Polyak "
        "averaging; default {default}; 0: the weights as trained)",
        type=int,
        metavar="N",
    )
    #: past commands (before the observation's prev_action) appended to the policy's observation, periods
    #: (agents.policies.action_history): what an Aero 2's rotors, 8 periods behind the voltage, still answer to; 0: none
    action_history: int = _option(
        0,
        _history,
        "append the K commands before prev_action to the policy's "
        "observation (agents.policies.action_history): a plant with a rotor lag (an Aero 2's 0.16 s is 8 "
        "periods) still answers to them; default: the periods of the profile's nominal "
        "lag (0 without one)",
        type=int,
        metavar="K",
    )
    #: the trained agent whose policy weights the run starts from (a .zip path, or a shipped agent's name:
    #: pretrained, pretrained-aero2), or None: a fresh policy (transfer to a user's own Aero)
    init: str | None = None
    #: what trains: "sb3" (Stable-Baselines3 in PyTorch) or "jax" (rejax under jit, agents.training.jax_engine; its
    #: models are .npz files that predict with numpy)
    engine: str = _option(
        "sb3",
        _one_of(ENGINES),
        "what trains: sb3 (default; Stable-Baselines3 in PyTorch) or jax "
        "(rejax under jit, on the JAX environment: the jax-train extra; its recipes are "
        "agents/hyperparams/jax.yml, PPO by default)",
        choices=ENGINES,
    )
    #: the stop at spec (agents.training.evaluations.StopRule): training stops once this many evaluations in a
    #: row pass at least stop_share of the validation's tests, and the model then held is the final one; 0: off
    stop_after: int = _option(
        STOP_AFTER,
        _steps_or_off,
        "stop once N evaluations in a row are at spec on validation, the model then held being the final "
        "model (default {default}; 0: train to the budget)",
        type=int,
        metavar="N",
    )
    #: the share of the validation's tests that an evaluation at spec passes (see stop_after)
    stop_share: float = _option(
        STOP_SHARE,
        check_share,
        "the share of the validation's tests that counts as at spec for the stop (default {default})",
        type=float,
        metavar="F",
    )
    #: several learners from several seeds, side by side, one kept (agents.training.learners): the SB3 main job
    #: trains LEARNERS; a config is one learner unless it says otherwise
    learners: int = _option(
        1,
        _positive_int,
        "learners trained side by side from seeds derived from --seed, the one that validation prefers kept "
        f"(default {LEARNERS} with --engine sb3, one per core on 2 cores; 1: one learner, the seed itself)",
        type=int,
        metavar="N",
    )
    #: 2: eval_freq and checkpoint_freq count environment steps (1: vector steps); 3: env_id recorded;
    #: 4: validation recorded; 5: reward weights recorded; 6: action history recorded; 7: init recorded;
    #: 8: engine recorded; 9: select_on names a suite (was validation: suite | protocol); 10: validation_plants
    #: recorded (3 before); 11: the stop at spec recorded (runs before it trained to their budget); 12: learners
    #: recorded (runs before it trained one); 13: select_on "protocol" (was "lab"), reference is schedule
    version: int = 13

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first invalid field and what is allowed."""
        if self.env_id != ENV_ID:
            raise ValueError(
                f"the run was trained on {self.env_id}, whose observation this version no longer has; it trains "
                f"and runs {ENV_ID} (see its Version History): retrain with python train.py"
            )
        for f in fields(self):
            check = f.metadata.get("check")
            if check is not None:
                try:
                    check(getattr(self, f.name))
                except ValueError as exc:
                    raise ValueError(f"{f.name} {exc}") from None
        StopRule(self.stop_after, self.stop_share)  # names what is wrong
        make_disturbances(self.disturbance)
        RewardWeights.make(self.reward_weights)

    def check_device(self) -> None:
        """A CUDA device must exist (SB3 would fall back to the CPU without a word)."""
        if self.device.startswith("cuda"):
            import torch

            if not torch.cuda.is_available():
                raise ValueError(f"--device {self.device}: no CUDA device is available here; use --device cpu")

    def check_hyperparams(self) -> None:
        """Every hyperparameter is a constructor argument of the algorithm (or a zoo-only key)."""
        import inspect

        params = inspect.signature(algo_class(self.algo).__init__).parameters
        public = {k for k in params if not k.startswith("_")}  # SB3's _init_setup_model is not a hyperparameter
        allowed = sorted((public - {"self", "policy", "env"}) | NON_MODEL_KEYS)
        unknown = sorted(set(self.hyperparams) - set(allowed))
        if unknown:
            raise ValueError(f"unknown {self.algo} hyperparameter(s) {unknown}; allowed: {allowed}")

    def save(self, path: Path) -> None:
        """Write ``config.yaml``, atomically."""
        atomic_write_text(path, yaml.safe_dump(asdict(self), sort_keys=False))

    @classmethod
    def load(cls, path: Path) -> TrainConfig:
        """Read and validate a saved ``config.yaml``."""
        try:
            data = yaml.safe_load(Path(path).read_text())
        except yaml.YAMLError as exc:
            raise ValueError(f"{path}: not a valid config.yaml ({type(exc).__name__}: {exc})") from None
        if not isinstance(data, dict):
            raise ValueError(f"{path}: not a training config (a YAML mapping of TrainConfig fields)")
        known = set(cls.__dataclass_fields__) | ({"validation"} if data.get("version", 1) < 9 else set())
        known |= {"reference"} if data.get("version", 1) < 13 else set()
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"{path}: unknown config key(s) {unknown}")
        if data.get("version", 1) == 1:  # frequencies were vector steps
            n = int(data.get("n_envs", 1))
            for k in ("eval_freq", "checkpoint_freq"):
                if k in data:
                    data[k] = int(data[k]) * n
            data["version"] = 2
        if data["version"] == 2:  # before env ids were recorded: every run trained on v0
            data.setdefault("env_id", "HalfQuadYaw-v0")
            data["version"] = 3
        if data["version"] == 3:  # before the validation suite: best_model.zip was ranked on the protocol
            data.setdefault("validation", "protocol")
            data["version"] = 4
        if data["version"] == 4:  # before reward shaping: every run trained on the task's reward
            data.setdefault("reward_weights", None)
            data.setdefault("average_steps", 0)  # nor averaged
            data["version"] = 5
        if data["version"] == 5:  # before the action history: the task's observation alone
            data.setdefault("action_history", 0)
            data["version"] = 6
        if data["version"] == 6:  # before --init: every run started from a fresh policy
            data.setdefault("init", None)
            data["version"] = 7
        if data["version"] == 7:  # before the JAX engine: every run trained with SB3
            data.setdefault("engine", "sb3")
            data["version"] = 8
        if data["version"] == 8:  # the field that names the suite ranking best_model.zip was validation: suite|protocol
            old = data.pop("validation", "suite")
            data["select_on"] = {"suite": "validation"}.get(old, old)
            data["version"] = 9
        if data["version"] == 9:  # before validation_plants: the validation drew 3 plants
            data.setdefault("validation_plants", 3)
            data["version"] = 10
        if data["version"] == 10:  # before the stop at spec: every run trained to its budget
            data.setdefault("stop_after", 0)
            data["version"] = 11
        if data["version"] == 11:  # before several learners: every run trained one
            data.setdefault("learners", 1)
            data["version"] = 12
        if data["version"] == 12:  # select_on named the protocol "lab", the name of a profile; schedule was reference
            picked, data["schedule"] = str(data.get("select_on", "validation")), data.pop("reference", "random_steps")
            data["select_on"], data["version"] = {"lab": "protocol"}.get(picked, picked), 13
        cfg = cls(**data)
        cfg.validate()
        return cfg


class LinearSchedule:
    """rl-zoo3's ``lin_<value>``: a rate that falls linearly from ``value`` at the start to 0 at the end.

    SB3 calls it with the progress remaining (1 at the start, 0 at the end).  A class, not
    a closure, so that a saved model pickles it.
    """

    def __init__(self, initial: float) -> None:
        self.initial = float(initial)

    def __call__(self, progress_remaining: Any) -> Any:  # a float (SB3), or an array (the JAX engine)
        return progress_remaining * self.initial

    def __repr__(self) -> str:
        return f"lin_{self.initial:g}"


#: hyperparameters that take rl-zoo3's ``lin_<value>`` schedules
SCHEDULED = ("learning_rate", "clip_range")


def schedules(hp: dict[str, Any]) -> dict[str, Any]:
    """``hp`` with every ``lin_<value>`` of :data:`SCHEDULED` turned into a :class:`LinearSchedule`."""
    out = dict(hp)
    for k in SCHEDULED:
        v = out.get(k)
        if isinstance(v, str):
            try:
                if not v.startswith("lin_"):
                    raise ValueError
                out[k] = LinearSchedule(float(v.removeprefix("lin_")))
            except ValueError:
                raise ValueError(
                    f"hyperparameter {k}={v!r}: give a number or rl-zoo3's lin_<number> "
                    "(linear decay to 0), e.g. lin_0.001"
                ) from None
    return out


def algo_class(algo: str) -> Any:
    """The Stable-Baselines3 class of ``algo`` (imported on first use)."""
    return algorithm(algo).sb3_class()
