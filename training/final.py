"""The sealed final split: the headline rows scored once on episodes no result has read.

    python -m training.final --out docs/results/final

Every task has a ``final`` split (:data:`~sync_formation_env.seeds.FINAL_SEEDS`, and on procedural tasks formations
of their own range; :meth:`~sync_formation_env.tasks.Task.episodes`). For each headline task
(:data:`training.headline.HEADLINE_TASKS`) this scores the task's best law and the shipped models of its headline
learner (:data:`FINAL_MODELS`: every training seed where all ship, seed 0 otherwise) on it, and writes
``final.json`` and ``final.md``. It refuses to write into a folder that already holds a ``final.json``: the split
is scored once, after every choice was made; a second scoring would make it a test split.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from evaluation.metrics import t_half_width
from evaluation.task_eval import evaluate_on_task
from sync_formation_env._cli import DefaultsHelpFormatter
from sync_formation_env.tasks import make_task

from .headline import MODELS, load_rows

__all__ = ["FINAL_MODELS", "score_final", "final_markdown", "main"]

#: headline task -> (the headline row's policy label, its shipped model files relative to models/)
FINAL_MODELS: dict[str, tuple[str, tuple[str, ...]]] = {
    "paper-vel-50ms-v0": ("mappo_mirror_shaped", ("mappo_mirror_shaped_paper_vel/policy.mappo",)),
    "noisy-torque-5ms-v0": ("residual_annealed", ("residual_annealed_over_cascade_noisy_5ms/model.zip",)),
    "slippery-torque-5ms-v0": ("residual_annealed", ("residual_annealed_over_tuned_slippery_5ms/model.zip",)),
    "noisy-vel-50ms-v0": ("mappo_mirror_shaped", ("mappo_mirror_shaped_noisy_vel/policy.mappo",)),
    "slippery-vel-50ms-v0": ("mappo_mirror_shaped", ("mappo_mirror_shaped_slippery_vel/policy.mappo",)),
    "mismatch-vel-50ms-v0": ("mappo_mirror_shaped", ("mappo_mirror_shaped_mismatch_vel/policy.mappo",)),
    "procedural-vel-50ms-v0": ("mappo_mirror_shaped", ("mappo_mirror_shaped_procedural/policy.mappo",)),
    "formation-vel-50ms-v0": ("ippo_mirror_shaped", tuple(f"ippo_mirror_shaped_formation_vel/s{k}/model.zip" for k in range(3))),
    "formation-torque-5ms-v0": ("residual_annealed",
                                tuple(f"residual_annealed_formation_torque/s{k}/model.zip" for k in range(3))),
}  # fmt: skip


def _best_law(rows: list[dict[str, Any]]) -> tuple[str, float, str]:
    """The headline row's best law, its test score and the ranking metric, from the task's shipped rows."""
    metric = next((r.get("ranking_metric") for r in rows if r.get("ranking_metric")), "rms_position_error")
    law = next(r["best_analytic"] for r in rows if r["learner"] != "analytic")
    test = next(r[metric] for r in rows if r["policy"] == law)
    return law, float(test), metric


def score_final(tasks: Sequence[str], max_episodes: int | None = None) -> list[dict[str, Any]]:
    """One record per task: the best law and the headline learner's shipped seeds on the final split."""
    out = []
    shipped = load_rows()
    for task_id in tasks:
        label, files = FINAL_MODELS[task_id]
        rows = [r for _, r in shipped if r["task"] == task_id]
        law, law_test, metric = _best_law(rows)
        res_law = evaluate_on_task(task_id, law, "final", max_episodes=max_episodes)
        seeds = [evaluate_on_task(task_id, str(MODELS / f), "final", max_episodes=max_episodes) for f in files]
        on_test = [evaluate_on_task(task_id, str(MODELS / f), "test", max_episodes=max_episodes) for f in files]
        test_mean = float(np.mean([r["summary"][metric]["mean"] for r in on_test]))
        learned = np.array([r["summary"][metric]["mean"] for r in seeds])
        sync = np.array([r["summary"]["rms_sync_error"]["mean"] for r in seeds])
        law_final = res_law["summary"][metric]["mean"]
        row = next(r for r in rows if r["policy"] == label)
        out.append({
            "task": task_id, "metric": metric, "best_law": law, "law_test": law_test, "law_final": law_final,
            "learner": label, "models": list(files), "learner_final": float(learned.mean()),
            "learner_final_ci95": t_half_width(learned), "per_model_final": learned.tolist(),
            "ratio_final": float(learned.mean() / law_final), "ratio_test_row": row["ratio_to_best_analytic"],
            "ratio_test": test_mean / law_test, "n_seeds_row": row["n_seeds"],
            "sync_ratio_final": float(sync.mean() / res_law["summary"]["rms_sync_error"]["mean"]),
            "n_episodes": len(res_law["seeds"]),
        })  # fmt: skip
    return out


def final_markdown(records: list[dict[str, Any]]) -> str:
    """The table of ``final.md``."""
    lines = ["| task | ranked on | best law: test → final | learner: models scored (row's seeds) | row × best, test | "
             "these models × best, test | × best, **final** | ε × best, final |",
             "|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for r in records:
        shown = "J" if r["metric"] == "formation_cost" else "RMS e"
        lines.append(
            f"| `{r['task']}` | {shown} | `{r['best_law']}` {r['law_test']:.4f} → {r['law_final']:.4f} m | "
            f"{r['learner']}: {len(r['models'])} ({r['n_seeds_row']}) | {r['ratio_test_row']:.2f} | "
            f"{r['ratio_test']:.2f} | **{r['ratio_final']:.2f}** | {r['sync_ratio_final']:.2f} |"
        )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m training.final", description=__doc__.split("\n\n")[0],
                                formatter_class=DefaultsHelpFormatter)  # fmt: skip
    p.add_argument("--out", required=True, help="output folder (refused if it already holds final.json)")
    p.add_argument("--tasks", nargs="+", default=list(FINAL_MODELS), help="headline tasks to score")
    p.add_argument("--max-episodes", type=int, default=None, help="only the first K final episodes (checks only)")
    args = p.parse_args(argv)
    out = Path(args.out)
    try:
        unknown = [t for t in args.tasks if t not in FINAL_MODELS]
        if unknown:
            raise ValueError(f"no headline models for {unknown}; tasks: {', '.join(FINAL_MODELS)}")
        for t in args.tasks:
            make_task(t)
            for f in FINAL_MODELS[t][1]:
                if not (MODELS / f).is_file():
                    raise ValueError(f"shipped model {f} is missing under {MODELS}")
        if (out / "final.json").exists():
            raise ValueError(f"{out / 'final.json'} exists: the final split is scored once (choose another --out)")
        if out.exists() and not out.is_dir():
            raise ValueError(f"--out {out} is a file")
    except ValueError as exc:
        p.error(str(exc))
    records = score_final(args.tasks, args.max_episodes)
    out.mkdir(parents=True, exist_ok=True)
    (out / "final.json").write_text(json.dumps(records, indent=1))
    table = final_markdown(records)
    (out / "final.md").write_text(table + "\n")
    print(table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
