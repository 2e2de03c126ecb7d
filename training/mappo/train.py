"""MAPPO on a task of the suite through TorchRL: a shared actor on each robot's observation and a centralised
critic on the global state ``env.state()``.

    python -m training.mappo --task paper-vel-50ms-v0 --seed 0 --total-timesteps 3000000 --out runs

The algorithm is TorchRL's: ``Collector`` (rollouts), ``ClipPPOLoss`` (clipped surrogate, value loss,
entropy bonus), ``GAE`` (advantages), ``ReplayBuffer`` with a sampler without replacement (minibatches);
the networks are in :mod:`training.mappo.policy`. The environment side is :class:`TaskTorchRLEnv`, a TorchRL
``EnvBase`` over the task's batched engine (``task.batched_env(B)``: the same physics as ``parallel_env()``,
stepped ``B`` environments at a time) with the key layout of TorchRL's ``PettingZooWrapper`` on the task's
``parallel_env()`` (group ``"robot"``, ``("robot", "observation")``, ``("robot", "action")``,
``("robot", "reward")``, ``"state"``); ``--backend pettingzoo`` trains on ``PettingZooWrapper`` itself (one
environment, two orders of magnitude slower: for checks, not for results).

Seeding: training environment ``j`` of training seed ``seed`` starts from episode seed
``1_000_000 + 1000·seed + j`` and continues its own stream at every automatic reset (never a validation or
test seed); torch is seeded with ``seed``.

Outputs under ``<out>/<name>/`` (``name`` defaults to ``mappo_<task>_s<seed>``): ``config.json``,
``progress.csv`` (learning curve: robot-steps, wall-clock, the finished training episodes' mean errors and
the losses), ``policy.mappo`` (the actor, loadable by ``evaluation.load_policy`` / ``evaluation.evaluate
--policy`` / ``evaluation.task_eval``), ``summary.json`` (``robot_steps``, ``wall_s``, ...) and, with
``--checkpoint-every``, ``checkpoints/policy_<robot-steps>.mappo`` (earlier actors; the last is ``policy.mappo``).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sync_formation_env._cli import DefaultsHelpFormatter
from sync_formation_env.observation import OBS_DIM, obs_slice
from sync_formation_env.seeds import TRAIN_SEED_OFFSET, training_stream_seeds
from sync_formation_env.tasks import Task, make_task, task_ids

from ..config import LR_SCHEDULES
from .env import TaskTorchRLEnv, pettingzoo_env
from .policy import FORMAT_VERSION, GROUP, POLICY_SUFFIX, build_actor, build_critic, mirror_input_stats

__all__ = ["MappoConfig", "TaskTorchRLEnv", "TRAIN_SEED_OFFSET", "train", "parse_args", "main"]

BACKENDS = ("batched", "pettingzoo")
E_COLUMNS = obs_slice("e_fwd", "e_lat")  #: the position error e_i (body frame) in an observation
CURVE_COLUMNS = ("robot_steps", "wall_s", "episodes", "team_return", "team_mean_position_error",
                 "team_mean_sync_error", "team_final_position_error", "loss_objective", "loss_critic",
                 "loss_entropy", "kl_approx", "clip_fraction", "explained_variance", "action_scale")  # fmt: skip


@dataclass(frozen=True)
class MappoConfig:
    """One MAPPO training run; every field is a ``--flag`` of the CLI (``_`` -> ``-``)."""

    task: str = "paper-vel-50ms-v0"  #: task id (sync_formation_env.tasks)
    seed: int = 0  #: training seed (environment streams and torch)
    total_timesteps: int = 2_000_000  #: training budget in robot-steps (environment steps × robots)
    time_budget_s: float = 600.0  #: stop after the first update past this wall-clock time [s]
    out: str = "runs"  #: parent folder of the run folder
    name: str = ""  #: run folder name (default: mappo_<task>_s<seed>)
    backend: str = "batched"  #: batched (TaskTorchRLEnv over the batched engine) or pettingzoo (PettingZooWrapper)
    num_envs: int = 64  #: environments stepped together (batched backend)
    rollout_steps: int = 200  #: control steps per environment per update
    epochs: int = 10  #: PPO epochs per update
    minibatch_size: int = 1600  #: environment-steps per minibatch (each holds all robots of that step)
    learning_rate: float = 3e-4  #: Adam step size
    learning_rate_schedule: str = "constant"  #: constant, or linear: to 0 over total_timesteps, set before each update
    gamma: float = 0.99  #: discount factor
    gae_lambda: float = 0.95  #: GAE lambda
    clip_epsilon: float = 0.2  #: PPO clip range
    entropy_coef: float = 0.0  #: entropy bonus weight
    reward_scale: float = 0.1  #: rewards are multiplied by this for the critic and advantages (values of order 10)
    init_scale: float = 0.4  #: initial standard deviation of the actor's Gaussian (before the tanh squashing)
    max_grad_norm: float = 1.0  #: gradient clipping (L2 norm)
    hidden: int = 64  #: units per hidden layer (actor and critic)
    depth: int = 2  #: hidden layers (actor and critic)
    norm_steps: int = 200  #: control steps of random actions used to measure the input normalisation
    torch_threads: int = 1  #: torch intra-op threads
    progress: bool = True  #: print a progress line after every update
    checkpoint_every: int = 0  #: save the actor every this many robot-steps in checkpoints/ (0: never)
    mirror_symmetry: bool = False  #: average the actor over the heading-reversal symmetry (sync_formation_env.symmetry)
    potential_shaping: float = 0.0  #: c [1/m]: train on reward + c·(‖e_t‖ − γ‖e_t+1‖) per robot (Φ = −c‖e‖; 0: off)

    def __post_init__(self) -> None:
        if self.task not in task_ids(latest_only=False):
            raise ValueError(f"unknown task {self.task!r}; tasks: {', '.join(task_ids())}")
        if self.backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {self.backend!r}")
        if self.learning_rate_schedule not in LR_SCHEDULES:
            raise ValueError(
                f"learning_rate_schedule must be one of {LR_SCHEDULES}, got {self.learning_rate_schedule!r}"
            )
        ints = ("seed", "total_timesteps", "num_envs", "rollout_steps", "epochs", "minibatch_size", "hidden", "depth",
                "norm_steps", "torch_threads", "checkpoint_every")  # fmt: skip
        for k in ints:
            v = getattr(self, k)
            lo = 0 if k in ("seed", "checkpoint_every") else 1
            if isinstance(v, bool) or not isinstance(v, int) or v < lo:
                raise ValueError(f"{k} must be an integer >= {lo}, got {v!r}")
        pos = ("time_budget_s", "learning_rate", "clip_epsilon", "max_grad_norm", "reward_scale", "init_scale")
        for k in pos:
            v = getattr(self, k)
            if not (isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0 and not math.isnan(v)):
                raise ValueError(f"{k} must be a number > 0, got {v!r}")
        for k in ("gamma", "gae_lambda"):
            v = getattr(self, k)
            if not (isinstance(v, (int, float)) and 0 < v <= 1):
                raise ValueError(f"{k} must be in (0, 1], got {v!r}")
        if not (isinstance(self.entropy_coef, (int, float)) and 0 <= self.entropy_coef < math.inf):
            raise ValueError(f"entropy_coef must be a finite number >= 0, got {self.entropy_coef!r}")
        training_stream_seeds(self.seed, self.envs)  # the seeds module's range checks: never a test or validation seed
        if self.minibatch_size > self.frames_per_batch:
            raise ValueError(
                f"minibatch_size={self.minibatch_size} exceeds the environment-steps of one update "
                f"({self.frames_per_batch} = num_envs × rollout_steps); lower it or raise rollout_steps"
            )
        if not isinstance(self.mirror_symmetry, bool):
            raise ValueError(f"mirror_symmetry must be True or False, got {self.mirror_symmetry!r}")
        c = self.potential_shaping
        if isinstance(c, bool) or not isinstance(c, (int, float)) or not (0 <= c < math.inf):
            raise ValueError(f"potential_shaping must be a finite number >= 0, got {c!r}")
        if self.name and ("/" in self.name or self.name in (".", "..")):
            raise ValueError(f"name must be a plain folder name, got {self.name!r}")

    @property
    def envs(self) -> int:
        """Environments stepped together (1 with the PettingZoo backend)."""
        return self.num_envs if self.backend == "batched" else 1

    @property
    def frames_per_batch(self) -> int:
        """Environment-steps per update."""
        return self.envs * self.rollout_steps

    @property
    def run_dir(self) -> Path:
        return Path(self.out) / (self.name or f"mappo_{self.task}_s{self.seed}")

    def to_json(self) -> str:
        return json.dumps(dataclasses.asdict(self), indent=2)


def _input_stats(env: Any, steps: int) -> tuple[np.ndarray, ...]:
    """Mean and scale of the observation columns and state columns under random actions (``steps`` steps)."""
    import torch

    with torch.no_grad():
        roll = env.rollout(steps, break_when_any_done=False)
    obs = roll.get((GROUP, "observation")).reshape(-1, OBS_DIM).numpy().astype(np.float64)
    state = roll.get("state").reshape(-1, roll.get("state").shape[-1]).numpy().astype(np.float64)

    def loc_scale(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        sd = x.std(axis=0)
        return x.mean(axis=0), np.where(sd > 1e-6, sd, 1.0)

    return (*loc_scale(obs), *loc_scale(state))


def _save_policy(path: Path, actor: Any, cfg: MappoConfig, task: Task, low: np.ndarray, high: np.ndarray) -> None:
    import torch

    payload = {
        "format": "sync_formation_mappo", "version": FORMAT_VERSION, "task": task.id,
        "n_robots": task.config.n_robots, "action_interface": task.config.action_interface,
        "action_mode": task.config.action_mode, "action_low": [float(x) for x in low],
        "action_high": [float(x) for x in high],
        "arch": {"hidden": cfg.hidden, "depth": cfg.depth, "init_scale": cfg.init_scale, "mirror": cfg.mirror_symmetry},
        "actor": actor.state_dict(),
    }  # fmt: skip
    path.parent.mkdir(exist_ok=True)
    torch.save(payload, path)


def _team_done(td: Any, n_robots: int) -> None:
    """Copy the environment's ``done`` / ``terminated`` onto every robot (what the per-robot GAE reads)."""
    for key in ("done", "terminated"):
        flag = td.get(("next", key))
        td.set(("next", GROUP, key), flag.unsqueeze(-2).expand(*flag.shape[:-1], n_robots, 1))


