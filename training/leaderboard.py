"""The leaderboard: reference learners against the best analytic law of every task.

    python -m training.leaderboard --grid smoke --out runs/leaderboard_smoke      # a minute: CI
    python -m training.leaderboard --grid measured --out runs/leaderboard        # takes hours

Protocol, for every cell (task × learner) of a grid:

1. **Analytic references.** Every analytic law that fits the task (``zero``, ``synchronous``,
   ``uncoupled`` on the task's 5 ms torque reference; ``velocity_tracking`` on velocity tasks at the
   task's own rate) is evaluated on the task's validation episodes; the one with the lowest RMS position
   error (``zero`` excluded) is the task's **best analytic law**. Every law is then evaluated on the test
   episodes for the table.
2. **Training.** Each (learner, training seed) is one trial of :func:`training.tune_runner.run_trials`
   (Ray Tune; one CPU each). Residual learners sit on the task's best *torque* law.
3. **Selection.** The final model and every checkpoint of a run are evaluated on the validation
   episodes; the one with the lowest RMS position error is kept (its robot-steps are reported).
4. **Test.** The kept policy is evaluated once, deterministically, on the task's 32 test episodes.
5. **Aggregation.** A learned row is the mean over training seeds of each seed's test mean, with a 95 %
   Student-t interval over seeds; an analytic row (one deterministic law) has its interval over episodes.

Outputs in ``--out``: ``leaderboard.json`` (a list of rows: ``task``, ``policy``, ``learner``,
``interface``, ``control_dt``, ``robot_steps``, ``wall_s``, ``n_seeds``, each metric with ``<metric>_ci95``,
``best_analytic``, ``ratio_to_best_analytic``), ``leaderboard.md`` (the table), ``marl_eval.json``
(the marl-eval raw-data schema, analytic laws as algorithms), ``learning_curves.png`` (over robot-steps and
wall-clock), and the runs under ``runs/``. Nothing here reads a test episode before every choice is made.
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
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from baselines import POLICY_NAMES, VELOCITY_POLICY_NAMES
from evaluation.metrics import t_half_width
from evaluation.task_eval import evaluate_on_task
from sync_formation_env._cli import DefaultsHelpFormatter
from sync_formation_env.tasks import make_task, task_ids

from .config import TrainConfig

__all__ = [
    "LEARNERS", "GRIDS", "Learner", "Cell", "ROW_METRICS", "analytic_candidates", "analytic_references", "select_and_test",
    "aggregate", "write_outputs", "run_leaderboard", "main",
]  # fmt: skip

#: metrics of a leaderboard row (means over the test episodes, then over training seeds)
ROW_METRICS = ("rms_position_error", "rms_sync_error", "final_position_error", "peak_sync_error", "terminated")
TORQUE_LAWS = ("zero", "synchronous", "uncoupled")


@dataclass(frozen=True)
class Learner:
    """A reference learner: its training settings (the same on every task unless the task forbids them).

    :param name: row name in the leaderboard.
    :param description: one line for the docs.
    :param settings: :class:`~training.config.TrainConfig` fields.
    :param interfaces: the action interfaces it can train on.
    :param per_interface: settings that differ by action interface (``{"velocity": {...}}``).
    :param discount_horizon_s: look-ahead of the discount [s] (``None``: ``gamma`` as in ``settings``).
    :param gae_horizon_s: look-ahead of GAE's ``λ`` [s] (``None``: ``gae_lambda`` as in ``settings``).
    :param exploration_hold_s: per action interface, how long the exploration noise is held [s]: gSDE with
        its noise redrawn every ``round(hold / control_dt)`` control steps where that is more than one.
    """

    name: str
    description: str
    settings: dict[str, Any] = field(default_factory=dict)
    interfaces: tuple[str, ...] = ("torque", "velocity")
    per_interface: dict[str, dict[str, Any]] = field(default_factory=dict)
    discount_horizon_s: float | None = 5.0
    gae_horizon_s: float | None = 1.0
    exploration_hold_s: dict[str, float] = field(default_factory=dict)

    def settings_for(self, interface: str, control_dt: float) -> dict[str, Any]:
        """The training settings on a task with action interface ``interface`` and policy step ``control_dt``.

        With ``discount_horizon_s`` (``gae_horizon_s``) set, ``γ = 1 − control_dt / horizon`` (and GAE's
        ``λ`` likewise): the same look-ahead in seconds at every control rate (5 s: γ = 0.99 at 50 ms,
        0.999 at 5 ms — a fixed γ = 0.99 at 5 ms would see 0.5 s ahead). A residual held ``k`` control
        steps makes one learner step ``k·control_dt`` long.
        """
        out = {**self.settings, **self.per_interface.get(interface, {})}
        if out.get("mode") == "residual":  # a learner step spans the residual hold
            control_dt = control_dt * int(out.get("residual_hold", 1))
        if self.discount_horizon_s is not None:
            out["gamma"] = 1.0 - control_dt / self.discount_horizon_s
        if self.gae_horizon_s is not None:
            out["gae_lambda"] = 1.0 - control_dt / self.gae_horizon_s
        hold = self.exploration_hold_s.get(interface)
        if hold is not None and round(hold / control_dt) > 1:
            out["sde_sample_freq"] = round(hold / control_dt)
        return out


#: the learners; hyper-parameters documented in docs/leaderboard.md
LEARNERS: dict[str, Learner] = {
    "ippo": Learner(
        "ippo",
        "PPO from scratch, one policy shared by every robot (independent learners, parameter sharing; SB3)",
        {
            "algo": "ppo",
            "mode": "scratch",
            "num_envs": 32,
            "batch_size": 4096,
            "n_steps": 128,
            "n_epochs": 5,
            "learning_rate": 3e-4,
            "net_arch": [64, 64],
        },
        # exploration scaled to the plant: σ = 0.37 of the limits on both interfaces; on torques the noise is
        # held 50 ms (gSDE), since the plant integrates a torque twice and averages i.i.d. 5 ms draws away
        # (docs/tasks.md, the probes)
        per_interface={"velocity": {"log_std_init": -1.0}, "torque": {"log_std_init": -1.0, "n_steps": 256}},
        exploration_hold_s={"torque": 0.05},
    ),
    "residual": Learner(
        "residual",
        "PPO residual over the task's best torque law (zero-initialised, held 10 control steps; SB3)",
        # a learner step spans 10 robot-steps, so rollouts are short (32 learner steps of 64 slots per update,
        # 10 epochs) to update as often per robot-step as IPPO; alpha = 0.5: the residual may move each wheel
        # torque by up to half the limit (the best law leaves the torque unsaturated while its error peaks)
        {
            "algo": "ppo",
            "mode": "residual",
            "num_envs": 16,
            "batch_size": 2048,
            "n_steps": 32,
            "n_epochs": 10,
            "learning_rate": 3e-4,
            "net_arch": [64, 64],
            "log_std_init": -1.0,
            "residual_hold": 10,
            "alpha": 0.5,
        },
        interfaces=("torque",),
    ),
}


@dataclass(frozen=True)
class Cell:
    """One cell of a grid: a learner on a task, with its training seeds and budget.

    :param task: task id.
    :param learner: a :data:`LEARNERS` name.
    :param seeds: training seeds.
    :param robot_steps: training budget per seed [robot-steps].
    :param time_budget_s: wall-clock cap per seed [s] (``inf``: none).
    """

    task: str
    learner: str
    seeds: tuple[int, ...]
    robot_steps: int
    time_budget_s: float = math.inf

    def __post_init__(self) -> None:
        make_task(self.task)  # raises for an unknown id
        if self.learner not in LEARNERS:
            raise ValueError(f"unknown learner {self.learner!r}; learners: {', '.join(LEARNERS)}")
        iface = make_task(self.task).config.action_interface
        if iface not in LEARNERS[self.learner].interfaces:
            raise ValueError(f"learner {self.learner!r} cannot train on {self.task!r} ({iface} actions)")
        if not self.seeds or self.robot_steps < 1:
            raise ValueError(f"a cell needs training seeds and a budget >= 1, got {self.seeds!r}, {self.robot_steps}")


def _grid_acceptance() -> list[Cell]:
    m20 = 20_000_000
    cells = [
        Cell("paper-vel-50ms-v0", "ippo", tuple(range(5)), m20, 600.0),
        Cell("paper-torque-5ms-v0", "ippo", tuple(range(5)), m20, 600.0),
    ]
    cells += [
        Cell(f"{s}-torque-5ms-v0", "residual", tuple(range(5)), m20, 600.0) for s in ("mismatch", "noisy", "slippery")
    ]
    return cells


def _grid_full() -> list[Cell]:
    cells = _grid_acceptance()
    done = {(c.task, c.learner) for c in cells}
    for tid in task_ids():
        iface = make_task(tid).config.action_interface
        for name, learner in LEARNERS.items():
            if iface in learner.interfaces and (tid, name) not in done:
                cells.append(Cell(tid, name, (0, 1, 2), 20_000_000, 600.0))
    return cells


def _grid_measured() -> list[Cell]:
    """The grid whose numbers docs/leaderboard.md reports — what two shared cores allowed in one sitting:
    IPPO on ``paper-vel-50ms`` at 5 seeds × 3 M robot-steps, residual PPO on ``mismatch``, ``noisy`` and
    ``slippery`` at 5 seeds × 10 M, IPPO on the procedural task at 2 seeds × 1.5 M."""
    cells = [Cell("paper-vel-50ms-v0", "ippo", tuple(range(5)), 3_000_000, 900.0)]
    cells += [Cell("noisy-torque-5ms-v0", "residual", tuple(range(5)), 10_000_000, 900.0)]
    # seeds 2-4 of mismatch and slippery were added in a later sitting on a busier machine: their wall-clock
    # cap is a guard against a hung trial (2400 s), not a budget — every run of this grid trains 10 M robot-steps
    for s in ("mismatch", "slippery"):
        cells += [Cell(f"{s}-torque-5ms-v0", "residual", (0, 1), 10_000_000, 900.0)]
        cells += [Cell(f"{s}-torque-5ms-v0", "residual", (2, 3, 4), 10_000_000, 2400.0)]
    cells += [Cell("procedural-vel-50ms-v0", "ippo", (0, 1), 1_500_000, 900.0)]
    return cells


#: named grids: ``smoke`` (CI, a minute), ``measured`` (the numbers of docs/leaderboard.md, about two hours
#: on two cores), ``acceptance`` (the rows the benchmark's goals are judged on: 20 M robot-steps, 5 seeds),
#: ``full`` (every task × every learner that fits it)
GRIDS: dict[str, Any] = {
    "smoke": lambda: [Cell("paper-vel-50ms-v0", "ippo", (0, 1), 4096)],
    "measured": _grid_measured,
    "acceptance": _grid_acceptance,
    "full": _grid_full,
}


# --- analytic references -----------------------------------------------------------------------
def _laws_for(task_id: str) -> list[str]:
    """The laws shown on every task: :data:`TORQUE_LAWS`, plus the velocity laws on a velocity task."""
    laws = list(TORQUE_LAWS)
    if make_task(task_id).config.action_interface == "velocity":
        laws += list(VELOCITY_POLICY_NAMES)
    return laws


def analytic_candidates(task_id: str) -> list[str]:
    """Every named analytic law that may be a task's best: the shown laws and each realisation × gain
    variant of the synchronous and uncoupled laws (``baselines.POLICY_NAMES``, without ``random``)."""
    laws = _laws_for(task_id)
    return laws + [n for n in POLICY_NAMES if n not in laws and n != "random" and n not in VELOCITY_POLICY_NAMES]


def analytic_references(task_id: str, max_episodes: int | None = None) -> dict[str, Any]:
    """The analytic laws of the task on validation and test, and the best law (chosen on validation).

    Every candidate of :func:`analytic_candidates` runs on the validation episodes; the best (lowest
    RMS position error, ``zero`` excluded) and the best torque law are chosen there, and only the shown
    laws and those two run on the test episodes, so the test episodes choose nothing.

    :returns: ``{"best": name, "best_torque": name, "validation": {law: result}, "test": {law: result}}``.
    """
    val = {law: evaluate_on_task(task_id, law, "validation", max_episodes=max_episodes)
           for law in analytic_candidates(task_id)}  # fmt: skip

    def best_of(names: Sequence[str]) -> str:
        cands = [n for n in names if n != "zero"]
        return min(cands, key=lambda n: val[n]["summary"]["rms_position_error"]["mean"])

    best = best_of(list(val))
    best_torque = best_of([n for n in val if n not in VELOCITY_POLICY_NAMES])
    shown = list(dict.fromkeys([*_laws_for(task_id), best_torque, best]))
    test = {law: evaluate_on_task(task_id, law, "test", max_episodes=max_episodes) for law in shown}
    return {"best": best, "best_torque": best_torque, "validation": val, "test": test}


# --- learned runs --------------------------------------------------------------------------------
def _candidates(run_dir: Path) -> list[tuple[int, Path, Path | None]]:
    """``(robot_steps, model, obs_rms)`` of the final model and every checkpoint of a run."""
    summary = json.loads((run_dir / "summary.json").read_text())
    out = [(int(summary["timesteps"]), run_dir / "model.zip", run_dir / "obs_rms.npz")]
    ck = run_dir / "checkpoints"
    if ck.is_dir():
        for m in sorted(ck.glob("model_*.zip")):
            steps = int(m.stem.split("_")[1])
            out.append((steps, m, ck / f"obs_rms_{steps}.npz"))
    return sorted(out, key=lambda c: c[0])


def _evaluate_model(run_dir: Path, model: Path, rms: Path | None, task_id: str, split: str, max_episodes: int | None):
    """Evaluate one model file of a run (checkpoints are copied beside the run's config.json)."""
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        shutil.copy(run_dir / "config.json", d / "config.json")
        shutil.copy(model, d / "model.zip")
        if rms is not None and rms.is_file():
            shutil.copy(rms, d / "obs_rms.npz")
        return evaluate_on_task(task_id, str(d / "model.zip"), split, max_episodes=max_episodes)


def select_and_test(run_dir: str | Path, task_id: str, max_episodes: int | None = None) -> dict[str, Any]:
    """Pick the run's best model on validation (final model or a checkpoint), then evaluate it on test.

    :returns: ``{"robot_steps", "validation": [(steps, rms e)], "test": result}`` for the kept model.
    """
    run_dir = Path(run_dir)
    scores = []
    for steps, model, rms in _candidates(run_dir):
        r = _evaluate_model(run_dir, model, rms, task_id, "validation", max_episodes)
        scores.append((steps, r["summary"]["rms_position_error"]["mean"], model, rms))
    steps, _, model, rms = min(scores, key=lambda s: (s[1], -s[0]))
    test = _evaluate_model(run_dir, model, rms, task_id, "test", max_episodes)
    out = {"robot_steps": steps, "validation": [(s[0], s[1]) for s in scores], "test": test}
    if make_task(task_id).spec.procedural:  # the generalisation gap: the same model on the formations it trained on
        out["train_formations"] = _evaluate_model(run_dir, model, rms, task_id, "train_formations", max_episodes)
    return out


def trial_configs(cell: Cell, out_dir: Path, base_policy: str) -> list[TrainConfig]:
    """The training configurations of a cell (one per training seed)."""
    learner = LEARNERS[cell.learner]
    tcfg = make_task(cell.task).config
    settings = learner.settings_for(tcfg.action_interface, tcfg.control_dt)
    if settings.get("mode") == "residual":
        settings["base_policy"] = base_policy
    every = max(cell.robot_steps // 8, 1)
    return [
        TrainConfig(
            **settings,
            task=cell.task,
            seed=s,
            total_timesteps=cell.robot_steps,
            time_budget_s=cell.time_budget_s,
            out_dir=str(out_dir / "runs"),
            name=f"{cell.learner}_{cell.task}_s{s}",
            checkpoint_every=every,
            log_every=max(min(every // 4, 50_000), 1),
            progress=False,
        )  # fmt: skip
        for s in cell.seeds
    ]


# --- aggregation and outputs --------------------------------------------------------------------
def _row(task_id: str, policy: str, learner: str, per_seed: list[dict[str, Any]], **extra: Any) -> dict[str, Any]:
    t = make_task(task_id)
    row: dict[str, Any] = {"task": task_id, "policy": policy, "learner": learner, **extra}
    for m in ROW_METRICS:
        if len(per_seed) == 1:  # one law or one seed: the interval is over episodes
            row[m] = per_seed[0]["summary"][m]["mean"]
            row[f"{m}_ci95"] = per_seed[0]["summary"][m]["ci95"]
        else:
            x = np.array([r["summary"][m]["mean"] for r in per_seed])
            row[m], row[f"{m}_ci95"] = float(x.mean()), t_half_width(x)
    row.setdefault("interface", per_seed[0]["interface"] if per_seed else t.config.action_interface)
    row.setdefault("control_dt", per_seed[0]["control_dt"] if per_seed else t.config.control_dt)
    row["n_seeds"] = len(per_seed) if learner != "analytic" else 1
    row["n_episodes"] = len(per_seed[0]["seeds"]) if per_seed else 0
    return row


def aggregate(refs: dict[str, Any], learned: dict[tuple[str, str], list[dict[str, Any]]]) -> list[dict[str, Any]]:
    """Leaderboard rows: analytic laws per task, then learners (means over training seeds)."""
    rows: list[dict[str, Any]] = []
    for task_id, ref in refs.items():
        best = ref["best"]
        best_rms = ref["test"][best]["summary"]["rms_position_error"]["mean"]
        for law, res in ref["test"].items():
            rows.append(_row(task_id, law, "analytic", [res], robot_steps=0, wall_s=0.0, best_analytic=best))
        for (tid, learner), runs in learned.items():
            if tid != task_id:
                continue
            tests = [r["test"] for r in runs]
            row = _row(tid, learner, learner, tests, best_analytic=best,
                       robot_steps=int(np.mean([r["robot_steps"] for r in runs])),
                       wall_s=float(np.mean([r["wall_s"] for r in runs])),
                       train_robot_steps=int(np.mean([r.get("train_robot_steps", r["robot_steps"]) for r in runs])),
                       base_policy=runs[0].get("base_policy"))  # fmt: skip
            if all("train_formations" in r for r in runs):
                x = np.array([r["train_formations"]["summary"]["rms_position_error"]["mean"] for r in runs])
                row["rms_position_error_train_formations"] = float(x.mean())
                row["rms_position_error_train_formations_ci95"] = t_half_width(x)
            rows.append(row)
        for row in rows:
            if row["task"] == task_id:
                row["ratio_to_best_analytic"] = row["rms_position_error"] / best_rms
    return rows


def _rate(r: dict[str, Any]) -> str:
    """Training robot-steps per second of a learned row (one whole training run over its wall-clock)."""
    return f"{r.get('train_robot_steps', r['robot_steps']) / r['wall_s']:,.0f}" if r.get("wall_s") else "–"


def _fmt(x: float, ci: float) -> str:
    return f"{x:.4g} ± {ci:.2g}"


def markdown_table(rows: list[dict[str, Any]]) -> str:
    head = ("| task | policy | interface, step | robot-steps | wall [s] | robot-steps/s | seeds | RMS e [m] | × best | "
            "RMS ε [m] | final e [m] | early end |")  # fmt: skip
    lines = [head, "|" + "---|" * 12]
    for r in rows:
        mark = " (best analytic)" if r["policy"] == r.get("best_analytic") else ""
        lines.append(
            f"| `{r['task']}` | {r['policy']}{mark} | {r['interface']}, {r['control_dt'] * 1000:g} ms | "
            f"{r['robot_steps']:,} | {r['wall_s']:.0f} | {_rate(r)} | {r['n_seeds']} | "
            f"{_fmt(r['rms_position_error'], r['rms_position_error_ci95'])} | {r['ratio_to_best_analytic']:.2f} | "
            f"{_fmt(r['rms_sync_error'], r['rms_sync_error_ci95'])} | "
            f"{_fmt(r['final_position_error'], r['final_position_error_ci95'])} | {r['terminated']:.2f} |"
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

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for (tid, learner), runs in learned.items():
        for k, r in enumerate(runs):
            with open(Path(r["run_dir"]) / "progress.csv") as f:
                data = list(csv.DictReader(f))
            if not data:
                continue
            x = [float(d["timesteps"]) for d in data]
            w = [float(d["wall_s"]) for d in data]
            y = [float(d["team_mean_position_error"]) for d in data]
            label = f"{learner} · {tid}" if k == 0 else None
            axes[0].plot(x, y, lw=1, alpha=0.8, label=label, color=f"C{list(learned).index((tid, learner)) % 10}")
            axes[1].plot(w, y, lw=1, alpha=0.8, color=f"C{list(learned).index((tid, learner)) % 10}")
    for ax, xl in zip(axes, ("robot-steps", "wall-clock [s]"), strict=True):
        ax.set_xlabel(xl)
        ax.set_ylabel("training episodes' mean ‖e‖ [m]")
        ax.set_yscale("log")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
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
    plot_curves(learned, out / "learning_curves.png")
    return rows


# --- the runner -----------------------------------------------------------------------------------
def run_leaderboard(
    cells: Sequence[Cell],
    out: str | Path,
    *,
    num_cpus: int | None = None,
    address: str | None = None,
    max_episodes: int | None = None,
    resume: bool = True,
) -> list[dict[str, Any]]:
    """Run a grid (module docstring) and write its outputs; returns the leaderboard rows."""
    from .tune_runner import Trial, run_trials

    out = Path(out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    refs_file = out / "analytic_references.json"
    refs: dict[str, Any] = json.loads(refs_file.read_text()) if resume and refs_file.is_file() else {}
    for tid in dict.fromkeys(c.task for c in cells):
        if tid not in refs:
            t0 = time.time()
            refs[tid] = analytic_references(tid, max_episodes)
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
            res.update(wall_s=summary["wall_s"], train_robot_steps=summary["timesteps"], run_dir=str(cfg.run_dir), seed=cfg.seed, base_policy=cfg.base_policy
                       if cfg.mode == "residual" else None)  # fmt: skip
            cache.write_text(json.dumps(res))
        learned.setdefault((c.task, c.learner), []).append(res)
    return write_outputs(out, refs, learned)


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
    args = p.parse_args(argv)
    if args.max_episodes is not None and args.max_episodes < 1:
        p.error(f"--max-episodes must be >= 1, got {args.max_episodes}")
    rows = run_leaderboard(GRIDS[args.grid](), args.out, num_cpus=args.num_cpus, address=args.address,
                           max_episodes=args.max_episodes, resume=not args.no_resume)  # fmt: skip
    print(markdown_table(rows))


if __name__ == "__main__":
    main()
