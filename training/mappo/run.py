"""MAPPO as a run of :func:`training.train.train`: a :class:`~training.config.TrainConfig` with ``algo="mappo"``
trains through :mod:`training.mappo.train` (TorchRL; the ``marl`` extra), so the leaderboard and the Ray Tune runner
treat MAPPO like the stable-baselines3 learners.

The run folder holds what :func:`training.mappo.train.train` writes (``policy.mappo``, ``progress.csv``,
``summary.json``), with ``config.json`` the :class:`TrainConfig` (what a resumed grid compares) and
``mappo_config.json`` the :class:`~training.mappo.train.MappoConfig` it became. ``summary.json`` also carries
``timesteps`` (the robot-steps, as a stable-baselines3 run's summary names them).

Field mapping: ``num_envs`` → ``num_envs``, ``n_steps`` → ``rollout_steps`` (control steps per environment per
update), ``n_epochs`` → ``epochs``, ``batch_size`` → ``minibatch_size`` (environment-steps, each with every
robot), ``net_arch`` → ``hidden`` × ``depth`` (equal widths only), ``clip_range`` → ``clip_epsilon``,
``ent_coef`` → ``entropy_coef``; ``learning_rate``, ``learning_rate_schedule``, ``gamma``, ``gae_lambda``, ``seed``, ``total_timesteps``,
``time_budget_s``, ``torch_threads``, ``progress``, ``checkpoint_every``, ``mirror_symmetry``, ``potential_shaping`` as they are (checkpoints are
``checkpoints/policy_<robot-steps>.mappo``). The options of the stable-baselines3 learners only (residual
mode, gSDE, VecNormalize's, SAC's) are refused by :class:`TrainConfig`.
"""

from __future__ import annotations

import json
from pathlib import Path

from ..config import TrainConfig
from .policy import POLICY_SUFFIX

__all__ = ["mappo_config", "train_mappo_run", "MAPPO_MODEL"]

MAPPO_MODEL = f"policy{POLICY_SUFFIX}"  #: the trained actor in a MAPPO run folder (what training.mappo writes)


def mappo_config(cfg: TrainConfig):  # noqa: ANN201 — MappoConfig (torchrl is optional; imported lazily)
    """The :class:`~training.mappo.train.MappoConfig` of a ``algo="mappo"`` training configuration."""
    from .train import MappoConfig

    if cfg.algo != "mappo":
        raise ValueError(f"not a MAPPO configuration (algo {cfg.algo!r})")
    return MappoConfig(
        task=cfg.task, seed=cfg.seed, total_timesteps=cfg.total_timesteps, time_budget_s=cfg.time_budget_s,
        out=cfg.out_dir, name=cfg.name, num_envs=cfg.num_envs, rollout_steps=cfg.n_steps, epochs=cfg.n_epochs,
        minibatch_size=cfg.batch_size, learning_rate=cfg.learning_rate,
        learning_rate_schedule=cfg.learning_rate_schedule, gamma=cfg.gamma, gae_lambda=cfg.gae_lambda,
        clip_epsilon=cfg.clip_range, entropy_coef=cfg.ent_coef, hidden=cfg.net_arch[0], depth=len(cfg.net_arch),
        torch_threads=cfg.torch_threads, progress=cfg.progress, checkpoint_every=cfg.checkpoint_every,
        mirror_symmetry=cfg.mirror_symmetry, potential_shaping=cfg.potential_shaping,
    )  # fmt: skip


def train_mappo_run(cfg: TrainConfig) -> Path:
    """Train (or, when the folder already holds this configuration's policy, skip) one MAPPO run."""
    run = cfg.run_dir
    if cfg.finished(MAPPO_MODEL):
        return run
    mcfg = mappo_config(cfg)  # validated before any folder is made
    if run.is_dir():  # an interrupted run: start it again (its checkpoints are actors only, no state to resume)
        for f in ("progress.csv", "summary.json", MAPPO_MODEL):
            (run / f).unlink(missing_ok=True)
        for f in (run / "checkpoints").glob(f"policy_*{POLICY_SUFFIX}"):
            f.unlink()
    from .train import train as train_mappo

    train_mappo(mcfg)
    (run / "mappo_config.json").write_text(mcfg.to_json())
    (run / "config.json").write_text(cfg.to_json())
    summary = json.loads((run / "summary.json").read_text())
    summary["timesteps"] = summary["robot_steps"]
    (run / "summary.json").write_text(json.dumps(summary, indent=2))
    return run
