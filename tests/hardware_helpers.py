"""What the hardware tests share: the simulated card, the check that it was left safe, and test policies."""

import time
from dataclasses import replace
from pathlib import Path

import numpy as np

import halfquad_gym  # noqa: F401  (registers the envs)
from baselines import make_baseline
from halfquad_gym.hardware import (
    SimulatedHIL,
)
from halfquad_gym.params import get_profile

ROOT = Path(__file__).resolve().parents[1]


def card(**kw):
    kw.setdefault("virtual_clock", True)
    return SimulatedHIL(**kw)


def assert_safe(rec):
    """0 V on both motors, amplifiers off, task gone, watchdog stopped, card closed."""
    assert rec["closed"]
    assert all(v == 0.0 for v in rec["analog"].values()) and set(rec["analog"]) == {"0", "1"}
    assert all(v == 0 for v in rec["digital"].values()) and set(rec["digital"]) == {"0", "1"}
    assert rec["motor_voltage"] == 0.0
    names = [e["event"] for e in rec["events"]]
    assert "task_delete" in names and names.index("task_delete") > names.index("task_start")
    assert names[-2:] == ["watchdog_stop", "close"]


class Raising:
    """A policy that fails after ``n`` calls."""

    def __init__(self, n):
        self.inner, self.n = make_baseline("lqi", 0.02), n

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        self.n -= 1
        if self.n < 0:
            raise RuntimeError("policy failure")
        return self.inner.predict(obs, state, episode_start, deterministic)


# -- configuration -----------------------------------------------------------------


SCRIPT = """
import signal, sys
signal.signal(signal.SIGINT, signal.default_int_handler)  # as in a terminal (pytest may run us with SIGINT ignored)
from agents.cli import main
raise SystemExit(main(sys.argv[1:]))
"""


class Slow:
    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        time.sleep(0.015)  # longer than half of dt = 0.02 s
        return np.zeros((1, 1), dtype=np.float32), state


def another_aero(Jy=0.9, Dy=1.1, Kyp=1.15, friction=1.2, thrust_lag=0.02):
    """A simulated Aero that is no profile: ``lab`` with other inertia, damping, thrust (factors), friction
    (a factor on both) and rotor lag (s)."""
    lab = get_profile("lab").nominal
    fc, fs = lab.coulomb_friction * friction, lab.static_friction * friction
    return replace(
        lab,
        Jy=lab.Jy * Jy,
        Dy=lab.Dy * Dy,
        Kyp=lab.Kyp * Kyp,
        thrust_lag=thrust_lag,
        coulomb_friction=fc,
        static_friction=fs,
    )


class _Stalling(SimulatedHIL):
    """A card whose host stalls for ``stall`` s after ``after`` sample reads (a virtual clock)."""

    def __init__(self, after, stall, **kw):
        super().__init__(virtual_clock=True, **kw)
        self.after, self.stall = after, stall

    def task_read(self, *a):
        self.after -= 1
        if self.after == 0:
            self.advance(self.stall)
        return super().task_read(*a)
