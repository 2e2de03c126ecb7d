"""A model trained by ``training.train`` as a policy: the loader of ``.zip`` model files.

:class:`ModelPolicy` turns a model trained by ``training.train`` (a stable-baselines3 ``.zip`` with its
``config.json`` and observation statistics beside it) into a policy for :mod:`evaluation`.
:func:`load_model_policy` is the ``zip`` plug-in of the entry-point group
``sync_formation_env.policy_loaders`` (:mod:`evaluation.registry`); it reads the run's settings as a
:class:`~training.config.TrainConfig` and imports stable-baselines3 only when a model is loaded.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from baselines import make_policy
from sync_formation_env.config import EnvConfig, is_normalised
from sync_formation_env.scenarios import make_config

from ..config import TrainConfig
from .residual import OBS_RMS_FILE, ResidualHold, augment_observation, compose_residual

__all__ = ["ModelPolicy", "load_model_policy"]


class ModelPolicy:
    """A trained stable-baselines3 model as a :class:`~baselines.policy.Policy` (batched over ``(B, N)``).

    The model acts in its training units (actions normalised by the training scenario's torque limit
    ``train_torque_limit``); its output is converted to the evaluation environment's units, so it
    applies the same wheel torques whether the environment takes normalised actions or N·m, and
    whatever that environment's torque limit (which the environment then enforces).

    :param predict: maps a ``(B·N, D')`` float32 array of normalised observations to ``(B·N, 2)`` actions
        in ``[−1, 1]`` (deterministic).
    :param obs_mean: the mean of the observation normalisation used in training (``None``: no normalisation).
    :param obs_var: its variance.
    :param clip_obs: its clipping bound (of the normalised observation).
    :param epsilon: the constant added to the variance.
    :param base: the base policy for residual models (``None`` for models trained from scratch), acting in
        the training units (normalised actions, ``train_torque_limit``).
    :param alpha: residual scale.
    :param observe_base_action: whether the model observes ``a_base``.
    :param train_torque_limit: the torque [N·m] that one training action unit stands for.
    :param env_action_mode: the evaluation environment's ``action_mode`` (``"normalised"`` or ``"physical"``; the old spelling ``"normalized"`` too).
    :param env_torque_limit: the evaluation environment's torque limit [N·m] (may be ``inf`` in physical mode).
    :param hold: residual models: a new residual every ``hold`` steps, held in between (as in training).
    :param interface: the action interface the model was trained on and acts in (``"torque"`` or
        ``"velocity"``; the environment must have the same).
    :param train_velocity_limits: velocity interface: ``(v_max, ω_max)`` of one training action unit.
    :param env_velocity_limits: velocity interface: ``(v_max, ω_max)`` of the evaluation environment.
    """

    def __init__(
        self,
        predict: Any,
        *,
        obs_mean: np.ndarray | None,
        obs_var: np.ndarray | None,
        clip_obs: float,
        epsilon: float,
        base: Any | None,
        alpha: float,
        observe_base_action: bool,
        train_torque_limit: float,
        env_action_mode: str,
        env_torque_limit: float,
        hold: int = 1,
        interface: str = "torque",
        train_velocity_limits: tuple[float, float] | None = None,
        env_velocity_limits: tuple[float, float] | None = None,
    ) -> None:
        if interface == "velocity":
            self._init_velocity(env_action_mode, train_velocity_limits, env_velocity_limits)
            env_torque_limit = train_torque_limit  # torques are the inner loop's: no torque conversion
        elif interface != "torque":
            raise ValueError(f"interface must be 'torque' or 'velocity', got {interface!r}")
        if not (math.isfinite(train_torque_limit) and train_torque_limit > 0):
            raise ValueError(f"train_torque_limit must be finite and > 0 N·m, got {train_torque_limit!r}")
        if not isinstance(env_action_mode, str) or not (
            is_normalised(env_action_mode) or env_action_mode == "physical"
        ):
            raise ValueError(f"env_action_mode must be 'normalised' or 'physical', got {env_action_mode!r}")
        if is_normalised(env_action_mode) and not (math.isfinite(env_torque_limit) and env_torque_limit > 0):
            raise ValueError(f"a normalised environment needs a finite torque limit > 0, got {env_torque_limit!r}")
        self.holder = ResidualHold(hold)
        self.hold = self.holder.hold
        self._predict = predict
        self._mean, self._var, self._clip, self._eps = obs_mean, obs_var, clip_obs, epsilon
        self.base = base
        self.alpha = alpha
        self.observe_base_action = observe_base_action
        self.train_torque_limit = float(train_torque_limit)
        self.env_action_mode = env_action_mode
        self.interface = interface
        if interface == "velocity":
            return
        if env_action_mode == "physical":
            self._to_env = self.train_torque_limit  # training unit -> N·m
        elif env_torque_limit == self.train_torque_limit:
            self._to_env = None  # the training units themselves: no conversion (bit for bit)
        else:
            self._to_env = self.train_torque_limit / float(env_torque_limit)

    def _init_velocity(self, env_action_mode: str, train: Any, env: Any) -> None:
        """Unit conversion of a velocity-command model: one training unit is ``(v_max, ω_max)`` of training."""
        if train is None or (is_normalised(env_action_mode) and env is None):
            raise ValueError("a velocity-interface model needs the training and environment velocity limits")
        t = np.asarray(train, dtype=float)
        if env_action_mode == "physical":
            self._to_env_velocity: np.ndarray | None = t  # training unit -> m/s, rad/s
        else:
            e = np.asarray(env, dtype=float)
            self._to_env_velocity = None if np.array_equal(t, e) else t / e

    def reset(self, batch_size: int, env_ids: np.ndarray | None = None) -> None:
        if self.base is not None:
            self.base.reset(batch_size, env_ids)
        n = self.holder.residual.shape[1] if self.holder.residual.ndim == 3 else 0
        self.holder.reset(batch_size, n, env_ids)

    def _normalise(self, x: np.ndarray) -> np.ndarray:
        if self._mean is None:
            return x
        return np.clip((x - self._mean) / np.sqrt(self._var + self._eps), -self._clip, self._clip).astype(np.float32)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        B, N, _ = obs.shape
        if self.base is not None:
            a_base = self.base(obs)
            x = augment_observation(obs, a_base) if self.observe_base_action else obs.astype(np.float32)
        else:
            a_base, x = None, obs.astype(np.float32)
        if self.holder.residual.shape[:2] != (B, N):
            self.holder.reset(B, N)
        new = np.zeros((B, N, 2))
        fresh = self.holder.due()
        if fresh.any():
            new = np.asarray(self._predict(self._normalise(x.reshape(B * N, -1)))).reshape(B, N, 2)
        a = self.holder.take(new)
        if a_base is not None:
            out = compose_residual(a_base, a, self.alpha, -1.0, 1.0)
        else:
            out = np.clip(a, -1.0, 1.0).astype(np.float32)
        if self.interface == "velocity":
            return out if self._to_env_velocity is None else out.astype(np.float64) * self._to_env_velocity
        if self._to_env is None:
            return out
        return out.astype(np.float64) * self._to_env  # float64: N·m = the normalised path's torque, bit for bit


def load_model_policy(path: str | Path, env_config: EnvConfig) -> ModelPolicy:
    """Load ``model.zip`` trained by ``training.train`` (its ``config.json`` lies beside it).

    :param path: the model file.
    :param env_config: the :class:`~sync_formation_env.EnvConfig` the policy will act in (its action box).
    :raises ValueError: if the file or its training configuration is missing.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"no model file at {path}")
    cfg_file = path.parent / "config.json"
    if not cfg_file.is_file():
        raise ValueError(f"{path} has no config.json beside it (written by training.train)")
    try:
        cfg = TrainConfig.from_json(cfg_file.read_text())
    except (ValueError, TypeError) as exc:
        raise ValueError(f"{cfg_file} is not a training configuration of this version: {exc}") from exc
    try:
        from stable_baselines3 import PPO, SAC
    except ImportError as exc:  # pragma: no cover - depends on the extra
        raise ImportError(
            "loading a trained model needs stable-baselines3: pip install 'sync-formation-env[train]'"
        ) from exc
    algo = {"ppo": PPO, "sac": SAC}[cfg.algo]
    policy_class = _policy_class(cfg)
    model = algo.load(
        str(path), device="cpu", custom_objects=None if policy_class is None else {"policy_class": policy_class}
    )

    def predict(x: np.ndarray) -> np.ndarray:
        return model.predict(x, deterministic=True)[0]

    stats = path.parent / OBS_RMS_FILE
    mean = var = None
    clip_obs, eps = 10.0, 1e-8
    if stats.is_file():
        with np.load(stats) as z:
            mean, var, clip_obs, eps = z["mean"], z["var"], float(z["clip_obs"]), float(z["epsilon"])
    elif cfg.norm_obs:
        raise ValueError(
            f"{path} was trained with normalised observations (norm_obs=True) but {stats.name} is missing beside it: "
            "run un-normalised it would see inputs it never saw; copy the run's obs_rms.npz next to the model"
        )
    train_cfg = _training_env_config(cfg)
    if train_cfg.action_interface != env_config.action_interface:
        raise ValueError(
            f"{path} was trained with {train_cfg.action_interface} actions; the environment takes "
            f"{env_config.action_interface} actions (evaluate it on its own task)"
        )
    if not is_normalised(train_cfg.action_mode) or not math.isfinite(train_cfg.torque_limit):
        raise ValueError(
            f"{path} was trained on {cfg.task or cfg.scenario!r} in {train_cfg.action_mode!r} action mode with torque limit "
            f"{train_cfg.torque_limit}; only models trained with normalised actions and a finite limit can be loaded"
        )
    base = None
    if cfg.mode == "residual":
        # the controller acts in the model's training units: normalised by the training torque limit
        base = make_policy(
            cfg.base_policy, make_config(env_config, action_mode="normalised", torque_limit=train_cfg.torque_limit)
        )
    return ModelPolicy(
        predict,
        obs_mean=mean,
        obs_var=var,
        clip_obs=clip_obs,
        epsilon=eps,
        base=base,
        alpha=float(cfg.alpha),
        observe_base_action=bool(cfg.observe_base_action),
        train_torque_limit=float(train_cfg.torque_limit),
        env_action_mode=env_config.action_mode,
        env_torque_limit=float(env_config.torque_limit),
        hold=cfg.residual_hold if cfg.mode == "residual" else 1,
        interface=train_cfg.action_interface,
        train_velocity_limits=train_cfg.velocity_loop.limits(train_cfg.robot),
        env_velocity_limits=env_config.velocity_loop.limits(env_config.robot),
    )


def _policy_class(cfg: TrainConfig) -> type | None:
    """The policy class of this project that a run of ``cfg`` trained with (the choice of
    ``training.sb3.train._ppo_policy``), or ``None`` for stable-baselines3's own.

    It is given to stable-baselines3's ``load`` in place of the class pickled in the file, which names the module the
    class lived in when the model was saved: ``training.mirror_policy`` for the models saved before the policies moved
    to :mod:`training.sb3` (the shipped ``ippo_mirror_shaped`` ones), a module that no longer exists.
    """
    if cfg.algo != "ppo":
        return None
    if cfg.mirror_symmetry:
        from .mirror_policy import MirrorSymmetricPolicy

        return MirrorSymmetricPolicy
    if cfg.bound_loss_coef:
        from .bound_policy import BoundLossPolicy

        return BoundLossPolicy
    return None


def _training_env_config(cfg: TrainConfig) -> EnvConfig:
    """The environment settings a run trained on: its task's, or its scenario's."""
    if cfg.task:
        from sync_formation_env.tasks import make_task

        return make_task(cfg.task).config
    return make_config(cfg.scenario)
