"""``halfquad sweep``: algorithms x seeds x hyperparameter samples on Ray Tune.

One trial per algorithm, seed and sample; each is a ``halfquad train`` run (its own run
directory) that reports the protocol's metrics to Tune at every periodic evaluation.
With ``--search`` the samples are drawn from the given distributions and ASHA stops
the weak ones early.  Ray starts locally on this machine's cores, or joins a cluster
with ``--address`` (``ray start --head`` on one machine, ``ray start --address=HEAD:6379``
on the others), so the same command scales out.  An interrupted sweep resumes where it
stopped (``Tuner.restore``) when run again with the same ``--out``.

At the end it writes, in ``--out``: ``trials.md`` (one row per trial: its best
evaluation, the one its ``best_model.zip`` holds, and its last), the seed
aggregate of :mod:`agents.commands.report` (``report.md``, ``report.json``, ``report.png``) and
``best_hyperparams.yml``, the best trial's hyperparameters in rl-zoo3's layout, which
``python train.py --hyperparams`` accepts.

Ray is an optional extra: ``pip install -e ".[sweep]"``.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

import yaml

from agents.commands.args import add_config_flags, add_shaping_args, check_outputs, reward_weights_arg
from agents.training.config import (
    ALGOS,
    TrainConfig,
    default_action_history,
    load_hyperparams,
)
from agents.training.grammar import SEEDS_HELP, parse_seeds, parse_value
from halfquad_gym import ENV_ID
from halfquad_gym.fileio import atomic_write_text

__all__ = ["add_parser", "run", "parse_search", "RAY_INSTALL"]

RAY_INSTALL = (
    'halfquad sweep runs on Ray Tune, an optional extra: pip install -e ".[sweep]" (or pip install "ray[tune]")'
)
#: the metric a sweep ranks trials by: validation tests passed, then lower validation IAE (never the protocol)
METRIC = "score"


def _seeds(text: str) -> list[int]:
    """``--seeds`` as ``halfquad train`` reads it (:func:`~agents.training.grammar.parse_seeds`)."""
    try:
        return parse_seeds(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix("--seeds").lstrip(": ")) from None


#: the distributions ``--search`` accepts: name -> (Tune factory, number of parameters or None for a list)
DISTRIBUTIONS = ("uniform", "loguniform", "randint", "choice")


def parse_search(items: list[str]) -> dict[str, tuple[str, list[Any]]]:
    """``KEY=DIST:ARGS`` items, e.g. ``learning_rate=loguniform:1e-4:3e-3`` or ``batch_size=choice:128,256``."""
    out: dict[str, tuple[str, list[Any]]] = {}
    for item in items:
        key, sep, spec = item.partition("=")
        dist, _, args = spec.partition(":")
        if not sep or not key or dist not in DISTRIBUTIONS or not args:
            raise ValueError(
                f"--search {item!r}: expected KEY=DIST:ARGS with DIST one of {list(DISTRIBUTIONS)}, e.g. "
                "learning_rate=loguniform:1e-4:3e-3 or batch_size=choice:128,256"
            )
        values = [parse_value(a) for a in (args.split(",") if dist == "choice" else args.split(":"))]
        if dist != "choice":
            if len(values) != 2 or not all(isinstance(v, (int, float)) for v in values) or values[0] >= values[1]:
                raise ValueError(f"--search {item!r}: {dist} takes LOW:HIGH with LOW < HIGH")
            if dist == "loguniform" and values[0] <= 0:
                raise ValueError(f"--search {item!r}: loguniform needs LOW > 0")
        out[key.strip()] = (dist, values)
    return out


def _space(search: dict[str, tuple[str, list[Any]]]) -> dict[str, Any]:
    from ray import tune

    make: dict[str, Any] = {d: getattr(tune, d) for d in DISTRIBUTIONS}  # tune.uniform, tune.loguniform, ...
    return {k: make[d](v) if d == "choice" else make[d](*v) for k, (d, v) in search.items()}


def _trial(config: dict[str, Any]) -> None:
    """One Tune trial: a training run that reports every periodic evaluation."""
    from ray import tune

    from agents.training.evaluations import selection_score
    from agents.training.sb3 import train

    hp = load_hyperparams(config["algo"])
    hp.update(config["hyperparams"])
    cfg = TrainConfig(
        algo=config["algo"],
        timesteps=int(config["timesteps"] or hp.get("n_timesteps", 60000)),
        seed=int(config["seed"]),
        profile=config["profile"],
        n_envs=int(hp.get("n_envs", 1)),
        eval_freq=int(config["eval_freq"]),
        checkpoint_freq=0,
        out=str(Path(config["runs"]) / tune.get_context().get_trial_name()),  # one folder per trial
        hyperparams=hp,
        reward_weights=config["reward_weights"],
        average_steps=int(config["average_steps"]),
        action_history=int(config["action_history"]),
        stop_after=int(config["stop_after"]),
        stop_share=float(config["stop_share"]),
    )

    def report(entry: dict[str, Any]) -> None:
        passed, neg_iae = selection_score(entry)  # trials are ranked as best_model.zip is: on validation
        tune.report(
            {
                METRIC: passed - 1e-3 * min(-neg_iae, 100.0),
                "validation_passed": passed,
                "passed": entry["passed"],
                "tests": entry["tests"],
                "mean_iae": entry["mean_iae"],
                "timesteps": entry["timesteps"],
                "wall_s": entry["wall_s"],
                "run_dir": cfg.run_dir,
            }
        )

    train(cfg, progress_bar=False, on_eval=report, baselines=False)


def add_parser(sub: Any) -> None:
    """Add the ``sweep`` subcommand to the ``halfquad`` parser."""
    p = sub.add_parser("sweep", help="algorithms x seeds x hyperparameter samples on Ray Tune (optional extra)")
    p.add_argument("--algos", nargs="+", choices=ALGOS, default=["sac"], help="algorithms (default sac)")
    p.add_argument("--seeds", type=_seeds, default=[0], help=f"seeds, {SEEDS_HELP} (default 0)")
    add_config_flags(p, ["profile", "timesteps", "eval_freq", "stop_after", "stop_share"])  # per trial, as for train
    p.add_argument(
        "--search",
        nargs="+",
        default=[],
        metavar="KEY=DIST:ARGS",
        help="sample hyperparameters (uniform, loguniform, randint LOW:HIGH; choice A,B,...); "
        "turns on ASHA early stopping",
    )
    p.add_argument("--num-samples", type=int, default=1, help="samples of the --search space (default 1)")
    add_shaping_args(p)
    p.add_argument("--address", help="join this Ray cluster (default: start Ray locally)")
    p.add_argument("--out", required=True, help="sweep directory (runs/, the Tune experiment, the tables)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """``halfquad sweep``."""
    check_outputs(dirs={"--out": args.out})
    if args.num_samples < 1:
        raise ValueError(f"--num-samples must be >= 1, got {args.num_samples}")
    profile = args.profile or TrainConfig.profile
    eval_freq = TrainConfig.eval_freq if args.eval_freq is None else args.eval_freq
    if eval_freq == 0:
        raise ValueError("--eval-freq must be positive: the trials report their evaluations to Tune")
    search = parse_search(args.search)
    weights = reward_weights_arg(args.reward_weights)
    average_steps = TrainConfig.average_steps if args.average_steps is None else args.average_steps
    action_history = (
        default_action_history(profile, TrainConfig.dt) if args.action_history is None else args.action_history
    )
    TrainConfig(
        average_steps=average_steps,
        action_history=action_history,
        **{k: getattr(args, k) for k in ("stop_after", "stop_share") if getattr(args, k) is not None},
    ).validate()
    for algo in args.algos:  # every searched key must be a hyperparameter of every algorithm
        TrainConfig(algo=algo, hyperparams={**load_hyperparams(algo), **{k: 0 for k in search}}).check_hyperparams()
    try:
        import ray
        from ray import tune
        from ray.tune.schedulers import ASHAScheduler
    except ImportError:
        print(f"halfquad sweep: {RAY_INSTALL}", file=sys.stderr)
        return 2

    out = Path(args.out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    space = {
        "algo": tune.grid_search(list(args.algos)),
        "seed": tune.grid_search(list(args.seeds)),
        "hyperparams": _space(search),
        "timesteps": args.timesteps,
        "profile": str(Path(profile).resolve()) if profile.endswith(".json") else profile,
        "eval_freq": eval_freq,
        "reward_weights": weights,
        "average_steps": average_steps,
        "action_history": action_history,
        "stop_after": TrainConfig.stop_after if args.stop_after is None else args.stop_after,
        "stop_share": TrainConfig.stop_share if args.stop_share is None else args.stop_share,
        "runs": str(out / "runs"),
    }
    scheduler = None
    if search:
        # the longest trial: ASHA stops the others at its rungs
        steps = args.timesteps or max(
            int(load_hyperparams(a).get("n_timesteps", TrainConfig.timesteps)) for a in args.algos
        )
        scheduler = ASHAScheduler(time_attr="timesteps", max_t=steps, grace_period=min(steps, 4 * eval_freq))
    ray.init(address=args.address, include_dashboard=False, log_to_driver=False, configure_logging=False)
    try:
        trainable = tune.with_resources(_trial, {"cpu": 1})
        exp = out / "tune"
        if tune.Tuner.can_restore(str(exp)):
            print(f"resuming the interrupted sweep in {exp}")
            tuner = tune.Tuner.restore(str(exp), trainable=trainable, resume_errored=True)
        else:
            tuner = tune.Tuner(
                trainable,
                param_space=space,
                tune_config=tune.TuneConfig(
                    metric=METRIC, mode="max", scheduler=scheduler, num_samples=args.num_samples
                ),
                run_config=tune.RunConfig(name="tune", storage_path=str(out), verbose=1),
            )
        results = tuner.fit()
    finally:
        ray.shutdown()
    return _write(out, results)


def _best_report(result: Any) -> dict[str, Any] | None:
    """The trial's best evaluation (by the sweep's metric), from its reported history."""
    hist = result.metrics_dataframe
    if hist is None or METRIC not in hist or hist[METRIC].isna().all():
        return None
    return dict(hist.loc[hist[METRIC].idxmax()])


def _write(out: Path, results: Any) -> int:
    """The per-trial table, the seed aggregate and the best configuration."""
    from agents.commands import report

    rows, dirs, best, best_score = [], [], None, -math.inf
    for r in results:
        m = r.metrics or {}  # the last evaluation
        top = _best_report(r) or m  # the best one: the trial's best_model.zip
        cfg = r.config
        row = {
            "algo": cfg["algo"],
            "seed": cfg["seed"],
            **cfg["hyperparams"],
            "best passed": top.get("passed"),
            "tests": m.get("tests"),
            "best mean_iae": top.get("mean_iae"),
            "best at steps": top.get("timesteps"),
            "last passed": m.get("passed"),
            "steps": m.get("timesteps"),
            "error": type(r.error).__name__ if r.error else "",
            "run_dir": m.get("run_dir", ""),
        }
        rows.append(row)
        if m.get("run_dir") and not r.error and Path(m["run_dir"], "best_model.zip").exists():
            dirs.append(m["run_dir"])
        if top.get(METRIC) is not None and top[METRIC] > best_score:
            best_score, best = top[METRIC], cfg
    keys = list(dict.fromkeys(k for row in rows for k in row))
    lines = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    lines += ["| " + " | ".join("" if row.get(k) is None else f"{row[k]}" for k in keys) + " |" for row in rows]
    table = "\n".join(lines)
    atomic_write_text(out / "trials.md", table + "\n")
    print(table)
    if dirs:
        report.write(report.collect(dirs), out)
    if best is not None:
        hp = load_hyperparams(best["algo"])
        hp.update(best["hyperparams"])
        header = (
            f"# best trial of halfquad sweep ({best['algo']}, seed {best['seed']}); use with --algo {best['algo']}\n"
        )
        atomic_write_text(out / "best_hyperparams.yml", header + yaml.safe_dump({ENV_ID: hp}, sort_keys=False))
        print(f"wrote {out / 'trials.md'}, {out / 'report.md'} and {out / 'best_hyperparams.yml'}")
    return 0 if dirs else 1
