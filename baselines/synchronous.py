"""The synchronous controller of Sun et al. (2009) / Sanhoury et al. (2012), SPEC §3–§4, batched.

For robot i (world frame, diagonal gains applied per axis; ``Δε_i = ε_i − ε_{i−1}``)::

    E_i = c_i e_i + β ∫ Δε_i dt                    (the controller's only state: the integral)
    u_i = c_i q̇_i^d + ċ_i e_i + β Δε_i + Λ E_i,    r_i = u_i − c_i q̇_i
    f_i = m c_i⁻¹ (u̇_i − ċ_i q̇_i) + K_r c_i⁻¹ r_i + c_i⁻¹ K_ε Δε_i

Every term comes from robot i's own observation (its errors, ε_i with robot i+1, ε_{i−1} with robot
i−1, and their rates), so the controller is decentralised over the ring. A differential-drive robot
cannot produce ``f_i`` (only its component along the heading), so the force is *realised*:

* ``heading`` (the paper's): push ``F = f_i·h_i`` along the heading and steer with the computed-torque
  law ``ω̇ = θ̈^d + k_v(θ̇^d − ω) + k_p wrap(θ^d − θ)`` toward ``θ^d``, the direction of the desired
  position. Degenerate cases: ``θ^d`` is undefined at ``e_i = 0``: the steering terms are blended by
  ``w = ‖e‖²/(‖e‖² + δ²)`` (``δ = hold_radius``) into pure yaw damping ``−k_v ω``, i.e. the heading is
  held near zero error. ``θ^d`` flips by π when the target is passed: with ``reverse=True`` (default)
  the robot faces the target with its back and drives backwards whenever the target lies behind it
  (switching with a hysteresis of ``reverse_hysteresis`` rad so that it does not chatter at 90°).
* ``offaxle``: assign the acceleration ``f_i/m`` to the point ``p = q + L h`` ahead of the axle,
  which is exactly possible through ``(v̇, ω̇)``: ``v̇ = a·h + L ω²``, ``ω̇ = (a·n − v ω)/L``. The
  errors stay those of the axle centre ``q``.

Wheel torques follow from ``(v̇, ω̇)`` with the nominal parameters including the wheel inertia
(``τ_R = (r/2)(m_eff v̇ + I_eff ω̇ / b)``, ``τ_L = (r/2)(m_eff v̇ − I_eff ω̇ / b)``).

Saturation: the command is limited to ``±torque_limit`` per wheel *with steering priority*: the
differential part ``(τ_R − τ_L)/2`` is kept (clipped to the limit itself) and the common part
``(τ_R + τ_L)/2`` is cut to what remains, so the robot keeps turning toward its target instead of
losing its heading when the drive saturates. While robot i's command is cut, its integral is frozen
(conditional-integration anti-windup).
"""

from __future__ import annotations

import math

import numpy as np

from sync_formation_env.config import EnvConfig
from sync_formation_env.observation import OBS_INDEX, from_body

from .gains import SyncGains
from .policy import action_bounds, check_obs, reset_ids

__all__ = ["SynchronousController", "REALISATIONS"]

REALISATIONS = ("heading", "heading_force", "offaxle")

_I = OBS_INDEX


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def _pair(obs: np.ndarray, name: str) -> np.ndarray:
    k = _I[name]
    return obs[..., k : k + 2]


