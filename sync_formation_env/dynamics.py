"""Reduced Lagrangian dynamics of the nonholonomic WMR (SPEC §1), batched and pure.

State per robot, last axis of an array of shape ``(B, N, 5)``: ``(x, y, θ, v, ω)`` — position of the
axle midpoint [m], heading [rad], forward speed [m/s], yaw rate [rad/s]. Inputs: wheel torques
``(τ_R, τ_L)`` [N·m], shape ``(B, N, 2)``, held constant over a step (zero-order hold).

The no-side-slip and rolling constraints are built into the state: the world velocity is always
``v·(cos θ, sin θ)``, so the robot cannot move sideways. The constraint forces that enforce this
(the Lagrange multipliers) are available in closed form from :func:`lagrange_multipliers`.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from .params import PhysicalParams

__all__ = [
    "STATE_DIM",
    "X",
    "Y",
    "THETA",
    "V",
    "OMEGA",
    "INTEGRATORS",
    "accelerations",
    "derivative",
    "integrate",
    "lagrange_multipliers",
    "saturate",
]

STATE_DIM = 5
X, Y, THETA, V, OMEGA = range(STATE_DIM)
INTEGRATORS = ("rk4", "euler")
Integrator = Literal["rk4", "euler"]


def saturate(torque: np.ndarray, torque_limit: float | np.ndarray) -> np.ndarray:
    """Clip each wheel torque to ``±torque_limit`` (``inf`` disables the limit)."""
    return np.clip(torque, -torque_limit, torque_limit)


def accelerations(torque: np.ndarray, p: PhysicalParams) -> tuple[np.ndarray, np.ndarray]:
    """Forward and yaw accelerations from wheel torques.

    ``(m + 2 I_w/r²) v̇ = (τ_R + τ_L)/r`` and ``(I + 2 b² I_w/r²) ω̇ = b (τ_R − τ_L)/r``.

    :param torque: wheel torques ``(τ_R, τ_L)``, shape ``(B, N, 2)`` [N·m].
    :returns: ``(v̇, ω̇)``, each of shape ``(B, N)``.
    """
    tau_r = torque[..., 0]
    tau_l = torque[..., 1]
    v_dot = (tau_r + tau_l) / (p.r * p.mass_eff)
    w_dot = p.b * (tau_r - tau_l) / (p.r * p.inertia_eff)
    return v_dot, w_dot


def derivative(state: np.ndarray, v_dot: np.ndarray, w_dot: np.ndarray) -> np.ndarray:
    """Time derivative of the state ``(ẋ, ẏ, θ̇, v̇, ω̇)``, shape ``(B, N, 5)``."""
    out = np.empty_like(state)
    theta = state[..., THETA]
    v = state[..., V]
    out[..., X] = v * np.cos(theta)
    out[..., Y] = v * np.sin(theta)
    out[..., THETA] = state[..., OMEGA]
    out[..., V] = v_dot
    out[..., OMEGA] = w_dot
    return out


def _step_rk4(state: np.ndarray, v_dot: np.ndarray, w_dot: np.ndarray, dt: float) -> np.ndarray:
    """One classic RK4 step, written per state component.

    Bit for bit the same numbers as ``state + dt/6·(k1 + 2 k2 + 2 k3 + k4)`` with the ``k`` from
    :func:`derivative`: the stage values are formed with the same operations in the same order, but
    only those that feed a derivative are computed (the stage positions never do, and ``v``, ``ω``
    of stages 2 and 3 coincide), which saves most of the array traffic.
    """
    h = 0.5 * dt
    theta, v, w = state[..., THETA], state[..., V], state[..., OMEGA]
    v2 = v + h * v_dot  # speed of stages 2 and 3
    w2 = w + h * w_dot  # yaw rate of stages 2 and 3
    v4 = v + dt * v_dot
    w4 = w + dt * w_dot
    th2 = theta + h * w
    th3 = theta + h * w2
    th4 = theta + dt * w2
    sixth = dt / 6.0
    out = np.empty_like(state)
    tmp = np.empty_like(v2)
    for comp, trig in ((X, np.cos), (Y, np.sin)):
        acc = trig(theta)
        acc *= v  # k1
        for vel, ang, weight in ((v2, th2, 2.0), (v2, th3, 2.0), (v4, th4, 1.0)):
            trig(ang, out=tmp)
            tmp *= vel
            if weight != 1.0:
                tmp *= weight
            acc += tmp
        acc *= sixth
        np.add(state[..., comp], acc, out=out[..., comp])
    acc = w + 2.0 * w2
    acc += 2.0 * w2
    acc += w4
    acc *= sixth
    np.add(theta, acc, out=out[..., THETA])
    for comp, rate in ((V, v_dot), (OMEGA, w_dot)):
        acc = rate + 2.0 * rate
        acc += 2.0 * rate
        acc += rate
        acc *= sixth
        np.add(state[..., comp], acc, out=out[..., comp])
    return out


def _step_euler(state: np.ndarray, v_dot: np.ndarray, w_dot: np.ndarray, dt: float) -> np.ndarray:
    return state + dt * derivative(state, v_dot, w_dot)


_STEPPERS = {"rk4": _step_rk4, "euler": _step_euler}


def integrate(
    state: np.ndarray,
    torque: np.ndarray,
    p: PhysicalParams,
    dt: float,
    n_steps: int = 1,
    integrator: Integrator = "rk4",
) -> np.ndarray:
    """Advance the state by ``n_steps`` physics steps of ``dt`` with the torques held constant.

    :param state: shape ``(B, N, 5)``.
    :param torque: applied (already saturated) wheel torques, shape ``(B, N, 2)`` [N·m].
    :param p: resolved robot parameters, arrays of shape ``(B, N)``.
    :param dt: physics step [s].
    :param n_steps: number of physics steps (frame skip).
    :param integrator: ``"rk4"`` (classic 4th order) or ``"euler"`` (explicit, 1st order).
    :returns: the new state, a new array.
    """
    step = _STEPPERS[integrator]
    v_dot, w_dot = accelerations(torque, p)
    for _ in range(n_steps):
        state = step(state, v_dot, w_dot, dt)
    return state


def lagrange_multipliers(
    state: np.ndarray, torque: np.ndarray, v_dot: np.ndarray, w_dot: np.ndarray, p: PhysicalParams
) -> np.ndarray:
    """Constraint forces ``(λ1, λ2, λ3)`` [N], shape ``(B, N, 3)``.

    ``λ1 = m v ω`` is the lateral force that prevents side slip; ``λ2``, ``λ3`` are the right and left
    wheel–ground traction forces, ``λ2 = (τ_R − I_w (v̇ + b ω̇)/r)/r`` and
    ``λ3 = (τ_L − I_w (v̇ − b ω̇)/r)/r``. The body's net force is ``(λ2 + λ3) h + λ1 n``.
    """
    out = np.empty(state.shape[:-1] + (3,), dtype=float)
    out[..., 0] = p.m * state[..., V] * state[..., OMEGA]
    out[..., 1] = (torque[..., 0] - p.wheel_inertia * (v_dot + p.b * w_dot) / p.r) / p.r
    out[..., 2] = (torque[..., 1] - p.wheel_inertia * (v_dot - p.b * w_dot) / p.r) / p.r
    return out
