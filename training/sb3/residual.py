"""Residual composition and the residual hold, shared by training and evaluation.

A residual policy acts on top of an analytic base policy:

    a = clip(a_base + alpha · a_res, low, high),     a_res ∈ [−1, 1]²

``a_base`` comes from the base policy (the synchronous controller) evaluated on the same observation;
``alpha`` is a fraction of the action box (the torque limit in normalised units). With ``a_res = 0``
the result is exactly the base policy's action. The learned policy may also observe ``a_base``
(:func:`augment_observation`).

Training applies them in :class:`training.sb3.residual_env.ResidualBatchedEnv`, evaluation in
:class:`training.sb3.model_policy.ModelPolicy` (a trained model as a policy): one implementation, so a model
sees the same actions and the same hold phase in both.
"""

from __future__ import annotations

import numpy as np

__all__ = ["compose_residual", "augment_observation", "ResidualHold", "OBS_RMS_FILE"]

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

    One implementation for training (:class:`training.sb3.residual_env.ResidualBatchedEnv`) and
    evaluation (:class:`training.sb3.model_policy.ModelPolicy`), so a model sees the same phase in both.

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
