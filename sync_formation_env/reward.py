"""Per-robot reward (see :class:`~sync_formation_env.config.RewardWeights`)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .config import RewardWeights
from .errors import FormationErrors, ring_prev

__all__ = ["RewardTerms", "compute_reward"]


class RewardTerms(NamedTuple):
    """Each term already weighted and signed (<= 0), shape ``(B, N)``; ``total`` is their sum."""

    total: np.ndarray
    position: np.ndarray
    sync: np.ndarray
    effort: np.ndarray


def compute_reward(err: FormationErrors, torque: np.ndarray, w: RewardWeights) -> RewardTerms:
    """``r_i = −(w_pos‖e_i‖² + w_sync·½(‖ε_i‖² + ‖ε_{i−1}‖²) + w_eff·½‖τ_i/τ_ref‖²)``."""
    pos_sq = np.sum(err.e * err.e, axis=-1)
    sync_sq = np.sum(err.sync * err.sync, axis=-1)
    tau = torque / w.effort_reference_torque
    position = -w.position * pos_sq
    sync = -w.sync * 0.5 * (sync_sq + ring_prev(sync_sq))
    effort = -w.effort * 0.5 * np.sum(tau * tau, axis=-1)
    return RewardTerms(position + sync + effort, position, sync, effort)
