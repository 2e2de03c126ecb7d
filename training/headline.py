"""The README's headline table, built from the shipped leaderboard files (``docs/results/**/leaderboard.json``).

    python -m training.headline          # prints the table the README shows (a test keeps them equal)

One row per task: the task's best analytic law (chosen on validation) and the best learner row of the
leaderboard files for that task, the ratio on the task's ranking metric, the RMS ε and RMS e ratios beside it,
and how many learner variants have been scored on that task's test split across all the files (a best-of-nine
row is not a fresh result).
"""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

__all__ = ["RESULTS", "HEADLINE_TASKS", "load_rows", "headline_table", "current_table", "main"]

#: the results folder of a checkout
RESULTS = Path(__file__).resolve().parents[1] / "docs" / "results"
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


def _ratio(row: dict[str, Any], best: dict[str, Any], key: str) -> float:
    return row[key] / best[key]


def headline_table(results: Path = RESULTS) -> str:
    """The Markdown table (module docstring)."""
    rows = load_rows(results)
    lines = ["| task | ranked on | best analytic law (test) | best learner (seeds) | × best | ε × best | e × best | "
             "learner variants in the shipped results |", "|---|---|---|---|---|---|---|---|"]  # fmt: skip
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
        steps = f"{best_row.get('train_robot_steps', best_row['robot_steps']) / 1e6:.1f} M"
        lines.append(
            f"| `{task}` | {shown} | `{law['policy']}` {law[metric]:.4f} m | [{best_row['policy']}]({page}) "
            f"({best_row['n_seeds']}, {steps}) | **{best_row['ratio_to_best_analytic']:.2f}** | "
            f"{_ratio(best_row, law, 'rms_sync_error'):.2f} | {_ratio(best_row, law, 'rms_position_error'):.2f} | "
            f"{variants} |"
        )
    return "\n".join(lines)


def current_table(results: Path = RESULTS) -> str:
    """Every row of the shipped leaderboard files, one per task × policy (docs/leaderboard.md opens with it): the
    row with the most training seeds where several files hold one, the task's best law first."""
    keep: dict[tuple[str, str], tuple[str, dict[str, Any]]] = {}
    for f, r in load_rows(results):
        key = (r["task"], r["policy"])
        if r["learner"] == "analytic" and r["policy"] != r.get("best_analytic"):
            continue
        if key not in keep or r["n_seeds"] > keep[key][1]["n_seeds"]:
            keep[key] = (f, r)
    lines = ["| task | policy | seeds | robot-steps | RMS e [m] | RMS ε [m] | ranked on | × best | ε × best | file |",
             "|---|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    tasks = list(dict.fromkeys(k[0] for k in keep))
    for task in tasks:
        rows = sorted((v for k, v in keep.items() if k[0] == task),
                      key=lambda fr: (fr[1]["learner"] != "analytic", fr[1]["ratio_to_best_analytic"]))  # fmt: skip
        for f, r in rows:
            law = next(x for g, x in load_rows(results) if g == f and x["task"] == task and x["policy"] == r["best_analytic"])
            metric = r.get("ranking_metric", "rms_position_error")
            name = f"{r['policy']} (best law)" if r["learner"] == "analytic" else r["policy"]
            steps = "–" if r["learner"] == "analytic" else f"{r.get('train_robot_steps', r['robot_steps']) / 1e6:.1f} M"
            lines.append(
                f"| `{task}` | {name} | {r['n_seeds']} | {steps} | {r['rms_position_error']:.4f} | "
                f"{r['rms_sync_error']:.4f} | {'J' if metric == 'formation_cost' else 'RMS e'} | "
                f"{r['ratio_to_best_analytic']:.2f} | {r['rms_sync_error'] / law['rms_sync_error']:.2f} | "
                f"[{f}](results/{f.replace('.json', '.md')}) |"
            )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    import argparse

    from sync_formation_env._cli import DefaultsHelpFormatter

    p = argparse.ArgumentParser(prog="python -m training.headline", description=__doc__.split("\n\n")[0],
                                formatter_class=DefaultsHelpFormatter)  # fmt: skip
    p.add_argument("--all", action="store_true", help="every row (docs/leaderboard.md's table), not the headline")
    args = p.parse_args(argv)
    print(current_table() if args.all else headline_table())
    return 0


if __name__ == "__main__":
    sys.exit(main())
