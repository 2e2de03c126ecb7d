"""Several batched environments with different settings behind one batched interface.

The engine steps ``B`` environments that share one :class:`~sync_formation_env.config.EnvConfig`.
A task that trains on many formations at once (the procedural task of :mod:`sync_formation_env.tasks`)
needs environments with different formations side by side: :class:`ConcatBatchedEnv` holds one
:class:`~sync_formation_env.vector.BatchedEnv` per setting and concatenates their arrays along the
batch axis, so that :class:`training.sb3.vec_env.SyncFormationVecEnv` (or any user of the
:class:`~sync_formation_env.vector.BatchedEnvLike` interface) sees ``sum(B_k)`` environments.

All parts must have the same number of robots and the same action box. Their observation bounds
are merged (the lowest low, the highest high). Seeding follows :class:`BatchedEnv`: ``reset(seed=s)``
seeds environment ``j`` of the whole batch with ``s + j``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces

from .vector import BatchedEnv

__all__ = ["ConcatBatchedEnv"]


def _concat(parts: list[Any]) -> Any:
    """Concatenate per-part info values along the batch axis (dicts key by key; scalars kept from the first)."""
    first = parts[0]
    if isinstance(first, dict):
        return {k: _concat([p[k] for p in parts]) for k in first}
    if isinstance(first, np.ndarray) and first.ndim >= 1:
        return np.concatenate(parts, axis=0)
    return first


class ConcatBatchedEnv:
    """``sum(B_k)`` environments made of the batched environments ``parts``, in order.

    :param parts: the batched environments (same ``n_robots``, same action box).
    """

    def __init__(self, parts: Sequence[BatchedEnv]) -> None:
        parts = list(parts)
        if not parts:
            raise ValueError("ConcatBatchedEnv needs at least one batched environment")
        n = {p.n_robots for p in parts}
        if len(n) != 1:
            raise ValueError(f"every part must have the same number of robots, got {sorted(n)}")
        a0 = parts[0].action_space
        for p in parts[1:]:
            if not (np.array_equal(p.action_space.low, a0.low) and np.array_equal(p.action_space.high, a0.high)):
                raise ValueError("every part must have the same action box")
        self.parts = parts
        self.n_robots = parts[0].n_robots
        self.num_envs = sum(p.num_envs for p in parts)
        self.config = parts[0].config  #: the first part's settings (spaces, control step)
        self.configs = [p.config for p in parts]
        low = np.min([p.observation_space.low for p in parts], axis=0)
        high = np.max([p.observation_space.high for p in parts], axis=0)
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self.action_space = a0
        self.render_mode = None
        self._offsets = np.cumsum([0] + [p.num_envs for p in parts])

    def reset(self, seed: int | Sequence[int] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every environment (``seed`` as in :meth:`BatchedEnv.reset`, over the whole batch)."""
        if seed is not None and not isinstance(seed, (int, np.integer)):
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"reset needs {self.num_envs} seeds, got {len(seeds)}")
        outs = []
        for k, p in enumerate(self.parts):
            lo, hi = self._offsets[k], self._offsets[k + 1]
            if seed is None:
                s: Any = None
            elif isinstance(seed, (int, np.integer)):
                s = int(seed) + int(lo)
            else:
                s = seeds[lo:hi]
            outs.append(p.reset(seed=s))
        return np.concatenate([o[0] for o in outs], axis=0), _concat([o[1] for o in outs])

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step every part with its slice of ``actions`` ``(sum B_k, N, 2)``."""
        a = np.asarray(actions)
        if a.shape[:1] != (self.num_envs,):
            raise ValueError(f"actions must have shape ({self.num_envs}, {self.n_robots}, 2), got {a.shape}")
        for k, p in enumerate(self.parts):  # validate every slice first: a bad action changes nothing
            p.engine.check_action(a[self._offsets[k] : self._offsets[k + 1]])
        outs = [p.step(a[self._offsets[k] : self._offsets[k + 1]]) for k, p in enumerate(self.parts)]
        obs, rew, term, trunc = (np.concatenate([o[i] for o in outs], axis=0) for i in range(4))
        return obs, rew, term, trunc, _concat([o[4] for o in outs])

    def state(self) -> np.ndarray:
        return np.concatenate([p.state() for p in self.parts], axis=0)

    def final_state(self) -> np.ndarray:
        """:meth:`BatchedEnv.final_state <sync_formation_env.vector.BatchedEnv.final_state>` of every part."""
        return np.concatenate([p.final_state() for p in self.parts], axis=0)

    def render(self) -> np.ndarray | None:
        return None

    def close(self) -> None:
        for p in self.parts:
            p.close()
