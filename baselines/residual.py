"""Residual composition and trained-model policies.

A residual policy acts on top of an analytic base policy:

    a = clip(a_base + alpha · a_res, low, high),     a_res ∈ [−1, 1]²

``a_base`` comes from the base policy (the synchronous controller) evaluated on the same observation;
``alpha`` is a fraction of the action box (the torque limit in normalised units). With ``a_res = 0``
the result is exactly the base policy's action. The learned policy may also observe ``a_base``
(:func:`augment_observation`).

:class:`ModelPolicy` turns a model trained by ``training.train`` (a stable-baselines3 ``.zip`` with its
``config.json`` and observation statistics beside it) into a policy for ``baselines.evaluate``. It
imports stable-baselines3 lazily, only when a model is loaded.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from sync_formation_env.scenarios import make_config

__all__ = [
    "compose_residual", "augment_observation", "ResidualHold", "ModelPolicy", "load_model_policy", "OBS_RMS_FILE",
]  # fmt: skip

OBS_RMS_FILE = "obs_rms.npz"  #: observation statistics saved beside the model (VecNormalize's)


def compose_residual(a_base: np.ndarray, a_res: np.ndarray, alpha: float, low: float, high: float) -> np.ndarray:
    """``clip(a_base + alpha · clip(a_res, −1, 1), low, high)``, float32, shape ``(B, N, 2)``."""
    a = a_base.astype(np.float64) + alpha * np.clip(np.asarray(a_res, dtype=np.float64), -1.0, 1.0)
    return np.clip(a, low, high).astype(np.float32)


def augment_observation(obs: np.ndarray, a_base: np.ndarray) -> np.ndarray:
    """Append the base action to each robot's observation: ``(B, N, D) → (B, N, D + 2)``, float32."""
    return np.concatenate([obs, a_base.astype(np.float32)], axis=-1)


class ResidualHold:
    """The residual hold, per environment: environment ``b`` takes a new residual at its steps
    ``0, hold, 2·hold, …`` counted from its own episode start, and keeps it in between.

    One implementation for training (:class:`training.residual_env.ResidualBatchedEnv`) and
    evaluation (:class:`ModelPolicy`), so a model sees the same phase in both.

    :param hold: control steps per residual (>= 1; 1: a new residual every step).
    """

    def __init__(self, hold: int = 1) -> None:
        if isinstance(hold, bool) or not isinstance(hold, (int, np.integer)) or hold < 1:
            raise ValueError(f"hold must be an integer >= 1, got {hold!r}")
        self.hold = int(hold)
        self.steps = np.zeros(0, dtype=np.int64)  #: (B,) control steps since each environment's episode start
        self.residual = np.zeros((0, 0, 2))  #: (B, N, 2) the residual each environment holds

    def reset(self, batch_size: int, n_robots: int, env_ids: np.ndarray | None = None) -> None:
        """Restart the phase of environments ``env_ids`` (default: all, for a batch of ``batch_size``)."""
        if env_ids is None or self.steps.shape[0] != batch_size or self.residual.shape[1] != n_robots:
            self.steps = np.zeros(batch_size, dtype=np.int64)
            self.residual = np.zeros((batch_size, n_robots, 2))
        else:
            ids = np.asarray(env_ids, dtype=np.int64)
            self.steps[ids] = 0
            self.residual[ids] = 0.0

    def due(self) -> np.ndarray:
        """``(B,)`` bool: the environments that take a new residual at this step."""
        return self.steps % self.hold == 0

    def take(self, new: np.ndarray) -> np.ndarray:
        """Store ``new`` ``(B, N, 2)`` where :meth:`due`, count one step for every environment; return the held residuals."""
        fresh = self.due()
        self.residual[fresh] = new[fresh]
        self.steps += 1
        return self.residual


