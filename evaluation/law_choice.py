"""How stable is the choice of a task's best analytic law? Bootstrap it over the episodes it is made on.

    python -m evaluation.law_choice --task procedural-vel-50ms-v0 --resamples 2000

Every candidate law of the leaderboard (``zero`` left out) runs on the task's validation episodes; the episodes
are resampled with replacement ``--resamples`` times and the law with the lowest mean of the task's ranking metric
is counted each time. A choice that wins in nearly every resample is stable on these episodes; one that wins in
half of them is a coin toss between the laws that share the rest, and a ratio against it should be given beside
the ratio against its rival. Writes ``--json`` (the per-episode scores and the counts) when asked.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from typing import Any

import numpy as np

from baselines import POLICY_NAMES
from sync_formation_env._cli import DefaultsHelpFormatter
from sync_formation_env.tasks import make_task

from .candidates import analytic_candidates
from .task_eval import evaluate_on_task

__all__ = ["candidate_laws", "bootstrap_choice", "main"]


def candidate_laws(task_id: str) -> list[str]:
    """The laws that may be a task's best, as the leaderboard chooses among them (``zero`` left out)."""
    return [n for n in analytic_candidates(task_id) if n != "zero"]


def bootstrap_choice(scores: dict[str, np.ndarray], resamples: int, seed: int = 0) -> dict[str, float]:
    """The fraction of bootstrap resamples of the episodes in which each law has the lowest mean score.

    :param scores: law -> its per-episode scores (the same episodes, in the same order, for every law).
    :param resamples: how many resamples (>= 1).
    :param seed: the resampling generator's seed.
    """
    names = list(scores)
    m = np.stack([np.asarray(scores[n], dtype=float) for n in names])  # (laws, episodes)
    m = np.where(np.isfinite(m), m, np.inf)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, m.shape[1], size=(resamples, m.shape[1]))
    wins = np.argmin(m[:, idx].mean(axis=2), axis=0)  # (resamples,)
    counts = np.bincount(wins, minlength=len(names)) / resamples
    return {n: float(c) for n, c in sorted(zip(names, counts, strict=True), key=lambda x: -x[1]) if c > 0}


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m evaluation.law_choice", description=__doc__.split("\n\n")[0],
                                formatter_class=DefaultsHelpFormatter)  # fmt: skip
    p.add_argument("--task", required=True, help="task id")
    p.add_argument("--resamples", type=int, default=2000, help="bootstrap resamples of the validation episodes")
    p.add_argument("--max-episodes", type=int, default=None, help="only the first K validation episodes")
    p.add_argument("--laws", nargs="+", default=None, help="only these candidate laws (default: every one)")
    p.add_argument("--json", default=None, help="also write the scores and counts here")
    args = p.parse_args(argv)
    try:
        task = make_task(args.task)
        if args.resamples < 1:
            raise ValueError(f"--resamples must be >= 1, got {args.resamples}")
        laws = args.laws or candidate_laws(task.id)
        unknown = [law for law in laws if law not in POLICY_NAMES]
        if unknown:
            raise ValueError(f"unknown law(s) {unknown}")
    except ValueError as exc:
        p.error(str(exc))
    metric = task.metric.name
    scores: dict[str, Any] = {}
    for law in laws:
        r = evaluate_on_task(task, law, "validation", max_episodes=args.max_episodes)
        scores[law] = np.array([ep[metric] for ep in r["episodes"]])
    means = {law: float(np.mean(s)) for law, s in scores.items()}
    counts = bootstrap_choice(scores, args.resamples)
    print(f"{task.id}: {metric} on {len(next(iter(scores.values())))} validation episodes, {args.resamples} resamples")
    print("| law | mean | chosen in |\n|---|---|---|")
    for law in sorted(means, key=means.get)[:8]:
        print(f"| {law} | {means[law]:.4g} | {100 * counts.get(law, 0.0):.1f} % |")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"task": task.id, "metric": metric, "means": means, "chosen_fraction": counts,
                       "scores": {k: v.tolist() for k, v in scores.items()}}, f, indent=1)  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
