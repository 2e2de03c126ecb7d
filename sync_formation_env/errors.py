"""Tracking and synchronisation errors (SPEC §3), batched over ``(B, N)``.

    e_i = q_i^d − q_i                         position error (world frame)
    ε_i = c_i e_i − c_{i+1} e_{i+1}           synchronisation error with the next ring neighbour

Indices are taken modulo N (a ring). The coupled error ``E_i`` and the controller's ``u_i``, ``r_i``
involve an integral and gains: they belong to the controller (``baselines``), not to the engine.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .dynamics import THETA, V
from .formation import FormationTargets

__all__ = ["FormationErrors", "compute_errors", "ring_next", "ring_prev"]


def ring_next(x: np.ndarray) -> np.ndarray:
    """``x[:, (i + 1) mod N]`` along the robot axis (axis 1)."""
    out = np.empty_like(x)
    out[:, :-1] = x[:, 1:]
    out[:, -1] = x[:, 0]
    return out


def ring_prev(x: np.ndarray) -> np.ndarray:
    """``x[:, (i − 1) mod N]`` along the robot axis (axis 1)."""
    out = np.empty_like(x)
    out[:, 1:] = x[:, :-1]
    out[:, 0] = x[:, -1]
    return out


def _minus_next(x: np.ndarray) -> np.ndarray:
    """``x[:, i] − x[:, (i + 1) mod N]`` for a contiguous ``(B, N, 2)`` array.

    The flat array is shifted by one robot (fast, contiguous); the entries that wrapped into the next
    environment are then overwritten with the ring's closing term.
    """
    out = np.empty_like(x)
    flat, out_flat, k = x.reshape(-1), out.reshape(-1), x.shape[-1]
    np.subtract(flat[:-k], flat[k:], out=out_flat[:-k])
    np.subtract(x[:, -1], x[:, 0], out=out[:, -1])
    return out


class FormationErrors(NamedTuple):
    """Errors of every robot, shapes ``(B, N, 2)`` in the world frame."""

    e: np.ndarray  #: position error e_i [m]
    e_dot: np.ndarray  #: ė_i [m/s]
    ce: np.ndarray  #: c_i e_i (scaled error) [m]
    ce_dot: np.ndarray  #: d/dt (c_i e_i) [m/s]
    sync: np.ndarray  #: ε_i = c_i e_i − c_{i+1} e_{i+1} [m]
    sync_dot: np.ndarray  #: ε̇_i [m/s]
    q_dot: np.ndarray  #: the robot's world velocity q̇_i = v (cos θ, sin θ) [m/s]


def compute_errors(
    state: np.ndarray, targets: FormationTargets, *, lateral_velocity: np.ndarray | None = None
) -> FormationErrors:
    """Position and synchronisation errors and their rates.

    :param state: robot states ``(B, N, 5)``.
    :param targets: the formation evaluated at the same times.
    :param lateral_velocity: skid velocity ``u`` ``(B, N)`` [m/s] when the robots can slip
        (:mod:`~sync_formation_env.slip`); then ``q̇ = v h + u n``. ``None``: no slip, ``q̇ = v h``.
    """
    theta = state[..., THETA]
    v = state[..., V]
    q_dot = np.empty(v.shape + (2,))
    np.multiply(v, np.cos(theta), out=q_dot[..., 0])
    np.multiply(v, np.sin(theta), out=q_dot[..., 1])
    if lateral_velocity is not None:
        q_dot[..., 0] -= lateral_velocity * np.sin(theta)
        q_dot[..., 1] += lateral_velocity * np.cos(theta)
    e = np.empty_like(q_dot)
    np.subtract(targets.q[..., 0], state[..., 0], out=e[..., 0])
    np.subtract(targets.q[..., 1], state[..., 1], out=e[..., 1])
    e_dot = targets.q_dot - q_dot
    ce = targets.c * e
    ce_dot = targets.c_dot * e
    ce_dot += targets.c * e_dot
    sync = _minus_next(ce)
    sync_dot = _minus_next(ce_dot)
    return FormationErrors(e, e_dot, ce, ce_dot, sync, sync_dot, q_dot)
