"""What a reset costs: one environment's reset, and stepping with staggered auto-resets.

    python -m benchmarks.reset_cost --batch-sizes 1 1024 8192

For each ``B`` (the ``paper`` scenario, N = 4): the wall-clock of ``Engine.reset(env_ids=[k])`` (one
environment of ``B``), of one ``Engine.step``, and the robot-steps per second of a
:class:`~sync_formation_env.vector.BatchedEnv` whose episodes are staggered — every step
``restart()`` starts a new episode in ``B / 200`` environments (at least one), as desynchronised
200-step episodes would. Each number is the best of ``--repeats`` windows. Run it on two versions of
the code, on the same machine and in the same sitting, to compare them.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from sync_formation_env._cli import DefaultsHelpFormatter
from sync_formation_env.engine import Engine
from sync_formation_env.scenarios import make_config
from sync_formation_env.vector import BatchedEnv

__all__ = ["measure", "main"]


def _best(fn, repeats: int, inner: int) -> float:
    """Best seconds per call of ``fn`` over ``repeats`` windows of ``inner`` calls."""
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(inner):
            fn()
        best = min(best, (time.perf_counter() - t0) / inner)
    return best


def measure(batch_size: int, repeats: int = 5, steps: int = 50) -> dict[str, float]:
    """``{"reset_one_ms", "step_ms", "staggered_robot_steps_per_s"}`` at ``B = batch_size``."""
    cfg = make_config("paper")
    eng = Engine(cfg, batch_size)
    eng.reset([np.random.default_rng(j) for j in range(batch_size)])
    zero = np.zeros((batch_size, cfg.n_robots, 2))
    eng.step(zero)
    rng = np.random.default_rng(0)
    reset_one = _best(lambda: eng.reset([rng], env_ids=[batch_size // 2]), repeats, 20)
    step = _best(lambda: eng.step(zero), repeats, 10)
    env = BatchedEnv(batch_size, "paper")
    env.reset(seed=0)
    k = max(1, batch_size // 200)
    ids = [np.random.default_rng(s).choice(batch_size, k, replace=False) for s in range(steps)]
    actions = np.zeros((batch_size, cfg.n_robots, 2), np.float32)

    def window() -> None:
        for j in range(steps):
            env.step(actions)
            env.restart(ids[j])

    per_window = _best(window, repeats, 1)
    return {"B": batch_size, "reset_one_ms": reset_one * 1e3, "step_ms": step * 1e3,
            "staggered_robot_steps_per_s": steps * batch_size * cfg.n_robots / per_window}  # fmt: skip


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m benchmarks.reset_cost", description=__doc__.split("\n\n")[0],
                                formatter_class=DefaultsHelpFormatter)  # fmt: skip
    p.add_argument("--batch-sizes", type=int, nargs="+", default=[1, 1024, 8192], help="values of B")
    p.add_argument("--repeats", type=int, default=5, help="timed windows per number (the best is kept)")
    p.add_argument("--json", default="", help="also write the rows to this file")
    args = p.parse_args(argv)
    if any(b < 1 for b in args.batch_sizes) or args.repeats < 1:
        p.error("--batch-sizes and --repeats must be >= 1")
    rows = [measure(b, args.repeats) for b in args.batch_sizes]
    print("| B | reset of one env [ms] | step [ms] | staggered resets [robot-steps/s] |\n|---|---|---|---|")
    for r in rows:
        print(f"| {r['B']} | {r['reset_one_ms']:.3f} | {r['step_ms']:.3f} | {r['staggered_robot_steps_per_s']:,.0f} |")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
