"""The heading-reversal symmetry of the differential-drive robot, written out for learners.

A differential-drive robot whose axle midpoint is the tracked point moves the same way facing ``θ``
and driving forwards at ``v`` as facing ``θ + π`` and driving backwards at ``−v``. The map

    M:  (x, y, θ, v, ω)  ->  (x, y, θ + π, −v, ω)

sends a state to a physically different one (the robot turned round) whose world motion, position
error, synchronisation error and reward are the same; the action that keeps the two in step is

    velocity interface:  (v_c, ω_c)  ->  (−v_c, ω_c)
    torque interface:    (τ_R, τ_L)  ->  (−τ_L, −τ_R)

(the reduced dynamics, SPEC §1, and the velocity loop see ``τ_R + τ_L`` and ``v`` change sign and
``τ_R − τ_L`` and ``ω`` keep it). In the observation (:data:`~sync_formation_env.observation.OBS_NAMES`) M
changes the sign of the forward speed, of ``cos θ, sin θ`` and of every body-frame vector (the body
axes turn round with the robot); yaw rate, shape-frame synchronisation errors, coupling parameters,
shape power and time keep theirs: :func:`mirror_observation_signs`. With limited grip the skid
velocity (along the left normal, which turns round too) changes sign as well.

So for a task that has the symmetry, an optimal policy can be chosen equivariant,
``π(M o) = M_a π(o)``, and its value function invariant: a learner that is built that way learns to
drive backwards from what it learns driving forwards (``training.sb3.mirror_policy``). The symmetry is
exact where every robot's two wheels are alike and nothing marks the robot's front: the dynamics,
the velocity loop, the torque limit, per-robot parameter mismatch, external forces (world frame) and
limited grip (a lateral force limit) keep it. It is exact in distribution, not sample by sample,
with sensor noise (the noise draws differ); options that keep a state per wheel (motor lag, control
delay) keep it when that state is swapped between the wheels as the torques are, which the map here
does not do. ``tests/test_symmetry.py`` checks the map on the tasks' physics step by step.
"""

from __future__ import annotations

import numpy as np

from .dynamics import STATE_DIM, THETA, V
from .observation import OBS_DIM, OBS_INDEX
from .velocity import ACTION_INTERFACES

__all__ = [
    "MIRROR_FLIPPED_OBSERVATIONS",
    "mirror_observation_signs",
    "mirror_action_matrix",
    "mirror_state",
    "mirror_observation",
    "mirror_action",
]

#: the observation columns whose sign M changes (the rest keep it)
MIRROR_FLIPPED_OBSERVATIONS: tuple[str, ...] = (
    "v", "cos_theta", "sin_theta", "e_fwd", "e_lat", "e_dot_fwd", "e_dot_lat",
    "qd_dot_fwd", "qd_dot_lat", "qd_ddot_fwd", "qd_ddot_lat",
)  # fmt: skip


def mirror_observation_signs() -> np.ndarray:
    """``(OBS_DIM,)`` float32 of ±1: the mirrored observation is ``signs * obs`` (the columns of :data:`MIRROR_FLIPPED_OBSERVATIONS` −1)."""
    signs = np.ones(OBS_DIM, dtype=np.float32)
    signs[[OBS_INDEX[n] for n in MIRROR_FLIPPED_OBSERVATIONS]] = -1.0
    return signs


def mirror_action_matrix(interface: str) -> np.ndarray:
    """The ``(2, 2)`` signed permutation ``M_a`` with ``a' = M_a a`` (its own inverse) for an action interface.

    :param interface: ``"velocity"`` (``(v_c, ω_c)``) or ``"torque"`` (``(τ_R, τ_L)``).
    :raises ValueError: another interface.
    """
    if interface == "velocity":
        return np.array([[-1.0, 0.0], [0.0, 1.0]])
    if interface == "torque":
        return np.array([[0.0, -1.0], [-1.0, 0.0]])
    raise ValueError(f"interface must be one of {ACTION_INTERFACES}, got {interface!r}")


def mirror_state(state: np.ndarray) -> np.ndarray:
    """Each robot turned round: ``θ + π`` (wrapped to ``(−π, π]``) and ``−v``; a new array of the same shape ``(..., 5)``.

    :raises ValueError: the last axis is not the robot state's 5.
    """
    s = np.array(state, dtype=np.float64, copy=True)
    if s.shape[-1:] != (STATE_DIM,):
        raise ValueError(f"robot states have {STATE_DIM} entries on their last axis, got shape {s.shape}")
    s[..., THETA] = np.pi - np.mod(np.pi - (s[..., THETA] + np.pi), 2.0 * np.pi)
    s[..., V] = -s[..., V]
    return s


def mirror_observation(obs: np.ndarray) -> np.ndarray:
    """``M o`` for observations of shape ``(..., OBS_DIM)`` (a new array, same dtype).

    :raises ValueError: the last axis is not the observation's :data:`~sync_formation_env.observation.OBS_DIM`.
    """
    o = np.asarray(obs)
    if o.shape[-1:] != (OBS_DIM,):
        raise ValueError(f"observations have {OBS_DIM} entries on their last axis, got shape {o.shape}")
    return (o * mirror_observation_signs()).astype(o.dtype, copy=False)


def mirror_action(action: np.ndarray, interface: str) -> np.ndarray:
    """``M_a a`` for actions of shape ``(..., 2)`` of ``interface`` (normalised or physical alike: the limits are symmetric).

    :raises ValueError: an unknown interface, or a last axis other than 2.
    """
    m = mirror_action_matrix(interface)
    a = np.asarray(action, dtype=np.float64)
    if a.shape[-1:] != (2,):
        raise ValueError(f"actions have 2 entries on their last axis, got shape {a.shape}")
    return a @ m.T
