"""The residual-RL experiment, end to end and resumable.

    python -m training.experiment --out runs/experiment                 # train, validate
    python -m training.experiment --out runs/experiment --final-test    # ... and the final table, once

1. trains, for every scenario × mode (residual, scratch) × training seed, one model with the same
   algorithm and budget, each run one Ray Tune trial (``training.tune_runner``; ``--num-cpus`` runs in
   parallel on a local Ray instance, or ``--address`` to use a Ray cluster; Tune's state lies in
   ``--out``/tune, so an interrupted experiment resumes where it stopped and finished runs are not
   run again; needs ``pip install 'sync-formation-env[ray]'``);
2. **validation** (every choice): evaluates every model and the analytic policies on the validation
   seeds (``--validation-seeds``, default :data:`~sync_formation_env.seeds.VALIDATION_SEEDS`); with
   ``--select-checkpoint`` each run's model is the checkpoint (or final model) with the lowest
   validation RMS position error. Writes ``selection.json``, ``validation.json``, ``validation.md``;
3. **test** (``--final-test``, once): evaluates the selected models and the analytic policies on the
   test seeds (``--test-seeds``, default :data:`~sync_formation_env.seeds.TEST_SEEDS`), which no
   selection reads; writes ``results.json``, ``results.md`` and refuses to run a second time on the
   same folder (``test_used.json``) — a test set looked at twice is a validation set;
4. writes ``learning_curves.png``.

Tables: learned policies mean ± 95% CI over training seeds (Student t) of each seed's mean over the
episodes; analytic policies over the episodes; and **paired per-episode differences** of each learned
policy against both ``synchronous`` and ``uncoupled`` (the same episode seeds: mean difference ± 95%
CI over episodes, and on how many episodes the learned policy is better).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from evaluation import load_policy
from evaluation.evaluate import parse_seeds
from evaluation.metrics import episode_metrics, t_half_width
from evaluation.rollout import run_episodes
from sync_formation_env._cli import DefaultsHelpFormatter, prog_name
from sync_formation_env.scenarios import make_config, scenario_names
from sync_formation_env.seeds import TEST_SEEDS, VALIDATION_SEEDS, check_disjoint_from_training

from .config import ALGOS, MODES, parse_args
from .tune_runner import require_ray

__all__ = ["main"]

METRICS = ("rms_position_error", "rms_sync_error", "peak_sync_error", "final_position_error", "final_sync_error")
REFERENCES = ("synchronous", "uncoupled")  #: the analytic policies every learned one is compared with, paired
PAIRED_METRICS = ("rms_position_error", "rms_sync_error", "final_position_error")
TEST_MARKER = "test_used.json"


def _run_name(algo: str, mode: str, scenario: str, seed: int) -> str:
    return f"{algo}_{mode}_{scenario}_s{seed}"


def _train_all(args: argparse.Namespace, out: Path) -> None:
    """Train every scenario × mode × seed run as one Ray Tune trial (resumable: see training.tune_runner)."""
    from .tune_runner import Trial, run_trials

    trials = []
    for sc in args.scenarios:
        for mode in args.modes:
            for seed in args.seeds:
                flags = ["--name", _run_name(args.algo, mode, sc, seed), "--out-dir", str(out), "--scenario", sc,
                         "--algo", args.algo, "--mode", mode, "--seed", str(seed),
                         "--time-budget-s", str(args.time_budget_s), "--total-timesteps", str(args.total_timesteps),
                         "--progress", "false", *args.train_args]  # fmt: skip
                trials.append(Trial(parse_args(flags), tags={"task": sc, "learner": f"{args.algo}-{mode}"}))
    # one Tune experiment per grid: the same grid resumes through Tune's restore; a grown grid is a new
    # experiment whose runs that are already trained return at once (train() skips a finished run)
    digest = hashlib.sha256("".join(t.to_json() for t in trials).encode()).hexdigest()[:10]
    print(f"training: {len(trials)} run(s) through Ray Tune, {args.total_timesteps} robot-steps each")
    run_trials(trials, name=f"training_{digest}", storage_path=out / "tune", num_cpus=args.num_cpus,
               address=args.address)  # fmt: skip


def _episodes(cfg: Any, policy_spec: str, seeds: list[int]) -> list[dict[str, float]]:
    """Per-episode metrics of one policy (name or model file) on ``seeds``."""
    return episode_metrics(run_episodes(cfg, load_policy(policy_spec, cfg), seeds))


def _candidates(run: Path, with_checkpoints: bool) -> list[Path]:
    """The final model and, optionally, every checkpoint of a run (with its ``obs_rms`` beside it)."""
    out = [run / "model.zip"]
    if with_checkpoints:
        out += sorted((run / "checkpoints").glob("model_*.zip"), key=lambda p: int(p.stem.split("_")[1]))
    return out


def _select_models(args: argparse.Namespace, out: Path) -> dict[str, str]:
    """Every run's model for the tables, chosen on the validation seeds only.

    Without ``--select-checkpoint``: the final model. With it: the candidate (checkpoint or final model)
    with the lowest mean validation RMS position error.

    :returns: run name -> model path; also written to ``selection.json``.
    """
    chosen: dict[str, str] = {}
    log: dict[str, Any] = {"seeds": list(args.validation_seeds), "criterion": "rms_position_error", "runs": {}}
    for sc in args.scenarios:
        cfg = make_config(sc)
        for mode in args.modes:
            for seed in args.seeds:
                name = _run_name(args.algo, mode, sc, seed)
                cands = _candidates(out / name, args.select_checkpoint)
                if len(cands) == 1:
                    chosen[name] = str(cands[0])
                    continue
                scores = {}
                for c in cands:
                    if c.parent.name == "checkpoints":  # a checkpoint's own observation statistics
                        _stage_checkpoint(c)
                    eps = _episodes(cfg, _model_file(str(c)), list(args.validation_seeds))
                    scores[str(c)] = float(np.mean([e["rms_position_error"] for e in eps]))
                chosen[name] = min(scores, key=scores.__getitem__)
                log["runs"][name] = {"scores": scores, "chosen": chosen[name]}
    log["chosen"] = chosen
    (out / "selection.json").write_text(json.dumps(log, indent=2))
    return chosen


def _stage_checkpoint(ckpt: Path) -> None:
    """Give a checkpoint the ``config.json`` and ``obs_rms.npz`` that loading a model expects beside it."""
    import shutil

    from .sb3.residual import OBS_RMS_FILE

    run = ckpt.parent.parent
    steps = ckpt.stem.split("_")[1]
    stage = ckpt.parent / f"eval_{steps}"
    stage.mkdir(exist_ok=True)
    shutil.copyfile(run / "config.json", stage / "config.json")
    rms = ckpt.parent / f"obs_rms_{steps}.npz"
    if rms.is_file():
        shutil.copyfile(rms, stage / OBS_RMS_FILE)
    if not (stage / "model.zip").is_file():
        shutil.copyfile(ckpt, stage / "model.zip")


def _model_file(path: str) -> str:
    """The loadable file of a chosen model (a checkpoint is loaded from its staged folder)."""
    p = Path(path)
    if p.parent.name == "checkpoints":
        return str(p.parent / f"eval_{p.stem.split('_')[1]}" / "model.zip")
    return path


def _evaluate_all(args: argparse.Namespace, out: Path, chosen: dict[str, str], seeds: list[int]) -> dict[str, Any]:
    """Evaluate the chosen models and the analytic policies on ``seeds`` (no choice is made here)."""
    results: dict[str, Any] = {"eval_seeds": list(seeds), "algo": args.algo, "total_timesteps": args.total_timesteps,
                               "training_seeds": args.seeds, "models": chosen, "scenarios": {},
                               "train_wall_s": {}}  # fmt: skip
    results["train_robot_steps"] = {}
    for path in sorted(out.glob("*/summary.json")):
        summary = json.loads(path.read_text())
        results["train_wall_s"][path.parent.name] = summary["wall_s"]
        results["train_robot_steps"][path.parent.name] = summary.get("timesteps")
    for sc in args.scenarios:
        cfg = make_config(sc)
        entries: dict[str, Any] = {}
        refs = {name: _episodes(cfg, name, seeds) for name in REFERENCES}
        for name, eps in refs.items():
            entries[name] = {"per_seed": None, **_aggregate([eps])}
        for mode in args.modes:
            per_seed = []
            for seed in args.seeds:
                model = _model_file(chosen[_run_name(args.algo, mode, sc, seed)])
                per_seed.append(_episodes(cfg, model, seeds))
            entries[f"{args.algo}-{mode}"] = {
                "per_seed": [{m: float(np.mean([e[m] for e in eps])) for m in METRICS} for eps in per_seed],
                **_aggregate(per_seed),
                "paired": {ref: _paired(per_seed, refs[ref]) for ref in REFERENCES},
            }
        results["scenarios"][sc] = entries
        print(f"evaluated {sc} on {len(seeds)} episode seeds")
    return results


def _paired(per_seed: list[list[dict[str, float]]], ref: list[dict[str, float]]) -> dict[str, Any]:
    """Paired per-episode differences (learned − reference; learned: mean over training seeds per episode)."""
    out: dict[str, Any] = {}
    for m in PAIRED_METRICS:
        learned = np.mean([[e[m] for e in eps] for eps in per_seed], axis=0)
        base = np.array([e[m] for e in ref])
        d = learned - base
        out[m] = {"mean_diff": float(np.mean(d)), "ci95": t_half_width(d), "relative": float(np.mean(d) / np.mean(base)),
                  "better_on": int(np.sum(d < 0)), "n": int(d.size)}  # fmt: skip
    return out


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


def _write_table(results: dict[str, Any], out: Path, stem: str, what: str) -> None:
    seeds = results["eval_seeds"]
    steps = [v for k, v in results.get("train_robot_steps", {}).items() if k in results["models"] and v]
    budget = (
        f"{min(steps):,}–{max(steps):,}"
        if steps and min(steps) != max(steps)
        else f"{(steps or [results['total_timesteps']])[0]:,}"
    )
    lines = [
        f"Algorithm {results['algo'].upper()}, {len(results['training_seeds'])} training seeds, "
        f"{budget} robot-steps each; {what}: {len(seeds)} episode seeds ({seeds[0]}–{seeds[-1]}). "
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
    lines += ["", "Paired per-episode differences, learned − reference (mean ± 95% CI over episodes; relative to the "
              "reference's mean; episodes on which the learned policy is better):", "",
              "| scenario | policy | vs | Δ RMS e [m] | Δ RMS ε [m] | Δ final e [m] |", "|---|---|---|---|---|---|"]  # fmt: skip
    for sc, entries in results["scenarios"].items():
        for name, e in entries.items():
            for ref, p in e.get("paired", {}).items():
                cells = [f"{p[m]['mean_diff']:+.4f} ± {p[m]['ci95']:.4f} ({p[m]['relative']:+.0%}; "
                         f"{p[m]['better_on']}/{p[m]['n']})" for m in PAIRED_METRICS]  # fmt: skip
                lines.append(f"| {sc} | {name} | {ref} | " + " | ".join(cells) + " |")
    (out / f"{stem}.md").write_text("\n".join(lines) + "\n")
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
    p = argparse.ArgumentParser(prog=prog_name("python -m training.experiment"), description=__doc__,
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
    p.add_argument(
        "--num-cpus",
        "--jobs",
        type=int,
        default=None,
        help="CPUs of the local Ray instance: training runs in parallel, one core each (default: all)",
    )
    p.add_argument("--address", default=None, help="run the training on this Ray cluster (HEAD:6379) instead")
    p.add_argument(
        "--validation-seeds",
        type=parse_seeds,
        default=list(VALIDATION_SEEDS),
        help="episode seeds of every choice (checkpoints, configurations); default: VALIDATION_SEEDS",
    )
    p.add_argument(
        "--test-seeds",
        type=parse_seeds,
        default=list(TEST_SEEDS),
        help="episode seeds of the final table, used once (--final-test); default: TEST_SEEDS",
    )
    p.add_argument(
        "--select-checkpoint",
        action="store_true",
        help="choose each run's model among its checkpoints and final model on the validation seeds",
    )
    p.add_argument("--final-test", action="store_true",
                   help="after validation, evaluate the chosen models once on the test seeds (results.md)")  # fmt: skip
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
    if (args.num_cpus is not None and args.num_cpus < 1) or not args.time_budget_s > 0 or args.total_timesteps < 1:
        p.error("--num-cpus and --total-timesteps must be >= 1 and --time-budget-s > 0")
    if args.num_cpus is not None and args.address is not None:
        p.error("--num-cpus sizes a local Ray instance; a cluster (--address) brings its own CPUs")
    if not args.skip_training:
        try:
            require_ray()
        except ImportError as exc:
            p.error(str(exc))
    try:
        check_disjoint_from_training(args.validation_seeds, "--validation-seeds")
        check_disjoint_from_training(args.test_seeds, "--test-seeds")
    except ValueError as exc:
        p.error(str(exc))
    if set(args.validation_seeds) & set(args.test_seeds):
        p.error("--validation-seeds and --test-seeds must be disjoint (choices must not see the test episodes)")
    out = Path(args.out)
    if args.final_test and (out / TEST_MARKER).is_file():
        p.error(f"the test seeds were already used for {out} ({out / TEST_MARKER}); a test set looked at twice "
                "is a validation set — report results.md as it is, or start a new experiment folder")  # fmt: skip
    out.mkdir(parents=True, exist_ok=True)
    if not args.skip_training:
        _train_all(args, out)
    if args.train_only:
        return
    chosen = _select_models(args, out)  # every choice: validation seeds only
    validation = _evaluate_all(args, out, chosen, list(args.validation_seeds))
    (out / "validation.json").write_text(json.dumps(validation, indent=2))
    _write_table(validation, out, "validation", "validation")
    _plot_curves(args, out, validation)
    written = ["validation.md", "validation.json", "selection.json", "learning_curves.png"]
    if args.final_test:
        (out / TEST_MARKER).write_text(json.dumps({"test_seeds": list(args.test_seeds), "models": chosen}, indent=2))
        results = _evaluate_all(args, out, chosen, list(args.test_seeds))
        (out / "results.json").write_text(json.dumps(results, indent=2))
        _write_table(results, out, "results", "test (used once)")
        written += ["results.md", "results.json"]
    print("wrote " + ", ".join(str(out / f) for f in written))


if __name__ == "__main__":
    main()
