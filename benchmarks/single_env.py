"""Step functions of the single environments :mod:`benchmarks.bench` times against each other: the PettingZoo
``parallel_env``, its AEC face, a task's environment and MPE2's ``simple_spread`` (random actions drawn beforehand,
reset at episode end)."""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from sync_formation_env.env import SyncFormationEnv

if TYPE_CHECKING:
    from benchmarks.bench import BenchSettings

__all__ = ["FORMATION_TASK_ID", "MPE2_SPREAD_MODULES", "POOL", "TASK_ID", "aec_step", "mpe2_spread_module", "mpe2_step", "pettingzoo_step",
           "task_step"]  # fmt: skip

POOL = 64  #: pre-drawn random action sets, cycled
#: the task environment timed beside MPE2 (velocity interface, 50 ms control)
TASK_ID = "paper-vel-50ms-v0"
#: the formation task timed beside it (the same interface, with disturbance events)
FORMATION_TASK_ID = "formation-vel-50ms-v0"


def pettingzoo_step(s: BenchSettings) -> Callable[[int], None]:
    """A step function of the PettingZoo environment (random actions, reset at episode end)."""
    env = SyncFormationEnv("paper")
    env.reset(seed=s.seed)
    rng = np.random.default_rng(s.seed)
    pool = rng.uniform(-1, 1, (POOL, env.config.n_robots, 2)).astype(np.float32)
    pool_dicts = [{a: pool[p, i] for i, a in enumerate(env.possible_agents)} for p in range(POOL)]

    def step(n: int) -> None:
        if not env.agents:
            env.reset()
        env.step(pool_dicts[n % POOL])

    return step


def aec_step(s: BenchSettings, max_cycles: int | None = None) -> tuple[Callable[[int], None], int]:
    """A step function of the AEC face (one agent's action per call) and the number of agents.

    :param max_cycles: episode length in environment steps (default: the scenario's).
    """
    from sync_formation_env.sync_formation_v0 import env as aec_env

    env = aec_env(scenario="paper", max_cycles=max_cycles)
    env.reset(seed=s.seed)
    rng = np.random.default_rng(s.seed)
    pool = rng.uniform(-1, 1, (POOL, 2)).astype(np.float32)

    def step(n: int) -> None:
        if not env.agents:
            env.reset()
        agent = env.agent_selection
        done = env.terminations[agent] or env.truncations[agent]  # a finished agent steps with None (AEC API)
        env.step(None if done else pool[n % POOL])

    return step, len(env.possible_agents)


def task_step(s: BenchSettings, task_id: str = TASK_ID) -> Callable[[int], None]:
    """A step function of the parallel environment of ``task_id`` (random actions, reset at episode end)."""
    from sync_formation_env.tasks import make_task

    env = make_task(task_id).parallel_env()
    env.reset(seed=s.seed)
    rng = np.random.default_rng(s.seed)
    agents = list(env.possible_agents)
    pool = [{a: rng.uniform(-1, 1, 2).astype(np.float32) for a in agents} for _ in range(POOL)]

    def step(n: int) -> None:
        if not env.agents:
            env.reset(seed=s.seed + n)
        env.step(pool[n % POOL])

    return step


#: MPE2's simple_spread modules, newest first (mpe2 1.2 renamed simple_spread_v3 to simple_spread_v4)
MPE2_SPREAD_MODULES = ("simple_spread_v4", "simple_spread_v3")


def mpe2_spread_module() -> Any | None:
    """The newest ``simple_spread`` module of the installed MPE2 (:data:`MPE2_SPREAD_MODULES`), ``None`` if absent."""
    for name in MPE2_SPREAD_MODULES:
        try:
            return importlib.import_module(f"mpe2.{name}")
        except ImportError:
            continue
    return None


def mpe2_step(s: BenchSettings) -> Callable[[int], None] | None:
    """A step function of MPE2's simple_spread (N = 4, continuous), or ``None`` if not installed."""
    spread = mpe2_spread_module()
    if spread is None:
        return None
    env = spread.parallel_env(N=4, continuous_actions=True, max_cycles=25)
    env.reset(seed=s.seed)
    rng = np.random.default_rng(s.seed)
    agents = list(env.possible_agents)
    shape = env.action_space(agents[0]).shape
    pool = [{a: rng.uniform(0, 1, shape).astype(np.float32) for a in agents} for _ in range(POOL)]

    def step(n: int) -> None:
        if not env.agents:
            env.reset()
        env.step(pool[n % POOL])

    return step
