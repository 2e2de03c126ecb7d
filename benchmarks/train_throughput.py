"""Training throughput: robot-steps per second of the reference learners, and where the time goes.

    python -m benchmarks.train_throughput                       # about a minute per configuration
    python -m benchmarks.train_throughput --task paper-vel-50ms-v0 --num-envs 32 128 --steps 300000

For each configuration it trains PPO from scratch (``training.train``, one torch thread) for
``--steps`` robot-steps and reports the robot-steps per second of the whole ``learn`` call, and the
share of it spent in the environment (the SB3 VecEnv's ``step``), in collecting actions (the policy's
forward pass and SB3's rollout bookkeeping) and in the gradient updates. Numbers depend on the CPU
and on what else runs: run it on an otherwise idle machine and give the CPU with the numbers.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from typing import Any

from sync_formation_env._cli import DefaultsHelpFormatter

from . import cpu_model

__all__ = ["measure", "main"]


def measure(task: str, num_envs: int, steps: int, n_steps: int, batch_size: int, n_epochs: int = 5) -> dict[str, Any]:
    """Train for ``steps`` robot-steps and time the parts (see the module docstring)."""
    from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm
    from stable_baselines3.ppo import PPO

    from training.config import TrainConfig
    from training.sb3.vec_env import SyncFormationVecEnv
    from training.train import train

    timers = {"env": 0.0, "update": 0.0}
    orig_step, orig_train = SyncFormationVecEnv.step_wait, PPO.train

    def timed_step(self):  # type: ignore[no-untyped-def]
        t = time.perf_counter()
        try:
            return orig_step(self)
        finally:
            timers["env"] += time.perf_counter() - t

    def timed_train(self):  # type: ignore[no-untyped-def]
        t = time.perf_counter()
        try:
            return orig_train(self)
        finally:
            timers["update"] += time.perf_counter() - t

    orig_learn = OnPolicyAlgorithm.learn
    learn_wall = {"s": 0.0}

    def timed_learn(self, *a, **k):  # type: ignore[no-untyped-def]
        t = time.perf_counter()
        try:
            return orig_learn(self, *a, **k)
        finally:
            learn_wall["s"] += time.perf_counter() - t

    SyncFormationVecEnv.step_wait, PPO.train, OnPolicyAlgorithm.learn = timed_step, timed_train, timed_learn
    try:
        with tempfile.TemporaryDirectory() as tmp:
            cfg = TrainConfig(task=task, mode="scratch", num_envs=num_envs, n_steps=n_steps, batch_size=batch_size,
                              n_epochs=n_epochs,
                              total_timesteps=steps, out_dir=tmp, name="bench", progress=False, checkpoint_every=0,
                              log_every=max(steps // 4, 1))  # fmt: skip
            train(cfg)
            done = json.loads(open(f"{tmp}/bench/summary.json").read())["timesteps"]
    finally:
        SyncFormationVecEnv.step_wait, PPO.train, OnPolicyAlgorithm.learn = orig_step, orig_train, orig_learn
    wall = learn_wall["s"]
    return {
        "task": task, "num_envs": num_envs, "n_steps": n_steps, "batch_size": batch_size, "n_epochs": n_epochs, "robot_steps": done,
        "learn_s": round(wall, 2), "robot_steps_per_s": round(done / wall),
        "env_share": round(timers["env"] / wall, 3), "update_share": round(timers["update"] / wall, 3),
        "collect_other_share": round(1 - (timers["env"] + timers["update"]) / wall, 3),
    }  # fmt: skip


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m benchmarks.train_throughput", description=__doc__.split("\n")[0],
                                formatter_class=DefaultsHelpFormatter)  # fmt: skip
    p.add_argument("--task", default="paper-vel-50ms-v0", help="task id")
    p.add_argument("--num-envs", type=int, nargs="+", default=[32, 128], help="environments per VecEnv")
    p.add_argument("--steps", type=int, default=400_000, help="robot-steps per configuration")
    p.add_argument("--n-steps", type=int, default=128, help="PPO steps per slot per rollout")
    p.add_argument("--batch-size", type=int, default=4096, help="PPO minibatch size")
    p.add_argument("--n-epochs", type=int, default=5, help="PPO epochs over each rollout")
    p.add_argument("--json", default=None, help="also write the rows to this file")
    args = p.parse_args(argv)
    if args.steps < 1 or args.n_epochs < 1 or any(n < 1 for n in args.num_envs):
        p.error("--steps, --n-epochs and --num-envs must be >= 1")
    rows = [measure(args.task, n, args.steps, args.n_steps, args.batch_size, args.n_epochs) for n in args.num_envs]
    print(f"CPU: {cpu_model()} ({os.cpu_count()} cores)")
    print(f"n_steps {args.n_steps}, batch {args.batch_size}, epochs {args.n_epochs}")
    print("| num_envs | robot-steps/s | env | updates | collect (policy, SB3) |\n|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['num_envs']} | {r['robot_steps_per_s']:,} | {r['env_share']:.0%} | {r['update_share']:.0%} | "
              f"{r['collect_other_share']:.0%} |")  # fmt: skip
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
