"""The residual wrapper: a batched environment whose action is a correction of the synchronous controller.

:class:`ResidualBatchedEnv` has the :class:`~sync_formation_env.vector.BatchedEnv` interface, so the
SB3 adapter (:class:`training.sb3.vec_env.SyncFormationVecEnv`) takes it unchanged. Each control step it applies

    a = clip(a_base + alpha · a_res, box),        a_res ∈ [−1, 1]²  (the learned part)

with ``a_base`` the base policy's action on the current observation (computed here, once per step,
so the controller's integral advances exactly as in a plain baseline run). Where an environment is
reset automatically (``infos["reset_mask"]``) the controller's state for it is cleared. With
``a_res = 0`` the trajectory is the base policy's, bit for bit.

**Hold.** With ``hold = k`` one call of :meth:`ResidualBatchedEnv.step` (one learner step) applies
the residual for ``k`` control steps of every environment, through the same per-environment phase
as evaluation (:class:`training.sb3.residual.ResidualHold`: new residuals at steps ``0, k, 2k, …`` of
each episode). An environment whose episode ends after ``j < k`` of those steps reports that end
(its rewards summed over the ``j`` steps); the steps the others still take are idle for it and then
it starts its next episode afresh (:meth:`~sync_formation_env.vector.BatchedEnv.restart`), so its next
learner step starts at phase 0 too. :attr:`ResidualBatchedEnv.robot_steps` counts only steps that
belong to reported transitions.

**Observations.** With ``observe_base_action`` the policy's observation is the environment's plus
``a_base`` (2 more values). ``infos["final_observation"]`` keeps the :class:`BatchedEnv` contract:
equal to the returned observation where no episode ended; where one ended, its last observation
augmented with the base action the controller would take on it (queried on a copy of the controller,
so its state is not advanced), which is what SB3 bootstraps from at a truncation.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces

from sync_formation_env._validate import check_positive
from sync_formation_env.vector import BatchedEnvLike

from .residual import ResidualHold, augment_observation, compose_residual

__all__ = ["ResidualBatchedEnv"]


class ResidualBatchedEnv:
    """A batched environment whose actions are residuals on top of ``base``.

    :param env: the batched environment (:class:`~sync_formation_env.vector.BatchedEnv` or alike; with
        ``hold > 1`` it must offer ``restart(env_ids)``).
    :param base: the base policy (``baselines.make_policy(...)``): ``reset(batch_size, env_ids)``,
        ``__call__(obs (B, N, D)) -> (B, N, 2)``.
    :param alpha: residual scale in action units (> 0; 0.2 = a fifth of the torque limit).
    :param observe_base_action: append ``a_base`` to the observation.
    :param hold: control steps per residual (module docstring); ``1``: a new residual every step.
    """

    def __init__(
        self, env: BatchedEnvLike, base: Any, alpha: float = 0.2, observe_base_action: bool = True, hold: int = 1
    ) -> None:
        check_positive("alpha", alpha)
        self.holder = ResidualHold(hold)
        self.hold = self.holder.hold
        if self.hold > 1 and not callable(getattr(env, "restart", None)):
            raise ValueError("hold > 1 needs an environment with restart(env_ids) (BatchedEnv has it)")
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
        #: robot-steps of the reported transitions (idle steps of an environment that ended mid-hold excluded)
        self.robot_steps = 0

    def _observe(self, obs: np.ndarray, a_base: np.ndarray) -> np.ndarray:
        return augment_observation(obs, a_base) if self.observe_base_action else obs

    def reset(self, seed: int | Sequence[int] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        obs, infos = self.env.reset(seed=seed)
        self.base.reset(self.num_envs)
        self.holder.reset(self.num_envs, self.n_robots)
        self._a_base = np.asarray(self.base(obs), dtype=np.float32)
        infos["base_action"] = self._a_base
        return self._observe(obs, self._a_base), infos

    def _final_base_action(self, final_obs: np.ndarray) -> np.ndarray:
        """The base action on the finished episodes' last observations, from a copy of the controller."""
        return np.asarray(copy.deepcopy(self.base)(final_obs), dtype=np.float32)

    def step(self, residual: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Apply ``residual`` for ``hold`` control steps of every environment (module docstring).

        :param residual: ``(B, N, 2)`` in ``[−1, 1]`` (clipped).
        :returns: observations, rewards summed over each environment's steps of this call, ``terminated``,
            ``truncated`` and infos, each environment's from the control step that ended its transition.
        """
        if self._a_base is None:
            raise RuntimeError("call reset() before step()")
        r = np.asarray(residual, dtype=np.float64)
        if r.shape != (self.num_envs, self.n_robots, 2):
            raise ValueError(f"residual actions must have shape {(self.num_envs, self.n_robots, 2)}, got {r.shape}")
        if not np.all(np.isfinite(r)):
            raise ValueError("residual actions must be finite")
        B, N = self.num_envs, self.n_robots
        active = np.ones(B, dtype=bool)  # still in the episode this transition started in
        total = np.zeros((B, N))
        out: dict[str, Any] = {}
        for k in range(self.hold):
            held = self.holder.take(r)
            applied_base = self._a_base
            action = compose_residual(applied_base, held, self.alpha, self._low, self._high)
            obs, rewards, terminated, truncated, infos = self.env.step(action)
            mask = np.asarray(infos["reset_mask"], dtype=bool)
            total[active] += rewards[active]
            self.robot_steps += int(active.sum()) * N
            infos["base_action"] = applied_base
            infos["applied_action"] = action
            infos["terminated"], infos["truncated"] = terminated, truncated
            ended = mask & active
            final = self._observe(obs, applied_base)  # placeholder rows, replaced below
            if ended.any():
                final = np.array(final)
                last_obs = infos["final_observation"]
                final[ended] = self._observe(last_obs, self._final_base_action(last_obs))[ended]
            infos["final_observation"] = final
            _merge_rows(out, infos, active)
            if mask.any():
                self.base.reset(B, np.flatnonzero(mask))
            active &= ~mask
            last = k == self.hold - 1 or not active.any()
            if last:
                idle = ~active & ~ended  # ended before this control step: they idled since, restart in phase
                if idle.any():
                    ids = np.flatnonzero(idle)
                    obs = self.env.restart(ids)  # type: ignore[attr-defined]
                    self.base.reset(B, ids)
                self.holder.reset(B, N, np.flatnonzero(~active))
            self._a_base = np.asarray(self.base(obs), dtype=np.float32)
            if last:
                break
        new_obs = self._observe(obs, self._a_base)
        final = out["final_observation"]
        keep = ~out["reset_mask"]
        final[keep] = new_obs[keep]  # the contract: equal to obs where no episode ended
        terminated, truncated = out.pop("terminated"), out.pop("truncated")
        return new_obs, total, terminated, truncated, out

    def render(self) -> np.ndarray | None:
        return self.env.render()

    def close(self) -> None:
        self.env.close()


def _merge_rows(out: dict[str, Any], infos: dict[str, Any], rows: np.ndarray) -> None:
    """Copy into ``out`` the environment rows ``rows`` of every per-environment array of ``infos`` (recursively)."""
    for key, value in infos.items():
        if isinstance(value, dict):
            _merge_rows(out.setdefault(key, {}), value, rows)
        elif isinstance(value, np.ndarray) and value.ndim >= 1 and value.shape[0] == rows.shape[0]:
            if key not in out:
                out[key] = np.array(value)  # a writable copy: the first step reports every environment
            else:
                out[key][rows] = value[rows]
        elif key not in out:
            out[key] = value
