"""Per-robot reward (see :class:`~sync_formation_env.config.RewardWeights`)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .config import RewardWeights
from .errors import FormationErrors

__all__ = ["RewardTerms", "compute_reward", "worst_reward_where_non_finite", "NON_FINITE_TERM_REWARD"]

#: each weighted term of a robot whose environment's state is not finite (and any term that
#: overflowed to −inf or NaN): the worst reward, a large finite negative value, never 0 (the best)
NON_FINITE_TERM_REWARD = -1e6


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


def worst_reward_where_non_finite(terms: RewardTerms, state_finite: np.ndarray, w: RewardWeights) -> RewardTerms:
    """Give a diverged environment the worst reward; keep every reward finite.

    In environments whose state is not finite (``state_finite[b]`` false) every term with a non-zero
    weight becomes :data:`NON_FINITE_TERM_REWARD` for every robot (a term with weight 0 stays 0).
    Elsewhere a term that overflowed (−inf, or NaN from ``0·inf``) becomes ``NON_FINITE_TERM_REWARD``
    too. Finite terms of finite states are returned unchanged (the same arrays, no copy).

    :param terms: the weighted terms, ``(B, N)`` each.
    :param state_finite: ``(B,)`` bool, whether each environment's physical state is finite.
    :param w: the reward weights.
    """
    if np.all(state_finite) and all(np.isfinite(np.add.reduce(t.reshape(-1))) for t in terms):
        return terms  # the common case: nothing to do
    parts = []
    for term, weight in zip(terms[1:], (w.position, w.sync, w.effort), strict=True):
        t = np.where(np.isfinite(term), term, NON_FINITE_TERM_REWARD)
        t[~state_finite] = NON_FINITE_TERM_REWARD if weight != 0 else 0.0
        parts.append(t)
    total = parts[0] + parts[1] + parts[2]
    total = np.where(np.isfinite(total), total, 3 * NON_FINITE_TERM_REWARD)  # finite parts whose sum overflowed
    return RewardTerms(total, *parts)
