"""Train PPO or SAC (stable-baselines3) on sync_formation_env with parameter sharing — residual or from scratch.

:func:`training.train.train` runs this for ``algo`` ``ppo`` and ``sac`` (and is the command line)::

    python -m training.train --scenario mismatch --mode residual --seed 0 --time-budget-s 900

Every robot of every environment is one slot of the VecEnv (one policy shared by all robots). In
``residual`` mode the policy outputs a correction ``a_res`` on top of the synchronous controller,
``a = clip(a_base + alpha · a_res)``, and its last layer starts at zero, so training starts from the
baseline. Outputs under ``<out_dir>/<name>/``: ``config.json`` (the exact configuration),
``model.zip`` (final model), ``obs_rms.npz`` (observation normalisation), ``progress.csv``
(learning curve), ``tb/`` (TensorBoard), ``checkpoints/``, ``summary.json``.

Training environment ``j`` of run ``seed`` is seeded with ``1_000_000 + 1000·seed + j``
(:func:`sync_formation_env.seeds.training_stream_seeds`), after SB3 has built the model (its
``set_random_seed`` would otherwise reseed the environments with ``seed + j``). Those streams lie in
``[1 000 000, 2 000 000)``, disjoint from every evaluation seed set (:mod:`sync_formation_env.seeds`).
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.utils import LinearSchedule
from stable_baselines3.common.vec_env import VecNormalize
from tqdm.auto import tqdm

from baselines import make_policy
from sync_formation_env.seeds import TRAIN_SEED_OFFSET, training_stream_seeds
from sync_formation_env.vector import BatchedEnv

from ..config import TrainConfig
from .residual import OBS_RMS_FILE
from .residual_env import ResidualBatchedEnv
from .vec_env import PotentialShaping, SyncFormationVecEnv, YawRatePenalty

__all__ = [
    "train",
    "make_training_env",
    "TrainingMonitor",
    "TRAIN_SEED_OFFSET",
    "CURVE_KEYS",
    "seed_training_env",
    "ActorWarmupSAC",
    "calibrate_gsde_noise",
    "SB3_ALGOS",
]

SB3_ALGOS = ("ppo", "sac")  #: the algorithms of this family (training.config.ALGOS has mappo too)

#: learning-curve columns of progress.csv: means over the team episodes finished since the last row;
#: ``episode_length`` in control steps, ``early_end_rate`` the fraction that terminated before the horizon
#: (an error that falls because episodes got shorter is not learning)
CURVE_KEYS = ("team_return", "team_mean_position_error", "team_mean_sync_error", "team_final_position_error",
              "episode_length", "early_end_rate")  # fmt: skip


def _robot_steps(venv: Any, learner_slot_steps: int) -> int:
    """Robot-steps taken for the transitions so far (``ResidualBatchedEnv.robot_steps`` where there is one)."""
    inner = getattr(getattr(venv, "venv", None), "batched_env", None)
    return int(inner.robot_steps) if isinstance(inner, ResidualBatchedEnv) else int(learner_slot_steps)


def _hold(cfg: TrainConfig) -> int:
    """Environment steps per learner step (the residual hold; 1 from scratch)."""
    return cfg.residual_hold if cfg.mode == "residual" else 1


def make_training_env(cfg: TrainConfig) -> VecNormalize:
    """The (normalised) SB3 VecEnv for ``cfg``: ``num_envs · N`` slots, residual or plain."""
    from sync_formation_env.scenarios import make_config
    from sync_formation_env.tasks import make_task

    task = make_task(cfg.task) if cfg.task else None
    scenario: Any = cfg.scenario
    change: dict[str, Any] = {}  # the learner's own reward settings, through the task's override mechanism
    if cfg.train_sync_weight is not None:
        change["sync"] = float(cfg.train_sync_weight)
    if cfg.train_reward_scale is not None:
        change["position_scale"] = change["sync_scale"] = float(cfg.train_reward_scale)
    if cfg.train_far_field is not None:
        change["far_field"] = float(cfg.train_far_field)
    if change:
        base = task.config if task else make_config(cfg.scenario)  # the bounded kind is checked by TrainConfig
        reward = dataclasses.replace(base.reward, **change)
        task = make_task(cfg.task, reward=reward) if task else None
        scenario = dataclasses.replace(base, reward=reward)
    cut: dict[str, Any] = {}
    if math.isfinite(cfg.train_episode_s):
        control_dt = (task.config if task else make_config(cfg.scenario)).control_dt
        cut = {"episode_steps": max(1, round(cfg.train_episode_s / control_dt))}
    if cfg.stagger_starts:
        cut["stagger_starts"] = True
    batched = task.batched_env(cfg.num_envs, **cut) if task else BatchedEnv(cfg.num_envs, scenario, **cut)
    env: Any = batched
    if cfg.mode == "residual":
        env = ResidualBatchedEnv(
            batched, make_policy(cfg.base_policy, batched.config), cfg.alpha, cfg.observe_base_action, cfg.residual_hold
        )
    venv: Any = SyncFormationVecEnv(env)
    seed_training_env(venv, cfg)
    if cfg.train_yaw_rate_weight is not None:
        venv = YawRatePenalty(
            venv, cfg.train_yaw_rate_weight, batched.config.velocity_loop.limits(batched.config.robot)[1]
        )
    if cfg.potential_shaping:
        venv = PotentialShaping(venv, cfg.potential_shaping, cfg.gamma)
    normalised = VecNormalize(venv, norm_obs=cfg.norm_obs, norm_reward=cfg.norm_reward, gamma=cfg.gamma)
    if cfg.mirror_symmetry and cfg.norm_obs:  # statistics that commute with the mirror map (training.sb3.mirror_policy)
        from sync_formation_env.symmetry import mirror_observation_signs

        from .mirror_policy import MirroredRunningMeanStd

        normalised.obs_rms = MirroredRunningMeanStd(mirror_observation_signs())
    return normalised


def seed_training_env(venv: SyncFormationVecEnv | VecNormalize, cfg: TrainConfig) -> list[int]:
    """Make the next reset seed environment ``j`` with ``training_stream_seeds(cfg.seed, cfg.num_envs)[j]``.

    Call it after the SB3 model is built: the model's ``set_random_seed`` reseeds the environments.

    :param venv: the training VecEnv (or its ``VecNormalize``).
    :param cfg: the training configuration.
    :returns: the per-environment seeds.
    """
    seeds = training_stream_seeds(cfg.seed, cfg.num_envs)
    venv.seed(seeds[0])  # SyncFormationVecEnv.seed(s): environment j gets s + j
    return seeds


class ActorWarmupSAC(SAC):
    """SAC whose warm-up (the first ``learning_starts`` steps, before any gradient step) samples the actor.

    SB3's SAC collects uniform random actions until ``learning_starts``: in residual mode that applies
    ``|a_res| ≈ 0.5`` instead of the zero-initialised actor's 0, and from scratch uniform ``±τ_max``
    torques. Here the warm-up transitions come from the initial stochastic actor (mean 0 in residual
    mode, std ``exp(log_std_init)``), so training starts where the policy starts; learning still waits
    for ``learning_starts`` transitions.
    """

    def _sample_action(
        self, learning_starts: int, action_noise: Any = None, n_envs: int = 1
    ) -> tuple[np.ndarray, np.ndarray]:
        return super()._sample_action(0, action_noise, n_envs)


def _ppo_policy(cfg: TrainConfig, venv: VecNormalize) -> tuple[Any, dict[str, Any]]:
    """SB3's ``MlpPolicy``, or the policy class the options ask for (the bounds loss, the mirror averaging, which
    takes the bounds loss too), with its extra constructor arguments."""
    if cfg.mirror_symmetry:
        from sync_formation_env.symmetry import mirror_action_matrix, mirror_observation_signs

        from .mirror_policy import MirrorSymmetricPolicy

        interface = venv.venv.batched_env.config.action_interface
        return MirrorSymmetricPolicy, {
            "obs_signs": mirror_observation_signs().tolist(),
            "action_matrix": mirror_action_matrix(interface).tolist(),
            "bound_loss_coef": cfg.bound_loss_coef,
        }
    if cfg.bound_loss_coef:
        from .bound_policy import BoundLossPolicy

        return BoundLossPolicy, {"bound_loss_coef": cfg.bound_loss_coef}
    return "MlpPolicy", {}


def _make_model(cfg: TrainConfig, venv: VecNormalize) -> PPO | SAC:
    lr = cfg.learning_rate if cfg.learning_rate_schedule == "constant" else LinearSchedule(cfg.learning_rate, 0.0, 1.0)
    common = dict(learning_rate=lr, gamma=cfg.gamma, seed=cfg.seed, device="cpu", verbose=0,
                  tensorboard_log=str(cfg.run_dir / "tb"))  # fmt: skip
    if cfg.algo == "ppo":
        policy, extra = _ppo_policy(cfg, venv)
        model = PPO(
            policy, venv, n_steps=cfg.n_steps, batch_size=cfg.batch_size, n_epochs=cfg.n_epochs,
            gae_lambda=cfg.gae_lambda, clip_range=cfg.clip_range, ent_coef=cfg.ent_coef,
            target_kl=None if math.isinf(cfg.target_kl) else cfg.target_kl,
            policy_kwargs=dict(net_arch=dict(pi=list(cfg.net_arch), vf=list(cfg.net_arch)), log_std_init=cfg.log_std_init,
                               squash_output=cfg.squash_output, **extra),
            use_sde=cfg.sde_sample_freq > 0, sde_sample_freq=cfg.sde_sample_freq or -1, **common,
        )  # fmt: skip
        last = model.policy.action_net
        if cfg.sde_sample_freq:
            calibrate_gsde_noise(model.policy, cfg.log_std_init)
    else:
        model = ActorWarmupSAC(
            "MlpPolicy", venv, buffer_size=cfg.buffer_size, learning_starts=cfg.learning_starts,
            batch_size=cfg.batch_size, train_freq=1, gradient_steps=cfg.gradient_steps,
            policy_kwargs=dict(net_arch=list(cfg.net_arch)), **common,
        )  # fmt: skip
        last = model.actor.mu
        with torch.no_grad():  # start with a small exploration noise, like PPO's log_std_init
            model.actor.log_std.weight.zero_()
            model.actor.log_std.bias.fill_(cfg.log_std_init)
    with torch.no_grad():  # the mean starts at zero: residual -> the baseline; scratch -> zero torques
        last.weight.zero_()  # (scratch: a non-zero initial mean is a constant torque, which the plant integrates twice)
        last.bias.zero_()
    return model


def calibrate_gsde_noise(policy: Any, log_std_init: float, n_samples: int = 4096) -> None:
    """Scale a gSDE policy's noise so that its initial action noise has std ``exp(log_std_init)``.

    gSDE's noise is ``φ(s)ᵀ W`` with ``W ~ N(0, exp(log_std)²)`` per latent feature, so its size per
    action is ``exp(log_std) · ‖φ(s)‖``, not ``exp(log_std)``. This shifts ``log_std`` by
    ``−log √E‖φ(s)‖²``, the mean taken over standard-normal observations (what VecNormalize feeds the
    policy), so ``--log-std-init`` means the same noise in action units with and without gSDE.
    """
    g = torch.Generator().manual_seed(0)
    obs = torch.randn(n_samples, *policy.observation_space.shape, generator=g)
    with torch.no_grad():
        latent_pi = policy.mlp_extractor.forward_actor(policy.extract_features(obs, policy.pi_features_extractor))
        mean_sq = float(latent_pi.pow(2).sum(dim=1).mean())
        policy.log_std.fill_(log_std_init - 0.5 * math.log(max(mean_sq, 1e-12)))
    policy.reset_noise()  # the exploration matrix drawn at construction used the uncalibrated log_std


class TrainingMonitor(BaseCallback):
    """Progress bar, time budget, CSV/TensorBoard learning curve and checkpoints."""

    def __init__(self, cfg: TrainConfig, venv: VecNormalize, n_robots: int) -> None:
        super().__init__()
        self.cfg, self.venv, self.n_robots = cfg, venv, n_robots
        self.t0 = time.time()
        self.next_log = cfg.log_every
        self.next_ckpt = cfg.checkpoint_every or math.inf
        self.stats: list[dict[str, float]] = []
        self.episodes = 0
        self.pbar: Any = None
        self.csv_file = (cfg.run_dir / "progress.csv").open("w", newline="")
        self.csv = csv.writer(self.csv_file)
        self.csv.writerow(["timesteps", "wall_s", "episodes", *CURVE_KEYS])

    def _on_training_start(self) -> None:
        if self.cfg.progress:
            self.pbar = tqdm(total=self.cfg.total_timesteps, unit="robot-step", desc=self.cfg.name, smoothing=0.05)

    @property
    def robot_steps(self) -> int:
        """Robot-steps so far: counted by the residual wrapper (a transition cut by an episode end spans
        fewer than ``hold`` steps), else one per slot and learner step."""
        return _robot_steps(self.venv, self.num_timesteps)

    def _on_step(self) -> bool:
        for k, info in enumerate(self.locals["infos"]):
            if k % self.n_robots == 0 and "episode_stats" in info:  # one entry per finished team episode
                stats = dict(info["episode_stats"])
                stats["episode_length"] = float(stats["length"])
                stats["early_end_rate"] = float(info["termination_reason"] != "")
                self.stats.append(stats)
                self.episodes += 1
        if self.pbar is not None:
            self.pbar.update(self.robot_steps - self.pbar.n)
        if self.robot_steps >= self.next_log:
            self._log_row()
            self.next_log += self.cfg.log_every
        if self.robot_steps >= self.next_ckpt:
            self._checkpoint()
            self.next_ckpt += self.cfg.checkpoint_every
        return time.time() - self.t0 < self.cfg.time_budget_s

    def _log_row(self) -> None:
        if not self.stats:
            return
        means = {k: float(np.mean([s[k] for s in self.stats])) for k in CURVE_KEYS}
        for k, v in means.items():
            self.logger.record(f"formation/{k}", v)
        self.csv.writerow([self.robot_steps, round(time.time() - self.t0, 2), self.episodes, *means.values()])
        self.csv_file.flush()
        self.stats.clear()

    def _checkpoint(self) -> None:
        d = self.cfg.run_dir / "checkpoints"
        d.mkdir(exist_ok=True)
        self.model.save(d / f"model_{self.robot_steps}.zip")
        save_obs_rms(self.venv, d / f"obs_rms_{self.robot_steps}.npz")

    def _on_training_end(self) -> None:
        self._log_row()
        self.csv_file.close()
        if self.pbar is not None:
            self.pbar.close()


def save_obs_rms(venv: VecNormalize, path: Path) -> None:
    """Write VecNormalize's observation statistics (what evaluation needs to normalise inputs)."""
    if getattr(venv, "norm_obs", False):
        rms = venv.obs_rms
        np.savez(path, mean=rms.mean, var=rms.var, clip_obs=venv.clip_obs, epsilon=venv.epsilon)


