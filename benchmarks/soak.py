"""Soak run: many environment steps over every scenario preset, counting non-finite values and memory growth.

Each preset runs in one batched :class:`~sync_formation_env.engine.Engine` of ``--batch`` environments:
the first half gets uniform random actions in [−1, 1], the second half saturated ones (±1, random
signs). Environments whose episode ends are reset at once with a fresh generator (partial reset),
so the run crosses many episode boundaries. Every step, every array that leaves the engine (obs,
reward, reward terms, torques, Lagrange multipliers, errors, targets, the global state) is checked
for NaN/inf, and so are the engine's own state arrays.

Memory: Python heap growth measured with ``tracemalloc`` between the end of a warm-up and the end of
the run, and the process's resident set size (RSS, from ``/proc/self/status`` where available) at
the same two points.

Usage::

    python -m benchmarks.soak --steps 1000000 --batch 64 --out results/soak.json
"""

from __future__ import annotations

import argparse
import json
import platform
import time
import tracemalloc
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from sync_formation_env import Engine, make_config, scenario_names
from sync_formation_env._cli import DefaultsHelpFormatter


@dataclass
class SoakArgs:
    """Command-line arguments."""

    steps: int = 1_000_000  #: total environment steps (summed over presets and batch)
    batch: int = 64  #: environments per engine
    seed: int = 0  #: root seed
    warmup: int = 50  #: batched steps per preset before the memory baseline
    out: str = "results/soak.json"  #: JSON report path


@dataclass
class PresetReport:
    """What one preset's soak produced."""

    name: str
    n_robots: int
    env_steps: int = 0
    episodes_ended: int = 0
    nonfinite_values: int = 0
    nonfinite_terminations: int = 0
    slipping_robot_steps: int = 0
    seconds: float = 0.0
    termination_counts: dict[str, int] = field(default_factory=dict)


def _rss_kib() -> int | None:
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        pass
    return None


def _count_nonfinite(*arrays: np.ndarray) -> int:
    return int(sum(np.size(a) - np.count_nonzero(np.isfinite(a)) for a in arrays))


def _soak_preset(name: str, env_steps: int, args: SoakArgs, seeds: np.random.SeedSequence, warm: bool) -> PresetReport:
    cfg = make_config(name)
    eng = Engine(cfg, args.batch)
    rep = PresetReport(name=name, n_robots=cfg.n_robots)
    eng.reset([np.random.default_rng(s) for s in seeds.spawn(args.batch)])
    act_rng = np.random.default_rng(seeds.spawn(1)[0])
    half = args.batch // 2
    shape = (args.batch, cfg.n_robots, 2)
    n_batched = args.warmup if warm else max(1, -(-env_steps // args.batch))  # ceil: at least env_steps
    t0 = time.perf_counter()
    for _ in tqdm(range(n_batched), desc=f"{name:>10}", disable=warm, leave=False):
        a = act_rng.uniform(-1.0, 1.0, shape)
        a[half:] = np.sign(a[half:])
        res = eng.step(a)
        rep.nonfinite_values += _count_nonfinite(
            res.obs, res.reward, *res.reward_terms, res.torque, res.lagrange, *res.errors, res.targets.q,
            eng.robot_state, eng.lateral_velocity, eng.global_state(),
        )  # fmt: skip
        rep.slipping_robot_steps += int(eng.slipping.sum())
        done = np.flatnonzero(res.terminated | res.truncated)
        for r in res.reason[done]:
            key = ["truncated", "position_error_bound", "non_finite_state"][int(r)]
            rep.termination_counts[key] = rep.termination_counts.get(key, 0) + 1
        rep.nonfinite_terminations += int(np.sum(res.reason == 2))
        if done.size:
            rep.episodes_ended += int(done.size)
            eng.reset([np.random.default_rng(s) for s in seeds.spawn(done.size)], env_ids=done)
    rep.env_steps = n_batched * args.batch
    rep.seconds = time.perf_counter() - t0
    return rep


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(prog="python -m benchmarks.soak", description=__doc__.split("\n\n")[0],
                                formatter_class=DefaultsHelpFormatter)  # fmt: skip
    d = SoakArgs()
    p.add_argument("--steps", type=int, default=d.steps, help="total environment steps (all presets, all envs)")
    p.add_argument("--batch", type=int, default=d.batch, help="environments per batched engine (>= 2)")
    p.add_argument("--seed", type=int, default=d.seed, help="root seed")
    p.add_argument("--warmup", type=int, default=d.warmup, help="batched warm-up steps per preset")
    p.add_argument("--out", default=d.out, help="JSON report path")
    args = SoakArgs(**vars(p.parse_args(argv)))
    if args.batch < 2 or args.steps < 1:
        p.error("--batch must be >= 2 and --steps >= 1")
    names = scenario_names()
    root = np.random.SeedSequence(args.seed)
    per_preset = -(-args.steps // len(names))  # ceil, so the total is at least --steps

    for k, name in enumerate(names):  # warm-up: imports, caches, first allocations
        _soak_preset(name, 0, args, root.spawn(len(names))[k], warm=True)
    tracemalloc.start()
    rss0, heap0 = _rss_kib(), tracemalloc.get_traced_memory()[0]
    reports = []
    for k, name in enumerate(names):
        reports.append(_soak_preset(name, per_preset, args, np.random.SeedSequence([args.seed, 1, k]), warm=False))
    heap1, peak = tracemalloc.get_traced_memory()
    rss1 = _rss_kib()
    tracemalloc.stop()

    result = {
        "command": "python -m benchmarks.soak " + " ".join(f"--{k} {v}" for k, v in asdict(args).items()),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "total_env_steps": sum(r.env_steps for r in reports),
        "total_nonfinite_values": sum(r.nonfinite_values for r in reports),
        "total_nonfinite_terminations": sum(r.nonfinite_terminations for r in reports),
        "heap_growth_bytes": heap1 - heap0,
        "heap_peak_bytes": peak,
        "rss_start_kib": rss0,
        "rss_end_kib": rss1,
        "rss_growth_kib": None if rss0 is None or rss1 is None else rss1 - rss0,
        "seconds": sum(r.seconds for r in reports),
        "presets": [asdict(r) for r in reports],
    }
    print(f"{'preset':>10} {'N':>3} {'env steps':>10} {'episodes':>8} {'non-finite':>10} {'slip steps':>10} {'s':>7}")
    for r in reports:
        print(
            f"{r.name:>10} {r.n_robots:>3} {r.env_steps:>10} {r.episodes_ended:>8} {r.nonfinite_values:>10} "
            f"{r.slipping_robot_steps:>10} {r.seconds:>7.1f}"
        )
    print(
        f"total {result['total_env_steps']} env steps, {result['total_nonfinite_values']} non-finite values, "
        f"heap growth {result['heap_growth_bytes'] / 1024:.1f} KiB (peak {peak / 1024:.1f} KiB), "
        f"RSS {rss0} -> {rss1} KiB, {result['seconds']:.0f} s"
    )
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2))
    print(f"report written to {out}")
    return result


if __name__ == "__main__":
    main()
