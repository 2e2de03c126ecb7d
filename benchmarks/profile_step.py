"""Where one PettingZoo step's time goes: ``python -m benchmarks.profile_step`` prints a per-part table.

``cProfile`` of ``--steps`` steps of one ``parallel_env`` (``paper`` unless ``--scenario``; random actions drawn
beforehand, reset at episode end), on the engine's fast path (:mod:`sync_formation_env.fastpath`, what the
engine chooses at ``B = 1``) and on its reference path (``Engine(..., fast_path=False)``, the kernels every
large batch uses), one after the other in the same process. Each part is the cumulative time of the
functions that compute it. The profiler adds a cost to every Python-level call, so the seconds are larger than
without it and the fast path (fewer, larger calls) gains less here than in :mod:`benchmarks.bench`; the table
is for where the time goes, the benchmark for the rates.
"""

from __future__ import annotations

import argparse
import cProfile
import pstats

import numpy as np

from sync_formation_env._cli import DefaultsHelpFormatter
from sync_formation_env.engine import Engine
from sync_formation_env.env import SyncFormationEnv

__all__ = ["PARTS", "profile_parts", "main"]

#: part -> the functions (file, name) whose cumulative times make it, on the (fast, reference) path; a
#: leading "-" subtracts (a caller's time without its callees listed elsewhere)
PARTS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "physics (RK4, accelerations)": (("engine.py:_integrate_rows",), ("dynamics.py:integrate",)),
    "formation": (("fastpath.py:targets",), ("formation.py:evaluate_formation",)),
    "errors": ((), ("errors.py:compute_errors",)),
    "observation": ((), ("observation.py:build_observation",)),
    "errors + observation (fused)": (("fastpath.py:evaluate", "-fastpath.py:_reward"), ()),
    "reward": (("fastpath.py:_reward",), ("reward.py:compute_reward", "reward.py:worst_reward_where_non_finite")),
    "Lagrange multipliers": (("fastpath.py:lagrange_multipliers",), ("dynamics.py:lagrange_multipliers",)),
    "end-of-step checks": (
        ("engine.py:_result_fast", "-fastpath.py:evaluate", "-fastpath.py:lagrange_multipliers"),
        ("engine.py:_result", "-reward.py:compute_reward", "-reward.py:worst_reward_where_non_finite"),
    ),
    "info dicts": (("env.py:_info_dict",), ("env.py:_info_dict",)),
}


def profile_parts(
    scenario: str = "paper", steps: int = 3000, *, fast_path: bool = True, seed: int = 0
) -> dict[str, float]:
    """Seconds per part (:data:`PARTS`) of ``steps`` profiled steps, plus ``"whole step"`` and ``"rest"``."""
    env = SyncFormationEnv(scenario)
    env.engine = Engine(env.config, 1, fast_path=fast_path)
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    pool = rng.uniform(-1, 1, (64, env.config.n_robots, 2)).astype(np.float32)
    actions = [{a: pool[p, i] for i, a in enumerate(env.possible_agents)} for p in range(64)]

    def run(n: int) -> None:
        for k in range(n):
            if not env.agents:
                env.reset()
            env.step(actions[k % 64])

    run(min(300, steps))  # warm-up (and the formation table's first blocks)
    prof = cProfile.Profile()
    prof.enable()
    run(steps)
    prof.disable()
    stats = pstats.Stats(prof).stats  # type: ignore[attr-defined]

    def cum(key: str) -> float:
        file, name = key.lstrip("-").split(":")
        t = sum(v[3] for (f, _, n), v in stats.items() if f.endswith(file) and n == name)
        return -t if key.startswith("-") else t

    path = 0 if fast_path else 1
    out = {part: sum(cum(k) for k in keys[path]) for part, keys in PARTS.items() if keys[path]}
    out["whole step"] = cum("env.py:step")
    out["rest"] = out["whole step"] - sum(v for k, v in out.items() if k != "whole step")
    return out


def main(argv: list[str] | None = None) -> None:
    """Command line: ``python -m benchmarks.profile_step [--steps 3000] [--scenario paper]``."""
    p = argparse.ArgumentParser(prog="python -m benchmarks.profile_step", description=__doc__.split("\n")[0],
                                formatter_class=DefaultsHelpFormatter)  # fmt: skip
    p.add_argument("--steps", type=int, default=3000, help="profiled environment steps (>= 1)")
    p.add_argument("--scenario", default="paper", help="scenario preset")
    a = p.parse_args(argv)
    if a.steps < 1:
        p.error(f"--steps must be >= 1, got {a.steps}")
    ref = profile_parts(a.scenario, a.steps, fast_path=False)
    fast = profile_parts(a.scenario, a.steps, fast_path=True)
    print(f"| part ({a.steps} steps, cProfile) | reference path [s] | fast path [s] |")
    print("|---|---|---|")
    for part in list(PARTS) + ["rest", "whole step"]:
        r, f = ref.get(part), fast.get(part)
        print(f"| {part} | {'–' if r is None else f'{r:.2f}'} | {'–' if f is None else f'{f:.2f}'} |")


if __name__ == "__main__":
    main()
