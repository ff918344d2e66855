"""An SB3 ``VecEnv`` over the native :class:`~halfquad_gym.vector.HalfQuadYawVectorEnv`.

SB3 does not take Gymnasium vector environments, and ``DummyVecEnv`` steps N copies of
the single env in a Python loop.  This adapter steps all N plants in one call of the
batched physics core and translates the result to SB3's conventions: same-step
autoreset, ``terminal_observation`` and ``TimeLimit.truncated`` in each info dict.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from agents.policies.action_history import augment, augmented_space, check_history
from halfquad_gym.vector import HalfQuadYawVectorEnv

__all__ = ["HalfQuadSB3VecEnv", "ActionHistoryVecEnv"]

_INFO_KEYS = ("yaw", "yaw_rate", "voltage", "reference", "time")


class HalfQuadSB3VecEnv(VecEnv):
    """``n_envs`` half-quadrotors as one SB3 ``VecEnv``.

    Parameters
    ----------
    n_envs : int
        Number of plants.
    seed : int, optional
        Seed of the first reset.
    **env_kwargs
        Keyword arguments of ``HalfQuadYaw-v1`` (``profile``, ``dt``, ``reference`` ...).
    """

    def __init__(self, n_envs: int = 1, seed: int | None = None, **env_kwargs: Any) -> None:
        self.venv = HalfQuadYawVectorEnv(n_envs, autoreset_mode=AutoresetMode.SAME_STEP, **env_kwargs)
        self.render_mode = None
        super().__init__(n_envs, self.venv.single_observation_space, self.venv.single_action_space)
        self._seed = seed
        self._actions: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        seed = self._seeds[0] if self._seeds[0] is not None else self._seed
        obs, info = self.venv.reset(seed=seed)
        self._seed = None
        self._reset_seeds()
        self.reset_infos = [{k: info[k][i] for k in _INFO_KEYS} for i in range(self.num_envs)]
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self):
        if self._actions is None:
            raise RuntimeError("step_wait() without step_async()")
        obs, rew, term, trunc, info = self.venv.step(self._actions.reshape(self.num_envs, 1))
        dones = term | trunc
        infos = [{k: info[k][i] for k in _INFO_KEYS} for i in range(self.num_envs)]
        for i in np.flatnonzero(dones):
            infos[i]["TimeLimit.truncated"] = bool(trunc[i] and not term[i])
            infos[i]["terminal_observation"] = info["final_obs"][i]
        return obs, rew.astype(np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        return [getattr(self.venv, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: Any = None, **method_kwargs: Any) -> list[Any]:
        fn = getattr(self.venv, method_name)
        return [fn(*method_args, **method_kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class: Any, indices: Any = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def seed(self, seed: int | None = None) -> list[int | None]:
        self._seed = seed
        return [seed for _ in range(self.num_envs)]

    def get_images(self):
        return [self.venv.render()]


class ActionHistoryVecEnv(VecEnvWrapper):
    """An SB3 vector env whose observations carry the last ``k`` commands before ``prev_action``.

    ``terminal_observation`` is augmented with the history it was seen with, so that
    off-policy algorithms bootstrap from the same input the policy saw.
    """

    def __init__(self, venv: VecEnv, k: int) -> None:
        check_history(k)
        assert isinstance(venv.observation_space, spaces.Box)
        super().__init__(venv, observation_space=augmented_space(venv.observation_space, k))
        self.k = k
        self._history = np.zeros((venv.num_envs, k), dtype=np.float32)

    def reset(self) -> np.ndarray:
        obs = np.asarray(self.venv.reset())
        aug, self._history = augment(obs, self._history, np.ones(self.num_envs, dtype=bool))
        return aug

    def step_wait(self) -> Any:
        obs, rew, dones, infos = self.venv.step_wait()
        for i in np.flatnonzero(dones):
            term = np.asarray(infos[i]["terminal_observation"], dtype=np.float32)[None]
            infos[i]["terminal_observation"] = augment(term, self._history[i : i + 1], np.zeros(1, bool))[0][0]
        aug, self._history = augment(np.asarray(obs), self._history, np.asarray(dones, dtype=bool))
        return aug, rew, dones, infos
