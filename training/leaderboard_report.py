"""The leaderboard's outputs: rows aggregated over training seeds, the Markdown table, the marl-eval JSON and
the learning curves (:mod:`training.leaderboard` runs the grid; this module only turns results into files).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from evaluation.metrics import t_half_width
from evaluation.rows import EVENT_ROW_METRICS, ROW_METRICS, add_ratios, result_row

__all__ = ["ROW_METRICS", "EVENT_ROW_METRICS", "aggregate", "markdown_table", "marl_eval_json", "plot_curves", "write_outputs"]

def aggregate(refs: dict[str, Any], learned: dict[tuple[str, str], list[dict[str, Any]]]) -> list[dict[str, Any]]:
    """Leaderboard rows: analytic laws per task, then learners (means over training seeds)."""
    rows: list[dict[str, Any]] = []
    for task_id, ref in refs.items():
        best = ref["best"]
        metric = ref.get("metric", "rms_position_error")
        best_test = ref["test"][best]["summary"]
        gen = ref.get("generalisation", {})
        for law, res in ref["test"].items():
            rows.append(result_row(task_id, law, "analytic", [res], robot_steps=0, wall_s=0.0, best_analytic=best))
            if law in gen:
                rows[-1]["generalisation"] = gen[law]["summary"][metric]["mean"]
        for (tid, label), runs in learned.items():
            if tid != task_id:
                continue
            tests = [r["test"] for r in runs]
            row = result_row(tid, label, runs[0].get("learner", label), tests, best_analytic=best,
                       robot_steps=int(np.mean([r["robot_steps"] for r in runs])),
                       wall_s=float(np.mean([r["wall_s"] for r in runs])),
                       train_robot_steps=int(np.mean([r.get("train_robot_steps", r["robot_steps"]) for r in runs])),
                       base_policy=runs[0].get("base_policy"))  # fmt: skip
            if all("generalisation" in r for r in runs):
                x = np.array([r["generalisation"]["summary"][metric]["mean"] for r in runs])
                row["generalisation"], row["generalisation_ci95"] = float(x.mean()), t_half_width(x)
            if all("train_formations" in r for r in runs):
                x = np.array([r["train_formations"]["summary"]["rms_position_error"]["mean"] for r in runs])
                row["rms_position_error_train_formations"] = float(x.mean())
                row["rms_position_error_train_formations_ci95"] = t_half_width(x)
            rows.append(row)
        for row in rows:
            if row["task"] == task_id:
                add_ratios(row, metric, best_test, gen[best]["summary"] if best in gen else None)
    return rows


def _rate(r: dict[str, Any]) -> str:
    """Training robot-steps per second of a learned row (one whole training run over its wall-clock)."""
    return f"{r.get('train_robot_steps', r['robot_steps']) / r['wall_s']:,.0f}" if r.get("wall_s") else "–"


def _fmt(x: float, ci: float) -> str:
    return f"{x:.4g} ± {ci:.2g}"


def markdown_table(rows: list[dict[str, Any]]) -> str:
    head = ("| task | policy | interface, step | robot-steps | wall [s] | robot-steps/s | seeds | RMS e [m] | × best | "
            "RMS ε [m] | final e [m] | early end | ranked on | × best (ranked) | ε × best | generalisation × best |")  # fmt: skip
    lines = [head, "|" + "---|" * 16]
    for r in rows:
        mark = " (best analytic)" if r["policy"] == r.get("best_analytic") else ""
        e_ratio = r.get("e_ratio_to_best_analytic", r["ratio_to_best_analytic"])
        gen = r.get("generalisation_ratio_to_best_analytic")
        sync = r.get("sync_ratio_to_best_analytic")
        lines.append(
            f"| `{r['task']}` | {r['policy']}{mark} | {r['interface']}, {r['control_dt'] * 1000:g} ms | "
            f"{r['robot_steps']:,} | {r['wall_s']:.0f} | {_rate(r)} | {r['n_seeds']} | "
            f"{_fmt(r['rms_position_error'], r['rms_position_error_ci95'])} | {e_ratio:.2f} | "
            f"{_fmt(r['rms_sync_error'], r['rms_sync_error_ci95'])} | "
            f"{_fmt(r['final_position_error'], r['final_position_error_ci95'])} | {r['terminated']:.2f} | "
            f"{r.get('ranking_metric', 'rms_position_error')} | {r['ratio_to_best_analytic']:.2f} | "
            f"{'–' if sync is None else f'{sync:.2f}'} | {'–' if gen is None else f'{gen:.2f}'} |"
        )
    return "\n".join(lines)


def marl_eval_json(refs: dict[str, Any], learned: dict[tuple[str, str], list[dict[str, Any]]]) -> dict[str, Any]:
    """The marl-eval raw-data schema: ``{env: {task: {algo: {run_k: {"step_0": ..., "absolute_metrics": ...}}}}}``.

    Metrics per evaluation episode: ``return`` (the per-robot return) and the negated RMS position and
    synchronisation errors (marl-eval aggregates as "higher is better"). Analytic laws are algorithms with
    one run each.
    """
    out: dict[str, Any] = {"sync_formation": {}}

    def metrics(res: dict[str, Any]) -> dict[str, list[float]]:
        eps = res["episodes"]
        return {
            "return": [float(e["return"]) for e in eps],
            "neg_rms_position_error": [-float(e["rms_position_error"]) for e in eps],
            "neg_rms_sync_error": [-float(e["rms_sync_error"]) for e in eps],
        }

    for task_id, ref in refs.items():
        algos: dict[str, Any] = {}
        for law, res in ref["test"].items():
            m = metrics(res)
            algos[law] = {"run_0": {"step_0": {"step_count": 0, **m}, "absolute_metrics": m}}
        for (tid, learner), runs in learned.items():
            if tid == task_id:
                algos[learner] = {
                    f"run_{k}": {"step_0": {"step_count": r["robot_steps"], "elapsed_time": r["wall_s"],
                                            **metrics(r["test"])}, "absolute_metrics": metrics(r["test"])}
                    for k, r in enumerate(runs)
                }  # fmt: skip
        out["sync_formation"][task_id] = algos
    return out


def plot_curves(learned: dict[tuple[str, str], list[dict[str, Any]]], path: Path) -> None:
    """Training curves (mean position error of finished episodes) over robot-steps and over wall-clock."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("learning curves skipped: matplotlib is missing (pip install 'sync-formation-env[viz]')")
        return
    import csv

    n_rows = -(-len(learned) // 2)  # legend rows below the plots, two entries a row
    fig, axes = plt.subplots(1, 2, figsize=(11, 4 + 0.18 * n_rows))
    colours = plt.get_cmap("tab20" if len(learned) > 10 else "tab10")
    for (tid, learner), runs in learned.items():
        for k, r in enumerate(runs):
            with open(Path(r["run_dir"]) / "progress.csv") as f:
                data = list(csv.DictReader(f))
            if not data:
                continue
            x = [float(d["timesteps"] if "timesteps" in d else d["robot_steps"]) for d in data]  # SB3 / MAPPO
            w = [float(d["wall_s"]) for d in data]
            y = [float(d["team_mean_position_error"]) for d in data]
            label = f"{learner} · {tid}" if k == 0 else None
            colour = colours(list(learned).index((tid, learner)) % colours.N)
            axes[0].plot(x, y, lw=1, alpha=0.8, label=label, color=colour)
            axes[1].plot(w, y, lw=1, alpha=0.8, color=colour)
    for ax, xl in zip(axes, ("robot-steps", "wall-clock [s]"), strict=True):
        ax.set_xlabel(xl)
        ax.set_ylabel("training episodes' mean ‖e‖ [m]")
        ax.set_yscale("log")
        ax.grid(alpha=0.3)
    if learned:
        fig.legend(loc="lower center", ncol=2, fontsize=7, frameon=False)
    fig.tight_layout(rect=(0, 0.06 * n_rows / (1 + 0.045 * n_rows), 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_outputs(out: Path, refs: dict[str, Any], learned: dict[tuple[str, str], list[dict[str, Any]]]) -> list:
    """Write leaderboard.json, leaderboard.md, marl_eval.json and learning_curves.png into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    rows = aggregate(refs, learned)
    (out / "leaderboard.json").write_text(json.dumps(rows, indent=1))
    (out / "leaderboard.md").write_text(markdown_table(rows) + "\n")
    (out / "marl_eval.json").write_text(json.dumps(marl_eval_json(refs, learned)))
    plot_curves(learned, out / "learning_curves.png")
    return rows
