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

__all__ = ["RESULTS", "HEADLINE_TASKS", "load_rows", "headline_table", "main"]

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


def main(argv: Sequence[str] | None = None) -> int:
    import argparse

    from sync_formation_env._cli import DefaultsHelpFormatter

    p = argparse.ArgumentParser(prog="python -m training.headline", description=__doc__.split("\n\n")[0],
                                formatter_class=DefaultsHelpFormatter)  # fmt: skip
    p.parse_args(argv)
    print(headline_table())
    return 0


if __name__ == "__main__":
    sys.exit(main())
