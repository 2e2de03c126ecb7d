"""Per-robot reward (see :class:`~sync_formation_env.config.RewardWeights`)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .config import RewardWeights
from .errors import FormationErrors

__all__ = ["RewardTerms", "compute_reward"]


class RewardTerms(NamedTuple):
    """Each term already weighted and signed (<= 0), shape ``(B, N)``; ``total`` is their sum."""

    total: np.ndarray
    position: np.ndarray
    sync: np.ndarray
    effort: np.ndarray


def compute_reward(err: FormationErrors, torque: np.ndarray, w: RewardWeights) -> RewardTerms:
    """``r_i = −(w_pos‖e_i‖² + w_sync·½(‖ε_i‖² + ‖ε_{i−1}‖²) + w_eff·½‖τ_i/τ_ref‖²)``."""
    e, eps = err.e, err.sync
    pos_sq = e[..., 0] * e[..., 0] + e[..., 1] * e[..., 1]  # = np.sum(e * e, axis=-1), bit for bit, faster
    sync_sq = eps[..., 0] * eps[..., 0] + eps[..., 1] * eps[..., 1]
    tau_r = torque[..., 0] / w.effort_reference_torque
    tau_l = torque[..., 1] / w.effort_reference_torque
    position = -w.position * pos_sq
    pair = sync_sq.copy()  # ‖ε_i‖² + ‖ε_{i−1}‖²: shift the flat array by one robot, then fix the wrap
    pair.reshape(-1)[1:] += sync_sq.reshape(-1)[:-1]
    np.add(sync_sq[:, 0], sync_sq[:, -1], out=pair[:, 0])
    sync = -w.sync * 0.5 * pair
    effort = -w.effort * 0.5 * (tau_r * tau_r + tau_l * tau_l)
    return RewardTerms(position + sync + effort, position, sync, effort)
