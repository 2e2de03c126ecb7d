"""A native stable-baselines3 ``VecEnv``: every (environment, robot) pair is one slot.

Parameter sharing, the usual way to train one policy for all robots: slot ``j·N + k`` is robot ``k``
of environment ``j`` of a batched environment (:class:`~sync_formation_env.vector.BatchedEnv` or any
object with its interface — e.g. a wrapper that adds a controller's action and clears its state on
``infos["reset_mask"]``). Observations are ``(B·N, D)`` float32, actions ``(B·N, 2)``, rewards ``(B·N,)``
float32. An environment's robots finish together, so their ``N`` slots are done at the same step.

Infos (a list of ``B·N`` dicts, fresh every step): empty while an episode runs; when it ends, the
slot's dict holds

* ``terminal_observation`` — its last observation ``(D,)`` (the returned one starts the next episode);
* ``TimeLimit.truncated`` — ``True`` when the episode was cut at the horizon (not terminated);
* ``episode`` — ``{"r": return, "l": length, "t": wall seconds since the VecEnv was made}`` (SB3's
  Monitor format, so the logger's ``rollout/ep_rew_mean`` works without ``VecMonitor``; ``VecMonitor``
  replaces it with its own identical counts);
* ``episode_stats`` — that robot's and its team's statistics (:data:`~sync_formation_env.vector.EPISODE_KEYS`,
  as floats), kept under their own key so that ``VecMonitor`` does not overwrite them;
* ``termination_reason`` — ``""`` or one of :data:`~sync_formation_env.engine.TERMINATION_REASONS`.

The batched infos of the latest step (with ``reset_mask`` ``(B,)``) stay available as
:attr:`SyncFormationVecEnv.last_infos`.

Seeding follows SB3: :meth:`seed` ``(s)`` makes the next :meth:`reset` call ``batched.reset(seed=s)``,
so environment ``j`` is seeded with ``s + j`` (the PettingZoo environment's ``reset(seed=s + j)``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import (
    VecEnv,
    VecEnvIndices,
    VecEnvObs,
    VecEnvStepReturn,
    VecEnvWrapper,
)

from sync_formation_env.engine import TERMINATION_REASONS
from sync_formation_env.observation import OBS_INDEX, obs_slice
from sync_formation_env.vector import EPISODE_KEYS, BatchedEnv, BatchedEnvLike

__all__ = ["SyncFormationVecEnv", "YawRatePenalty", "PotentialShaping", "make_vec_env", "make_task_vec_env"]

_OMEGA = OBS_INDEX["omega"]  # the yaw-rate column of a slot's observation
_E = obs_slice("e_fwd", "e_lat")  # its position error e_i (body frame)


class SyncFormationVecEnv(VecEnv):
    """SB3 ``VecEnv`` over a batched environment, one slot per robot.

    :param batched_env: a :class:`~sync_formation_env.vector.BatchedEnv`, or any object with its
        interface (:class:`~sync_formation_env.vector.BatchedEnvLike`).
    """

    def __init__(self, batched_env: BatchedEnvLike) -> None:
        for name in ("num_envs", "n_robots", "observation_space", "action_space", "reset", "step", "render"):
            if not hasattr(batched_env, name):
                raise ValueError(f"batched_env must have the BatchedEnv interface; it lacks {name!r}")
        self.batched_env = batched_env
        self.n_envs = int(batched_env.num_envs)
        self.n_robots = int(batched_env.n_robots)
        self._actions: np.ndarray | None = None
        self._pending_seed: int | None = None
        self._t_start = time.time()
        self.last_infos: dict[str, Any] = {}
        super().__init__(self.n_envs * self.n_robots, batched_env.observation_space, batched_env.action_space)

    # --- core API ----------------------------------------------------------------------------------
    def reset(self) -> VecEnvObs:
        """Reset every environment (with the seed of a preceding :meth:`seed` call, if any)."""
        obs, infos = self.batched_env.reset(seed=self._pending_seed)
        self._pending_seed = None
        self._reset_seeds()
        self._reset_options()
        self.last_infos = infos
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return self._flat(obs)

    def step_async(self, actions: np.ndarray) -> None:
        a = np.asarray(actions)
        if a.shape != (self.num_envs, 2) and a.shape != (self.num_envs * 2,):
            raise ValueError(f"actions must have shape ({self.num_envs}, 2) (one row per robot slot), got {a.shape}")
        self._actions = a.reshape(self.n_envs, self.n_robots, 2)

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_wait() without a preceding step_async()")
        actions, self._actions = self._actions, None
        obs, rewards, terminated, truncated, infos = self.batched_env.step(actions)
        self.last_infos = infos
        n = self.n_robots
        done = np.repeat(np.asarray(terminated) | np.asarray(truncated), n)
        slot_infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        ended = np.flatnonzero(infos["reset_mask"])
        if ended.size:
            self._fill_final_infos(slot_infos, ended, infos, terminated, truncated)
        return self._flat(obs), np.asarray(rewards, dtype=np.float32).reshape(-1), done, slot_infos

    def _fill_final_infos(
        self,
        slot_infos: list[dict[str, Any]],
        ended: np.ndarray,
        infos: dict[str, Any],
        terminated: np.ndarray,
        truncated: np.ndarray,
    ) -> None:
        final_obs = infos["final_observation"]
        ep = infos["episode"]
        elapsed = round(time.time() - self._t_start, 6)
        for j in ended:
            team = {k: float(ep[k][j]) for k in EPISODE_KEYS if k.startswith("team_")}
            reason = TERMINATION_REASONS[int(ep["termination_reason"][j])]
            length = int(ep["length"][j])
            for k in range(self.n_robots):
                stats = {key: float(ep[key][j, k]) for key in EPISODE_KEYS if np.ndim(ep[key]) == 2}
                stats.update(team, length=length)
                slot_infos[j * self.n_robots + k] = {
                    "terminal_observation": final_obs[j, k].copy(),
                    "TimeLimit.truncated": bool(truncated[j] and not terminated[j]),
                    "episode": {"r": stats["return"], "l": length, "t": elapsed},
                    "episode_stats": stats,
                    "termination_reason": reason,
                }

    def _flat(self, obs: np.ndarray) -> np.ndarray:
        return np.asarray(obs, dtype=np.float32).reshape(self.num_envs, -1)

    # --- SB3 contract ----------------------------------------------------------------------------
    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Seed the next :meth:`reset`: environment ``j`` (slots ``j·N … j·N + N − 1``) gets ``seed + j``.

        :returns: the seed of every slot.
        """
        if seed is None:
            seed = int(np.random.default_rng().integers(0, 2**31 - 1))
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed must be a non-negative integer or None, got {seed!r}")
        self._pending_seed = int(seed)
        return [int(seed) + j for j in range(self.n_envs) for _ in range(self.n_robots)]

    def close(self) -> None:
        self.batched_env.close()

    def render(self, mode: str | None = None) -> np.ndarray | None:
        """The chosen environment's frame (``render_env`` of the batched environment), not a tiling of all slots."""
        if mode is not None and mode != self.render_mode:
            raise ValueError(f"render mode {mode!r} differs from the environment's render_mode {self.render_mode!r}")
        return self.batched_env.render()

    def get_images(self) -> Sequence[np.ndarray | None]:
        """One frame (the chosen environment's); slots are robots, not separate scenes."""
        return [self.batched_env.render()]

    def _check_indices(self, indices: VecEnvIndices) -> list[int]:
        idx = list(self._get_indices(indices))
        bad = [i for i in idx if not 0 <= int(i) < self.num_envs]
        if bad:
            raise ValueError(f"slot indices must be in [0, {self.num_envs - 1}], got {bad[:5]}")
        return idx

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """The batched environment's attribute, once per requested slot (all slots share it)."""
        idx = self._check_indices(indices)
        value = getattr(self.batched_env, attr_name)
        return [value for _ in idx]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set an attribute of the batched environment; it is shared, so ``indices`` must cover all slots."""
        idx = self._check_indices(indices)
        if len(set(idx)) != self.num_envs:
            raise ValueError("set_attr: every slot shares one batched environment; pass indices=None (all slots)")
        setattr(self.batched_env, attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any):
        """Call a method of the batched environment once; its result is returned for every requested slot."""
        idx = self._check_indices(indices)
        result = getattr(self.batched_env, method_name)(*method_args, **method_kwargs)
        return [result for _ in idx]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        """Slots are not gymnasium environments, so no gymnasium wrapper (e.g. ``Monitor``) wraps them."""
        return [False for _ in self._check_indices(indices)]

    def _get_indices(self, indices: VecEnvIndices) -> Iterable[int]:
        if indices is None:
            return range(self.num_envs)
        if isinstance(indices, (int, np.integer)):
            return [int(indices)]
        return [int(i) for i in indices]


def make_vec_env(num_envs: int, scenario: str | Any = "paper", **kwargs: Any) -> SyncFormationVecEnv:
    """``SyncFormationVecEnv(BatchedEnv(num_envs, scenario, **kwargs))``: ``num_envs · N`` slots.

    :param num_envs: number of environments ``B`` (each contributes ``N`` robot slots).
    :param scenario: preset name or ``EnvConfig``.
    :param kwargs: ``render_mode``, ``render_env``, ``render_size`` and any ``EnvConfig`` field.
    """
    return SyncFormationVecEnv(BatchedEnv(num_envs, scenario, **kwargs))


def make_task_vec_env(task: str | Any, num_envs: int, **kwargs: Any) -> SyncFormationVecEnv:
    """The SB3 face of a task (:mod:`sync_formation_env.tasks`): ``num_envs · N`` slots.

    :param task: a task id (``"paper-vel-50ms-v0"``) or a :class:`~sync_formation_env.tasks.Task`.
    :param num_envs: number of environments ``B``.
    :param kwargs: ``render_mode``, ``render_env``, ``render_size`` of the batched environment.
    """
    from sync_formation_env.tasks import Task, make_task

    t = task if isinstance(task, Task) else make_task(task)
    return SyncFormationVecEnv(t.batched_env(num_envs, **kwargs))


class YawRatePenalty(VecEnvWrapper):
    """Adds ``−weight·(ω/omega_ref)²`` to every slot's reward each step: a learner's own shaping term
    (``TrainConfig.train_yaw_rate_weight``), read from the observation's ``omega`` column after the step (the
    final observation where an episode ended). Evaluation and the episode statistics keep the task's reward.

    :param venv: the slot VecEnv (observations as the environment gives them, before any normalisation).
    :param weight: ``w`` (finite, >= 0).
    :param omega_ref: the yaw rate that costs ``w`` per step [rad/s] (> 0).
    """

    def __init__(self, venv: VecEnv, weight: float, omega_ref: float) -> None:
        if not (math.isfinite(weight) and weight >= 0) or not (math.isfinite(omega_ref) and omega_ref > 0):
            raise ValueError(
                f"the yaw-rate penalty needs a finite weight >= 0 and omega_ref > 0, got {weight}, {omega_ref}"
            )
        super().__init__(venv)
        self.weight, self.omega_ref = float(weight), float(omega_ref)

    def reset(self) -> np.ndarray:
        return self.venv.reset()

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, done, infos = self.venv.step_wait()
        omega = np.asarray(obs[:, _OMEGA], dtype=np.float64)
        for k in np.flatnonzero(done):
            omega[k] = infos[k]["terminal_observation"][_OMEGA]
        penalty = self.weight * (omega / self.omega_ref) ** 2
        return obs, (rewards - penalty).astype(np.float32), done, infos


class PotentialShaping(VecEnvWrapper):
    """Adds the potential-based shaping ``c·(‖e_t‖ − γ‖e_t+1‖)`` to every slot's reward (potential ``Φ = −c‖e_i‖``;
    Ng, Harada & Russell 1999): a learner's own training signal (``TrainConfig.potential_shaping``), the same as
    MAPPO's (:func:`training.mappo.train.potential_shaping`). ``e_t`` is the error of the observation the action was taken
    on, ``e_t+1`` that of the step's (the final observation where an episode ended, so ending with a large error is
    charged: at a termination ``Φ(s_T) = −c‖e_T‖`` is kept, not set to 0, so the shaped return differs from the
    task's by a policy-dependent ``−γ^T c‖e_T‖`` where an episode terminates; see
    :func:`training.mappo.train.potential_shaping`). Evaluation and the episode statistics keep the task's reward.

    :param venv: the slot VecEnv (observations as the environment gives them, before any normalisation).
    :param weight: ``c`` [1/m] (finite, >= 0).
    :param gamma: the learner's discount factor, in (0, 1].
    """

    def __init__(self, venv: VecEnv, weight: float, gamma: float) -> None:
        if not (math.isfinite(weight) and weight >= 0) or not (0 < gamma <= 1):
            raise ValueError(
                f"the potential shaping needs a finite weight >= 0 and gamma in (0, 1], got {weight}, {gamma}"
            )
        super().__init__(venv)
        self.weight, self.gamma = float(weight), float(gamma)
        self._e_now: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        obs = self.venv.reset()
        self._e_now = _error_norm(obs)
        return obs

    def step_wait(self) -> VecEnvStepReturn:
        if self._e_now is None:
            raise RuntimeError("PotentialShaping: step() before reset()")
        obs, rewards, done, infos = self.venv.step_wait()
        e_obs = _error_norm(obs)  # where an episode ended: the next episode's first, acted on next
        e_next = e_obs.copy()
        for k in np.flatnonzero(done):
            e_next[k] = _error_norm(infos[k]["terminal_observation"])
        shaping = self.weight * (self._e_now - self.gamma * e_next)
        self._e_now = e_obs
        return obs, (rewards + shaping).astype(np.float32), done, infos


def _error_norm(obs: np.ndarray) -> np.ndarray:
    """‖e_i‖ of each slot's observation ``(..., D)`` -> ``(...)``, in float64."""
    return np.linalg.norm(np.asarray(obs[..., _E], dtype=np.float64), axis=-1)
