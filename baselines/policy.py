"""The policy protocol shared by every named policy, and the two trivial policies.

A policy maps the environment's observations ``(B, N, OBS_DIM)`` float32 to actions ``(B, N, 2)``
float32 in the environment's action units (``config.action_mode``: wheel torques divided by
``torque_limit`` by default, N·m with ``action_mode="physical"``). Policies with internal state
(the synchronous controller's integral) clear it in :meth:`Policy.reset`.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from sync_formation_env.config import EnvConfig
from sync_formation_env.engine import action_box
from sync_formation_env.observation import OBS_DIM

__all__ = ["Policy", "ZeroPolicy", "RandomPolicy", "action_bounds", "check_obs", "reset_ids"]


@runtime_checkable
class Policy(Protocol):
    """What the evaluation script and the trainer call."""

    def reset(self, batch_size: int, env_ids: np.ndarray | None = None) -> None:
        """Clear internal state of ``env_ids`` (all if ``None``); a new ``batch_size`` re-sizes the state."""

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """``obs`` ``(B, N, OBS_DIM)`` float32 -> actions ``(B, N, 2)`` float32 in the env's action units."""


def action_bounds(config: EnvConfig) -> tuple[float, float, float]:
    """``(low, high, torque_per_unit)``: the action box and the N·m that one action unit stands for.

    :raises ValueError: for the velocity interface — the analytic laws command wheel torques; evaluate
        them on the torque interface of the same scenario (a task's ``reference_config``).
    """
    if config.action_interface != "torque":
        raise ValueError(
            f"this policy outputs wheel torques but the environment takes action_interface="
            f"{config.action_interface!r}; run it with action_interface='torque' (a task's reference_config)"
        )
    low, high, scale = action_box(config)  # the engine's box: one definition
    return float(low), float(high), float(scale)


def check_obs(obs: np.ndarray, n_robots: int) -> np.ndarray:
    """Validate an observation batch ``(B, N, OBS_DIM)``; returns it as float64."""
    x = np.asarray(obs, dtype=np.float64)
    if x.ndim != 3 or x.shape[1:] != (n_robots, OBS_DIM):
        raise ValueError(f"observations must have shape (B, {n_robots}, {OBS_DIM}), got {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError("observations must be finite")
    return x


def reset_ids(batch_size: int, env_ids: np.ndarray | None) -> np.ndarray:
    """``env_ids`` as an index array (all environments when ``None``), validated against ``batch_size``."""
    if isinstance(batch_size, bool) or not isinstance(batch_size, (int, np.integer)) or batch_size < 1:
        raise ValueError(f"batch_size must be an integer >= 1, got {batch_size!r}")
    if env_ids is None:
        return np.arange(batch_size)
    ids = np.asarray(env_ids, dtype=np.int64).reshape(-1)
    if ids.size and (ids.min() < 0 or ids.max() >= batch_size):
        raise ValueError(f"env_ids must lie in [0, {batch_size}), got {ids.tolist()}")
    return ids


class ZeroPolicy:
    """Zero wheel torques: the robots stay at rest (a lower bound for any controller)."""

    def __init__(self, config: EnvConfig) -> None:
        self.n_robots = config.n_robots

    def reset(self, batch_size: int, env_ids: np.ndarray | None = None) -> None:
        reset_ids(batch_size, env_ids)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        x = check_obs(obs, self.n_robots)
        return np.zeros(x.shape[:2] + (2,), dtype=np.float32)


class RandomPolicy:
    """Uniformly random actions over the whole action box.

    :param config: the environment settings (for the action box).
    :param rng: the generator every draw comes from.
    """

    def __init__(self, config: EnvConfig, rng: np.random.Generator | None = None) -> None:
        self.n_robots = config.n_robots
        low, high, _ = action_bounds(config)
        if not (np.isfinite(low) and np.isfinite(high)):
            raise ValueError("the random policy needs a finite torque_limit")
        self.low, self.high = low, high
        self.rng = rng if rng is not None else np.random.default_rng(0)

    def reset(self, batch_size: int, env_ids: np.ndarray | None = None) -> None:
        reset_ids(batch_size, env_ids)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        x = check_obs(obs, self.n_robots)
        return self.rng.uniform(self.low, self.high, x.shape[:2] + (2,)).astype(np.float32)