def train(cfg: MappoConfig) -> Path:
    """Run one MAPPO training; returns the run folder (it holds ``policy.mappo`` and ``summary.json``)."""
    import torch
    from torchrl.collectors import Collector
    from torchrl.data import LazyTensorStorage, ReplayBuffer, SamplerWithoutReplacement
    from torchrl.objectives import ClipPPOLoss, ValueEstimators

    run = cfg.run_dir
    if (run / f"policy{POLICY_SUFFIX}").is_file():
        raise ValueError(f"{run} already holds a trained policy; choose another --name or --out")
    run.mkdir(parents=True, exist_ok=True)
    (run / "config.json").write_text(cfg.to_json())
    torch.set_num_threads(cfg.torch_threads)
    torch.manual_seed(cfg.seed)
    task = make_task(cfg.task)
    n = task.config.n_robots
    env = TaskTorchRLEnv(task, cfg.envs) if cfg.backend == "batched" else pettingzoo_env(task)
    env.set_seed(training_stream_seeds(cfg.seed, cfg.envs)[0])  # the training streams; the stats below use them too
    obs_loc, obs_scale, st_loc, st_scale = _input_stats(env, cfg.norm_steps)
    if cfg.mirror_symmetry:
        obs_loc, obs_scale = mirror_input_stats(obs_loc, obs_scale)
    spec = env.full_action_spec[GROUP, "action"]
    low, high = spec.space.low.reshape(-1, 2)[0].numpy(), spec.space.high.reshape(-1, 2)[0].numpy()
    actor = build_actor(n, obs_loc, obs_scale, low, high, hidden=cfg.hidden, depth=cfg.depth, init_scale=cfg.init_scale,
                        mirror_interface=task.config.action_interface if cfg.mirror_symmetry else None)  # fmt: skip
    critic = build_critic(n, st_loc, st_scale, hidden=cfg.hidden, depth=cfg.depth)
    loss = ClipPPOLoss(actor_network=actor, critic_network=critic, clip_epsilon=cfg.clip_epsilon,
                       entropy_coeff=cfg.entropy_coef, normalize_advantage=True,
                       loss_critic_type="l2")  # fmt: skip
    loss.set_keys(reward=(GROUP, "reward"), action=(GROUP, "action"), value=(GROUP, "state_value"),
                  done=(GROUP, "done"), terminated=(GROUP, "terminated"),
                  sample_log_prob=(GROUP, "sample_log_prob"))  # fmt: skip
    loss.make_value_estimator(ValueEstimators.GAE, gamma=cfg.gamma, lmbda=cfg.gae_lambda)
    optim = torch.optim.Adam(loss.parameters(), lr=cfg.learning_rate)
    frames_total = -(-cfg.total_timesteps // n)  # environment-steps
    frames_total = -(-frames_total // cfg.frames_per_batch) * cfg.frames_per_batch
    collector = Collector(env, actor, frames_per_batch=cfg.frames_per_batch, total_frames=frames_total, device="cpu")
    buffer = ReplayBuffer(storage=LazyTensorStorage(cfg.frames_per_batch), sampler=SamplerWithoutReplacement(),
                          batch_size=cfg.minibatch_size)  # fmt: skip
    t0 = time.time()
    frames = episodes = 0
    next_checkpoint = cfg.checkpoint_every
    stopped_by_time = False
    with (run / "progress.csv").open("w", newline="") as f:
        out = csv.writer(f)
        out.writerow(CURVE_COLUMNS)
        for data in collector:
            frames += data.numel()
            _team_done(data, n)
            reward = data.get(("next", GROUP, "reward"))
            if cfg.potential_shaping:
                e_now = data.get((GROUP, "observation"))[..., E_COLUMNS]
                e_next = data.get(("next", GROUP, "observation"))[..., E_COLUMNS]
                reward = reward + potential_shaping(e_now, e_next, cfg.gamma, cfg.potential_shaping)
            data.set(("next", GROUP, "reward"), reward * cfg.reward_scale)
            with torch.no_grad():
                loss.value_estimator(data, params=loss.critic_network_params,
                                     target_params=loss.target_critic_network_params)  # fmt: skip
            buffer.extend(data.reshape(-1))
            for group in optim.param_groups:
                group["lr"] = scheduled_learning_rate(cfg, frames - data.numel(), frames_total)
            parts: dict[str, list[float]] = {k: [] for k in CURVE_COLUMNS[7:-1]}
            for _ in range(cfg.epochs):
                for _ in range(cfg.frames_per_batch // cfg.minibatch_size):
                    vals = loss(buffer.sample())
                    total = vals["loss_objective"] + vals["loss_critic"] + vals["loss_entropy"]
                    total.backward()
                    torch.nn.utils.clip_grad_norm_(loss.parameters(), cfg.max_grad_norm)
                    optim.step()
                    optim.zero_grad()
                    for k in parts:
                        parts[k].append(float(vals[k].detach().mean()))
            collector.update_policy_weights_()
            eps = _drain_episodes(env)
            episodes += len(eps)
            means = {k: (float(np.mean([e[k] for e in eps])) if eps else math.nan) for k in CURVE_COLUMNS[3:7]}
            row = [frames * n, round(time.time() - t0, 2), episodes, *means.values(),
                   *(float(np.mean(v)) for v in parts.values()), float(data.get((GROUP, "scale")).mean())]  # fmt: skip
            out.writerow(row)
            f.flush()
            if cfg.progress:
                shown = (f"mean |e| {means['team_mean_position_error']:.3f} m  return {means['team_return']:.1f}"
                         if eps else "no episode ended in this update")  # fmt: skip
                shown += f"  kl {row[-4]:.4f}  clip {row[-3]:.3f}  ev {row[-2]:.2f}  std {row[-1]:.3f}"
                print(f"{cfg.task} s{cfg.seed}: {frames * n:>9d} robot-steps  {row[1]:7.1f} s  episodes {episodes:5d}  "
                      f"{shown}", flush=True)  # fmt: skip
            if time.time() - t0 > cfg.time_budget_s:
                stopped_by_time = frames < frames_total
                break
            if cfg.checkpoint_every and frames * n >= next_checkpoint and frames < frames_total:
                _save_policy(run / "checkpoints" / f"policy_{frames * n}{POLICY_SUFFIX}", actor, cfg, task, low, high)
                next_checkpoint = (frames * n // cfg.checkpoint_every + 1) * cfg.checkpoint_every
    collector.shutdown()
    wall = time.time() - t0
    _save_policy(run / f"policy{POLICY_SUFFIX}", actor, cfg, task, low, high)
    summary = {"robot_steps": int(frames * n), "wall_s": round(wall, 1), "episodes": episodes,
               "stopped_by_time_budget": bool(stopped_by_time), "backend": cfg.backend}  # fmt: skip
    (run / "summary.json").write_text(json.dumps(summary, indent=2))
    return run


def potential_shaping(e_now: Any, e_next: Any, gamma: float, c: float) -> Any:
    """The potential-based shaping term ``γΦ(s') − Φ(s)`` with ``Φ = −c‖e_i‖`` (Ng, Harada & Russell 1999), per robot.

    Added to the task's reward for training only: the sum over an episode telescopes to ``γ^T Φ(s_T) − Φ(s_0)``.
    At a truncation (the horizon) that is the potential-based form of Ng et al.; at a **termination** the code
    keeps ``Φ(s_T) = −c‖e_T‖`` (not ``Φ = 0`` at a terminal state), so the shaped return carries the
    policy-dependent term ``−γ^T c‖e_T‖``: an early end is charged its error, never paid, and the ranking of
    policies by the shaped return is that of the task's return only among policies that do not terminate. It
    gives a slope toward the target where the bounded reward's position term is flat (‖e‖ beyond about
    2σ_e = 1 m). ``e_next`` of an ended episode is its true last state (``final_observation``).

    :param e_now: ``(..., 2)`` position errors of the observations acted on [m].
    :param e_next: ``(..., 2)`` position errors of the next observations [m].
    :param gamma: the discount factor.
    :param c: the potential's weight [1/m].
    :returns: ``(..., 1)``: ``c·(‖e_now‖ − γ‖e_next‖)``.
    """
    return c * (e_now.norm(dim=-1, keepdim=True) - gamma * e_next.norm(dim=-1, keepdim=True))


def _drain_episodes(env: Any) -> list[dict[str, float]]:
    """The training episodes finished since the last call (batched backend; none recorded for PettingZoo)."""
    eps = list(getattr(env, "finished_episodes", []))
    if hasattr(env, "finished_episodes"):
        env.finished_episodes.clear()
    return eps


def scheduled_learning_rate(cfg: MappoConfig, done: int, total: int) -> float:
    """The learning rate of an update that starts after ``done`` of the run's ``total`` environment-steps:
    ``learning_rate``, or with the linear schedule ``learning_rate · (1 − done / total)`` (the SB3 learners' schedule,
    whose rate is also set from the progress at the start of each update)."""
    if cfg.learning_rate_schedule == "constant":
        return cfg.learning_rate
    return cfg.learning_rate * max(0.0, 1.0 - done / max(total, 1))


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m training.mappo",
        description="Train MAPPO (TorchRL; shared actor, centralised critic on env.state()) on a task of the suite.",
        formatter_class=DefaultsHelpFormatter,
    )
    docs = _field_docs()
    for f in dataclasses.fields(MappoConfig):
        flag = "--" + f.name.replace("_", "-")
        if f.type in ("bool", bool):
            p.add_argument(flag, action=argparse.BooleanOptionalAction, default=f.default, help=docs.get(f.name, ""))
        else:
            kind = {"int": int, "float": float, "str": str}[str(f.type)]
            choices = {"backend": BACKENDS, "learning_rate_schedule": LR_SCHEDULES}.get(f.name)
            p.add_argument(flag, type=kind, default=f.default, choices=choices, help=docs.get(f.name, ""))
    return p


def _field_docs() -> dict[str, str]:
    """The ``#:`` comments of :class:`MappoConfig`'s fields (they become ``--help``)."""
    import inspect

    docs = {}
    for line in inspect.getsource(MappoConfig).splitlines():
        if "#:" in line and ":" in line.split("#:")[0]:
            docs[line.split(":")[0].strip()] = line.split("#:", 1)[1].strip()
    return docs


def parse_args(argv: Sequence[str] | None = None) -> MappoConfig:
    """The :class:`MappoConfig` of a command line (``argparse`` ``error:`` and exit 2 on a bad value)."""
    p = _parser()
    args = p.parse_args(argv)
    try:
        return MappoConfig(**vars(args))
    except ValueError as exc:
        p.error(str(exc))
        raise  # unreachable: p.error exits


def main(argv: Sequence[str] | None = None) -> int:
    cfg = parse_args(argv)
    try:
        import torchrl  # noqa: F401
    except ImportError as exc:
        print(f"training.mappo needs the marl extra (pip install 'sync-formation-env[marl]'): {exc}", file=sys.stderr)
        return 2
    try:
        run = train(cfg)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"policy: {run / ('policy' + POLICY_SUFFIX)}")
    return 0
