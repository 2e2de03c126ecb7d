"""Training configuration: one frozen dataclass whose fields are the command-line flags."""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sync_formation_env._cli import DefaultsHelpFormatter, prog_name
from sync_formation_env._validate import check_positive
from sync_formation_env.seeds import MAX_TRAIN_SEEDS, TRAIN_SEED_STRIDE

__all__ = ["TrainConfig", "parse_args", "ALGOS", "MODES", "LR_SCHEDULES", "DEFAULT_LOG_STD_INIT"]

ALGOS = ("ppo", "sac", "mappo")
MODES = ("residual", "scratch")
LR_SCHEDULES = ("constant", "linear")
#: default ``log_std_init`` per mode: the residual's noise is scaled by alpha already (0.2·e^-1 = 0.07 of the
#: torque limit); from scratch e^-3 = 0.05 of it (e^-1 = 0.37 loses 15x the return of zero torques on paper)
DEFAULT_LOG_STD_INIT = {"residual": -1.0, "scratch": -3.0}


def _f(default: Any, help: str, **kw: Any) -> Any:
    if isinstance(default, (list, dict)):
        return field(default_factory=lambda: default, metadata={"help": help, **kw})
    return field(default=default, metadata={"help": help, **kw})


@dataclass(frozen=True)
class TrainConfig:
    """Every training option. ``python -m training.train --help`` lists them with their defaults."""

    name: str = _f("", "run name; outputs go to <out_dir>/<name>/ (default: <algo>_<mode>_<scenario>_s<seed>)")
    out_dir: str = _f("runs", "folder that holds the runs")
    scenario: str = _f(
        "mismatch", "environment scenario preset (sync_formation_env.scenario_names()); unused with --task"
    )
    task: str = _f("", "a task id of sync_formation_env.tasks (e.g. paper-vel-50ms-v0); overrides --scenario")
    algo: str = _f(
        "ppo", "learning algorithm: ppo or sac (stable-baselines3), or mappo (TorchRL, a --task, training.mappo.run)"
    )
    mode: str = _f(
        "residual", "residual: learn a correction on top of the synchronous controller; scratch: learn the torques"
    )
    base_policy: str = _f("synchronous", "the analytic policy under the residual (a baselines.make_policy name)")
    alpha: float = _f(0.2, "residual scale: action = clip(a_base + alpha * a_res), a_res in [-1, 1]")
    observe_base_action: bool = _f(
        True, "append the base action a_base (2 values) to the policy's observation (residual mode)"
    )
    residual_hold: int = _f(
        1, "residual mode: hold each residual for this many control steps (the controller acts every step)"
    )
    train_episode_s: float = _f(
        math.inf,
        "cut training episodes after this many seconds (a truncation: the value is bootstrapped there) and start "
        "new ones, so that more of the training data is the start-up, where most of the error is; the observation "
        "is unchanged and evaluation runs whole episodes (inf: whole episodes)",
    )
    stagger_starts: bool = _f(
        False,
        "cut each training environment's first episode at a random step (a truncation), so that the "
        "environments' episodes are out of phase and a rollout shorter than an episode sees every phase of it",
    )
    train_sync_weight: float | None = _f(
        None,
        "weight of the synchronisation term of the training reward, in place of the task's (none: the task's "
        "reward); a learner setting: evaluation and model selection use the task's metrics, not the reward",
    )
    train_reward_scale: float | None = _f(
        None,
        "scale sigma [m] of both bounded terms of the training reward (position_scale and sync_scale), in place of "
        "the task's 0.5 m (none: the task's); smaller is sharper near zero error; a learner setting like "
        "train_sync_weight (bounded rewards only)",
    )
    train_far_field: float | None = _f(
        None,
        "weight of the linear far-field part of both bounded terms of the training reward, in place of the task's 1 "
        "(none: the task's); its slope is the same at every error, so a larger weight pays for settling to the "
        "last centimetre as much as for the start-up (bounded rewards only)",
    )
    train_yaw_rate_weight: float | None = _f(
        None,
        "weight w of a term -w*(omega/omega_max)^2 added to each robot's training reward every step (omega_max: the "
        "velocity interface's yaw-rate limit, 4 rad/s for the default robot), which makes turning on the spot cost "
        "(none: no such term); a learner setting like train_sync_weight",
    )
    seed: int = _f(0, "seed of the network initialisation and of the training environments")
    total_timesteps: int = _f(2_000_000, "training budget in robot-steps (one slot = one robot of one environment)")
    time_budget_s: float = _f(math.inf, "stop after this many seconds of wall-clock (inf: no limit)")
    num_envs: int = _f(8, "parallel environments; the VecEnv has num_envs * n_robots slots (parameter sharing)")
    torch_threads: int = _f(1, "torch CPU threads")
    learning_rate: float = _f(3e-4, "optimizer learning rate")
    learning_rate_schedule: str = _f(
        "constant", "constant, or linear: decay the learning rate linearly to 0 over the training budget"
    )
    gamma: float = _f(0.99, "discount factor")
    net_arch: list = _f([64, 64], "hidden layer sizes of the actor and critic (e.g. --net-arch 64 64)")
    log_std_init: float | None = _f(
        None,
        "initial log std of the Gaussian policy, in action units (default: -1 residual, i.e. alpha*0.37 of the "
        "torque limit; -3 from scratch, 0.05 of it: noise scaled to the plant, see docs/rl.md)",
    )
    sde_sample_freq: int = _f(
        0,
        "PPO: 0 draws independent Gaussian noise every control step; k >= 1 uses generalised state-dependent "
        "exploration (gSDE) whose noise matrix is redrawn every k control steps, so the exploration is not "
        "averaged away by a plant that integrates the torque (initial noise scaled to --log-std-init)",
    )
    squash_output: bool = _f(
        False,
        "PPO: squash the Gaussian through tanh into the action limits (SB3 offers it with gSDE only: needs "
        "--sde-sample-freq >= 1), so that the mean cannot sit beyond a limit as it can when the sampled action is "
        "clipped",
    )
    mirror_symmetry: bool = _f(
        False,
        "PPO or MAPPO from scratch: average the actor (PPO: and the critic) over the robot's heading-reversal "
        "symmetry (sync_formation_env.symmetry; training.sb3.mirror_policy), so that the policy drives backwards as it "
        "learns to drive forwards; the observation statistics are those of the observations and their mirror images",
    )
    potential_shaping: float = _f(
        0.0,
        "PPO, SAC or MAPPO: weight c [1/m] of a potential-based shaping of the training reward, c*(|e_t| - gamma*|e_t+1|) per "
        "robot (potential -c|e_i|; Ng et al. 1999): a slope toward the target where the bounded reward is flat "
        "(errors beyond about 1 m); the task's reward and metrics are unchanged (0: off)",
    )
    bound_loss_coef: float = _f(
        0.0,
        "PPO: weight of an auxiliary loss on the Gaussian's mean beyond the action limits, mean of "
        "sum max(|mu|-1, 0)^2 (rl_games' bounds loss): a mean that drifted out, where every sample is clipped "
        "and no advantage reaches it, is pulled back to the limit (training.sb3.bound_policy; 0: off)",
    )
    n_steps: int = _f(128, "PPO: steps per slot per rollout")
    batch_size: int = _f(2048, "PPO: minibatch size; SAC: batch size")
    n_epochs: int = _f(5, "PPO: epochs per rollout")
    gae_lambda: float = _f(0.95, "PPO: GAE lambda")
    clip_range: float = _f(0.2, "PPO: clipping range")
    ent_coef: float = _f(0.0, "PPO: entropy coefficient")
    target_kl: float = _f(
        math.inf, "PPO: stop a rollout's epochs early once the approximate KL exceeds this (inf: never)"
    )
    buffer_size: int = _f(300_000, "SAC: replay buffer size (transitions)")
    learning_starts: int = _f(10_000, "SAC: transitions collected (by the initial actor) before learning starts")
    gradient_steps: int = _f(4, "SAC: gradient steps per VecEnv step")
    norm_obs: bool = _f(True, "normalise observations with running statistics (VecNormalize)")
    norm_reward: bool = _f(True, "normalise rewards with running return statistics (VecNormalize)")
    checkpoint_every: int = _f(250_000, "save a checkpoint every this many robot-steps (0: never)")
    log_every: int = _f(20_000, "write a CSV row every this many robot-steps")
    progress: bool = _f(True, "show a progress bar")

    def __post_init__(self) -> None:
        if self.algo not in ALGOS:
            raise ValueError(f"algo must be one of {ALGOS}, got {self.algo!r}")
        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {self.mode!r}")
        check_positive("alpha", self.alpha)
        for k in ("residual_hold", "total_timesteps", "num_envs", "torch_threads", "n_steps", "batch_size", "n_epochs",
                  "buffer_size", "gradient_steps", "log_every"):  # fmt: skip
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{k} must be an integer >= 1, got {v!r}")
        self._check_exploration()
        self._check_mirror()
        self._check_bound_loss()
        self._check_shaping()
        for k in ("seed", "learning_starts", "checkpoint_every", "sde_sample_freq"):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ValueError(f"{k} must be an integer >= 0, got {v!r}")
        if not isinstance(self.stagger_starts, bool):
            raise ValueError(f"stagger_starts must be True or False, got {self.stagger_starts!r}")
        if not (self.train_episode_s > 0):
            raise ValueError(f"train_episode_s must be > 0 s (inf: whole episodes), got {self.train_episode_s!r}")
        if not (self.time_budget_s > 0):
            raise ValueError(f"time_budget_s must be > 0, got {self.time_budget_s!r}")
        if not (0 < self.gamma <= 1) or not (0 < self.gae_lambda <= 1):
            raise ValueError(f"gamma and gae_lambda must be in (0, 1], got {self.gamma}, {self.gae_lambda}")
        if not (self.target_kl > 0):
            raise ValueError(f"target_kl must be > 0 (inf: off), got {self.target_kl!r}")
        if not (self.learning_rate > 0):
            raise ValueError(f"learning_rate must be > 0, got {self.learning_rate}")
        if not self.net_arch or any(not isinstance(h, int) or h < 1 for h in self.net_arch):
            raise ValueError(f"net_arch must be a non-empty list of positive integers, got {self.net_arch!r}")
        self._check_task()
        self._check_and_resolve()

    def _check_exploration(self) -> None:
        """gSDE and the squashed Gaussian are PPO options, and SB3 squashes only with gSDE."""
        if self.sde_sample_freq and self.algo != "ppo":
            raise ValueError(f"sde_sample_freq (gSDE) is a PPO option; algo is {self.algo!r}")
        if not isinstance(self.squash_output, bool):
            raise ValueError(f"squash_output must be True or False, got {self.squash_output!r}")
        if self.squash_output and (self.algo != "ppo" or not self.sde_sample_freq):
            raise ValueError(
                "squash_output is a PPO option that needs gSDE (--sde-sample-freq >= 1); "
                f"got algo {self.algo!r}, sde_sample_freq {self.sde_sample_freq!r}"
            )

    def _check_mirror(self) -> None:
        """The mirror averaging is for PPO (the plain diagonal Gaussian, no gSDE) or MAPPO, from scratch."""
        if not isinstance(self.mirror_symmetry, bool):
            raise ValueError(f"mirror_symmetry must be True or False, got {self.mirror_symmetry!r}")
        if self.mirror_symmetry and (self.algo == "sac" or self.mode != "scratch" or self.sde_sample_freq):
            raise ValueError(
                "mirror_symmetry is a PPO or MAPPO option from scratch with Gaussian noise drawn every step (the "
                f"residual's base action and gSDE's noise are not mirrored); got algo {self.algo!r}, mode "
                f"{self.mode!r}, sde_sample_freq {self.sde_sample_freq!r}"
            )

    def _check_shaping(self) -> None:
        """The potential-based shaping's weight (training.sb3.vec_env.PotentialShaping, training.mappo)."""
        c = self.potential_shaping
        if isinstance(c, bool) or not isinstance(c, (int, float)) or not (0 <= c < math.inf):
            raise ValueError(f"potential_shaping must be a finite number >= 0, got {c!r}")

    def _check_bound_loss(self) -> None:
        """The bounds loss acts on the diagonal Gaussian of a PPO policy."""
        c = self.bound_loss_coef
        if isinstance(c, bool) or not isinstance(c, (int, float)) or not (0 <= c < math.inf):
            raise ValueError(f"bound_loss_coef must be a finite number >= 0, got {c!r}")
        if c and (self.algo != "ppo" or self.sde_sample_freq or self.squash_output):
            raise ValueError(
                "bound_loss_coef is a PPO option for the Gaussian with noise drawn every step (no gSDE, no squashed "
                f"output); got algo {self.algo!r}, sde_sample_freq {self.sde_sample_freq!r}, squash_output "
                f"{self.squash_output!r}"
            )

    def _check_mappo(self) -> None:
        """MAPPO (:mod:`training.mappo.run`) trains from scratch on a task; the stable-baselines3-only options
        that would change its result are refused (VecNormalize does not apply: it normalises its inputs itself;
        its checkpoints are actors, ``checkpoints/policy_<robot-steps>.mappo``)."""
        if not self.task:
            raise ValueError("algo mappo trains on a task: give --task (e.g. paper-vel-50ms-v0)")
        if self.mode != "scratch":
            raise ValueError(f"algo mappo learns from scratch: use --mode scratch, got {self.mode!r}")
        if len(set(self.net_arch)) != 1:
            raise ValueError(f"algo mappo needs equal hidden widths (e.g. --net-arch 64 64), got {self.net_arch!r}")
        unsupported = {"train_sync_weight": self.train_sync_weight is not None,
                       "train_reward_scale": self.train_reward_scale is not None,
                       "train_far_field": self.train_far_field is not None,
                       "train_yaw_rate_weight": self.train_yaw_rate_weight is not None,
                       "train_episode_s": math.isfinite(self.train_episode_s),
                       "stagger_starts": self.stagger_starts,
                       "target_kl": math.isfinite(self.target_kl)}  # fmt: skip
        bad = [k for k, on in unsupported.items() if on]
        if bad:
            raise ValueError(f"algo mappo does not take {bad} (stable-baselines3 options)")

    def _check_and_resolve(self) -> None:
        """The checks that tie fields together, and the mode-dependent defaults."""
        if self.algo == "mappo":
            self._check_mappo()
        if self.learning_rate_schedule not in LR_SCHEDULES:
            raise ValueError(
                f"learning_rate_schedule must be one of {LR_SCHEDULES}, got {self.learning_rate_schedule!r}"
            )
        # the training reward's own settings: finite, >= 0 (the scale > 0); the scale and the far field are
        # parameters of the bounded reward only
        for name, positive in (("train_sync_weight", False), ("train_reward_scale", True), ("train_far_field", False),
                               ("train_yaw_rate_weight", False)):  # fmt: skip
            v = getattr(self, name)
            if v is not None and (
                isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0
                or (positive and v == 0)
            ):  # fmt: skip
                raise ValueError(f"{name} must be a finite number {'>' if positive else '>='} 0 (or none), got {v!r}")
        bounded_only = [n for n in ("train_reward_scale", "train_far_field") if getattr(self, n) is not None]
        if bounded_only and (kind := self._reward_kind()) != "bounded":
            raise ValueError(f"{bounded_only[0]} needs a bounded reward; this one is {kind!r}")
        if self.num_envs > TRAIN_SEED_STRIDE:
            raise ValueError(
                f"num_envs must be <= {TRAIN_SEED_STRIDE} (each training seed owns {TRAIN_SEED_STRIDE} environment "
                f"streams), got {self.num_envs}"
            )
        if self.seed >= MAX_TRAIN_SEEDS:
            raise ValueError(f"seed must be < {MAX_TRAIN_SEEDS} (its environment streams would reach the test seeds)")
        if self.log_std_init is None:
            object.__setattr__(self, "log_std_init", DEFAULT_LOG_STD_INIT[self.mode])
        elif not math.isfinite(self.log_std_init):
            raise ValueError(f"log_std_init must be finite, got {self.log_std_init!r}")
        if not self.name:
            env_name = self.task or self.scenario
            object.__setattr__(self, "name", f"{self.algo}_{self.mode}_{env_name}_s{self.seed}")

    def _reward_kind(self) -> str:
        """The kind of the task's (or the scenario's) reward."""
        from sync_formation_env.scenarios import make_config
        from sync_formation_env.tasks import make_task

        return (make_task(self.task).config if self.task else make_config(self.scenario)).reward.kind

    def _check_task(self) -> None:
        """The task id (or the scenario) exists, residual mode has a torque task under it, and the output folder can
        be one (checked here, before a run writes anything)."""
        out = Path(self.out_dir)
        for up in (out, *out.parents):
            if up.exists():
                if not up.is_dir():
                    raise ValueError(f"out_dir {self.out_dir!r}: {str(up)!r} is a file, not a folder")
                break
        if not self.task:
            from sync_formation_env.scenarios import scenario_names

            if self.scenario not in scenario_names():
                raise ValueError(f"unknown scenario {self.scenario!r}; scenarios: {', '.join(scenario_names())}")
            return
        from sync_formation_env.tasks import make_task

        try:
            task = make_task(self.task)
        except ValueError as exc:
            raise ValueError(f"task: {exc}") from None
        if self.mode == "residual" and task.config.action_interface != "torque":
            raise ValueError(
                f"residual mode needs a torque task (the analytic base law commands torques); {self.task!r} takes "
                f"{task.config.action_interface} commands — use --mode scratch or a -torque- task"
            )

    @property
    def run_dir(self) -> Path:
        return Path(self.out_dir) / self.name

    def finished(self, model_file: str) -> bool:
        """Whether :attr:`run_dir` already holds this configuration's trained ``model_file``.

        :raises ValueError: the folder holds a finished run of another configuration.
        """
        run = self.run_dir
        if not ((run / model_file).is_file() and (run / "config.json").is_file()):
            return False
        if TrainConfig.from_json((run / "config.json").read_text()) != self:
            raise ValueError(f"{run} holds a finished run with a different configuration; choose another --name")
        print(f"{run}: already trained, skipping")
        return True

    def to_json(self) -> str:
        d = dataclasses.asdict(self)
        for k in ("time_budget_s", "target_kl", "train_episode_s"):
            if math.isinf(d[k]):
                d[k] = None
        return json.dumps(d, indent=2)

    @classmethod
    def from_json(cls, text: str) -> TrainConfig:
        d = json.loads(text)
        for k in ("time_budget_s", "target_kl", "train_episode_s"):
            if d.get(k, None) is None:
                d[k] = math.inf
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"unknown training option(s) in config file: {sorted(unknown)}")
        return cls(**d)


