"""The leaderboard: reference learners against the best analytic law of every task.

    python -m training.leaderboard --grid smoke --out runs/leaderboard_smoke      # a minute: CI
    python -m training.leaderboard --grid measured --out runs/leaderboard        # takes hours

Protocol, for every cell (task × learner) of a grid:

1. **Analytic references.** Every analytic law that fits the task (``zero``, ``synchronous``,
   ``uncoupled`` on the task's 5 ms torque reference; ``velocity_tracking`` on velocity tasks at the
   task's own rate) is evaluated on the task's validation episodes; the one with the lowest RMS position
   error (``zero`` excluded; a task that declares another ranking metric, e.g. the formation tasks'
   ``formation_cost``, ranks on that) is the task's **best analytic law**. Every law is then evaluated on the test
   episodes for the table.
2. **Training.** Each (learner, training seed) is one trial of :func:`training.tune_runner.run_trials`
   (Ray Tune; one CPU each). Residual learners sit on the task's best *torque* law.
3. **Selection.** The final model and every checkpoint of a run are evaluated on the validation
   episodes; the one with the lowest value of the task's ranking metric is kept (its robot-steps are reported).
4. **Test.** The kept policy is evaluated once, deterministically, on the task's 32 test episodes.
5. **Aggregation.** A learned row is the mean over training seeds of each seed's test mean, with a 95 %
   Student-t interval over seeds; an analytic row (one deterministic law) has its interval over episodes.

Outputs in ``--out``: ``leaderboard.json`` (a list of rows: ``task``, ``policy``, ``learner``,
``interface``, ``control_dt``, ``robot_steps``, ``wall_s``, ``n_seeds``, each metric with ``<metric>_ci95``,
``best_analytic``, ``ratio_to_best_analytic``), ``leaderboard.md`` (the table), ``marl_eval.json``
(the marl-eval raw-data schema, analytic laws as algorithms), ``learning_curves.png`` (over robot-steps and
wall-clock), and the runs under ``runs/``. Nothing here reads a test episode before every choice is made.

The learners and grids are defined in :mod:`training.leaderboard_grids`, the aggregation and the output
files in :mod:`training.leaderboard_report`; their public names are importable from here too.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import shutil
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from evaluation.candidates import analytic_candidates, shown_laws
from evaluation.task_eval import evaluate_on_task
from sync_formation_env._cli import DefaultsHelpFormatter
from sync_formation_env.companions import require_extra
from sync_formation_env.tasks import make_task

from .config import TrainConfig
from .leaderboard_grids import GRIDS, LEARNERS, Cell, Learner
from .leaderboard_report import ROW_METRICS, aggregate, markdown_table, marl_eval_json, plot_curves, write_outputs
from .mappo.policy import POLICY_SUFFIX
from .mappo.run import MAPPO_MODEL

__all__ = [
    "LEARNERS", "GRIDS", "Learner", "Cell", "ROW_METRICS", "analytic_candidates", "analytic_references", "select_and_test",
    "aggregate", "markdown_table", "marl_eval_json", "plot_curves", "write_outputs", "trial_configs", "run_leaderboard",
    "main",
]  # fmt: skip

# --- analytic references -----------------------------------------------------------------------
def analytic_references(
    task_id: str, max_episodes: int | None = None, variants: Sequence[str] | None = None
) -> dict[str, Any]:
    """The analytic laws of the task on validation and test, and the best law (chosen on validation).

    Every candidate of :func:`analytic_candidates` runs on the validation episodes; the best (lowest
    RMS position error, ``zero`` excluded) and the best torque law are chosen there, and only the shown
    laws and those two run on the test episodes, so the test episodes choose nothing.

    :returns: ``{"best": name, "best_torque": name, "candidates": [law], "validation": {law: result},
        "test": {law: result}}``.
    """
    val = {law: evaluate_on_task(task_id, law, "validation", max_episodes=max_episodes)
           for law in analytic_candidates(task_id, variants)}  # fmt: skip

    metric = make_task(task_id).metric.name  # each task ranks on its own metric

    def best_of(names: Sequence[str]) -> str:
        cands = [n for n in names if n != "zero"]
        return min(cands, key=lambda n: _score(val[n], metric))

    best = best_of(list(val))
    best_torque = best_of([n for n in val if val[n]["interface"] == "torque"])  # a residual task's base
    shown = list(dict.fromkeys([*shown_laws(task_id), best_torque, best]))
    test = {law: evaluate_on_task(task_id, law, "test", max_episodes=max_episodes) for law in shown}
    out = {"best": best, "best_torque": best_torque, "metric": metric, "candidates": list(val), "validation": val,
           "test": test}  # fmt: skip
    if "generalisation" in make_task(task_id).splits:
        out["generalisation"] = {law: evaluate_on_task(task_id, law, "generalisation", max_episodes=max_episodes)
                                 for law in shown}  # fmt: skip
    return out


def _score(result: dict[str, Any], metric: str) -> float:
    """The mean of ``metric`` in an evaluation result; an episode that ended early counts as the worst (inf)."""
    x = result["summary"][metric]["mean"]
    return math.inf if not math.isfinite(x) else x


# --- learned runs --------------------------------------------------------------------------------
def _candidates(run_dir: Path) -> list[tuple[int, Path, Path | None]]:
    """``(robot_steps, model, obs_rms)`` of the final model and every checkpoint of a run."""
    steps = int(json.loads((run_dir / "summary.json").read_text())["timesteps"])
    ck = run_dir / "checkpoints"
    if (run_dir / MAPPO_MODEL).is_file():  # a MAPPO run: actors only (it normalises its inputs itself)
        out = [(steps, run_dir / MAPPO_MODEL, None)]
        out += [(int(m.stem.split("_")[1]), m, None) for m in ck.glob(f"policy_*{POLICY_SUFFIX}")]
    else:  # stable-baselines3: each model with its VecNormalize statistics
        out = [(steps, run_dir / "model.zip", run_dir / "obs_rms.npz")]
        for m in ck.glob("model_*.zip"):
            k = int(m.stem.split("_")[1])
            out.append((k, m, ck / f"obs_rms_{k}.npz"))
    return sorted(out, key=lambda c: c[0])


def _evaluate_model(run_dir: Path, model: Path, rms: Path | None, task_id: str, split: str, max_episodes: int | None):
    """Evaluate one model file of a run (checkpoints are copied beside the run's config.json)."""
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        shutil.copy(run_dir / "config.json", d / "config.json")
        target = d / (MAPPO_MODEL if model.suffix == POLICY_SUFFIX else "model.zip")
        shutil.copy(model, target)
        if rms is not None and rms.is_file():
            shutil.copy(rms, d / "obs_rms.npz")
        return evaluate_on_task(task_id, str(target), split, max_episodes=max_episodes)


def select_and_test(run_dir: str | Path, task_id: str, max_episodes: int | None = None) -> dict[str, Any]:
    """Pick the run's best model on validation (final model or a checkpoint), then evaluate it on test.

    :returns: ``{"robot_steps", "validation": [(steps, rms e)], "test": result}`` for the kept model.
    """
    run_dir = Path(run_dir)
    task = make_task(task_id)
    scores = []
    for steps, model, rms in _candidates(run_dir):
        r = _evaluate_model(run_dir, model, rms, task_id, "validation", max_episodes)
        scores.append((steps, _score(r, task.metric.name), model, rms))
    steps, _, model, rms = min(scores, key=lambda s: (s[1], -s[0]))
    test = _evaluate_model(run_dir, model, rms, task_id, "test", max_episodes)
    out = {"robot_steps": steps, "metric": task.metric.name, "validation": [(s[0], s[1]) for s in scores],
           "test": test}  # fmt: skip
    if "generalisation" in task.splits:
        out["generalisation"] = _evaluate_model(run_dir, model, rms, task_id, "generalisation", max_episodes)
    if make_task(task_id).spec.procedural:  # the generalisation gap: the same model on the formations it trained on
        out["train_formations"] = _evaluate_model(run_dir, model, rms, task_id, "train_formations", max_episodes)
    return out


def trial_configs(cell: Cell, out_dir: Path, base_policy: str) -> list[TrainConfig]:
    """The training configurations of a cell (one per training seed)."""
    learner = LEARNERS[cell.learner]
    tcfg = make_task(cell.task).config
    settings = learner.settings_for(tcfg.action_interface, tcfg.control_dt)
    if settings.get("mode") == "residual":
        settings["base_policy"] = cell.base or base_policy
    every = max(cell.robot_steps // 8, 1)
    return [
        TrainConfig(
            **settings,
            task=cell.task,
            seed=s,
            total_timesteps=cell.robot_steps,
            time_budget_s=cell.time_budget_s,
            out_dir=str(out_dir / "runs"),
            name=cell.trial_name(s, base_policy),
            checkpoint_every=every,
            log_every=max(min(every // 4, 50_000), 1),
            progress=False,
        )  # fmt: skip
        for s in cell.seeds
    ]


# --- the runner -----------------------------------------------------------------------------------
def run_leaderboard(
    cells: Sequence[Cell],
    out: str | Path,
    *,
    num_cpus: int | None = None,
    address: str | None = None,
    max_episodes: int | None = None,
    resume: bool = True,
    variants: Sequence[str] | None = None,
) -> list[dict[str, Any]]:
    """Run a grid (module docstring) and write its outputs; returns the leaderboard rows.

    :param variants: the law variants that may be a task's best beside the shown laws (``None``: every named
        one; :func:`analytic_candidates`) — fewer for a quick run, never for reported numbers.
    """
    from .tune_runner import Trial, run_trials

    out = Path(out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    refs_file = out / "analytic_references.json"
    refs: dict[str, Any] = json.loads(refs_file.read_text()) if resume and refs_file.is_file() else {}
    for tid in dict.fromkeys(c.task for c in cells):
        # references made with another list of laws (a law or gain preset added since) are made again
        if tid not in refs or refs[tid].get("candidates") != analytic_candidates(tid, variants):
            t0 = time.time()
            refs[tid] = analytic_references(tid, max_episodes, variants)
            print(f"{tid}: best analytic law {refs[tid]['best']} (validation), {time.time() - t0:.0f} s")
            refs_file.write_text(json.dumps(refs))
    trials, owner = [], {}
    for c in cells:
        for cfg in trial_configs(c, out, refs[c.task]["best_torque"]):
            trials.append(Trial(cfg))
            owner[cfg.name] = c
    # one Tune experiment per set of trials: the same grid resumes through Tune's restore; a grown grid is a
    # new experiment whose already trained runs return at once (train() skips a finished run)
    digest = hashlib.sha256("".join(t.to_json() for t in trials).encode()).hexdigest()[:10]
    run_trials(trials, name=f"leaderboard_{digest}", storage_path=str(out / "tune"), num_cpus=num_cpus,
               address=address, resume=resume)  # fmt: skip
    learned: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for tr in trials:
        cfg, c = tr.config, owner[tr.config.name]
        cache = cfg.run_dir / "leaderboard_eval.json"
        if resume and cache.is_file():
            res = json.loads(cache.read_text())
        else:
            res = select_and_test(cfg.run_dir, c.task, max_episodes)
            summary = json.loads((cfg.run_dir / "summary.json").read_text())
            res.update(wall_s=summary["wall_s"], train_robot_steps=summary["timesteps"], seed=cfg.seed, base_policy=cfg.base_policy
                       if cfg.mode == "residual" else None)  # fmt: skip
            cache.write_text(json.dumps(res))
        res["learner"], res["run_dir"] = c.learner, str(cfg.run_dir)  # where the run is now (a folder may move)
        learned.setdefault((c.task, c.label), []).append(res)
    # the tables hold this grid's tasks only (the references file of a shared folder may hold more)
    return write_outputs(out, {tid: refs[tid] for tid in dict.fromkeys(c.task for c in cells)}, learned)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(
        prog="python -m training.leaderboard",
        description="Train the reference learners on a grid of tasks and rank them against the analytic laws.",
        formatter_class=DefaultsHelpFormatter,
    )
    p.add_argument("--grid", choices=sorted(GRIDS), default="smoke", help="which grid to run")
    p.add_argument("--out", default="runs/leaderboard", help="output folder (runs, Tune state, tables)")
    p.add_argument("--num-cpus", type=int, default=None, help="CPUs of the local Ray instance (default: all)")
    p.add_argument("--address", default=None, help="join this Ray cluster instead of starting a local one")
    p.add_argument("--max-episodes", type=int, default=None, help="evaluate on the first K episodes only (smoke)")
    p.add_argument("--no-resume", action="store_true", help="start over instead of resuming")
    p.add_argument(
        "--variants",
        nargs="+",
        default=None,
        help="only these law variants may be a task's best beside the shown laws (quick runs; default: all)",
    )
    args = p.parse_args(argv)
    if args.max_episodes is not None and args.max_episodes < 1:
        p.error(f"--max-episodes must be >= 1, got {args.max_episodes}")
    cells = GRIDS[args.grid]()
    try:  # an unknown variant is a usage error, found before any work
        for tid in dict.fromkeys(c.task for c in cells):
            analytic_candidates(tid, args.variants)
    except ValueError as exc:
        p.error(str(exc))
    require_extra("ray", ("ray", "torch", "stable_baselines3"), "python -m training.leaderboard")  # before any work
    rows = run_leaderboard(cells, args.out, num_cpus=args.num_cpus, address=args.address,
                           max_episodes=args.max_episodes, resume=not args.no_resume,
                           variants=args.variants)  # fmt: skip
    print(markdown_table(rows))


if __name__ == "__main__":
    main()
