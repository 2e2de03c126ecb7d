"""Where one PettingZoo step's time goes: ``python -m benchmarks.profile_step`` prints a per-part table.

``cProfile`` of ``--steps`` steps of one ``parallel_env`` (``paper`` unless ``--scenario``; random actions drawn
beforehand, reset at episode end) on each of the engine's three paths, one after the other in the same process:
the reference kernels every large batch uses (``Engine(..., fast_path=False)``), the numpy small-batch fast path
(:mod:`sync_formation_env.fastpath`, ``scalar_path=False``) and the scalar path the engine chooses at ``B = 1``
(:mod:`sync_formation_env.scalar`; its column is left out where it does not apply). Each part is the cumulative
time of the functions that compute it. The profiler adds a cost to every Python-level call, so the seconds are
larger than without it and the paths with fewer calls gain less here than in :mod:`benchmarks.bench`; the table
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

__all__ = ["PARTS", "PATHS", "profile_parts", "main"]

#: the engine's paths, in the table's column order: name -> ``Engine`` keywords
PATHS: dict[str, dict[str, bool]] = {
    "reference": {"fast_path": False},
    "numpy fast path": {"fast_path": True, "scalar_path": False},
    "scalar path": {"fast_path": True, "scalar_path": True},
}
#: part -> path -> the functions (file, name) whose cumulative times make it; a leading "-" subtracts (a caller's
#: time without its callees listed elsewhere); a path a part does not name has no such part
PARTS: dict[str, dict[str, tuple[str, ...]]] = {
    "physics (RK4, accelerations)": {"reference": ("dynamics.py:integrate",),
                                     "numpy fast path": ("engine.py:_integrate_rows",)},
    "formation": {"reference": ("formation.py:evaluate_formation",), "numpy fast path": ("fastpath.py:targets",),
                  "scalar path": ("scalar.py:_rows",)},
    "errors": {"reference": ("errors.py:compute_errors",)},
    "observation": {"reference": ("observation.py:build_observation",)},
    "errors + observation (fused)": {"numpy fast path": ("fastpath.py:evaluate", "-fastpath.py:_reward")},
    "reward": {"reference": ("reward.py:compute_reward", "reward.py:worst_reward_where_non_finite"),
               "numpy fast path": ("fastpath.py:_reward",), "scalar path": ("scalar.py:_reward",)},
    "Lagrange multipliers": {"reference": ("dynamics.py:lagrange_multipliers",),
                             "numpy fast path": ("fastpath.py:lagrange_multipliers",)},
    "physics, errors, observation, Lagrange multipliers (one loop per robot)": {
        "scalar path": ("scalar.py:_step", "-scalar.py:_rows", "-scalar.py:_reward", "-scalar.py:_commit"),
    },
    "end-of-step checks": {
        "reference": ("engine.py:_result", "-reward.py:compute_reward", "-reward.py:worst_reward_where_non_finite"),
        "numpy fast path": ("engine.py:_result_fast", "-fastpath.py:evaluate", "-fastpath.py:lagrange_multipliers"),
    },
    "results handed out (checks, one array, views)": {"scalar path": ("scalar.py:_commit",)},
    "info dicts": {path: ("env.py:_info_dict",) for path in PATHS},
}  # fmt: skip


def profile_parts(scenario: str = "paper", steps: int = 3000, *, path: str = "scalar path",
                  seed: int = 0) -> dict[str, float] | None:  # fmt: skip
    """Seconds per part (:data:`PARTS`) of ``steps`` profiled steps on ``path`` (:data:`PATHS`), plus
    ``"whole step"`` and ``"rest"``; ``None`` when the scalar path does not apply to ``scenario`` here."""
    if path not in PATHS:
        raise ValueError(f"path must be one of {list(PATHS)}, got {path!r}")
    env = SyncFormationEnv(scenario)
    try:
        env.engine = Engine(env.config, 1, **PATHS[path])
    except ValueError:
        if path == "scalar path":
            return None
        raise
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

    out = {part: sum(cum(k) for k in keys[path]) for part, keys in PARTS.items() if path in keys}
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
    columns = {path: profile_parts(a.scenario, a.steps, path=path) for path in PATHS}
    shown = [path for path, parts in columns.items() if parts is not None]
    print(f"| part ({a.steps} steps, cProfile) | " + " | ".join(f"{path} [s]" for path in shown) + " |")
    print("|---" * (len(shown) + 1) + "|")
    for part in list(PARTS) + ["rest", "whole step"]:
        cells = [columns[path].get(part) for path in shown]  # type: ignore[union-attr]
        print(f"| {part} | " + " | ".join("–" if c is None else f"{c:.2f}" for c in cells) + " |")
    if len(shown) < len(PATHS):
        print("(the scalar path does not apply here: see sync_formation_env.scalar)")


if __name__ == "__main__":
    main()
