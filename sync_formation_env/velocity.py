"""The velocity-command action interface: ``(v, ω)`` commands tracked by an inner wheel-torque loop.

Real robot stacks command a mobile base with velocities (ROS's ``cmd_vel``) at tens of Hz; the base's
firmware turns them into wheel torques at a much higher rate. With ``action_interface="velocity"``
the policy's action is such a command and this module is that firmware, run at every physics step
``dt`` underneath the (coarser) control step. The torque physics, constraint forces, slip, actuator
lag and the torque limit all stay exactly as with torque actions.

The inner loop (a proportional loop with model-based decoupling) asks for the accelerations
``a_v = k (v_c − v)`` and ``a_ω = k (ω_c − ω)`` and produces them through the reduced dynamics of the
*nominal* robot (the firmware knows the catalogue parameters, not the randomised ones)::

    τ_R = (r/2)(M_v a_v + M_ω a_ω / b),   τ_L = (r/2)(M_v a_v − M_ω a_ω / b)
    M_v = m + 2 I_w/r²,   M_ω = I + 2 b² I_w/r²

so that, unsaturated and without mismatch, ``v`` and ``ω`` approach their commands as first-order
lags of time constant ``1/k`` (``bandwidth`` k = 20 1/s: 95 % of a step in 3/k = 0.15 s, sampled
with ``k·dt = 0.1``). When a wheel would exceed ``τ_max`` both wheel torques are scaled by the same
factor, which keeps the ratio between the forward and turning effort (clipping each wheel alone would
rotate it). Commands are limited to ``|v_c| <= max_speed`` and ``|ω_c| <= max_yaw_rate``; the
default ``max_yaw_rate`` is ``max_speed / b`` — the turn on the spot at which a wheel rim moves at
``max_speed`` (4 rad/s for the default robot and 3 m/s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._validate import check_positive
from .dynamics import OMEGA, V
from .params import PhysicalParams, RobotParams

__all__ = ["VelocityLoopSpec", "ACTION_INTERFACES", "velocity_loop_torque"]

ACTION_INTERFACES = ("torque", "velocity")


@dataclass(frozen=True)
class VelocityLoopSpec:
    """Settings of the inner velocity loop (used only with ``action_interface="velocity"``).

    :param max_speed: ``v_max`` [m/s], the largest forward/backward speed command (> 0).
    :param max_yaw_rate: ``ω_max`` [rad/s], the largest yaw-rate command (> 0), or ``None`` (default):
        ``max_speed / b`` with the robot's largest half axle ``b``.
    :param bandwidth: ``k`` [1/s], the inverse time constant of the loop (> 0, at most ``1/dt``).
    """

    max_speed: float = 3.0
    max_yaw_rate: float | None = None
    bandwidth: float = 20.0

    def __post_init__(self) -> None:
        for name in ("max_speed", "bandwidth"):
            check_positive(f"velocity_loop.{name}", getattr(self, name))
        if self.max_yaw_rate is not None:
            check_positive("velocity_loop.max_yaw_rate (or None)", self.max_yaw_rate)

    def limits(self, robot: RobotParams) -> tuple[float, float]:
        """``(v_max [m/s], ω_max [rad/s])`` for ``robot``."""
        w = self.max_yaw_rate
        if w is None:
            w = self.max_speed / float(np.max(np.asarray(robot.half_axle, dtype=float)))
        return float(self.max_speed), float(w)


def velocity_loop_torque(
    state: np.ndarray, command: np.ndarray, nominal: PhysicalParams, bandwidth: float, torque_limit: float
) -> np.ndarray:
    """Wheel torques ``(B, N, 2)`` [N·m] that drive ``(v, ω)`` toward ``command`` (formulas in the module doc).

    :param state: robot states ``(B, N, 5)``.
    :param command: ``(v_c, ω_c)`` per robot ``(B, N, 2)`` [m/s, rad/s], already within the limits.
    :param nominal: the nominal robot parameters, arrays ``(B, N)``.
    :param bandwidth: the loop gain ``k`` [1/s].
    :param torque_limit: ``τ_max`` per wheel [N·m] (``inf``: no limit).
    """
    a_v = bandwidth * (command[..., 0] - state[..., V])
    a_w = bandwidth * (command[..., 1] - state[..., OMEGA])
    force = nominal.mass_eff * a_v
    turn = nominal.inertia_eff * a_w / nominal.b
    half_r = 0.5 * nominal.r
    torque = np.stack((half_r * (force + turn), half_r * (force - turn)), axis=-1)
    if math.isfinite(torque_limit):
        peak = np.max(np.abs(torque), axis=-1, keepdims=True)
        torque = torque * np.minimum(1.0, torque_limit / np.maximum(peak, 1e-300))
    return torque
