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
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["compose_residual", "augment_observation", "ModelPolicy", "load_model_policy", "OBS_RMS_FILE"]

OBS_RMS_FILE = "obs_rms.npz"  #: observation statistics saved beside the model (VecNormalize's)


def compose_residual(a_base: np.ndarray, a_res: np.ndarray, alpha: float, low: float, high: float) -> np.ndarray:
    """``clip(a_base + alpha · clip(a_res, −1, 1), low, high)``, float32, shape ``(B, N, 2)``."""
    a = a_base.astype(np.float64) + alpha * np.clip(np.asarray(a_res, dtype=np.float64), -1.0, 1.0)
    return np.clip(a, low, high).astype(np.float32)


def augment_observation(obs: np.ndarray, a_base: np.ndarray) -> np.ndarray:
    """Append the base action to each robot's observation: ``(B, N, D) → (B, N, D + 2)``, float32."""
    return np.concatenate([obs, a_base.astype(np.float32)], axis=-1)


class ModelPolicy:
    """A trained stable-baselines3 model as a :class:`baselines` policy (batched over ``(B, N)``).

    :param predict: maps a ``(B·N, D')`` float32 array of normalised observations to ``(B·N, 2)`` actions
        in ``[−1, 1]`` (deterministic).
    :param obs_mean, obs_var, clip_obs, epsilon: the observation normalisation used in training
        (``None`` mean: no normalisation).
    :param base: the base policy for residual models (``None`` for models trained from scratch).
    :param alpha: residual scale.
    :param observe_base_action: whether the model observes ``a_base``.
    :param action_low, action_high: the environment's action box.
    :param hold: residual models: a new residual every ``hold`` steps, held in between (as in training).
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
        action_low: float,
        action_high: float,
        hold: int = 1,
    ) -> None:
        if isinstance(hold, bool) or not isinstance(hold, int) or hold < 1:
            raise ValueError(f"hold must be an integer >= 1, got {hold!r}")
        self.hold = hold
        self._calls = np.zeros(0, dtype=np.int64)  # calls since each environment's reset
        self._a_res = np.zeros((0, 0, 2))
        self._predict = predict
        self._mean, self._var, self._clip, self._eps = obs_mean, obs_var, clip_obs, epsilon
        self.base = base
        self.alpha = alpha
        self.observe_base_action = observe_base_action
        self.low, self.high = action_low, action_high

    def reset(self, batch_size: int, env_ids: np.ndarray | None = None) -> None:
        if self.base is not None:
            self.base.reset(batch_size, env_ids)
        if self._calls.shape[0] != batch_size or env_ids is None:
            self._calls = np.zeros(batch_size, dtype=np.int64)
        else:
            self._calls[np.asarray(env_ids, dtype=np.int64)] = 0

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
        if self._calls.shape[0] != B:
            self._calls = np.zeros(B, dtype=np.int64)
        if self._a_res.shape[:2] != (B, N):
            self._a_res = np.zeros((B, N, 2))
        fresh = self._calls % self.hold == 0  # a new residual every `hold` steps of each environment
        if fresh.any():
            new = np.asarray(self._predict(self._normalise(x.reshape(B * N, -1)))).reshape(B, N, 2)
            self._a_res[fresh] = new[fresh]
        self._calls += 1
        a = self._a_res
        if a_base is not None:
            return compose_residual(a_base, a, self.alpha, self.low, self.high)
        return np.clip(a * self.high, self.low, self.high).astype(np.float32)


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
    base = None
    if cfg["mode"] == "residual":
        from . import make_policy

        base = make_policy(cfg["base_policy"], env_config)
    low = -1.0 if env_config.action_mode == "normalized" else -env_config.torque_limit
    high = -low
    return ModelPolicy(
        predict,
        obs_mean=mean,
        obs_var=var,
        clip_obs=clip_obs,
        epsilon=eps,
        base=base,
        alpha=float(cfg["alpha"]),
        observe_base_action=bool(cfg["observe_base_action"]),
        action_low=low,
        action_high=high,
        hold=int(cfg.get("residual_hold", 1)) if cfg["mode"] == "residual" else 1,
    )
