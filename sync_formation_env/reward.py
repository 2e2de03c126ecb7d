"""Per-robot reward (see :class:`~sync_formation_env.config.RewardWeights` for both kinds)."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .config import RewardWeights
from .errors import FormationErrors

__all__ = [
    "RewardTerms", "compute_reward", "termination_penalty", "worst_reward_where_non_finite", "NON_FINITE_TERM_REWARD",
]  # fmt: skip

_FAR_DEFAULT = 10.0  # [m] far-field distance of the bounded reward when the error bound is off

#: each weighted term of the quadratic reward of a robot whose environment's state is not finite (and
#: any term that overflowed to −inf or NaN): the worst reward, a large finite negative value, never 0
#: (the best). The bounded reward uses each term's own lowest value instead.
NON_FINITE_TERM_REWARD = -1e6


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


def worst_reward_where_non_finite(terms: RewardTerms, state_finite: np.ndarray, w: RewardWeights) -> RewardTerms:
    """Give a diverged environment the worst reward; keep every reward finite.

    In environments whose state is not finite (``state_finite[b]`` false) every term with a non-zero
    weight becomes its worst value for every robot (a term with weight 0 stays 0): the term's lowest
    value for the bounded reward, :data:`NON_FINITE_TERM_REWARD` for the quadratic one. Elsewhere a
    term that overflowed (−inf, or NaN from ``0·inf``) becomes that worst value too. Finite terms of
    finite states are returned unchanged (the same arrays, no copy). The termination term is kept.

    :param terms: the weighted terms, ``(B, N)`` each.
    :param state_finite: ``(B,)`` bool, whether each environment's physical state is finite.
    :param w: the reward weights.
    """
    if np.all(state_finite) and all(np.isfinite(np.add.reduce(t.reshape(-1))) for t in terms):
        return terms  # the common case: nothing to do
    if w.kind == "bounded":
        worst = (-w.position * (1 + w.far_field), -w.sync * (1 + w.far_field), -w.effort)
    else:
        worst = (NON_FINITE_TERM_REWARD,) * 3
    parts = []
    for term, weight, low in zip((terms.position, terms.sync, terms.effort), (w.position, w.sync, w.effort), worst,
                                 strict=True):  # fmt: skip
        t = np.where(np.isfinite(term), term, low)
        t[~state_finite] = low if weight != 0 else 0.0
        parts.append(t)
    total = parts[0] + parts[1] + parts[2]
    total = np.where(np.isfinite(total), total, sum(worst))  # finite parts whose sum overflowed
    return RewardTerms(total, *parts, terms.termination)