def train(cfg: TrainConfig, callback: BaseCallback | None = None) -> Path:
    """Run one training; returns the run folder. Skips the work if ``model.zip`` is already there.

    :param cfg: the training configuration.
    :param callback: an optional extra stable-baselines3 callback, called after the
        :class:`TrainingMonitor` at every step (e.g. to report intermediate evaluations to a
        scheduler); returning ``False`` from it stops the training early, like the time budget.
    """
    if cfg.algo not in SB3_ALGOS:  # MAPPO is the other family's (training.train.train picks the family)
        raise ValueError(f"training.sb3 trains {' and '.join(SB3_ALGOS)}, not {cfg.algo!r} (use training.train.train)")
    run = cfg.run_dir
    if cfg.finished("model.zip"):
        return run
    run.mkdir(parents=True, exist_ok=True)
    (run / "config.json").write_text(cfg.to_json())
    torch.set_num_threads(cfg.torch_threads)
    venv = make_training_env(cfg)
    model = _make_model(cfg, venv)
    seed_training_env(venv, cfg)  # after the model: SB3's set_random_seed has just reseeded the envs with seed + j
    monitor = TrainingMonitor(cfg, venv, venv.venv.n_robots)
    t0 = time.time()
    # the budget in learner steps of up to `hold` robot-steps each; summary.json reports the robot-steps taken
    learner_steps = -(-cfg.total_timesteps // _hold(cfg))
    callbacks = monitor if callback is None else CallbackList([monitor, callback])
    model.learn(total_timesteps=learner_steps, callback=callbacks, tb_log_name="tb", progress_bar=False)
    wall = time.time() - t0
    save_obs_rms(venv, run / OBS_RMS_FILE)
    model.save(run / "model.zip")
    summary = {"timesteps": _robot_steps(venv, int(model.num_timesteps)), "wall_s": round(wall, 1), "episodes": monitor.episodes,
               "stopped_by_time_budget": bool(model.num_timesteps < learner_steps)}  # fmt: skip
    (run / "summary.json").write_text(json.dumps(summary, indent=2))
    venv.close()
    return run
