"""Batched episodes on the engine: one environment per seed, one policy for all of them.

The engine is driven directly (``B`` = number of seeds), environment ``j`` seeded with
``np.random.default_rng(seeds[j])`` — the same stream as the PettingZoo environment's
``reset(seed=seeds[j])``. Only :class:`~sync_formation_env.engine.StepResult` fields are recorded.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from baselines.policy import Policy
from sync_formation_env.config import EnvConfig
from sync_formation_env.engine import Engine
from sync_formation_env.events import events_of

__all__ = ["Trace", "run_episodes"]


@dataclass(frozen=True)
class Trace:
    """What one batch of episodes recorded. ``T`` = recorded instants (reset + every step).

    :param time: ``(T,)`` [s].
    :param position: ``(T, B, N, 2)`` robot positions q_i [m] (``q^d − e``).
    :param desired: ``(T, B, N, 2)`` desired positions q_i^d [m].
    :param position_error: ``(T, B, N, 2)`` e_i [m].
    :param sync_error: ``(T, B, N, 2)`` ε_i [m].
    :param torque: ``(T, B, N, 2)`` applied wheel torques [N·m] (row 0: zeros at reset).
    :param reward: ``(T, B, N)`` per-robot rewards (row 0: zeros at reset).
    :param valid: ``(T, B)`` bool, False after an environment's episode ended early.
    :param terminated: ``(B,)`` bool, the episode ended early.
    :param reason: ``(B,)`` int termination codes (``engine.TERMINATION_REASONS``).
    :param config: the settings the episodes ran with.
    :param seeds: ``(B,)`` the seeds.
    :param velocity: ``(T, B, N, 2)`` the robots' forward speed v [m/s] and yaw rate ω [rad/s] (the true state;
        ``None`` in traces made by hand).
    :param events: ``(B, MAX_EVENTS, 6)`` the episodes' drawn events (:mod:`sync_formation_env.events`; all zero
        without events; ``None`` in traces made by hand).
    """

    time: np.ndarray
    position: np.ndarray
    desired: np.ndarray
    position_error: np.ndarray
    sync_error: np.ndarray
    torque: np.ndarray
    reward: np.ndarray
    valid: np.ndarray
    terminated: np.ndarray
    reason: np.ndarray
    config: EnvConfig
    seeds: np.ndarray
    velocity: np.ndarray | None = None
    events: np.ndarray | None = None


def run_episodes(
    config: EnvConfig, policy: Policy, seeds: Sequence[int], max_steps: int | None = None, progress: bool = False
) -> Trace:
    """Run one episode per seed in a batch, until every episode ended or ``max_steps`` steps.

    :param config: environment settings.
    :param policy: the policy (reset here to ``len(seeds)`` environments).
    :param seeds: one integer seed per environment.
    :param max_steps: optional cap on the steps (default ``config.max_steps``).
    :param progress: show a tqdm progress bar over the steps.
    """
    seeds_arr = np.asarray(list(seeds), dtype=np.int64)
    if seeds_arr.ndim != 1 or seeds_arr.size < 1:
        raise ValueError(f"seeds must be a non-empty list of integers, got {seeds!r}")
    steps = config.max_steps if max_steps is None else int(max_steps)
    if steps < 1:
        raise ValueError(f"max_steps must be >= 1, got {max_steps!r}")
    B = int(seeds_arr.size)
    engine = Engine(config, B)
    res = engine.reset([np.random.default_rng(int(s)) for s in seeds_arr])
    events = events_of(engine)
    policy.reset(B)
    keys = ("position", "desired", "position_error", "sync_error", "torque", "velocity")
    rec: dict[str, list[np.ndarray]] = {k: [] for k in keys}
    rewards, valid, times = [], [], []
    alive = np.ones(B, dtype=bool)
    terminated = np.zeros(B, dtype=bool)
    reason = np.zeros(B, dtype=np.int64)

    def record(r, torque: np.ndarray, reward: np.ndarray) -> None:
        rec["desired"].append(r.targets.q.copy())
        rec["position_error"].append(r.errors.e.copy())
        rec["position"].append(r.targets.q - r.errors.e)
        rec["sync_error"].append(r.errors.sync.copy())
        rec["torque"].append(torque)
        rec["velocity"].append(engine.robot_state[..., 3:5].copy())
        rewards.append(reward)
        valid.append(alive.copy())
        times.append(float(r.time[0]))

    record(res, np.zeros_like(res.torque), np.zeros_like(res.reward))
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=steps, desc="steps", unit="step", leave=False)
    for _ in range(steps):
        with np.errstate(over="ignore", invalid="ignore"):  # ended environments may hold huge clamped values
            action = policy(res.obs)
        action = np.where(alive[:, None, None], action, 0.0)  # ended environments only idle until all end
        res = engine.step(action)
        record(res, res.torque.copy(), res.reward.copy())
        ended_now = alive & res.terminated
        terminated |= ended_now
        reason[ended_now] = res.reason[ended_now]
        alive &= ~(res.terminated | res.truncated)
        if bar is not None:
            bar.update(1)
        if not alive.any():
            break
    if bar is not None:
        bar.close()
    return Trace(
        time=np.asarray(times),
        **{k: np.stack(v) for k, v in rec.items()},
        reward=np.stack(rewards),
        valid=np.stack(valid),
        terminated=terminated,
        reason=reason,
        config=config,
        seeds=seeds_arr,
        events=events,
    )
