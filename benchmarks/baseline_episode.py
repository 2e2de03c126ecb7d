"""Wall-clock cost of the baseline: a full episode of environment + synchronous controller.

``python -m benchmarks.baseline_episode`` times, on the ``paper`` scenario (10 s = 2000 steps):

* the batched engine with ``B = 1`` (one episode) and with ``B = --batch`` (per episode),
* the PettingZoo environment (dict API, ``B = 1``),

each the best of ``--repeats`` runs, and prints one line per case.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from baselines import make_policy
from evaluation.rollout import run_episodes
from sync_formation_env._cli import DefaultsHelpFormatter
from sync_formation_env.env import SyncFormationEnv
from sync_formation_env.scenarios import make_config

__all__ = ["main", "time_engine_episode", "time_pettingzoo_episode"]


def time_engine_episode(scenario: str, policy: str, batch: int) -> float:
    """Seconds for one batch of ``batch`` full episodes on the engine (recording included)."""
    cfg = make_config(scenario)
    pol = make_policy(policy, cfg)
    t0 = time.perf_counter()
    run_episodes(cfg, pol, list(range(batch)))
    return time.perf_counter() - t0


def time_pettingzoo_episode(scenario: str, policy: str) -> float:
    """Seconds for one full episode through the PettingZoo dict API."""
    env = SyncFormationEnv(scenario=scenario)
    pol = make_policy(policy, env.config)
    t0 = time.perf_counter()
    obs, _ = env.reset(seed=0)
    pol.reset(1)
    agents = env.possible_agents
    while env.agents:
        act = pol(np.stack([obs[a] for a in agents])[None])[0]
        obs, *_ = env.step({a: act[i] for i, a in enumerate(agents)})
    return time.perf_counter() - t0


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m benchmarks.baseline_episode", description=__doc__.split("\n\n")[0],
                                formatter_class=DefaultsHelpFormatter)  # fmt: skip
    p.add_argument("--scenario", default="paper", help="scenario preset")
    p.add_argument("--policy", default="synchronous", help="named policy")
    p.add_argument("--batch", type=int, default=32, help="B of the batched case")
    p.add_argument("--repeats", type=int, default=3, help="runs per case (the best is kept)")
    args = p.parse_args(argv)
    if args.batch < 1 or args.repeats < 1:
        raise SystemExit("--batch and --repeats must be >= 1")
    steps = make_config(args.scenario).max_steps
    one = min(time_engine_episode(args.scenario, args.policy, 1) for _ in range(args.repeats))
    many = min(time_engine_episode(args.scenario, args.policy, args.batch) for _ in range(args.repeats))
    pz = min(time_pettingzoo_episode(args.scenario, args.policy) for _ in range(args.repeats))
    print(f"{args.scenario}, {args.policy}, {steps} steps per episode (best of {args.repeats}):")
    print(f"  engine B=1:            {one:.3f} s per episode")
    print(f"  engine B={args.batch:<3d}          {many / args.batch:.4f} s per episode ({many:.3f} s per batch)")
    print(f"  PettingZoo dict API:   {pz:.3f} s per episode")


if __name__ == "__main__":
    main()