class SynchronousController:
    """The synchronous controller as a batched policy over ``(B, N)``.

    :param config: the environment settings: the *nominal* robot parameters ``config.robot``, the
        control step ``config.control_dt`` (the integrator's step), the torque limit and action units.
    :param gains: controller gains (:class:`SyncGains`).
    :param realisation: ``"heading"`` (the paper's) or ``"offaxle"`` (see the module docstring).
    :param reverse: heading realisation: drive backwards to a target behind the robot.
    :param hold_radius: ``δ`` [m], heading realisation: below this error the heading is held.
    :param reverse_hysteresis: [rad] hysteresis of the forward/reverse switch around ±90°.
    :param offaxle_distance: ``L`` [m] of the off-axle point (> 0).
    :param anti_windup: freeze the integral of a robot while its command saturates.
    """

    def __init__(
        self,
        config: EnvConfig,
        gains: SyncGains | None = None,
        realisation: str = "heading",
        reverse: bool = True,
        hold_radius: float = 0.02,
        reverse_hysteresis: float = 0.2,
        offaxle_distance: float = 0.3,
        anti_windup: bool = True,
    ) -> None:
        if realisation not in REALISATIONS:
            raise ValueError(f"realisation must be one of {REALISATIONS}, got {realisation!r}")
        for name, val, lo in (("hold_radius", hold_radius, 0.0), ("offaxle_distance", offaxle_distance, 0.0)):
            if not (isinstance(val, (int, float)) and math.isfinite(val) and val > lo):
                raise ValueError(f"{name} must be a finite number > {lo} m, got {val!r}")
        if not (isinstance(reverse_hysteresis, (int, float)) and 0 <= reverse_hysteresis < math.pi / 2):
            raise ValueError(f"reverse_hysteresis must be in [0, pi/2) rad, got {reverse_hysteresis!r}")
        self.config = config
        self.gains = gains if gains is not None else SyncGains()
        self.realisation = realisation
        self.reverse = bool(reverse)
        self.hold_radius = float(hold_radius)
        self.reverse_hysteresis = float(reverse_hysteresis)
        self.offaxle_distance = float(offaxle_distance)
        self.anti_windup = bool(anti_windup)
        self.force_hold = 0.05
        self.n_robots = config.n_robots
        self.dt = config.control_dt
        p = config.robot.broadcast(1, config.n_robots)
        self._m, self._inertia = p.m[0], p.inertia[0]  # (N,)
        self._m_eff, self._i_eff, self._b, self._r = p.mass_eff[0], p.inertia_eff[0], p.b[0], p.r[0]
        self._low, self._high, self._unit = action_bounds(config)
        self._beta = np.asarray(self.gains.beta)
        self._lam = np.asarray(self.gains.lam)
        self._k_r = np.asarray(self.gains.k_r)
        self._k_sync = np.asarray(self.gains.k_sync)
        self.integral = np.zeros((0, self.n_robots, 2))
        self.backwards = np.zeros((0, self.n_robots), dtype=bool)
        self.saturated = np.zeros((0, self.n_robots), dtype=bool)

    # ------------------------------------------------------------------------------------------
    def reset(self, batch_size: int, env_ids: np.ndarray | None = None) -> None:
        """Zero the integral (and the reverse flag) of ``env_ids``; a new ``batch_size`` resets all."""
        ids = reset_ids(batch_size, env_ids)
        if self.integral.shape[0] != batch_size:
            self.integral = np.zeros((batch_size, self.n_robots, 2))
            self.backwards = np.zeros((batch_size, self.n_robots), dtype=bool)
            self.saturated = np.zeros((batch_size, self.n_robots), dtype=bool)
            return
        self.integral[ids] = 0.0
        self.backwards[ids] = False
        self.saturated[ids] = False

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Actions ``(B, N, 2)`` float32 for observations ``(B, N, OBS_DIM)``; advances the integral by one step."""
        x = check_obs(obs, self.n_robots)
        if self.integral.shape[0] != x.shape[0]:
            self.reset(x.shape[0])
        torque, delta_sync = self.torques(x)
        limit = self.config.torque_limit
        torque, cut = self._limit(torque, limit)
        self.saturated = cut
        grow = ~cut[..., None] if self.anti_windup else True
        self.integral = self.integral + np.where(grow, self.dt * delta_sync, 0.0)
        return np.clip(torque / self._unit, self._low, self._high).astype(np.float32)

    # ------------------------------------------------------------------------------------------
    def desired_force(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The law's world-frame force ``f_i`` [N] and ``Δε_i`` [m], shapes ``(B, N, 2)``.

        :param obs: float64 observations ``(B, N, OBS_DIM)``.
        """
        cos_t, sin_t = obs[..., _I["cos_theta"]], obs[..., _I["sin_theta"]]
        e = from_body(_pair(obs, "e_fwd"), cos_t, sin_t)
        e_dot = from_body(_pair(obs, "e_dot_fwd"), cos_t, sin_t)
        qd_dot = from_body(_pair(obs, "qd_dot_fwd"), cos_t, sin_t)
        qd_ddot = from_body(_pair(obs, "qd_ddot_fwd"), cos_t, sin_t)
        v = obs[..., _I["v"]]
        q_dot = np.stack([v * cos_t, v * sin_t], axis=-1)
        if self.realisation == "offaxle":  # the law acts on p = q + L h: e_p = e − L h, ė_p = ė − L ω n
            lw = self.offaxle_distance * obs[..., _I["omega"]]
            h = np.stack([cos_t, sin_t], axis=-1)
            n_lw = np.stack([-sin_t * lw, cos_t * lw], axis=-1)
            e = e - self.offaxle_distance * h
            e_dot = e_dot - n_lw
            q_dot = q_dot + n_lw
        c, c_dot, c_ddot = _pair(obs, "c_x"), _pair(obs, "c_dot_x"), _pair(obs, "c_ddot_x")
        return self.desired_force_world(
            e, e_dot, q_dot, qd_dot, qd_ddot, c, c_dot, c_ddot,
            _pair(obs, "sync_x"), _pair(obs, "sync_prev_x"), _pair(obs, "sync_dot_x"), _pair(obs, "sync_prev_dot_x"),
        )  # fmt: skip

    def desired_force_world(
        self,
        e: np.ndarray,
        e_dot: np.ndarray,
        q_dot: np.ndarray,
        qd_dot: np.ndarray,
        qd_ddot: np.ndarray,
        c: np.ndarray,
        c_dot: np.ndarray,
        c_ddot: np.ndarray,
        sync: np.ndarray,
        sync_prev: np.ndarray,
        sync_dot: np.ndarray,
        sync_prev_dot: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The law of SPEC §4 from world-frame arrays ``(B, N, 2)``: returns ``(f_i [N], Δε_i [m])``.

        Uses the controller's current integral; does not change it.
        """
        d_sync = sync - sync_prev
        d_sync_dot = sync_dot - sync_prev_dot
        beta, lam = self._beta, self._lam
        big_e = c * e + beta * self.integral
        big_e_dot = c_dot * e + c * e_dot + beta * d_sync
        u = c * qd_dot + c_dot * e + beta * d_sync + lam * big_e
        r = u - c * q_dot
        u_dot = c_dot * qd_dot + c * qd_ddot + c_ddot * e + c_dot * e_dot + beta * d_sync_dot + lam * big_e_dot
        m = self._m[None, :, None]
        f = (m * (u_dot - c_dot * q_dot) + self._k_r * r + self._k_sync * d_sync) / c
        return f, d_sync

    def torques(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Unsaturated wheel torques ``(B, N, 2)`` [N·m] and ``Δε`` ``(B, N, 2)``.

        Updates only the forward/reverse flag of the heading realisations, not the integral.
        """
        f, d_sync = self.desired_force(obs)
        a = f / self._m[None, :, None]  # desired acceleration [m/s²]
        if self.realisation == "offaxle":
            v_dot, w_dot = self._offaxle(obs, a)
        else:
            v_dot, w_dot = self._heading(obs, a)
        common = 0.5 * self._r * self._m_eff * v_dot
        diff = 0.5 * self._r * self._i_eff * w_dot / self._b
        return np.stack([common + diff, common - diff], axis=-1), d_sync

    # ------------------------------------------------------------------------------------------
    def _facing(self, bearing: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """``θ^d`` from a bearing: the bearing itself, or the bearing + π while driving backwards."""
        if not self.reverse:
            return bearing
        off = np.abs(_wrap(bearing - theta))
        half = 0.5 * np.pi
        h = self.reverse_hysteresis
        self.backwards = np.where(self.backwards, off > half - h, off > half + h)
        return np.where(self.backwards, bearing + np.pi, bearing)

    def _heading(self, obs: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        cos_t, sin_t = obs[..., _I["cos_theta"]], obs[..., _I["sin_theta"]]
        v, omega = obs[..., _I["v"]], obs[..., _I["omega"]]
        g = self.gains
        v_dot = a[..., 0] * cos_t + a[..., 1] * sin_t  # F / m along the heading
        theta = np.arctan2(sin_t, cos_t)
        if self.realisation == "heading_force":  # face the demanded force; no feed-forward
            a2 = np.sum(a * a, axis=-1)
            w = a2 / (a2 + self.force_hold**2)
            theta_d = self._facing(np.arctan2(a[..., 1], a[..., 0]), theta)
            return v_dot, w * g.k_p * _wrap(theta_d - theta) - g.k_v * omega
        e = from_body(_pair(obs, "e_fwd"), cos_t, sin_t)
        e_dot = from_body(_pair(obs, "e_dot_fwd"), cos_t, sin_t)
        qd_ddot = from_body(_pair(obs, "qd_ddot_fwd"), cos_t, sin_t)
        theta_d = self._facing(np.arctan2(e[..., 1], e[..., 0]), theta)
        e2 = np.sum(e * e, axis=-1)
        safe = np.maximum(e2, 1e-12)
        cross = e[..., 0] * e_dot[..., 1] - e[..., 1] * e_dot[..., 0]
        theta_d_dot = cross / safe
        # ë = q̈^d − q̈ with the robot's acceleration as commanded now: q̈ = v̇ h + v ω n
        vw = v * omega
        e_ddot_x = qd_ddot[..., 0] - (v_dot * cos_t - vw * sin_t)
        e_ddot_y = qd_ddot[..., 1] - (v_dot * sin_t + vw * cos_t)
        cross_dd = e[..., 0] * e_ddot_y - e[..., 1] * e_ddot_x
        theta_d_ddot = (cross_dd - 2.0 * theta_d_dot * np.sum(e * e_dot, axis=-1)) / safe
        w = e2 / (e2 + self.hold_radius**2)
        w_dot = w * (theta_d_ddot + g.k_v * theta_d_dot + g.k_p * _wrap(theta_d - theta)) - g.k_v * omega
        return v_dot, w_dot

    def _offaxle(self, obs: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        cos_t, sin_t = obs[..., _I["cos_theta"]], obs[..., _I["sin_theta"]]
        v, omega = obs[..., _I["v"]], obs[..., _I["omega"]]
        L = self.offaxle_distance
        a_fwd = a[..., 0] * cos_t + a[..., 1] * sin_t
        a_lat = -a[..., 0] * sin_t + a[..., 1] * cos_t
        return a_fwd + L * omega**2, (a_lat - v * omega) / L

    @staticmethod
    def _limit(torque: np.ndarray, limit: float) -> tuple[np.ndarray, np.ndarray]:
        """Per-wheel limit with steering priority; returns the torques and a ``(B, N)`` 'was cut' mask."""
        if math.isinf(limit):
            return torque, np.zeros(torque.shape[:2], dtype=bool)
        common = 0.5 * (torque[..., 0] + torque[..., 1])
        diff = 0.5 * (torque[..., 0] - torque[..., 1])
        diff_c = np.clip(diff, -limit, limit)
        room = limit - np.abs(diff_c)
        common_c = np.clip(common, -room, room)
        cut = (diff_c != diff) | (common_c != common)
        return np.stack([common_c + diff_c, common_c - diff_c], axis=-1), cut
