"""One trial of an experiment on Ray Tune, as it runs in a Tune worker: train one configuration, then evaluate it.

:class:`Trial` and :class:`EvalSpec` describe a trial; :func:`_trial_fn` is the Tune trainable that runs one
(:mod:`training.tune_runner` builds the trials and drives Tune; its module docstring describes the outputs,
resume and sweeps). Ray is imported only inside the functions that need it (:func:`require_ray`).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .config import TrainConfig

__all__ = [
    "EvalSpec", "Trial", "require_ray", "evaluate_run", "RESULT_METRICS", "RAY_EXTRA", "RESULT_FILE", "ATTEMPTS_FILE",
]  # fmt: skip

RAY_EXTRA = "pip install 'sync-formation-env[ray]'"
#: evaluation metrics of a trial (means over the evaluation episodes), as in ``training.experiment``
RESULT_METRICS = ("rms_position_error", "rms_sync_error", "peak_sync_error", "final_position_error", "final_sync_error")
RESULT_FILE = "trial_result.json"
ATTEMPTS_FILE = "trial_attempts.jsonl"


def require_ray() -> Any:
    """Import Ray Tune or fail with a message that names the extra to install.

    :returns: the ``ray.tune`` module.
    :raises ImportError: Ray (with Tune) is not installed.
    """
    try:
        import ray  # noqa: F401
        from ray import tune
    except ImportError as exc:
        raise ImportError(f"running experiments on Ray Tune needs the 'ray' extra: {RAY_EXTRA}") from exc
    return tune


@dataclass(frozen=True)
class EvalSpec:
    """How a trial's model is evaluated after (and, in sweeps, during) training.

    :param seeds: episode seeds, one episode each (use validation seeds for any selection).
    :param scenario: scenario to evaluate on (default: the trial's training scenario).
    :param horizon: episode length [s] (default: the scenario's); short horizons are for smoke runs.
    :param every: report an intermediate evaluation every this many robot-steps from the training
        callback (0: only at the end); sweeps with an early-stopping scheduler need it > 0.
    """

    seeds: tuple[int, ...]
    scenario: str | None = None
    horizon: float | None = None
    every: int = 0

    def __post_init__(self) -> None:
        seeds = tuple(self.seeds)
        if not seeds or any(isinstance(s, bool) or not isinstance(s, int) or s < 0 for s in seeds):
            raise ValueError(f"EvalSpec.seeds must be a non-empty list of integers >= 0, got {self.seeds!r}")
        object.__setattr__(self, "seeds", seeds)
        if self.horizon is not None and not (math.isfinite(self.horizon) and self.horizon > 0):
            raise ValueError(f"EvalSpec.horizon must be finite and > 0 (or None), got {self.horizon!r}")
        if isinstance(self.every, bool) or not isinstance(self.every, int) or self.every < 0:
            raise ValueError(f"EvalSpec.every must be an integer >= 0, got {self.every!r}")


@dataclass(frozen=True)
class Trial:
    """One trial: train ``config`` with :func:`training.train.train`, then evaluate it with ``evaluation``.

    :param config: the training configuration (its ``out_dir``/``name`` give the run folder).
    :param evaluation: the evaluation (``None``: train only; the result row then has no metrics).
    :param tags: labels copied into the result row (e.g. ``{"task": "mismatch", "learner": "ppo"}``).
    """

    config: TrainConfig
    evaluation: EvalSpec | None = None
    tags: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> str:
        """The trial as JSON (what travels to the Tune worker and is compared on resume)."""
        ev = None if self.evaluation is None else dataclasses.asdict(self.evaluation)
        return json.dumps({"config": json.loads(self.config.to_json()), "evaluation": ev, "tags": self.tags},
                          sort_keys=True)  # fmt: skip

    @classmethod
    def from_json(cls, text: str) -> Trial:
        d = json.loads(text)
        ev = d.get("evaluation")
        if ev is not None:
            ev = EvalSpec(**{**ev, "seeds": tuple(ev["seeds"])})
        return cls(TrainConfig.from_json(json.dumps(d["config"])), ev, d.get("tags", {}))


def evaluate_run(run_dir: Path, cfg: TrainConfig, spec: EvalSpec) -> dict[str, float]:
    """Evaluate the model in ``run_dir`` on ``spec``'s seeds: the mean of each of :data:`RESULT_METRICS`.

    :param run_dir: a run folder written by :func:`training.train.train` (``model.zip`` and ``config.json``).
    :param cfg: the run's training configuration (its scenario is the default evaluation scenario).
    :param spec: seeds, scenario and horizon of the evaluation.
    """
    import numpy as np

    from evaluation import load_policy
    from evaluation.metrics import episode_metrics
    from evaluation.rollout import run_episodes
    from sync_formation_env.scenarios import make_config

    settings = {} if spec.horizon is None else {"horizon": spec.horizon}
    env_cfg = make_config(spec.scenario or cfg.scenario, **settings)
    eps = episode_metrics(run_episodes(env_cfg, load_policy(str(run_dir / "model.zip"), env_cfg), spec.seeds))
    return {m: float(np.mean([e[m] for e in eps])) for m in RESULT_METRICS}


def _result_row(trial: Trial, run: Path, metrics: dict[str, float], robot_steps: int | None = None) -> dict[str, Any]:
    """A trial's result row; ``robot_steps`` given: an intermediate report (training not finished).

    ``node_id`` is the Ray node that ran the trial (on a cluster: which machine trained it).
    """
    import ray

    cfg = trial.config
    summary = json.loads((run / "summary.json").read_text()) if robot_steps is None else {}
    steps = summary.get("timesteps", 0) if robot_steps is None else robot_steps
    return {"name": cfg.name, "run_dir": str(run.resolve()), **trial.tags, "scenario": cfg.scenario, "algo": cfg.algo,
            "mode": cfg.mode, "seed": cfg.seed, "robot_steps": int(steps), "train_wall_s": summary.get("wall_s"),
            "finished": robot_steps is None, "node_id": ray.get_runtime_context().get_node_id(),
            **metrics}  # fmt: skip


def _make_report_callback(trial: Trial, tune: Any) -> Any:
    """An SB3 callback that evaluates the current model every ``trial.evaluation.every`` robot-steps and
    reports it to Tune (the metric an early-stopping scheduler reads)."""
    from stable_baselines3.common.callbacks import BaseCallback

    from .sb3.train import _hold, save_obs_rms

    cfg, spec = trial.config, trial.evaluation
    assert spec is not None and spec.every > 0

    class _Report(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.next = spec.every
            self.folder = cfg.run_dir / "sweep_eval"

        def _on_step(self) -> bool:
            steps = self.num_timesteps * _hold(cfg)
            # the report at the full budget is the final one (after the model is saved): a scheduler that
            # stops a trial on reaching max_t must not stop it before that
            if self.next <= steps < cfg.total_timesteps:
                self.next += spec.every
                self.folder.mkdir(exist_ok=True)
                self.model.save(self.folder / "model.zip")
                save_obs_rms(self.training_env, self.folder / "obs_rms.npz")
                (self.folder / "config.json").write_text(cfg.to_json())
                metrics = evaluate_run(self.folder, cfg, spec)
                tune.report(_result_row(trial, cfg.run_dir, metrics, robot_steps=steps))
            return True

    return _Report()


def _trial_fn(config: dict[str, Any], trials: dict[str, str], cwd: str) -> None:
    """The Tune trainable: one trial in a Tune worker (runs in the driver's working directory).

    :param config: Tune's sample: ``run`` (the run name, a key of ``trials``) and, in sweeps, ``hparams``.
    :param trials: run name -> :meth:`Trial.to_json` (passed through the object store, not the config,
        so that Tune's tables show run names).
    :param cwd: the driver's working directory (relative run folders are relative to it).
    """
    tune = require_ray()
    from .train import train

    if not os.path.isdir(cwd):
        raise RuntimeError(f"the experiment's working directory {cwd} does not exist on this node; on a cluster "
                           "run from a folder that every node sees at the same path")  # fmt: skip
    os.chdir(cwd)
    trial = Trial.from_json(trials[config["run"]])
    if config.get("hparams"):
        hparams = {k: v.item() if hasattr(v, "item") else v for k, v in config["hparams"].items()}  # numpy -> python
        name = f"{trial.config.name}_{tune.get_context().get_trial_id()}"
        cfg = dataclasses.replace(trial.config, name=name, **hparams)
        trial = Trial(cfg, trial.evaluation, {**trial.tags, **hparams})
    run = trial.config.run_dir
    run.mkdir(parents=True, exist_ok=True)
    done = run / RESULT_FILE
    if done.is_file():
        saved = json.loads(done.read_text())
        if saved.get("trial") == json.loads(trial.to_json()):
            tune.report(saved["result"])
            return
    with (run / ATTEMPTS_FILE).open("a") as f:
        f.write(json.dumps({"started": time.strftime("%Y-%m-%dT%H:%M:%S"), "pid": os.getpid()}) + "\n")
    spec = trial.evaluation
    callback = _make_report_callback(trial, tune) if spec is not None and spec.every > 0 else None
    train(trial.config, callback=callback)
    metrics = evaluate_run(run, trial.config, spec) if spec is not None else {}
    row = _result_row(trial, run, metrics)
    done.write_text(json.dumps({"trial": json.loads(trial.to_json()), "result": row}, indent=2))
    tune.report(row)
