"""The README's headline table, built from the shipped leaderboard files (``docs/results/**/leaderboard.json``).

    python -m training.headline          # prints the table the README shows (a test keeps them equal)

One row per task: the task's best analytic law (chosen on validation) and the best learner row of the
leaderboard files for that task, the ratio on the task's ranking metric, the RMS ε and RMS e ratios beside it
(from the first event on where the task ranks on the formation cost, over the episode elsewhere),
the median over training seeds with its 95 % bootstrap interval (:func:`seed_stats`; a mean over five seeds with
one failed run reads differently from its median), and how many learner variants have been scored on that task's
test split across all the files (a best-of-nine row is not a fresh result).
"""

from __future__ import annotations

import functools
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "RESULTS",
    "MODELS",
    "HEADLINE_TASKS",
    "load_rows",
    "headline_table",
    "current_table",
    "models_table",
    "formation_table",
    "seed_stats",
    "main",
]

#: the results folder of a checkout
RESULTS = Path(__file__).resolve().parents[1] / "docs" / "results"
#: the shipped models of a checkout
MODELS = Path(__file__).resolve().parents[1] / "models"
#: task -> the results page that explains its rows (relative to the README)
HEADLINE_TASKS: dict[str, str] = {
    "paper-vel-50ms-v0": "docs/leaderboard.md",
    "noisy-torque-5ms-v0": "docs/leaderboard.md",
    "mismatch-torque-5ms-v0": "docs/leaderboard.md",
    "slippery-torque-5ms-v0": "docs/leaderboard.md",
    "noisy-vel-50ms-v0": "docs/leaderboard.md",
    "slippery-vel-50ms-v0": "docs/leaderboard.md",
    "mismatch-vel-50ms-v0": "docs/leaderboard.md",
    "procedural-vel-50ms-v0": "docs/leaderboard.md",
    "formation-vel-50ms-v0": "docs/formation.md",
    "formation-torque-5ms-v0": "docs/formation.md",
}


def load_rows(results: Path = RESULTS) -> list[tuple[str, dict[str, Any]]]:
    """``(file relative to results, row)`` of every row of every ``leaderboard.json`` under ``results``."""
    out = []
    for f in sorted(results.rglob("leaderboard.json")):
        for row in json.loads(f.read_text()):
            out.append((f.relative_to(results).as_posix(), row))
    return out


def _key(name: str, metric: str) -> str:
    """The RMS error a task's ratios use: from the first event on where the task ranks on the formation cost."""
    return f"{name}_after_event" if metric == "formation_cost" else name


def _steps(row: dict[str, Any]) -> str:
    """A row's training robot-steps, in millions ('–' for a law)."""
    if row["learner"] == "analytic":
        return "–"
    return f"{row.get('train_robot_steps', row['robot_steps']) / 1e6:.1f} M"


def _ratio(row: dict[str, Any], best: dict[str, Any], key: str) -> float:
    return row[key] / best[key]


