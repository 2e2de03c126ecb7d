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

__all__ = ["ROW_METRICS", "EVENT_ROW_METRICS", "aggregate", "iqm", "seed_statistics", "markdown_table", "marl_eval_json",
           "plot_curves", "write_outputs"]  # fmt: skip


def iqm(x: Any) -> float:
    """The interquartile mean: the mean of the middle half, ``⌊n/4⌋`` values cut from each end (as
    ``scipy.stats.trim_mean(x, 0.25)`` and rliable compute it; for ``n < 4`` nothing is cut: the mean)."""
    v = np.sort(np.asarray(x, dtype=np.float64))
    cut = int(0.25 * v.size)
    return float(v[cut : v.size - cut].mean())


def seed_statistics(scores: Any, best: float, resamples: int = 10_000, seed: int = 0) -> dict[str, Any]:
    """Mean, median and IQM of a learner's per-training-seed scores as ratios to the best law's ``best``, each with
    a 95 % percentile bootstrap interval over the seeds (rliable's interval estimate for one task: the seeds
    resampled with replacement ``resamples`` times, from a fixed generator so that a table is reproducible).

    With 3–5 seeds the intervals are wide and a bimodal set of seeds (one failing run) shows as a mean far from
    the median: the reason to give all three.
    """
    x = np.asarray(scores, dtype=np.float64) / float(best)
    if x.size == 0 or not np.all(np.isfinite(x)):
        raise ValueError(f"seed_statistics needs finite scores, got {scores!r}")
    idx = np.random.default_rng(seed).integers(0, x.size, size=(resamples, x.size))
    boot = x[idx]
    cut = int(0.25 * x.size)  # as iqm(), on every resample at once
    trimmed = np.sort(boot, axis=1)[:, cut : x.size - cut]
    stats = {"mean": boot.mean(axis=1), "median": np.median(boot, axis=1), "iqm": trimmed.mean(axis=1)}
    point = {"mean": float(x.mean()), "median": float(np.median(x)), "iqm": iqm(x)}
    out: dict[str, Any] = {"n_seeds": int(x.size), "resamples": resamples}
    for k, b in stats.items():
        lo, hi = np.percentile(b, [2.5, 97.5])
        out[k] = {"ratio": point[k], "ci95": [float(lo), float(hi)]}
    return out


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
            scores = [r["test"]["summary"][metric]["mean"] for r in runs]
            row["seed_scores"] = [float(v) for v in scores]
            row["seed_statistics"] = seed_statistics(scores, best_test[metric]["mean"])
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


def _validation_curves(runs: list[dict[str, Any]]) -> list[tuple[np.ndarray, np.ndarray | None, np.ndarray]]:
    """Per training seed: its checkpoints' robot-steps, their wall-clock (from the run's ``progress.csv``;
    ``None`` where the run folder has none) and the validation scores there."""
    import csv

    out = []
    for r in runs:
        pts = sorted((int(k), float(v)) for k, v in r.get("validation", []))
        if not pts:
            continue
        steps, y = np.array([p[0] for p in pts], dtype=float), np.array([p[1] for p in pts])
        wall = None
        f = Path(r.get("run_dir", "")) / "progress.csv"
        if f.is_file():
            with open(f) as fh:
                data = list(csv.DictReader(fh))
            if data:
                x = [float(d["timesteps"] if "timesteps" in d else d["robot_steps"]) for d in data]  # SB3 / MAPPO
                wall = np.interp(steps, x, [float(d["wall_s"]) for d in data])
        out.append((steps, wall, y))
    return out


def _band(curves: list[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Median and interquartile range over seeds of curves ``(x, y)`` interpolated on a common grid, where at
    least two seeds reach the grid point (each seed only between its first and last checkpoint)."""
    lo, hi = min(c[0][0] for c in curves), max(c[0][-1] for c in curves)
    grid = np.linspace(lo, hi, 200)
    ys = np.array([np.where((grid >= x[0]) & (grid <= x[-1]), np.interp(grid, x, y), np.nan) for x, y in curves])
    ok = np.sum(np.isfinite(ys), axis=0) >= 2
    q = np.full((3, grid.size), np.nan)
    if ok.any():
        q[:, ok] = np.nanpercentile(ys[:, ok], [25, 50, 75], axis=0)
    return grid, q[0], q[1], q[2]


def plot_curves(
    learned: dict[tuple[str, str], list[dict[str, Any]]], path: Path, refs: dict[str, Any] | None = None
) -> None:
    """One row of panels per task: each learner's validation score at its checkpoints (the task's ranking metric,
    the episodes its checkpoint is kept on) for every training seed (faint), and the median over seeds with the
    interquartile band where at least two seeds have got that far — over
    robot-steps and over wall-clock, and the task's best law on the same episodes as a horizontal line."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("learning curves skipped: matplotlib is missing (pip install 'sync-formation-env[viz]')")
        return
    tasks = list(dict.fromkeys(t for t, _ in learned))
    if not tasks:
        return
    fig, axes = plt.subplots(len(tasks), 2, figsize=(11, 3.2 * len(tasks)), squeeze=False)
    colours = plt.get_cmap("tab10")
    for row, task in zip(axes, tasks, strict=True):
        ref = (refs or {}).get(task)
        metric = (ref or {}).get("metric", "rms_position_error")
        labels = [lab for t, lab in learned if t == task]
        for k, label in enumerate(labels):
            seeds = _validation_curves(learned[(task, label)])
            if not seeds:
                continue
            c = colours(k % colours.N)
            for col, pick in enumerate((lambda sd: sd[0], lambda sd: sd[1])):
                curves = [(pick(sd), sd[2]) for sd in seeds if pick(sd) is not None]
                for x, y in curves:  # every seed, faint; its kept checkpoint is among these points
                    row[col].plot(x, y, "o-", ms=2, lw=0.6, alpha=0.35, color=c)
                if len(curves) >= 2:
                    grid, q25, med, q75 = _band(curves)
                    name = f"{label}: median of {len(curves)} seeds, IQR band" if col == 0 else None
                    row[col].plot(grid, med, lw=2, color=c, label=name)
                    row[col].fill_between(grid, q25, q75, color=c, alpha=0.2)
        if ref is not None:
            law = ref["validation"][ref["best"]]["summary"][metric]["mean"]
            for ax in row:
                ax.axhline(law, color="k", ls="--", lw=1, label=f"best law {ref['best']}" if ax is row[0] else None)
        shown = "J" if metric == "formation_cost" else "RMS e"
        for ax, xl in zip(row, ("robot-steps", "wall-clock [s]"), strict=True):
            ax.set_xlabel(xl)
            ax.set_ylabel(f"validation {shown} [m]")
            ax.set_yscale("log")
            ax.grid(alpha=0.3)
        row[0].set_title(task, fontsize=10, loc="left")
        row[0].legend(fontsize=7, loc="upper right", framealpha=0.8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_outputs(out: Path, refs: dict[str, Any], learned: dict[tuple[str, str], list[dict[str, Any]]]) -> list:
    """Write leaderboard.json, leaderboard.md, marl_eval.json and learning_curves.png into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    rows = aggregate(refs, learned)
    (out / "leaderboard.json").write_text(json.dumps(rows, indent=1))
    (out / "leaderboard.md").write_text(markdown_table(rows) + "\n")
    (out / "marl_eval.json").write_text(json.dumps(marl_eval_json(refs, learned)))
    plot_curves(learned, out / "learning_curves.png", refs)
    return rows
