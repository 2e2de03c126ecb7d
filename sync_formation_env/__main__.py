"""``python -m sync_formation_env``: a short random-policy rollout on a scenario, with a summary."""

from __future__ import annotations

import argparse

import numpy as np

from .env import SyncFormationEnv
from .scenarios import scenario_names


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--scenario", default="paper", choices=scenario_names())
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    env = SyncFormationEnv(scenario=args.scenario)
    env.reset(seed=args.seed)
    rng = np.random.default_rng(args.seed)
    ret, steps, info = 0.0, 0, {}
    while env.agents:
        _, rew, _, _, info = env.step({a: rng.uniform(-1, 1, 2) for a in env.agents})
        ret += sum(rew.values())
        steps += 1
    any_info = next(iter(info.values()))
    err = max(float(np.linalg.norm(i["position_error"])) for i in info.values())
    print(
        f"scenario={args.scenario} robots={env.config.n_robots} steps={steps} t={any_info['time']:.3f}s "
        f"team_return={ret:.2f} max_final_position_error={err:.3f}m end={any_info['termination_reason'] or 'horizon'}"
    )


if __name__ == "__main__":
    main()
