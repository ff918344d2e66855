"""How the JAX engine's default recipe was chosen: candidates ranked on the validation suite, on tuning seeds.

Each candidate (overrides of ``agents/hyperparams/jax.yml``) trains seeds 100 to 104 in one
compiled program (``agents.training.jax_engine.train_jax``).  A candidate is ranked by its *final*
models on the validation suite (:func:`halfquad_gym.benchmark.run_validation`, which shares
no case with the protocol): the fewest validation tests passed over the seeds, then the
mean; with ``--rank steps``, by the median steps to the end of training (the stop at spec,
or the budget) among the candidates whose final models are all at spec on validation; with
``--rank time``, among the same, by the slowest seed's steps times the seconds a step of one
seed's compiled chunk takes alone (every candidate timed side by side after all the runs:
the training's own cost, without the evaluations the host runs beside it), then the median seed's: a user trains one
seed and waits for it, so the slowest seed is the wait to bound.  The
protocol's own figures are printed beside them but rank nothing, and the seeds that are
reported (0 to 9) are not used here.

python benchmarks/tune_jax_recipe.py [--algo ppo] [--seeds 100-104] [--rank steps|time] [--only NAME ...]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")

#: SAC's recipe with rejax's own time limit (a terminal state) and the actor as trained
_REJAX_PLAIN = ["bootstrap_timeouts=false", "average_steps=0"]
#: the same, with the actor averaged over about 20 000 steps
_REJAX_AVERAGED = ["bootstrap_timeouts=false", "average_steps=20000"]
#: the candidates: name -> --set overrides of the recipe
CANDIDATES: dict[str, dict[str, list[str]]] = {
    "ppo": {
        # (every candidate names average_steps, which the recipe later took; 0 is the recipe before it)
        "16 envs x 256, 400k (SB3's recipe)": [
            "num_envs=16",
            "num_minibatches=8",
            "n_timesteps=409600",
            "eval_freq=20480",
            "average_steps=0",
        ],
        "16 envs x 256, 800k": [
            "num_envs=16",
            "num_minibatches=8",
            "n_timesteps=819200",
            "eval_freq=20480",
            "average_steps=0",
        ],
        # (the chunks of 20 480 steps round up to 3 iterations of 32 x 256: 40 chunks of 24 576, 983 040 steps)
        "32 envs x 256, 983k": [
            "num_envs=32",
            "num_minibatches=16",
            "n_timesteps=983040",
            "eval_freq=24576",
            "average_steps=0",
        ],
        "64 envs x 64, 400k": [
            "num_envs=64",
            "num_steps=64",
            "num_minibatches=8",
            "n_timesteps=409600",
            "eval_freq=20480",
            "average_steps=0",
        ],
        "64 envs x 64, 800k": [
            "num_envs=64",
            "num_steps=64",
            "num_minibatches=8",
            "n_timesteps=819200",
            "eval_freq=20480",
            "average_steps=0",
        ],
        # the recipe's 32 envs x 256 and 983k steps, with the stop at spec, its actor averaged over a horizon of
        # environment steps (--rank steps: the fewest steps to the stop; "32 envs x 256, 983k" is the one without)
        "32 envs x 256, averaged over 20 000 steps": ["average_steps=20000"],
        "32 envs x 256, averaged over 50 000 steps": ["average_steps=50000"],
        "32 envs x 256, averaged over 100 000 steps (the default)": ["average_steps=100000"],
        "32 envs x 256, averaged over 200 000 steps": ["average_steps=200000"],
        # the default, averaged over 100 000 steps, with one knob more (the update-to-data ratio, the step size,
        # the horizon, more environments per update)
        "averaged, 20 epochs": ["average_steps=100000", "num_epochs=20"],
        "averaged, learning rate 0.0006": ["average_steps=100000", "learning_rate=0.0006"],
        "averaged, gamma 0.99": ["average_steps=100000", "gamma=0.99"],
        "averaged, 64 envs x 256": ["average_steps=100000", "num_envs=64", "num_minibatches=32"],
        # fewer epochs: each environment step costs less to learn from (--rank time: the fewest seconds to the stop)
        "averaged, 5 epochs": ["average_steps=100000", "num_epochs=5"],
        "averaged, 3 epochs": ["average_steps=100000", "num_epochs=3"],
        "averaged, 5 epochs, 64 envs x 256": [
            "average_steps=100000",
            "num_epochs=5",
            "num_envs=64",
            "num_minibatches=32",
        ],
        "averaged, 4 epochs, 64 envs x 256": [
            "average_steps=100000",
            "num_epochs=4",
            "num_envs=64",
            "num_minibatches=32",
        ],
        "averaged, 5 epochs, 64 envs x 128": ["average_steps=100000", "num_epochs=5", "num_envs=64", "num_steps=128"],
        "averaged, 5 epochs, 128 envs x 128": [
            "average_steps=100000",
            "num_epochs=5",
            "num_envs=128",
            "num_steps=128",
            "num_minibatches=32",
        ],
        # the step size decaying linearly to 0 over the budget (rl-zoo3's lin_, as SB3 reads it): the update late
        # in a run shrinks, against the collapses to 32 of 52 that the default's runs to the budget show
        "averaged, learning rate lin_0.0003": ["average_steps=100000", "learning_rate=lin_0.0003"],
        "averaged, learning rate lin_0.0006": ["average_steps=100000", "learning_rate=lin_0.0006"],
        "averaged, learning rate lin_0.001": ["average_steps=100000", "learning_rate=lin_0.001"],
        # a narrower first exploration (rejax's actor starts at a standard deviation of 1 on actions in [-1, 1])
        "averaged, log std -0.5": ["average_steps=100000", "log_std_init=-0.5"],
        "averaged, log std -1": ["average_steps=100000", "log_std_init=-1.0"],
        "averaged, learning rate lin_0.0015": ["average_steps=100000", "learning_rate=lin_0.0015"],
    },
    # rejax's observation normalisation cannot run here: its running statistics are float32 and jax_enable_x64
    # (the physics' float64) makes their update float64, which its scan refuses
    # (with SB3's replay sampling, agents.training.jax_engine.uniform_replay, whose cost does not grow with the buffer)
    "sac": {
        # (each candidate names both of the recipe's later knobs: bootstrap_timeouts, average_steps)
        "buffer 20 000, 200k (the recipe before)": ["buffer_size=20000", "n_timesteps=200000", *_REJAX_PLAIN],
        "buffer 100 000 (sac.yml's), 200k": ["buffer_size=100000", "n_timesteps=200000", *_REJAX_PLAIN],
        "buffer 100 000, 300k (sac.yml's)": ["buffer_size=100000", "n_timesteps=300000", *_REJAX_PLAIN],
        # the actor averaged over about 20 000 steps, as SB3's training by default (--average-steps)
        "buffer 100 000, 200k, averaged": ["buffer_size=100000", "n_timesteps=200000", *_REJAX_AVERAGED],
        "buffer 100 000, 300k, averaged": ["buffer_size=100000", "n_timesteps=300000", *_REJAX_AVERAGED],
        # the time limit stored as SB3 stores it, a truncation the critic's target bootstraps through
        "buffer 100 000, 300k, timeouts bootstrapped": ["bootstrap_timeouts=true", "average_steps=0"],
        "timeouts bootstrapped, averaged (the default)": ["bootstrap_timeouts=true", "average_steps=20000"],
        "timeouts bootstrapped, learning rate 0.0003": [
            "bootstrap_timeouts=true",
            "average_steps=0",
            "learning_rate=0.0003",
        ],
        "timeouts bootstrapped, 400k": ["bootstrap_timeouts=true", "average_steps=0", "n_timesteps=400000"],
    },
    "td3": {
        # (the first three were measured under rejax's replay sampling, the first of them the default then: this
        # script now runs them under SB3's, agents.training.jax_engine.uniform_replay, as the rest; every candidate
        # names average_steps, which the recipe later took)
        "64 x 64, exploration 0.2, 300k": ["buffer_size=20000", "average_steps=0"],
        "64 x 64, exploration 0.1, 200k (td3.yml's noise)": [
            "exploration_noise=0.1",
            "n_timesteps=200000",
            "average_steps=0",
        ],
        "256 x 256 (SB3's net_arch), relu, exploration 0.1, 200k": [
            "hidden_layer_sizes=[256, 256]",
            "critic_kwargs={activation: relu}",
            "exploration_noise=0.1",
            "n_timesteps=200000",
            "average_steps=0",
        ],
        "64 x 64, exploration 0.2, 300k, SB3's sampling": ["buffer_size=20000", "average_steps=0"],
        "64 x 64, exploration 0.2, 300k, buffer 100 000 (td3.yml's)": ["buffer_size=100000", "average_steps=0"],
        "64 x 64, exploration 0.2, 300k, timeouts bootstrapped": ["bootstrap_timeouts=true", "average_steps=0"],
        "64 x 64, exploration 0.2, 300k, averaged (the default)": ["average_steps=20000"],
        "64 x 64, exploration 0.2, 300k, timeouts bootstrapped, averaged": [
            "bootstrap_timeouts=true",
            "average_steps=20000",
        ],
        "averaged, exploration 0.1 (td3.yml's)": ["average_steps=20000", "exploration_noise=0.1"],
        "averaged, buffer 100 000 (td3.yml's)": ["average_steps=20000", "buffer_size=100000"],
    },
}


def seconds_per_step(programs: list[Any], rounds: int = 5) -> list[float]:
    """Each compiled program's seconds per environment step, measured side by side: ``rounds`` rounds, each
    running one chunk of every program in turn (waited for), after one untimed chunk each; the median."""
    from halfquad_gym.backend_jax import jax

    carries = [jax.block_until_ready(p.chunk(p.carry)) for p in programs]
    times: list[list[float]] = [[] for _ in programs]
    for _ in range(rounds):
        for i, p in enumerate(programs):
            t = time.perf_counter()
            carries[i] = jax.block_until_ready(p.chunk(carries[i]))
            times[i].append(time.perf_counter() - t)
    return [statistics.median(t) / p.chunk_steps for t, p in zip(times, programs, strict=True)]


def main() -> None:
    from agents.training.config import TrainConfig
    from agents.training.evaluations import StopRule
    from agents.training.grammar import parse_seeds
    from agents.training.jax_engine import compile_program, train_jax
    from agents.training.jax_recipe import load_jax_hyperparams

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--algo", default="ppo", choices=sorted(CANDIDATES))
    p.add_argument("--seeds", default="100-104")
    p.add_argument("--out", default="runs/tune_jax")
    p.add_argument("--only", nargs="*", help="candidate names to run (default: all)")
    p.add_argument(
        "--rank",
        choices=["validation", "steps", "time"],
        default="validation",
        help="validation: the final models' validation (min, then mean); steps: the fewest steps to the end of "
        "training (the stop at spec, or the budget), median over the seeds, among candidates whose final models "
        "are all at spec on validation; time: the slowest seed's steps times the seconds a step of one seed's chunk "
        "takes, among the same",
    )
    args = p.parse_args()
    unknown = sorted(set(args.only or []) - set(CANDIDATES[args.algo]))
    if unknown:
        p.error(f"unknown candidate(s) {unknown} for {args.algo}; allowed: {sorted(CANDIDATES[args.algo])}")
    seeds = parse_seeds(args.seeds)
    rows: list[list[Any]] = []
    recipes = []
    for name, sets in CANDIDATES[args.algo].items():
        if args.only and name not in args.only:
            continue
        hp = load_jax_hyperparams(args.algo, sets)
        out = Path(args.out) / "".join(c if c.isalnum() else "_" for c in name)
        cfg = TrainConfig(
            algo=args.algo,
            engine="jax",
            timesteps=int(hp["n_timesteps"]),
            eval_freq=int(hp["eval_freq"]),
            checkpoint_freq=0,
            average_steps=0,
            out=str(out),
            hyperparams=hp,
        )
        t0 = time.time()
        try:
            dirs = train_jax(cfg, seeds, baselines=False)
        except Exception as exc:  # one candidate that cannot run does not lose the others
            print(f"candidate {name!r} failed: {type(exc).__name__}: {str(exc)[:300]}")
            continue
        wall = time.time() - t0
        final_val, final_prot, stable, ended = [], [], 0, []
        for d in dirs:
            evals = json.loads((d / "evaluations.json").read_text())
            final_val.append(evals[-1]["validation"]["passed"])
            final_prot.append(evals[-1]["passed"])
            stable += all(e["passed"] == e["tests"] for e in evals[-3:])
            ended.append(int(evals[-1]["timesteps"]))
            val_tests = int(evals[-1]["validation"]["tests"])
        rows.append([min(final_val), sum(final_val) / len(final_val), name, final_val, final_prot, stable, wall, ended])
        recipes.append((cfg, hp))
    if not rows:
        raise SystemExit("error: no candidate ran to the end; see the lines above")
    # one seed's training cost per step (--rank time), every candidate timed side by side after the trainings
    timed = [math.nan] * len(rows)
    if args.rank == "time":
        try:
            timed = seconds_per_step([compile_program(c, h, seeds[:1]) for c, h in recipes])
        except Exception as exc:  # the trainings' table is printed all the same
            print(f"timing the candidates failed: {type(exc).__name__}: {str(exc)[:300]}")
    for row, per_step in zip(rows, timed, strict=True):
        row.append(per_step)
    at_spec = StopRule(cfg.stop_after, cfg.stop_share).needed(val_tests)
    if args.rank == "steps":
        rows.sort(key=lambda r: (r[0] < at_spec, statistics.median(r[7]), statistics.mean(r[7])))
        order = f"the median steps to the end of training, every final model at spec ({at_spec} of {val_tests})"
    elif args.rank == "time":
        rows.sort(key=lambda r: (r[0] < at_spec, max(r[7]) * r[8], statistics.median(r[7]) * r[8]))
        order = (
            f"the slowest seed's steps to the end of training times one seed's seconds per step (then the median's), "
            f"every final model at spec ({at_spec} of {val_tests})"
        )
    else:
        rows.sort(key=lambda r: (r[0], r[1]), reverse=True)
        order = "the final models' validation (min, then mean; of 52)"
    print(f"\n{args.algo} candidates on seeds {seeds}, ranked by {order}")
    print(
        "| candidate | validation min | mean | per seed | protocol per seed (not ranked) | last 3 all 7/7 "
        "| steps per seed | median | us per step, one seed | training s, median | slowest | wall s |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for lo, mean, name, val, prot, stable, wall, ended, per_step in rows:
        med = statistics.median(ended)
        print(
            f"| {name} | {lo} | {mean:.1f} | {val} | {prot} | {stable}/{len(seeds)} | {ended} "
            f"| {med:.0f} | {per_step * 1e6:.1f} | {med * per_step:.1f} | {max(ended) * per_step:.1f} | {wall:.0f} |"
        )


if __name__ == "__main__":
    main()
