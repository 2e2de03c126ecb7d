"""``python -m sync_formation_env``: a short random-policy rollout on a scenario, with a summary."""

from __future__ import annotations

import argparse

import numpy as np

from ._cli import DefaultsHelpFormatter
from .engine import TERMINATION_REASONS
from .env import SyncFormationEnv
from .scenarios import scenario_names


def main(argv: list[str] | None = None) -> None:
    """Command line: see ``python -m sync_formation_env --help``."""
    p = argparse.ArgumentParser(
        prog="python -m sync_formation_env", description=__doc__, formatter_class=DefaultsHelpFormatter
    )
    p.add_argument("--scenario", default="paper", choices=scenario_names(), help="scenario preset")
    p.add_argument("--seed", type=int, default=0, help="seed of the reset and of the random actions")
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
        f"team_return={ret:.2f} max_final_position_error={err:.3f}m end={TERMINATION_REASONS[any_info['termination_reason']] or 'horizon'}"
    )


if __name__ == "__main__":
    main()
