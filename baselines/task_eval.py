"""Evaluate a policy on a task of the suite (:mod:`sync_formation_env.tasks`) with its own seeds.

The analytic torque laws (``synchronous``, ``uncoupled``, ``zero``, ...) run on the task's
:meth:`~sync_formation_env.tasks.Task.reference_config` — torque actions every 5 ms, the same physics,
reset noise and seeds — and velocity laws (``velocity_tracking``) and learned models on the task itself. The metrics (:mod:`baselines.metrics`) are computed on the physical trajectory, so both are
ranked on the same footing.

    python -m baselines.task_eval --task paper-vel-50ms-v0 --policy uncoupled runs/x/model.zip --split validation
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from typing import Any

import numpy as np

from sync_formation_env.tasks import Task, make_task, task_ids

from . import POLICY_NAMES, VELOCITY_POLICY_NAMES, load_policy
from .metrics import episode_metrics, summarise
from .rollout import run_episodes

__all__ = ["SPLITS", "evaluate_on_task", "split_seeds", "main"]

SPLITS = ("validation", "test")


def split_seeds(task: Task, split: str) -> tuple[int, ...]:
    """The episode seeds of ``split`` (``"validation"`` or ``"test"``) of ``task``."""
    if split == "validation":
        return task.validation_seeds
    if split == "test":
        return task.test_seeds
    raise ValueError(f"split must be one of {SPLITS}, got {split!r}")


def evaluate_on_task(
    task: str | Task, policy: str, split: str = "validation", *, max_episodes: int | None = None
) -> dict[str, Any]:
    """Run ``policy`` (a policy name or a model path) on the episodes of ``split`` of ``task``.

    :returns: ``{"task", "policy", "split", "control_dt", "interface", "seeds", "episodes": [metrics per
        episode], "summary": {metric: {"mean", "ci95"}}}``.
    """
    t = task if isinstance(task, Task) else make_task(task)
    seeds = list(split_seeds(t, split))
    if max_episodes is not None:
        if max_episodes < 1:
            raise ValueError(f"max_episodes must be >= 1, got {max_episodes!r}")
        seeds = seeds[:max_episodes]
    torque_law = policy in POLICY_NAMES and policy not in VELOCITY_POLICY_NAMES
    cfg = t.reference_config() if torque_law else t.config
    pol = load_policy(policy, cfg)
    trace = run_episodes(cfg, pol, seeds)
    eps = episode_metrics(trace)
    return {
        "task": t.id,
        "policy": policy,
        "split": split,
        "control_dt": cfg.control_dt,
        "interface": cfg.action_interface,
        "seeds": seeds,
        "episodes": eps,
        "summary": summarise(eps),
    }


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m baselines.task_eval",
        description="Evaluate policies on a task of the suite, on its validation or test episodes.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--task", required=True, help=f"task id: {', '.join(task_ids())}")
    p.add_argument("--policy", nargs="+", default=["zero", "uncoupled", "synchronous"], help="names or model files")
    p.add_argument("--split", choices=SPLITS, default="validation", help="which episode seeds")
    p.add_argument("--max-episodes", type=int, default=None, help="use only the first K episodes of the split")
    p.add_argument("--json", default=None, help="also write the results to this JSON file")
    args = p.parse_args(argv)
    try:
        results = [evaluate_on_task(args.task, pol, args.split, max_episodes=args.max_episodes) for pol in args.policy]
    except ValueError as exc:
        p.error(str(exc))
    shown = ("rms_position_error", "final_position_error", "rms_sync_error", "terminated")
    print("| policy | " + " | ".join(shown) + " |")
    print("|---" * (len(shown) + 1) + "|")
    for r in results:
        cells = [f"{r['summary'][k]['mean']:.4g} ± {r['summary'][k]['ci95']:.2g}" for k in shown]
        print(f"| {r['policy']} | " + " | ".join(cells) + " |")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=1, default=lambda x: x.tolist() if isinstance(x, np.ndarray) else str(x))
    return 0


if __name__ == "__main__":
    sys.exit(main())
