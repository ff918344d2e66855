"""Brax's PPO trainer on the task, beside the JAX engine's (rejax's) PPO, in one run on this machine.

Issue 30 asks for the JAX learner to be chosen by measurement among rejax, Brax's trainers and SBX.
This script measures Brax (``brax.training.agents.ppo``) on the same training bank as the JAX engine
(:func:`agents.training.jax_engine.training_bank`), through a small Brax ``Env`` adapter of the task's JAX core
(:class:`halfquad_gym.jax_env.JaxYaw`), with the engine's PPO recipe mapped onto Brax's knobs:

* 32 envs, rollouts of 256 steps (Brax: ``unroll_length=256``, ``batch_size * num_minibatches = 32``
  rollouts per update, so 8 192 steps), 16 minibatches of 512 steps, 10 epochs;
* lr 3e-4, gamma 0.98, GAE 0.95, clip 0.2, no entropy, value coefficient 0.5, gradient clip 0.5;
* 64 x 64 tanh networks for the policy and the value, observations as the task gives them;
* 983 040 steps, an evaluation every 24 576 (40 epochs), as the engine's recipe.

Brax's policy differs in one way that cannot be mapped: its Gaussian's scale is an output of the
network, squashed by ``tanh`` (``NormalTanhDistribution``), where SB3 and rejax learn one state-free
log standard deviation and clip.  Its deterministic action is ``tanh`` of the mean, which exports to
:class:`agents.policies.mlp.MlpPolicy` with ``squash=True``.

Each evaluation exports the policy to numpy and scores it with the numpy protocol and the validation
suite (:func:`agents.training.evaluations.score_policy`), as every engine's evaluations are.  Brax waits for
them (its ``policy_params_fn`` runs between its compiled epochs), where the engine overlaps them with
training, so the script also reports Brax's time without them.

Both trainers run in a cold process, one after the other (seed 0, ``lab``): the wall time from the
launch to the first evaluation of a stable 7/7 (``agents.commands.report.stable_from``), and of the whole run.

Needs the ``jax-train`` extra and Brax (``pip install brax``; it brings MuJoCo, which the task does
not use).

    python benchmarks/bench_brax.py [--timesteps 983040] [--seed 0] [--parts brax rejax]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from agents.commands.report import stable_from


# --------------------------------------------------------------------------- the adapter
def brax_env(bank: Any) -> Any:
    """The task on ``bank`` as a Brax ``Env``: one plant per call (Brax's ``VmapWrapper`` batches it).

    It resets itself where an episode ends, on a random episode of the bank, as the gymnax adapter
    does; ``done`` is the truncation after ``bank.n_steps`` periods (the task has no terminal state),
    and ``info`` carries what Brax's PPO reads (``truncation``, ``episode_done``, ``episode_metrics``).
    """
    import jax
    import jax.numpy as jnp
    from brax.envs.base import Env, State

    from halfquad_gym.jax_env import JaxYaw
    from halfquad_gym.task import OBS_NAMES

    yaw = JaxYaw(bank)

    class BraxYaw(Env):
        def _start(self, key: Any) -> Any:
            return yaw.initial(yaw.params, jax.random.randint(key, (), 0, yaw.num_episodes))

        def _wrap(self, s: Any, key: Any, reward: Any, done: Any) -> State:
            done = done.astype(jnp.float32)
            info = {"key": key, "truncation": done, "episode_done": done, "episode_metrics": {}}
            return State(
                pipeline_state=s,
                obs=yaw.observation(s).astype(jnp.float32),
                reward=reward.astype(jnp.float32),
                done=done,
                metrics={},
                info=info,
            )

        def reset(self, rng: Any) -> State:
            key, sub = jax.random.split(rng)
            return self._wrap(self._start(sub), key, jnp.zeros(()), jnp.zeros((), bool))

        def step(self, state: State, action: Any) -> State:
            new, done = yaw.step(yaw.params, state.pipeline_state, jnp.reshape(action, ()))
            key, sub = jax.random.split(state.info["key"])
            fresh = self._start(sub)
            nxt = jax.tree_util.tree_map(lambda a, b: jnp.where(done, a, b), fresh, new)
            return self._wrap(nxt, key, new.reward, done)

        @property
        def observation_size(self) -> int:
            return len(OBS_NAMES)

        @property
        def action_size(self) -> int:
            return 1

        @property
        def backend(self) -> str:
            return "jax"

    return BraxYaw()


def export(params: Any, dt: float) -> Any:
    """Brax's PPO policy network as a numpy :class:`~agents.policies.mlp.MlpPolicy`: its hidden layers,
    and of the last layer only the mean's half (``tanh`` of it is the deterministic action)."""
    import numpy as np

    from agents.policies.mlp import MlpPolicy

    p = params[1]["params"]
    layers = [p[k] for k in sorted(p, key=lambda k: int(k.split("_")[1]))]
    weights = [np.asarray(x["kernel"], dtype=np.float64) for x in layers]
    biases = [np.asarray(x["bias"], dtype=np.float64) for x in layers]
    n = weights[-1].shape[1] // 2  # (loc, scale) per action
    weights[-1], biases[-1] = weights[-1][:, :n], biases[-1][:n]
    return MlpPolicy(weights, biases, "tanh", np.zeros(n), dt, squash=True)


# --------------------------------------------------------------------------- the Brax worker
def _replicate_shim() -> None:
    """Brax 0.14.2's trainers call ``jax.device_put_replicated``, which JAX 0.10 removed; put back its
    one-host meaning (a leading axis of one copy per device), as JAX's pmap migration guide replaces it."""
    import jax
    import jax.numpy as jnp

    def device_put_replicated(x: Any, devices: list) -> Any:
        stacked = jax.tree_util.tree_map(lambda a: jnp.stack([jnp.asarray(a)] * len(devices)), x)
        return jax.device_put(stacked, devices[0]) if len(devices) == 1 else stacked

    try:
        jax.device_put_replicated  # noqa: B018  (present on JAX before 0.10)
    except AttributeError:
        jax.device_put_replicated = device_put_replicated


def worker(seed: int, timesteps: int, out: Path, launched: float) -> None:
    """Train Brax's PPO and write its evaluations (with their epoch clocks) to ``out``."""
    import functools

    from brax.envs.wrappers.training import VmapWrapper
    from brax.training.agents.ppo import networks as ppo_networks
    from brax.training.agents.ppo import train as ppo
    from flax import linen

    from agents.training.config import TrainConfig
    from agents.training.evaluations import evaluation_entry, evaluation_line, score_policy
    from agents.training.jax_engine import training_bank

    _replicate_shim()
    cfg = TrainConfig(algo="ppo", engine="jax", seed=seed, timesteps=timesteps)
    env = brax_env(training_bank(cfg))
    evals: list[dict[str, Any]] = []
    scoring = [0.0]
    marks = {"first_params": None}

    def on_params(step: int, make_policy: Any, params: Any) -> None:
        t0 = time.time()
        if marks["first_params"] is None:
            marks["first_params"] = t0 - launched  # imports, the bank and the networks: training starts
        if step == 0:
            return
        s, lab, val = score_policy(export(params, cfg.dt), cfg)
        e = evaluation_entry(step, launched, s, lab, val, "validation")
        evals.append(e)
        print(evaluation_line(e, False, "brax "), flush=True)
        scoring[0] += time.time() - t0

    network = functools.partial(
        ppo_networks.make_ppo_networks,
        policy_hidden_layer_sizes=(64, 64),
        value_hidden_layer_sizes=(64, 64),
        activation=linen.tanh,
    )
    ppo.train(
        environment=env,
        num_timesteps=timesteps,
        episode_length=1000,
        num_envs=32,
        unroll_length=256,
        batch_size=2,
        num_minibatches=16,
        num_updates_per_batch=10,
        learning_rate=3e-4,
        discounting=0.98,
        gae_lambda=0.95,
        clipping_epsilon=0.2,
        entropy_cost=0.0,
        vf_loss_coefficient=0.5,
        max_grad_norm=0.5,
        normalize_observations=False,
        reward_scaling=1.0,
        network_factory=network,
        seed=seed,
        num_evals=timesteps // 24576 + 1,
        run_evals=False,
        use_pmap_on_reset=False,
        wrap_env_fn=lambda env, **kw: VmapWrapper(env),
        policy_params_fn=on_params,
    )
    out.write_text(
        json.dumps(
            {
                "evals": evals,
                "scoring_s": scoring[0],
                "whole_s": time.time() - launched,
                "first_params_s": marks["first_params"],
            }
        )
    )


# --------------------------------------------------------------------------- the parent
def _brax(seed: int, timesteps: int) -> dict[str, Any]:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "brax.json"
        launched = time.time()
        cmd = [
            sys.executable,
            __file__,
            "--worker",
            str(out),
            "--seed",
            str(seed),
            "--timesteps",
            str(timesteps),
            "--launched",
            repr(launched),
        ]
        subprocess.run(cmd, check=True, env={**os.environ, "OMP_NUM_THREADS": "1"})
        res = json.loads(out.read_text())
    st = stable_from(res["evals"])
    last = res["evals"][-1]
    return {
        "trainer": "brax ppo",
        "stable_s": st["clock"] - launched if st else None,
        "stable_steps": st["timesteps"] if st else None,
        "whole_s": res["whole_s"],
        "without_scoring_s": res["whole_s"] - res["scoring_s"],
        "first_epoch_s": res["first_params_s"],
        "final_passed": f"{last['passed']}/{last['tests']}",
        "passes": [e["passed"] for e in res["evals"]],
    }


def _rejax(seed: int) -> dict[str, Any]:
    from bench_jax_train import _runs, _train  # (this folder is on sys.path when run as a script)

    with tempfile.TemporaryDirectory() as tmp:
        launched = time.time()
        _train("jax", "ppo", tmp, seed=seed).wait()
        whole = time.time() - launched
        run = _runs(tmp)[0]
    st = stable_from(run["evals"])
    return {
        "trainer": "rejax ppo (--engine jax)",
        "stable_s": st["clock"] - launched if st else None,
        "stable_steps": st["timesteps"] if st else None,
        "whole_s": whole,
        "without_scoring_s": None,
        "first_epoch_s": None,
        "final_passed": f"{run['final']}/7",
        "passes": [e["passed"] for e in run["evals"]],
    }


def _fmt(x: float | None) -> str:
    return "never" if x is None else f"{x:.2f}"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--timesteps", type=int, default=983_040)
    p.add_argument("--parts", nargs="+", choices=("brax", "rejax"), default=["brax", "rejax"])
    p.add_argument("--worker", type=Path, help=argparse.SUPPRESS)
    p.add_argument("--launched", type=float, help=argparse.SUPPRESS)
    a = p.parse_args()
    if a.worker is not None:
        worker(a.seed, a.timesteps, a.worker, a.launched)
        return
    rows = [_brax(a.seed, a.timesteps) if part == "brax" else _rejax(a.seed) for part in a.parts]
    print(f"\nPPO, seed {a.seed}, lab, cold process to a stable 7/7 (s):")
    print(
        "| trainer | stable 7/7 at (s) | at steps | whole run (s) | without the evaluations (s) "
        "| set-up (s) | final model |"
    )
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['trainer']} | {_fmt(r['stable_s'])} | {r['stable_steps'] or '-'} | {r['whole_s']:.1f} "
            f"| {_fmt(r['without_scoring_s']) if r['without_scoring_s'] else '-'} "
            f"| {_fmt(r['first_epoch_s']) if r['first_epoch_s'] else '-'} | {r['final_passed']} |"
        )
    for r in rows:
        print(f"{r['trainer']}: passes per evaluation {r['passes']}")


if __name__ == "__main__":
    main()
