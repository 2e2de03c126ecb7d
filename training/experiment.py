"""The residual-RL experiment, end to end and resumable.

    python -m training.experiment --out runs/experiment

1. trains, for every scenario × mode (residual, scratch) × training seed, one model with the same
   algorithm and wall-clock budget (``--jobs`` runs in parallel; a run whose ``model.zip`` exists is
   skipped, so an interrupted experiment resumes where it stopped);
2. evaluates every model and the analytic policies (``synchronous``, ``uncoupled``) on the same held-out
   episode seeds (``--eval-seeds``, disjoint from the training environments' seeds);
3. writes ``results.json``, ``results.md`` (mean ± 95% CI over training seeds, Student t) and
   ``learning_curves.png`` into ``--out``.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from baselines import load_policy
from baselines.evaluate import parse_seeds
from baselines.metrics import episode_metrics, t_half_width
from baselines.rollout import run_episodes
from sync_formation_env._cli import DefaultsHelpFormatter
from sync_formation_env.scenarios import make_config, scenario_names

from .config import ALGOS, MODES

__all__ = ["main"]

METRICS = ("rms_position_error", "rms_sync_error", "peak_sync_error", "final_position_error", "final_sync_error")


def _run_name(algo: str, mode: str, scenario: str, seed: int) -> str:
    return f"{algo}_{mode}_{scenario}_s{seed}"


def _train_all(args: argparse.Namespace, out: Path) -> None:
    todo = []
    for sc in args.scenarios:
        for mode in args.modes:
            for seed in args.seeds:
                name = _run_name(args.algo, mode, sc, seed)
                if not (out / name / "model.zip").is_file():
                    todo.append((name, sc, mode, seed))
    print(f"training: {len(todo)} run(s) to do, {args.jobs} at a time, {args.total_timesteps} robot-steps each")
    running: list[tuple[str, subprocess.Popen]] = []
    while todo or running:
        while todo and len(running) < args.jobs:
            name, sc, mode, seed = todo.pop(0)
            (out / name).mkdir(parents=True, exist_ok=True)
            cmd = [sys.executable, "-m", "training.train", "--name", name, "--out-dir", str(out), "--scenario", sc,
                   "--algo", args.algo, "--mode", mode, "--seed", str(seed), "--time-budget-s", str(args.time_budget_s),
                   "--total-timesteps", str(args.total_timesteps), "--progress", "false", *args.train_args]  # fmt: skip
            log = (out / name / "train.log").open("w")
            running.append((name, subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT)))
            print(f"  started {name}")
        time.sleep(2.0)
        for item in list(running):
            name, proc = item
            if proc.poll() is not None:
                running.remove(item)
                status = (
                    "done"
                    if proc.returncode == 0
                    else f"FAILED (exit {proc.returncode}, see {out / name / 'train.log'})"
                )
                print(f"  {name}: {status}")
                if proc.returncode != 0:
                    raise SystemExit(f"training run {name} failed")


def _evaluate_all(args: argparse.Namespace, out: Path) -> dict[str, Any]:
    results: dict[str, Any] = {"eval_seeds": args.eval_seeds, "algo": args.algo, "total_timesteps": args.total_timesteps,
                               "training_seeds": args.seeds, "scenarios": {}, "train_wall_s": {}}  # fmt: skip
    for path in sorted(out.glob("*/summary.json")):
        results["train_wall_s"][path.parent.name] = json.loads(path.read_text())["wall_s"]
    for sc in args.scenarios:
        cfg = make_config(sc)
        entries: dict[str, Any] = {}
        for name in ("synchronous", "uncoupled"):
            eps = episode_metrics(run_episodes(cfg, load_policy(name, cfg), args.eval_seeds))
            entries[name] = {"per_seed": None, **_aggregate([eps])}
        for mode in args.modes:
            per_seed = []
            for seed in args.seeds:
                model = out / _run_name(args.algo, mode, sc, seed) / "model.zip"
                per_seed.append(episode_metrics(run_episodes(cfg, load_policy(str(model), cfg), args.eval_seeds)))
            entries[f"{args.algo}-{mode}"] = {
                "per_seed": [{m: float(np.mean([e[m] for e in eps])) for m in METRICS} for eps in per_seed],
                **_aggregate(per_seed),
            }
        results["scenarios"][sc] = entries
        print(f"evaluated {sc}")
    return results


def _aggregate(groups: list[list[dict[str, float]]]) -> dict[str, Any]:
    """Mean ± t-CI over training seeds of each seed's mean over episodes (one group: over episodes)."""
    out: dict[str, Any] = {}
    for m in METRICS:
        if len(groups) == 1:
            x = np.array([e[m] for e in groups[0]])
        else:
            x = np.array([np.mean([e[m] for e in g]) for g in groups])
        out[m] = {"mean": float(np.mean(x)), "ci95": t_half_width(x), "n": int(x.size)}
    return out