class ModelPolicy:
    """A trained stable-baselines3 model as a :class:`baselines` policy (batched over ``(B, N)``).

    The model acts in its training units (actions normalised by the training scenario's torque limit
    ``train_torque_limit``); its output is converted to the evaluation environment's units, so it
    applies the same wheel torques whether the environment takes normalised actions or N·m, and
    whatever that environment's torque limit (which the environment then enforces).

    :param predict: maps a ``(B·N, D')`` float32 array of normalised observations to ``(B·N, 2)`` actions
        in ``[−1, 1]`` (deterministic).
    :param obs_mean, obs_var, clip_obs, epsilon: the observation normalisation used in training
        (``None`` mean: no normalisation).
    :param base: the base policy for residual models (``None`` for models trained from scratch), acting in
        the training units (normalised actions, ``train_torque_limit``).
    :param alpha: residual scale.
    :param observe_base_action: whether the model observes ``a_base``.
    :param train_torque_limit: the torque [N·m] that one training action unit stands for.
    :param env_action_mode: the evaluation environment's ``action_mode`` (``"normalized"`` or ``"physical"``).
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
        if env_action_mode not in ("normalized", "physical"):
            raise ValueError(f"env_action_mode must be 'normalized' or 'physical', got {env_action_mode!r}")
        if env_action_mode == "normalized" and not (math.isfinite(env_torque_limit) and env_torque_limit > 0):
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
        if train is None or (env_action_mode == "normalized" and env is None):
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


def load_model_policy(path: str | Path, env_config: Any) -> ModelPolicy:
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
    cfg = json.loads(cfg_file.read_text())
    try:
        from stable_baselines3 import PPO, SAC
    except ImportError as exc:  # pragma: no cover - depends on the extra
        raise ImportError(
            "loading a trained model needs stable-baselines3: pip install 'sync-formation-env[train]'"
        ) from exc
    algo = {"ppo": PPO, "sac": SAC}[cfg["algo"]]
    model = algo.load(str(path), device="cpu")

    def predict(x: np.ndarray) -> np.ndarray:
        return model.predict(x, deterministic=True)[0]

    stats = path.parent / OBS_RMS_FILE
    mean = var = None
    clip_obs, eps = 10.0, 1e-8
    if stats.is_file():
        with np.load(stats) as z:
            mean, var, clip_obs, eps = z["mean"], z["var"], float(z["clip_obs"]), float(z["epsilon"])
    train_cfg = _training_env_config(cfg)
    if train_cfg.action_interface != env_config.action_interface:
        raise ValueError(
            f"{path} was trained with {train_cfg.action_interface} actions; the environment takes "
            f"{env_config.action_interface} actions (evaluate it on its own task)"
        )
    if train_cfg.action_mode != "normalized" or not math.isfinite(train_cfg.torque_limit):
        raise ValueError(
            f"{path} was trained on {cfg['scenario']!r} in {train_cfg.action_mode!r} action mode with torque limit "
            f"{train_cfg.torque_limit}; only models trained with normalised actions and a finite limit can be loaded"
        )
    base = None
    if cfg["mode"] == "residual":
        from . import make_policy

        # the controller acts in the model's training units: normalised by the training torque limit
        base = make_policy(
            cfg["base_policy"], make_config(env_config, action_mode="normalized", torque_limit=train_cfg.torque_limit)
        )
    return ModelPolicy(
        predict,
        obs_mean=mean,
        obs_var=var,
        clip_obs=clip_obs,
        epsilon=eps,
        base=base,
        alpha=float(cfg["alpha"]),
        observe_base_action=bool(cfg["observe_base_action"]),
        train_torque_limit=float(train_cfg.torque_limit),
        env_action_mode=env_config.action_mode,
        env_torque_limit=float(env_config.torque_limit),
        hold=int(cfg.get("residual_hold", 1)) if cfg["mode"] == "residual" else 1,
        interface=train_cfg.action_interface,
        train_velocity_limits=train_cfg.velocity_loop.limits(train_cfg.robot),
        env_velocity_limits=env_config.velocity_loop.limits(env_config.robot),
    )


def _training_env_config(cfg: dict[str, Any]) -> Any:
    """The environment settings a run trained on: its task's, or its scenario's."""
    if cfg.get("task"):
        from sync_formation_env.tasks import make_task

        return make_task(cfg["task"]).config
    return make_config(cfg["scenario"])
