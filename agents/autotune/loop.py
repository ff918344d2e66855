"""The stages of ``halfquad autotune`` (:data:`STAGES`, described in :mod:`agents.autotune`), each kept in the
output folder as it finishes, so that an interrupted loop resumes at the stage it stopped in.

Each stage runs the command the guides document, in this process, with the card flags
the loop was given; ``autotune.json`` records the settings, each finished stage and its
wall time.  A stage that fails stops the loop naming the stage, why and what to do;
Ctrl-C stops it with the card at 0 V and its amplifiers off, as every hardware command
leaves it.
"""

from __future__ import annotations

import json
import shutil
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from agents.autotune.agent import training_plan
from agents.autotune.scoring import save_series, true_yaw_score
from agents.policies.agent import model_file
from halfquad_gym.fileio import atomic_write_text, to_json
from halfquad_gym.hardware.config import CARDS, HardwareConfig

__all__ = ["STAGES", "Autotune", "StageFailed", "STATE_FILE", "STATE_VERSION"]

#: the stages, in the order they run
STAGES = ("check", "identify", "design", "train", "simulate", "device", "report")
#: the file in the output folder that holds the loop's settings and its finished stages
STATE_FILE = "autotune.json"
#: its format
STATE_VERSION = 1
#: the controllers the loop designs, checks and runs, beside the agent
CLASSICAL = ("lqi", "mpc")
#: the device runs' schedule and length: the lab's test
DEVICE_SCHEDULE, DEVICE_SECONDS = "lab_square", 20.0


class StageFailed(Exception):
    """A stage that could not finish: which, why, and what to do."""

    def __init__(self, stage: str, why: str, todo: str, code: int = 1) -> None:
        self.stage, self.why, self.todo, self.code = stage, why, todo, code
        super().__init__(f"stage '{stage}' failed: {why}; {todo}")


