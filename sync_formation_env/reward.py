"""Per-robot reward (see :class:`~sync_formation_env.config.RewardWeights` for both kinds)."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .config import RewardWeights
from .errors import FormationErrors

__all__ = ["RewardTerms", "compute_reward", "termination_penalty"]

_FAR_DEFAULT = 10.0  # [m] far-field distance of the bounded reward when the error bound is off


class RewardTerms(NamedTuple):
    """Each term already weighted and signed (<= 0), shape ``(B, N)``; ``total`` is their sum.

    ``termination`` is the termination penalty (0 except at a termination with
    ``termination_penalty`` on); it is added by the engine, which knows the steps left.
    """

    total: np.ndarray
    position: np.ndarray
    sync: np.ndarray
    effort: np.ndarray
    termination: np.ndarray


def _rho(sq: np.ndarray, scale: float) -> np.ndarray:
    """``1 − exp(−x²/σ²)`` from ``x²``."""
    return -np.expm1(-sq / (scale * scale))


def compute_reward(
    err: FormationErrors, torque: np.ndarray, w: RewardWeights, far_distance: float = math.inf
) -> RewardTerms:
    """The weighted reward terms of one step (formulas: :class:`~sync_formation_env.config.RewardWeights`).

    :param err: the formation errors, ``e`` and ``sync`` ``(B, N, 2)``.
    :param torque: wheel torques applied ``(B, N, 2)`` [N·m].
    :param w: the reward settings.
    :param far_distance: ``d`` of the bounded far-field term [m] (the error bound; ``inf``: 10 m).
    """
    e, eps = err.e, err.sync
    pos_sq = e[..., 0] * e[..., 0] + e[..., 1] * e[..., 1]  # = np.sum(e * e, axis=-1), bit for bit, faster
    sync_sq = eps[..., 0] * eps[..., 0] + eps[..., 1] * eps[..., 1]
    tau_r = torque[..., 0] / w.effort_reference_torque
    tau_l = torque[..., 1] / w.effort_reference_torque
    pair = sync_sq.copy()  # ‖ε_i‖² + ‖ε_{i−1}‖²: shift the flat array by one robot, then fix the wrap
    pair.reshape(-1)[1:] += sync_sq.reshape(-1)[:-1]
    np.add(sync_sq[:, 0], sync_sq[:, -1], out=pair[:, 0])
    effort_sq = 0.5 * (tau_r * tau_r + tau_l * tau_l)
    if w.kind == "quadratic":
        position = -w.position * pos_sq
        sync = -w.sync * 0.5 * pair
        effort = -w.effort * effort_sq
    else:
        d = far_distance if math.isfinite(far_distance) else _FAR_DEFAULT
        sync_mean_sq = 0.5 * pair
        position = -w.position * (_rho(pos_sq, w.position_scale) + w.far_field * np.minimum(np.sqrt(pos_sq) / d, 1.0))
        sync = -w.sync * (_rho(sync_mean_sq, w.sync_scale) + w.far_field * np.minimum(np.sqrt(sync_mean_sq) / d, 1.0))
        effort = -w.effort * np.minimum(effort_sq, 1.0)
    return RewardTerms(position + sync + effort, position, sync, effort, np.zeros_like(position))


def termination_penalty(w: RewardWeights, steps_left: np.ndarray, terminated: np.ndarray) -> np.ndarray:
    """``(B,)``: the penalty of each environment's step, ``worst_step_reward · steps_left`` where it terminated.

    :param w: the reward settings (``termination_penalty`` on, bounded kind).
    :param steps_left: control steps left in each episode after this step ``(B,)``.
    :param terminated: which environments terminated this step ``(B,)``.
    """
    return np.where(terminated, w.worst_step_reward() * np.maximum(steps_left, 0), 0.0)
