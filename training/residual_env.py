"""The residual wrapper: a batched environment whose action is a correction of the synchronous controller.

:class:`ResidualBatchedEnv` has the :class:`~sync_formation_env.vector.BatchedEnv` interface, so the
SB3 adapter (:class:`training.vec_env.SyncFormationVecEnv`) takes it unchanged. Each step it applies

    a = clip(a_base + alpha · a_res, box),        a_res ∈ [−1, 1]²  (the learned part)

with ``a_base`` the base policy's action on the current observation (computed here, once per step,
so the controller's integral advances exactly as in a plain baseline run). Where an environment is
reset automatically (``infos["reset_mask"]``) the controller's state for it is cleared. With
``a_res = 0`` the trajectory is the base policy's, bit for bit.

With ``observe_base_action`` the policy's observation is the environment's plus ``a_base`` (2 more
values). The final observation of an episode that ended is augmented with the base action applied at
its last step (the controller is not queried a second time; that entry only feeds value bootstrapping).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces

from baselines.residual import augment_observation, compose_residual
from sync_formation_env.vector import BatchedEnvLike

__all__ = ["ResidualBatchedEnv"]


class ResidualBatchedEnv:
    """A batched environment whose actions are residuals on top of ``base``.

    :param env: the batched environment (:class:`~sync_formation_env.vector.BatchedEnv` or alike).
    :param base: the base policy (``baselines.make_policy(...)``): ``reset(batch_size, env_ids)``,
        ``__call__(obs (B, N, D)) -> (B, N, 2)``.
    :param alpha: residual scale in action units (> 0; 0.2 = a fifth of the torque limit).
    :param observe_base_action: append ``a_base`` to the observation.
    :param hold: control steps per residual: one call of :meth:`step` holds ``a_res`` for ``hold``
        environment steps (the controller still acts every step) and returns the summed rewards; it
        stops early at an episode end. ``1``: a new residual every step.
    """

    def __init__(
        self, env: BatchedEnvLike, base: Any, alpha: float = 0.2, observe_base_action: bool = True, hold: int = 1
    ) -> None:
        if not (np.isfinite(alpha) and alpha > 0):
            raise ValueError(f"alpha must be finite and > 0, got {alpha!r}")
        if isinstance(hold, bool) or not isinstance(hold, int) or hold < 1:
            raise ValueError(f"hold must be an integer >= 1, got {hold!r}")
        self.hold = hold
        self.env = env
        self.base = base
        self.alpha = float(alpha)
        self.observe_base_action = bool(observe_base_action)
        self.config = env.config
        self.num_envs = env.num_envs
        self.n_robots = env.n_robots
        self.render_mode = env.render_mode
        inner = env.action_space
        self._low, self._high = float(inner.low[0]), float(inner.high[0])
        self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        o = env.observation_space
        if self.observe_base_action:
            low = np.concatenate([o.low, np.full(2, self._low, np.float32)])
            high = np.concatenate([o.high, np.full(2, self._high, np.float32)])
            self.observation_space = spaces.Box(low, high, dtype=np.float32)
        else:
            self.observation_space = o
        self._a_base: np.ndarray | None = None

    def _observe(self, obs: np.ndarray, a_base: np.ndarray) -> np.ndarray:
        return augment_observation(obs, a_base) if self.observe_base_action else obs

    def reset(self, seed: int | Sequence[int] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        obs, infos = self.env.reset(seed=seed)
        self.base.reset(self.num_envs)
        self._a_base = np.asarray(self.base(obs), dtype=np.float32)
        infos["base_action"] = self._a_base
        return self._observe(obs, self._a_base), infos

    def step(self, residual: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """:param residual: ``(B, N, 2)`` in ``[−1, 1]`` (clipped)."""
        if self._a_base is None:
            raise RuntimeError("call reset() before step()")
        r = np.asarray(residual, dtype=np.float64)
        if r.shape != (self.num_envs, self.n_robots, 2):
            raise ValueError(f"residual actions must have shape {(self.num_envs, self.n_robots, 2)}, got {r.shape}")
        if not np.all(np.isfinite(r)):
            raise ValueError("residual actions must be finite")
        total = None
        for _ in range(self.hold):
            applied_base = self._a_base
            action = compose_residual(applied_base, r, self.alpha, self._low, self._high)
            obs, rewards, terminated, truncated, infos = self.env.step(action)
            total = rewards.copy() if total is None else total + rewards
            mask = np.asarray(infos["reset_mask"], dtype=bool)
            if mask.any():
                self.base.reset(self.num_envs, np.flatnonzero(mask))
            self._a_base = np.asarray(self.base(obs), dtype=np.float32)
            if mask.any():
                break
        if "final_observation" in infos:
            infos["final_observation"] = self._observe(infos["final_observation"], applied_base)
        infos["base_action"] = applied_base
        infos["applied_action"] = action
        return self._observe(obs, self._a_base), total, terminated, truncated, infos

    def render(self) -> np.ndarray | None:
        return self.env.render()

    def close(self) -> None:
        self.env.close()