def _str2bool(s: str) -> bool:
    if s.lower() in ("1", "true", "yes", "on"):
        return True
    if s.lower() in ("0", "false", "no", "off"):
        return False
    raise argparse.ArgumentTypeError(f"expected a boolean (true/false), got {s!r}")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=prog_name("python -m training.train"),
        description="Train PPO or SAC (stable-baselines3) on sync_formation_env with parameter sharing, "
        "as a residual on top of the synchronous controller or from scratch.",
        formatter_class=DefaultsHelpFormatter,
    )
    for f in dataclasses.fields(TrainConfig):
        flag = "--" + f.name.replace("_", "-")
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()  # type: ignore[misc]
        help_ = f.metadata["help"]
        if isinstance(default, bool):
            p.add_argument(flag, type=_str2bool, default=default, metavar="BOOL", help=help_)
        elif isinstance(default, list):
            p.add_argument(flag, type=int, nargs="+", default=default, help=help_)
        elif f.name == "algo":
            p.add_argument(flag, choices=ALGOS, default=default, help=help_)
        elif f.name in ("log_std_init", "train_sync_weight", "train_reward_scale", "train_far_field",
                        "train_yaw_rate_weight"):  # fmt: skip
            p.add_argument(flag, type=float, default=None, help=help_)
        elif f.name == "learning_rate_schedule":
            p.add_argument(flag, choices=LR_SCHEDULES, default=default, help=help_)
        elif f.name == "mode":
            p.add_argument(flag, choices=MODES, default=default, help=help_)
        else:
            p.add_argument(flag, type=type(default), default=default, help=help_)
    return p


def parse_args(argv: list[str] | None = None) -> TrainConfig:
    ns = build_parser().parse_args(argv)
    try:
        return TrainConfig(**vars(ns))
    except ValueError as exc:
        build_parser().error(str(exc))
        raise  # pragma: no cover

