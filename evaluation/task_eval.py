"""Evaluate a policy on a task of the suite (:mod:`sync_formation_env.tasks`) with its own seeds.

The analytic torque laws (``synchronous``, ``uncoupled``, ``zero``, ...) run on the task's
:meth:`~sync_formation_env.tasks.Task.reference_config` — torque actions every 5 ms, the same physics,
reset noise and seeds — and velocity laws (``velocity_tracking``) and learned models on the task itself.
The velocity-level cascade laws (``baselines.CASCADE_POLICY_NAMES``) command either interface: on a
velocity task they run on the task itself, ``(v, ω)`` at the task's rate through its inner wheel loop, as
they would be deployed on such a robot; on a torque task, on the reference (:func:`runs_on_reference`).
The metrics (:mod:`evaluation.metrics`) are computed on the physical trajectory, so all are ranked on the
same footing.

    python -m evaluation.task_eval --task paper-vel-50ms-v0 --policy uncoupled runs/x/model.zip --split validation

**Submitting a policy.** ``--policy my_module:make_policy`` evaluates a user's own policy (``make_policy(config)``
returns a :class:`~baselines.Policy` or a callable ``obs -> action``; :mod:`evaluation.registry`), and ``--row
row.json`` writes one leaderboard row per policy in the leaderboard's schema (:mod:`evaluation.rows`), compared
with ``--best-law`` (evaluated on the same episodes) when given:

    python -m evaluation.task_eval --task formation-vel-50ms-v0 --policy my_module:make_policy \
        --split test --best-law synchronous-cascade-swept --row row.json
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from baselines import CASCADE_POLICY_NAMES, POLICY_NAMES, VELOCITY_POLICY_NAMES
from sync_formation_env._cli import DefaultsHelpFormatter
from sync_formation_env.events import describe_events
from sync_formation_env.tasks import Task, make_task, task_ids

from .metrics import DEFAULT_SYNC_WEIGHT, episode_metrics, summarise
from .registry import check_policy_spec, load_policy
from .rollout import run_episodes
from .rows import add_ratios, result_row

__all__ = [
    "SPLITS", "add_episode_arguments", "episode_batches", "evaluate_on_task", "runs_on_reference", "split_seeds",
    "task_episodes", "submission_rows", "check_output_file", "main",
]  # fmt: skip

SPLITS = ("validation", "test", "final", "generalisation", "train_formations")


def runs_on_reference(task: Task, policy: str) -> bool:
    """Whether ``policy`` runs on ``task``'s 5 ms torque reference: a named torque law, or a cascade law on a
    torque task. Velocity laws, cascade laws on a velocity task and model files run on the task itself."""
    if policy not in POLICY_NAMES or policy in VELOCITY_POLICY_NAMES:
        return False
    return not (policy in CASCADE_POLICY_NAMES and task.config.action_interface == "velocity")


def split_seeds(task: Task, split: str) -> tuple[int, ...]:
    """The episode seeds of ``split`` of ``task``."""
    return tuple(s for _, s in task.episodes(split))


def task_episodes(
    task: str | Task, policy: str, split: str, max_episodes: int | None = None
) -> tuple[Task, list[tuple[Any, int]]]:
    """The task and the ``(config, seed)`` episodes of ``split`` that ``policy`` runs on (the 5 ms reference for a
    torque law, :func:`runs_on_reference`), the first ``max_episodes`` of them if given.

    :raises ValueError: an unknown task or split, or ``max_episodes`` not an integer >= 1.
    """
    t = task if isinstance(task, Task) else make_task(task)
    pairs = t.episodes(split, reference=runs_on_reference(t, policy))
    if max_episodes is not None:
        if isinstance(max_episodes, bool) or not isinstance(max_episodes, int) or max_episodes < 1:
            raise ValueError(f"max_episodes must be an integer >= 1, got {max_episodes!r}")
        pairs = pairs[:max_episodes]
    return t, pairs


def episode_batches(pairs: Sequence[tuple[Any, int]]) -> Iterator[tuple[Any, list[int]]]:
    """``(config, seeds)`` for each run of consecutive episodes with the same settings (one batch each; a
    procedural task has one configuration per formation)."""
    k = 0
    while k < len(pairs):
        cfg, j = pairs[k][0], k
        while j < len(pairs) and pairs[j][0] is cfg:
            j += 1
        yield cfg, [s for _, s in pairs[k:j]]
        k = j


def add_episode_arguments(p: argparse.ArgumentParser, policies: Sequence[str]) -> None:
    """Add the flags every script over a task's episodes has: ``--task``, ``--policy`` (default ``policies``),
    ``--split``, ``--max-episodes``."""
    p.add_argument("--task", required=True, help=f"task id: {', '.join(task_ids())}")
    p.add_argument("--policy", nargs="+", default=list(policies), help="names or model files")
    p.add_argument("--split", choices=SPLITS, default="validation", help="which episode seeds")
    p.add_argument("--max-episodes", type=int, default=None, help="use only the first K episodes of the split")


def evaluate_on_task(
    task: str | Task, policy: str, split: str = "validation", *, max_episodes: int | None = None
) -> dict[str, Any]:
    """Run ``policy`` (a policy name or a model path) on the episodes of ``split`` of ``task``.

    :param split: ``"validation"``, ``"test"`` or, on a procedural task, ``"train_formations"``.
    :param max_episodes: use only the first ``K`` episodes of the split (smoke runs).
    :returns: ``{"task", "policy", "split", "metric", "control_dt", "interface", "seeds", "episodes": [metrics per
        episode], "drawn_events": [the drawn events of each episode] (tasks with events), "summary": {metric: {"mean",
        "ci95", "n"}}}``.
    """
    t, pairs = task_episodes(task, policy, split, max_episodes)
    w = t.metric.sync_weight if t.metric.name == "formation_cost" else DEFAULT_SYNC_WEIGHT
    eps: list[dict[str, float]] = []
    events: list[list[dict[str, Any]]] = []
    for cfg, seeds in episode_batches(pairs):
        trace = run_episodes(cfg, load_policy(policy, cfg), seeds)
        eps += episode_metrics(trace, sync_weight=w)
        if trace.events is not None:
            events += [describe_events(trace.events[j]) for j in range(len(seeds))]
    cfg = pairs[0][0]
    return {
        "task": t.id,
        "policy": policy,
        "split": split,
        "metric": t.metric.name,
        "control_dt": cfg.control_dt,
        "interface": cfg.action_interface,
        "seeds": [s for _, s in pairs],
        "episodes": eps,
        **({"drawn_events": events} if any(events) else {}),
        "summary": summarise(eps),
    }


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m evaluation.task_eval",
        description="Evaluate policies on a task of the suite, on its validation or test episodes.",
        formatter_class=DefaultsHelpFormatter,
    )
    add_episode_arguments(p, ("zero", "uncoupled", "synchronous"))
    p.add_argument("--json", default=None, help="also write the results to this JSON file")
    p.add_argument("--row", default=None, help="write leaderboard rows (evaluation.rows' schema) to this JSON file")
    p.add_argument("--best-law", default=None,
                   help="an analytic law to compare with (evaluated on the same episodes; the rows get its ratios)")  # fmt: skip
    args = p.parse_args(argv)
    try:  # every input and output checked before the first episode runs
        task = make_task(args.task)
        if args.split not in task.splits:
            raise ValueError(f"--split {args.split!r} does not exist on {task.id}; splits: {', '.join(task.splits)}")
        for spec in [*args.policy, *([args.best_law] if args.best_law else [])]:
            check_policy_spec(spec)
        if args.best_law is not None and args.best_law not in POLICY_NAMES:
            raise ValueError(f"--best-law must be a named analytic law, got {args.best_law!r}")
        for flag, path in (("--json", args.json), ("--row", args.row)):
            if path is not None:
                check_output_file(flag, path)
        results = [evaluate_on_task(task, pol, args.split, max_episodes=args.max_episodes) for pol in args.policy]
        best = evaluate_on_task(task, args.best_law, args.split, max_episodes=args.max_episodes) if args.best_law else None
    except ValueError as exc:
        p.error(str(exc))
    shown = ("rms_position_error", "final_position_error", "rms_sync_error", "terminated")
    if task.metric.name != "rms_position_error":
        shown = (task.metric.name, "rms_position_error_after_event", "rms_sync_error_after_event",
                 "peak_sync_error_after_event", "recovery_time", "closest_approach", "terminated")  # fmt: skip
    print("| policy | " + " | ".join(shown) + " |")
    print("|---" * (len(shown) + 1) + "|")
    for r in results:
        cells = [f"{r['summary'][k]['mean']:.4g} ± {r['summary'][k]['ci95']:.2g}" for k in shown]
        print(f"| {r['policy']} | " + " | ".join(cells) + " |")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=1, default=lambda x: x.tolist() if isinstance(x, np.ndarray) else str(x))
    if args.row:
        rows = submission_rows(task, results, best)
        with open(args.row, "w") as f:
            json.dump(rows, f, indent=1)
        print(f"wrote {len(rows)} leaderboard row(s) to {args.row}")
    return 0


def submission_rows(task: Task, results: Sequence[dict[str, Any]], best: dict[str, Any] | None) -> list[dict[str, Any]]:
    """Leaderboard rows (:func:`evaluation.rows.result_row`) of evaluated policies, with the ratios to ``best``.

    :param results: :func:`evaluate_on_task` results, one per policy.
    :param best: the best analytic law's result on the same episodes (``None``: no ratios).
    """
    rows = []
    for r in results:
        learner = "analytic" if r["policy"] in POLICY_NAMES else "submitted"
        row = result_row(task.id, r["policy"], learner, [r], split=r["split"], robot_steps=0, wall_s=0.0,
                         best_analytic=best["policy"] if best else None)  # fmt: skip
        if best is not None:
            add_ratios(row, task.metric.name, best["summary"], None)
        rows.append(row)
    return rows


def check_output_file(flag: str, path: str) -> None:
    """Refuse an output file path that cannot be written (a folder, or under a file), before any work.

    :raises ValueError: naming ``flag`` and the problem.
    """
    target = Path(path)
    if target.is_dir():
        raise ValueError(f"{flag} {path!r} is a folder; give a file path")
    parent = target.parent
    for up in (parent, *parent.parents):
        if up.exists():
            if not up.is_dir():
                raise ValueError(f"{flag} {path!r}: {str(up)!r} is a file, not a folder")
            break
    if parent.exists() and not os.access(parent, os.W_OK):
        raise ValueError(f"{flag} {path!r}: the folder {str(parent)!r} is not writable")
    parent.mkdir(parents=True, exist_ok=True)


if __name__ == "__main__":
    sys.exit(main())
