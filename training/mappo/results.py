"""Evaluate MAPPO runs of one task on its test episodes (and validation) and write one results JSON.

    python -m training.mappo.results runs/mappo_paper/mappo_paper-vel-50ms-v0_s* --out docs/results/mappo_paper.json

For each run folder (``training.mappo`` output): its ``policy.mappo`` on the task's test episodes, once,
deterministic (:func:`evaluation.task_eval.evaluate_on_task`), with the run's ``robot_steps`` and ``wall_s``
from ``summary.json``; the validation episodes too, reported apart. The analytic references
(``--references``) are evaluated on the same splits for context.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from evaluation.task_eval import evaluate_on_task
from sync_formation_env._cli import DefaultsHelpFormatter
from sync_formation_env.tasks import make_task

__all__ = ["METRICS", "collect", "main"]

#: the metrics reported per seed
METRICS = ("rms_position_error", "rms_sync_error", "final_position_error")


def _means(res: dict[str, Any]) -> dict[str, float]:
    return {k: float(res["summary"][k]["mean"]) for k in METRICS}


def collect(runs: Sequence[str | Path], references: Sequence[str] = ()) -> dict[str, Any]:
    """Per-seed test and validation metrics of MAPPO runs of one task, and the references' on the same episodes.

    :param runs: run folders written by :func:`training.mappo.train.train` (same task).
    :param references: policy names evaluated on the same splits for context.
    :returns: per-seed rows, their min/mean/max on test, the references, and the episode seeds used.
    :raises ValueError: a folder without ``policy.mappo``/``summary.json``/``config.json``, or runs of different tasks.
    """
    rows, tasks = [], set()
    for r in map(Path, runs):
        files = [r / "policy.mappo", r / "summary.json", r / "config.json"]
        if not all(f.is_file() for f in files):
            raise ValueError(f"{r} is not a finished training.mappo run (needs {', '.join(f.name for f in files)})")
        cfg, summary = json.loads(files[2].read_text()), json.loads(files[1].read_text())
        tasks.add(cfg["task"])
        test = evaluate_on_task(cfg["task"], str(files[0]), "test")
        val = evaluate_on_task(cfg["task"], str(files[0]), "validation")
        rows.append({"seed": cfg["seed"], "run": r.name, "robot_steps": summary["robot_steps"],
                     "wall_s": summary["wall_s"], "test": _means(test), "validation": _means(val),
                     "test_n_episodes": len(test["episodes"])})  # fmt: skip
    if len(tasks) != 1:
        raise ValueError(f"the runs must share one task, got {sorted(tasks)}")
    task = tasks.pop()
    refs = {p: {s: _means(evaluate_on_task(task, p, s)) for s in ("test", "validation")} for p in references}
    agg = {k: {"mean": float(np.mean([x["test"][k] for x in rows])), "min": float(min(x["test"][k] for x in rows)),
               "max": float(max(x["test"][k] for x in rows))} for k in METRICS}  # fmt: skip
    t = make_task(task)
    return {"task": task, "learner": "mappo (torchrl)", "split": "test", "seeds": rows, "test_over_seeds": agg,
            "references": refs, "episode_seeds": {"test": list(t.test_seeds), "validation": list(t.validation_seeds)}}  # fmt: skip


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m training.mappo.results",
        description="Evaluate training.mappo runs on their task's test (and validation) episodes; write one JSON.",
        formatter_class=DefaultsHelpFormatter,
    )
    p.add_argument("runs", nargs="+", help="run folders of training.mappo, one task (required; default: none)")
    p.add_argument("--out", required=True, help="JSON file to write")
    p.add_argument("--references", nargs="*", default=["uncoupled", "synchronous", "velocity_tracking"],
                   help="analytic policies evaluated on the same episodes")  # fmt: skip
    args = p.parse_args(argv)
    try:
        res = collect(args.runs, args.references)
    except ValueError as exc:
        p.error(str(exc))
    Path(args.out).write_text(json.dumps(res, indent=1) + "\n")
    for row in res["seeds"]:
        print(f"seed {row['seed']}: {row['robot_steps']} robot-steps, {row['wall_s']} s, test {row['test']}")
    for name, r in res["references"].items():
        print(f"{name}: test {r['test']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