def _write_table(results: dict[str, Any], out: Path) -> None:
    lines = [
        f"Algorithm {results['algo'].upper()}, {len(results['training_seeds'])} training seeds, "
        f"{results['total_timesteps']:,} robot-steps each; {len(results['eval_seeds'])} held-out episode seeds. "
        "Learned policies: mean ± 95% CI over training seeds; analytic policies: over episodes.",
        "",
        "| scenario | policy | RMS e [m] | RMS ε [m] | peak ε [m] | final e [m] | final ε [m] |",
        "|---|---|---|---|---|---|---|",
    ]
    for sc, entries in results["scenarios"].items():
        base = entries["synchronous"]["rms_position_error"]["mean"]
        for name, e in entries.items():
            cells = [f"{e[m]['mean']:.4f} ± {e[m]['ci95']:.4f}" for m in METRICS]
            rel = e["rms_position_error"]["mean"] / base - 1.0
            cells[0] += f" ({rel:+.0%})" if name != "synchronous" else ""
            lines.append(f"| {sc} | {name} | " + " | ".join(cells) + " |")
    (out / "results.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


def _plot_curves(args: argparse.Namespace, out: Path, results: dict[str, Any]) -> None:
    import csv

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(args.scenarios), figsize=(5.5 * len(args.scenarios), 4), squeeze=False)
    colours = {"residual": "tab:blue", "scratch": "tab:orange"}
    for ax, sc in zip(axes[0], args.scenarios, strict=True):
        for mode in args.modes:
            for k, seed in enumerate(args.seeds):
                path = out / _run_name(args.algo, mode, sc, seed) / "progress.csv"
                if not path.is_file():
                    continue
                with path.open() as f:
                    rows = list(csv.DictReader(f))
                if not rows:
                    continue
                x = [float(r["timesteps"]) for r in rows]
                y = [float(r["team_mean_position_error"]) for r in rows]
                ax.plot(x, y, color=colours.get(mode, "k"), alpha=0.8, label=f"{args.algo} {mode}" if k == 0 else None)
        ax.set_title(f"{sc}: training episodes")
        ax.set_xlabel("robot-steps")
        ax.set_ylabel("team mean ‖e_i‖ per episode [m]")
        ax.set_yscale("log")
        ax.grid(True, alpha=0.3)
        ax.legend()
    fig.tight_layout()
    fig.savefig(out / "learning_curves.png", dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m training.experiment", description=__doc__,
                                formatter_class=DefaultsHelpFormatter)  # fmt: skip
    p.add_argument("--out", default="runs/experiment", help="experiment folder (runs, results, figures)")
    p.add_argument("--scenarios", nargs="+", default=["mismatch", "noisy"], help="scenario presets")
    p.add_argument("--modes", nargs="+", default=list(MODES), choices=MODES, help="residual and/or scratch")
    p.add_argument("--algo", default="ppo", choices=ALGOS, help="learning algorithm")
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2], help="training seeds")
    p.add_argument(
        "--total-timesteps",
        type=int,
        default=2_500_000,
        help="training budget per run in robot-steps (the same for every mode, so runs compare fairly)",
    )
    p.add_argument("--time-budget-s", type=float, default=math.inf, help="optional wall-clock cap per run [s]")
    p.add_argument("--jobs", type=int, default=2, help="training runs in parallel (one CPU core each)")
    p.add_argument(
        "--eval-seeds",
        type=parse_seeds,
        default=parse_seeds("100-109"),
        help="held-out episode seeds (default: 100-109)",
    )
    p.add_argument("--skip-training", action="store_true", help="only evaluate existing models")
    p.add_argument("--train-only", action="store_true", help="only train (evaluate later)")
    p.add_argument(
        "train_args", nargs=argparse.REMAINDER, help="after '--': extra flags for training.train (default: none)"
    )
    args = p.parse_args(argv)
    if args.train_args and args.train_args[0] == "--":
        args.train_args = args.train_args[1:]
    unknown = [s for s in args.scenarios if s not in scenario_names()]
    if unknown:
        p.error(f"unknown scenario(s) {unknown}; available: {', '.join(scenario_names())}")
    if args.jobs < 1 or not args.time_budget_s > 0 or args.total_timesteps < 1:
        p.error("--jobs and --total-timesteps must be >= 1 and --time-budget-s > 0")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if not args.skip_training:
        _train_all(args, out)
    if args.train_only:
        return
    results = _evaluate_all(args, out)
    (out / "results.json").write_text(json.dumps(results, indent=2))
    _write_table(results, out)
    _plot_curves(args, out, results)
    print(f"wrote {out / 'results.md'}, {out / 'results.json'}, {out / 'learning_curves.png'}")


if __name__ == "__main__":
    main()