def headline_table(results: Path = RESULTS) -> str:
    """The Markdown table (module docstring)."""
    rows = load_rows(results)
    lines = ["| task | ranked on | best analytic law (test) | best learner (seeds) | × best (mean) | median × best "
             "[95 % CI] | ε × best | e × best | learner variants in the shipped results |",
             "|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for task, page in HEADLINE_TASKS.items():
        mine = [(f, r) for f, r in rows if r["task"] == task]
        learned = [(f, r) for f, r in mine if r["learner"] != "analytic"]
        if not learned:
            continue
        f, best_row = min(learned, key=lambda fr: fr[1]["ratio_to_best_analytic"])
        law = next(r for g, r in mine if g == f and r["policy"] == best_row["best_analytic"])
        metric = best_row.get("ranking_metric", "rms_position_error")
        shown = "J" if metric == "formation_cost" else "RMS e"
        variants = len({r["policy"] for _, r in learned})
        steps = _steps(best_row)
        lines.append(
            f"| `{task}` | {shown} | `{law['policy']}` {law[metric]:.4f} m | [{best_row['policy']}]({page}) "
            f"({best_row['n_seeds']}, {steps}) | **{best_row['ratio_to_best_analytic']:.2f}** | "
            f"{_interval(seed_stats(results, f, best_row, law), 'median')} | "
            f"{_ratio(best_row, law, _key('rms_sync_error', metric)):.2f} | "
            f"{_ratio(best_row, law, _key('rms_position_error', metric)):.2f} | {variants} |"
        )
    return "\n".join(lines)


def seed_stats(results: Path, file: str, row: dict[str, Any], law: dict[str, Any]) -> dict[str, Any] | None:
    """Mean, median and IQM over a learned row's training seeds as ratios to its best law, with bootstrap intervals
    (:func:`training.leaderboard_report.seed_statistics`): from the row's ``seed_scores`` where it has them, else
    from the per-seed test episodes of the ``marl_eval.json`` beside its file (rows ranked on RMS e)."""
    from .leaderboard_report import seed_statistics

    metric = row.get("ranking_metric", "rms_position_error")
    if row["learner"] == "analytic" or row["n_seeds"] < 2:
        return None
    scores = row.get("seed_scores")
    if scores is None and metric == "rms_position_error":
        raw = _marl_eval(results / Path(file).parent / "marl_eval.json")
        runs = raw.get(row["task"], {}).get(row["policy"], {})
        scores = [-float(np.mean(r["absolute_metrics"]["neg_rms_position_error"])) for r in runs.values()]
        if len(scores) != row["n_seeds"] or not np.isclose(np.mean(scores), row[metric]):
            raise ValueError(f"{file}: {row['policy']}'s per-seed scores in marl_eval.json do not match its row")
    return seed_statistics(scores, law[metric]) if scores else None


@functools.lru_cache(maxsize=32)
def _marl_eval(path: Path) -> dict[str, Any]:
    return json.loads(path.read_text())["sync_formation"] if path.is_file() else {}


def _interval(stats: dict[str, Any] | None, key: str) -> str:
    if stats is None:
        return "–"
    lo, hi = stats[key]["ci95"]
    return f"{stats[key]['ratio']:.2f} [{lo:.2f}, {hi:.2f}]"


def current_table(results: Path = RESULTS) -> str:
    """Every row of the shipped leaderboard files, one per task × policy (docs/leaderboard.md opens with it): the
    row with the most training seeds where several files hold one, the task's best law first."""
    every = load_rows(results)
    keep: dict[tuple[str, str], tuple[str, dict[str, Any]]] = {}
    for f, r in every:
        key = (r["task"], r["policy"])
        if r["learner"] == "analytic" and r["policy"] != r.get("best_analytic"):
            continue
        if key not in keep or r["n_seeds"] > keep[key][1]["n_seeds"]:
            keep[key] = (f, r)
    lines = ["| task | policy | seeds | robot-steps | RMS e [m] | RMS ε [m] | ranked on | × best (mean) | median × best "
             "[95 % CI] | IQM × best [95 % CI] | ε × best | variants on this test split | file |",
             "|" + "---|" * 13]  # fmt: skip
    variants = {t: len({r["policy"] for _, r in every if r["task"] == t and r["learner"] != "analytic"})
                for t in {r["task"] for _, r in every}}  # fmt: skip
    tasks = list(dict.fromkeys(k[0] for k in keep))
    for task in tasks:
        rows = sorted((v for k, v in keep.items() if k[0] == task),
                      key=lambda fr: (fr[1]["learner"] != "analytic", fr[1]["ratio_to_best_analytic"]))  # fmt: skip
        for f, r in rows:
            law = next(x for g, x in every if g == f and x["task"] == task and x["policy"] == r["best_analytic"])
            metric = r.get("ranking_metric", "rms_position_error")
            name = f"{r['policy']} (best law)" if r["learner"] == "analytic" else r["policy"]
            stats = seed_stats(results, f, r, law)
            lines.append(
                f"| `{task}` | {name} | {r['n_seeds']} | {_steps(r)} | {r['rms_position_error']:.4f} | "
                f"{r['rms_sync_error']:.4f} | {'J' if metric == 'formation_cost' else 'RMS e'} | "
                f"{r['ratio_to_best_analytic']:.2f} | {_interval(stats, 'median')} | {_interval(stats, 'iqm')} | "
                f"{_ratio(r, law, _key('rms_sync_error', metric)):.2f} | "
                f"{'–' if r['learner'] == 'analytic' else variants[task]} | [{f}](results/{f.replace('.json', '.md')}) |"
            )
    return "\n".join(lines)


def formation_table(results: Path = RESULTS) -> str:
    """The formation tasks' rows with their event metrics (docs/formation.md opens with it)."""
    f = results / "formation" / "leaderboard" / "leaderboard.json"
    if not f.is_file():
        return ""
    lines = ["| task | policy | seeds | robot-steps | J [m] | × best | RMS ε after event [m] | ε × best | "
             "RMS e after event [m] | e × best | peak ε per event [m] | recovery [s] | closest approach [m] | "
             "generalisation: J × best |", "|" + "---|" * 14]  # fmt: skip
    rows = json.loads(f.read_text())
    for r in rows:
        if r["policy"] in ("zero",):
            continue
        best = next(x for x in rows if x["task"] == r["task"] and x["policy"] == r["best_analytic"])
        name = f"{r['policy']} (best law)" if r["policy"] == r["best_analytic"] else r["policy"]
        steps = _steps(r)
        gen = r.get("generalisation_ratio_to_best_analytic")
        rec = r.get("recovery_time")
        lines.append(
            f"| `{r['task']}` | {name} | {r['n_seeds']} | {steps} | {r['formation_cost']:.4f} | "
            f"**{r['ratio_to_best_analytic']:.2f}** | {r['rms_sync_error_after_event']:.4f} | "
            f"{r['rms_sync_error_after_event'] / best['rms_sync_error_after_event']:.2f} | "
            f"{r['rms_position_error_after_event']:.4f} | "
            f"{r['rms_position_error_after_event'] / best['rms_position_error_after_event']:.2f} | "
            f"{r['peak_sync_error_after_event']:.3f} | {'–' if rec is None or rec != rec else f'{rec:.2f}'} | "
            f"{r['closest_approach']:.2f} | {'–' if gen is None else f'{gen:.2f}'} |"
        )
    return "\n".join(lines)


def models_table(models: Path = MODELS) -> str:
    """The table of models/README.md: every shipped model folder (one with a ``summary.json``), what it is and
    the score its test reproduces (``tests/test_task_models.py``)."""
    lines = ["| model | task | learner | training seed | robot-steps (kept) | validation score (reproduced) | "
             "test score |", "|---|---|---|---|---|---|---|"]  # fmt: skip
    for f in sorted(models.rglob("summary.json")):
        rec = json.loads(f.read_text())
        if "task" not in rec or "learner" not in rec:
            continue
        metric = rec.get("ranking_metric", "rms_position_error")
        by = dict(
            map(tuple, rec.get("validation_by_checkpoint", rec.get("validation_rms_position_error_by_checkpoint", [])))
        )
        kept = rec.get("kept_checkpoint_robot_steps")
        val = f"{'J' if metric == 'formation_cost' else 'RMS e'} {by[kept]:.4f} m" if kept in by else "–"
        test = rec.get("test", {})
        shown = (f"J {test['formation_cost']:.4f} m, RMS ε {test['rms_sync_error']:.4f} m" if "formation_cost" in test
                 else "–")  # fmt: skip
        folder = f.parent.relative_to(models).as_posix()
        base = f" over `{rec['base_policy']}`" if rec.get("base_policy") else ""
        lines.append(f"| `{folder}` | `{rec['task']}` | {rec['learner']}{base} | {rec.get('training_seed', 0)} | "
                     f"{kept / 1e6:.1f} M | {val} | {shown} |" if kept else "")  # fmt: skip
    return "\n".join(x for x in lines if x)


def main(argv: Sequence[str] | None = None) -> int:
    import argparse

    from sync_formation_env._cli import DefaultsHelpFormatter

    p = argparse.ArgumentParser(prog="python -m training.headline", description=__doc__.split("\n\n")[0],
                                formatter_class=DefaultsHelpFormatter)  # fmt: skip
    p.add_argument("--all", action="store_true", help="every row (docs/leaderboard.md's table), not the headline")
    p.add_argument("--models", action="store_true", help="the shipped models' table (models/README.md)")
    p.add_argument("--formation", action="store_true", help="the formation tasks' table (docs/formation.md)")
    args = p.parse_args(argv)
    if args.formation:
        print(formation_table())
        return 0
    print(models_table() if args.models else current_table() if args.all else headline_table())
    return 0


if __name__ == "__main__":
    sys.exit(main())