@dataclass
class Autotune:
    """One loop in the folder ``out``: its settings, the stages done, and how to run the rest.

    ``settings`` holds ``card`` (the card flags, as a list of command-line words), ``profile``
    (the model identification starts from, or ``None``: the card's device), ``seed``,
    ``bootstrap``, ``engine``, ``train_steps`` and ``card_logs``.
    """

    out: Path
    settings: dict[str, Any]
    stages: dict[str, dict[str, Any]] = field(default_factory=dict)
    log: Callable[[str], None] = field(default=lambda line: print(line, flush=True))

    # -- the folder ------------------------------------------------------------
    @classmethod
    def start(cls, out: str | Path, settings: dict[str, Any]) -> Autotune:
        """A new loop in ``out``, which must be empty or absent."""
        path = Path(out)
        if (path / STATE_FILE).exists():
            raise ValueError(f"--out {out} holds a loop already ({STATE_FILE}): --resume {out} goes on with it")
        if path.exists() and (not path.is_dir() or any(path.iterdir())):
            raise ValueError(f"--out {out} is not an empty folder; give a new one (the loop writes only there)")
        path.mkdir(parents=True, exist_ok=True)
        loop = cls(path.resolve(), dict(settings))
        loop.save()
        return loop

    @classmethod
    def resume(cls, out: str | Path) -> Autotune:
        """The loop kept in ``out`` (``--resume``)."""
        path = Path(out)
        state = path / STATE_FILE
        if not state.is_file():
            raise ValueError(f"--resume {out}: no {STATE_FILE} there; start a loop with --out {out}")
        try:
            data = json.loads(state.read_text())
        except json.JSONDecodeError as exc:
            raise ValueError(f"--resume {out}: {STATE_FILE} is not valid JSON ({exc}); start a new loop") from None
        if not isinstance(data, dict) or data.get("version") != STATE_VERSION or "settings" not in data:
            version = data.get("version") if isinstance(data, dict) else None
            raise ValueError(f"--resume {out}: {STATE_FILE} is no loop of version {STATE_VERSION} (version {version})")
        return cls(path.resolve(), data["settings"], data.get("stages", {}))

    def save(self) -> None:
        """Write ``autotune.json``, atomically."""
        data = {"version": STATE_VERSION, "settings": self.settings, "stages": self.stages}
        atomic_write_text(self.out / STATE_FILE, to_json(data))

    def path(self, *parts: str) -> Path:
        return self.out.joinpath(*parts)

    @property
    def simulated(self) -> bool:
        """Whether the card is a simulated one (``--simulated-card``)."""
        return "--simulated-card" in self.settings["card"]

    # -- running -----------------------------------------------------------------
    def run(self) -> int:
        """Run every stage not yet done; 0 when the report is written, else the failed stage's code."""
        todo = [s for s in STAGES if not self.stages.get(s, {}).get("done")]
        if not todo:
            self.log(f"autotune: every stage of {self.out} is done; the report is {self.path('report.html')}")
            return 0
        done = [s for s in STAGES if s not in todo]
        if done:
            self.log(f"autotune: resuming {self.out} at '{todo[0]}' ({', '.join(done)} done)")
        for stage in todo:
            n = STAGES.index(stage) + 1
            self.log(f"[{n}/{len(STAGES)}] {stage}")
            t0 = time.perf_counter()
            try:
                found = getattr(self, f"_{stage}")()
            except KeyboardInterrupt:
                self._stopped(stage, time.perf_counter() - t0)
                self.log(
                    f"autotune: interrupted in '{stage}'; the card is at 0 V with its amplifiers off. "
                    f"halfquad autotune --resume {self.out} goes on from this stage"
                )
                return 130
            except StageFailed as exc:
                self._stopped(stage, time.perf_counter() - t0)
                print(f"halfquad autotune: {exc.stage} failed: {exc.why}", file=sys.stderr)
                print(f"  what to do: {exc.todo}; then halfquad autotune --resume {self.out}", file=sys.stderr)
                return exc.code
            seconds = time.perf_counter() - t0
            self.stages[stage] = {"done": True, "seconds": seconds, **found}
            self.save()
            self.log(f"  {stage} done in {seconds:.1f} s")
        self._print_times()
        return 0

    def _stopped(self, stage: str, seconds: float) -> None:
        """Keep the time a stage spent before it stopped (the stage stays to do)."""
        entry = self.stages.setdefault(stage, {})
        entry["seconds_before_stop"] = entry.get("seconds_before_stop", 0.0) + seconds
        self.save()

    def _print_times(self) -> None:
        total = sum(float(self.stages[s]["seconds"]) for s in STAGES)
        self.log("autotune: every stage done; wall time by stage:")
        for s in STAGES:
            self.log(f"  {s:9s} {self.stages[s]['seconds']:7.1f} s")
        self.log(f"  {'total':9s} {total:7.1f} s")
        self.log(f"the report: {self.path('report.html')} (and report.json)")

    def _command(self, words: Sequence[str]) -> int:
        """One ``halfquad`` command, as typed, in this process (:func:`agents.cli.main`)."""
        from agents.cli import main

        self.log("  $ halfquad " + " ".join(words))
        code = int(main(list(words)))
        if code == 130:
            raise KeyboardInterrupt
        return code

    def _card(self, stage: str = "") -> list[str]:
        """The card flags of every hardware stage after the check (the check's config), and with
        ``card_logs`` the stage's card log."""
        return [*self.settings["card"], "--hardware-config", str(self.path("aero.json")), *self._log_flag(stage)]

    def _log_flag(self, stage: str) -> list[str]:
        if not (stage and self.settings.get("card_logs") and self.simulated):
            return []
        self.path("card").mkdir(exist_ok=True)
        return ["--card-log", str(self.path("card", f"{stage}.json"))]

    # -- the stages ----------------------------------------------------------------
    def _check(self) -> dict[str, Any]:
        given = {"write_config": self.path("aero.json"), "json": self.path("check.json")}
        code = self._command(["check", *_flags(given), *self.settings["card"], *self._log_flag("check")])
        if code == 1:
            raise StageFailed(
                "check",
                "the wiring check found a fault (above); nothing moved beyond its pulses",
                "fix what it names (a cable, a channel, a sign: docs/hardware.md has each fix)",
            )
        if code != 0:
            raise StageFailed("check", f"halfquad check ended with exit code {code} (above)", "fix what it says", code)
        report = json.loads(self.path("check.json").read_text())
        source = HardwareConfig.load(self.path("aero.json")).rate_source
        self.log(f"  wiring: every check passed; the yaw rate from the {source.replace('_', ' ')}")
        return {"rate_source": source, "faults": len(report.get("faults", []))}

    def _base_profile(self) -> str:
        """The model identification starts from: the one given, else the device's (from the checked config)."""
        if self.settings.get("profile"):
            return str(self.settings["profile"])
        card = HardwareConfig.load(self.path("aero.json")).card
        return "lab" if card == CARDS["aero1"].card_type else "aero2"

    def _identify(self) -> dict[str, Any]:
        traces = self.path("traces")
        if traces.exists():  # an interrupted identification's partial traces: kept aside, and all recorded again
            kept = self.path("traces-interrupted")
            if kept.exists():
                shutil.rmtree(kept)
            traces.rename(kept)
            self.log(f"  the interrupted identification's traces are kept in {kept.name}/; recording them all again")
        base = self._base_profile()
        given = {"experiment": "all", "profile": base, "seed": self.settings["seed"]}
        given.update(bootstrap=self.settings["bootstrap"], programs="short", save_profile=self.path("profile.json"))
        given.update(json=self.path("identify.json"), plot=self.path("fit.png"), traces_out=traces)
        code = self._command(["identify", *_flags(given), *self._card("identify")])
        if code != 0:
            raise StageFailed(
                "identify",
                f"halfquad identify ended with exit code {code} (above)",
                "a safety stop or a card error leaves the outputs at 0 V: make sure the Aero turns freely",
                code,
            )
        p = self._nominal()
        self.log(
            f"  identified from '{base}': Dy/Jy {p.Dy / p.Jy:.4g} 1/s, Kyp/Jy {p.Kyp / p.Jy:.4g} rad/(V s^2), "
            f"rotor lag {p.thrust_lag:.3f} s, Coulomb {p.coulomb_friction:.3g} N m"
        )
        return {"base_profile": base}

    def _nominal(self) -> Any:
        from halfquad_gym.params import get_profile

        return get_profile(str(self.path("profile.json"))).nominal

    def _classical(self) -> list[str]:
        """The classical controllers the loop runs: LQI, and MPC where its extra (OSQP) is installed."""
        import importlib.util

        return [c for c in CLASSICAL if c != "mpc" or importlib.util.find_spec("osqp") is not None]

    def _design(self) -> dict[str, Any]:
        from baselines.analysis import design_summary

        p = self._nominal()
        designs = {}
        for name in self._classical():
            d = design_summary(name, p)
            designs[name] = d
            m = d["margins"]
            pred = d.get("predicted_step")
            self.log(
                f"  {name}: K = [{', '.join(f'{k:.4g}' for k in d['K'])}]; phase margin {m['phase_deg']:.1f} deg, "
                f"delay margin {m['delay_s']:.3f} s"
                + (f"; predicted PO {pred['overshoot_pct']:.1f} %, t_p {pred['peak_time_s']:.2f} s" if pred else "")
            )
        if "mpc" not in designs:
            self.log("  mpc: not designed (its solver is missing: pip install 'halfquad_gym[mpc]')")
        atomic_write_text(self.path("designs.json"), to_json(designs))
        return {"controllers": list(designs)}

    def _train_dir(self) -> Path | None:
        """The newest run directory under ``train/`` (an interrupted training's stay beside it, with their models)."""
        runs = [d for d in self.path("train").glob("*") if (d / "config.yaml").is_file()]
        return max(runs, key=lambda d: (d / "config.yaml").stat().st_mtime_ns) if runs else None

    def _train(self) -> dict[str, Any]:
        try:
            plan = training_plan(self._nominal(), self.settings.get("engine", "auto"))
        except ValueError as exc:  # --engine jax on a lagged Aero
            raise StageFailed("train", str(exc), "add --engine auto to the --resume below", 2) from None
        if self._train_dir() is not None:  # its learners' models are kept; a fine-tune takes seconds: train anew
            self.log("  an interrupted training's run is kept in train/; training again")
        self.log(
            f"  the identified Aero is nearer the {'Aero 2' if plan['nearer'] == 'aero2' else 'Aero 1'}: "
            + (f"fine-tuning {plan['init']} ({plan['algo']}, SB3)" if plan["init"] else "PPO on the JAX engine")
        )
        given = {"profile": self.path("profile.json"), "out": self.path("train"), "seed": self.settings["seed"]}
        words = ["train", *_flags(given), "--no-progress"]
        if plan["engine"] == "jax":
            words += ["--engine", "jax"]
        else:
            words += ["--algo", plan["algo"], "--init", str(plan["init"])]
        if self.settings.get("train_steps"):
            words += ["--timesteps", str(self.settings["train_steps"])]
        started = time.time_ns()
        code = self._command(words)
        if code != 0:
            raise StageFailed(
                "train", f"halfquad train ended with exit code {code} (above)", "its message says what to change", code
            )
        run_dir = self._train_dir()
        if run_dir is None or (run_dir / "config.yaml").stat().st_mtime_ns < started:
            raise StageFailed("train", "training wrote no run directory", "run it again", 1)
        model = model_file(run_dir)
        if not model.is_file():
            raise StageFailed("train", f"{run_dir} holds no best_model", "train again (--resume)", 1)
        self.log(f"  the agent: {model.relative_to(self.out)} (picked on validation on the identified profile)")
        return {"run_dir": str(run_dir.relative_to(self.out)), "agent": str(model.relative_to(self.out)), **plan}

    def _policies(self) -> list[tuple[str, str]]:
        """``(name, spec)`` of every controller of the loop: the classical ones, then the agent."""
        agent = self.stages.get("train", {}).get("agent")
        return [(c, c) for c in self._classical()] + ([("agent", str(self.path(agent)))] if agent else [])

    def _simulate(self) -> dict[str, Any]:
        from agents.policies.loading import load_policy
        from halfquad_gym.benchmark import run_episode, run_protocol
        from halfquad_gym.env import HalfQuadYawEnv
        from halfquad_gym.params import Profile, get_profile

        profile = str(self.path("profile.json"))
        drawn = get_profile(profile).randomized  # within the identification's intervals
        p = self._nominal()
        sim = self.path("sim")
        sim.mkdir(exist_ok=True)
        out = {}
        for name, spec in self._policies():
            policy, dt = load_policy(spec, params=p)
            card = run_protocol(policy, profile=profile, dt=dt, name=name, seed=self.settings["seed"], record=False)
            card.save_json(sim / f"{name}.json")
            env = HalfQuadYawEnv(
                profile=Profile("identified", p), dt=dt, schedule=DEVICE_SCHEDULE, episode_seconds=DEVICE_SECONDS
            )
            step = run_episode(load_policy(spec, params=p)[0], env, seed=self.settings["seed"], name=name)
            save_series(step, sim / f"{name}_{DEVICE_SCHEDULE}.csv")
            s = card.summary()
            out[name] = {"passed": s["passed"], "tests": s["tests"], "mean_iae": s["mean_iae"]}
            self.log(
                f"  {name}: {s['passed']}/{s['tests']} of the protocol's tests on the identified profile "
                f"({'its drawn plants' if drawn else 'its plant'}); lab_square on its nominal plant: "
                f"{'pass' if step.records and step.records[-1]['passed'] else 'FAIL'}"
            )
        return {"scores": out}

    def _device(self) -> dict[str, Any]:
        runs_dir = self.path("runs")
        runs_dir.mkdir(exist_ok=True)
        runs = dict(self.stages.get("device", {}).get("runs", {}))
        for name, spec in self._policies():
            if name in runs:
                self.log(f"  {name}: run before the interruption, kept")
                continue
            files = {k: runs_dir / f"{name}.{k}" for k in ("csv", "json", "png")}
            for f in files.values():
                f.unlink(missing_ok=True)
            given = {"policy": spec, "profile": self.path("profile.json"), "schedule": DEVICE_SCHEDULE}
            given.update(seconds=f"{DEVICE_SECONDS:g}", seed=self.settings["seed"])
            given.update(csv=files["csv"], json=files["json"], plot=files["png"])
            words = ["run", *_flags(given), *self._card()]
            log = runs_dir / f"{name}.card.json"
            if self.simulated:
                words += ["--card-log", str(log)]
            code = self._command(words)
            if code == 2:
                raise StageFailed("device", f"halfquad run {name} could not start (above)", "fix what it says", 2)
            entry: dict[str, Any] = {"policy": spec if name != "agent" else str(Path(spec).relative_to(self.out))}
            entry["csv"] = str(files["csv"].relative_to(self.out))
            if code == 0:
                (rec,) = json.loads(files["json"].read_text())["records"]
                entry.update(completed=True, metrics=rec, passed=bool(rec["passed"]))
                if self.simulated and log.is_file():
                    entry["true_yaw"] = true_yaw_score(files["csv"], log, self._nominal(), name)
                    entry["card_log"] = str(log.relative_to(self.out))
            else:  # a safety stop: the outputs at 0 V, the samples up to it kept
                entry.update(completed=False, metrics=None, passed=False, stopped=f"exit {code}: a safety stop")
            runs[name] = entry
            self.stages.setdefault("device", {})["runs"] = runs
            self.save()
            verdict = "pass" if entry["passed"] else ("FAIL" if code == 0 else "stopped")
            extra = ""
            if "true_yaw" in entry:
                extra = f" (on the card's true yaw: {'pass' if entry['true_yaw']['passed'] else 'FAIL'})"
            self.log(f"  {name}: {verdict}{extra}")
        return {"runs": runs}

    def _report(self) -> dict[str, Any]:
        from agents.autotune.report import write_report

        write_report(self)
        self.log(f"  wrote {self.path('report.html')} and {self.path('report.json')}")
        return {}


def _flags(given: dict[str, Any]) -> list[str]:
    """Command-line words of ``given``: ``{"save_profile": p}`` is ``["--save-profile", "p"]``."""
    return [w for name, value in given.items() for w in (f"--{name.replace('_', '-')}", str(value))]
