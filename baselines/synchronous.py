"""The synchronous controller of Sun et al. (2009) / Sanhoury et al. (2012), SPEC §3–§4, batched.

For robot i (world frame, diagonal gains applied per axis; ``Δε_i = ε_i − ε_{i−1}``)::

    E_i = c_i e_i + β I_i,   İ_i = Δε_i − κ I_i    (the controller's only state: the leaky integral)
    u_i = c_i q̇_i^d + ċ_i e_i + β Δε_i + Λ E_i,    r_i = u_i − c_i q̇_i
    f_i = m c_i⁻¹ (u̇_i − ċ_i q̇_i) + K_r c_i⁻¹ r_i + c_i⁻¹ K_ε Δε_i

Every term comes from robot i's own observation (its errors, ε_i with robot i+1, ε_{i−1} with robot
i−1, and their rates), so the controller is decentralised over the ring. A differential-drive robot
cannot produce ``f_i`` (only its component along the heading), so the force is *realised*:

* ``heading`` (the paper's): push ``F = f_i·h_i`` along the heading and steer with the computed-torque
  law ``ω̇ = θ̈^d + k_v(θ̇^d − ω) + k_p wrap(θ^d − θ)`` toward ``θ^d``, the direction of the desired
  position (``θ̇^d``, ``θ̈^d`` analytic from ``e``, ``ė`` and the commanded acceleration).
  Degenerate cases: ``θ^d`` is undefined at ``e_i = 0``: the steering terms are blended by
  ``w = ‖e‖²/(‖e‖² + δ²)`` (``δ = hold_radius``) into pure yaw damping ``−k_v ω``, i.e. the heading is
  held near zero error. ``θ^d`` flips by π when the target is passed: with ``reverse=True`` (default)
  the robot faces the target with its back and drives backwards whenever the target lies behind it
  (switching with a hysteresis of ``reverse_hysteresis`` rad so that it does not chatter at 90°).
* ``heading_scaled`` (the default): the paper's steering law toward the same ``θ^d`` (by default
  without its feed-forward ``θ̇^d``, ``θ̈^d``, see ``steering_feedforward``), but the push along the
  heading is the least-squares fit of the demanded acceleration in the shape's *scaled* coordinates,
  where the coupling is defined:
  with ``w = c_i a`` (``a = f_i/m``) and ``g = c_i h_i`` the scaled image of the heading,
  ``v̇ = (g·w)/‖g‖²`` (``‖g‖ >= 1`` because ``|c| >= 1``, so this is never singular). The realised
  scaled acceleration is then the *orthogonal* projection of ``w`` onto ``g``; ``heading`` applies
  ``F = f_i·h_i``, whose scaled image ``c h hᵀ c⁻¹ w`` is an *oblique* projection. Why it matters:
  the coupling acts on the scaled errors through the ring Laplacian ``L``; the realised coupling is
  ``P L`` with ``P`` the block-diagonal projections. With orthogonal projections ``P L`` has the
  eigenvalues of ``P L P`` (>= 0), so the coupling cannot destabilise; with the oblique ones it can
  have eigenvalues with negative real part (on ``asymmetric`` down to −16 at m = 3), an instability
  for every ``β > 0``. ``steering_feedforward=False`` (the default for ``heading_scaled``) drops
  ``θ̇^d``, ``θ̈^d`` from the steering of both target-facing realisations
  (``k_p wrap(θ^d − θ) − k_v ω``); with the scaled push and 50 N·m that keeps the coupled
  ``asymmetric`` run bounded (:mod:`baselines.coupling_analysis`, docs/baseline.md).
* ``heading_velocity``: the same force along the heading, but steering toward the velocity at which
  the law's sliding variable vanishes, ``c_i⁻¹ u_i`` (the direction the coupled law wants to move in,
  not the direction of the robot's own target); blended into yaw damping when that velocity is below
  ``velocity_hold``; no feed-forward.
* ``offaxle``: the law acts on the point ``p = q + L h`` ahead of the axle (own errors ``e − L h``,
  ``ė − L ω n``), whose acceleration is exactly assignable: ``v̇ = a·h + L ω²``, ``ω̇ = (a·n − v ω)/L``
  with ``a = f/m``. The synchronisation errors are those the environment observes, at the axle
  (robot i does not observe its neighbours' headings, which ε at ``p`` would need). Cost: a converged
  ``p`` leaves ``q`` a distance ``L`` behind its target.

Wheel torques follow from ``(v̇, ω̇)`` with the nominal parameters including the wheel inertia
(``τ_R = (r/2)(m_eff v̇ + I_eff ω̇ / b)``, ``τ_L = (r/2)(m_eff v̇ − I_eff ω̇ / b)``).

Saturation (``saturation``): by default (``"priority"``) the command is limited to ``±torque_limit``
per wheel *with steering priority*: the differential part ``(τ_R − τ_L)/2`` is kept (clipped to the
limit itself) and the common part ``(τ_R + τ_L)/2`` is cut to what remains, so the robot keeps turning
toward its target instead of losing its heading when the drive saturates. ``"scale"`` scales the whole
pair ``(τ_R, τ_L)`` by one factor so that the larger one meets the limit, which keeps the ratio of
push and turn that the law asked for. While robot i's command is cut, its integral is frozen
(conditional-integration anti-windup).

Coupling options (all off by default, so the paper's law and the defaults are unchanged):

* ``coupling_bound`` ``b`` [m] (Lawton, Beard & Young 2003): every coupling term is bounded, ``Δε`` is
  replaced by ``b·tanh(Δε/b)`` per axis (and its rate by ``sech²(Δε/b)·Δε̇``) in ``u_i``, ``u̇_i``,
  ``f_i`` and the integral, so the coupling cannot demand more than ``(β Λ + K_ε/m …)·b`` however far the
  neighbours are.
* *Reference-shift coupling* (gain ``SyncGains.k_ref`` ``ρ``, schedule ``k_ref_power`` ``p``): instead of
  adding a coupling force, robot i tracks a target shifted by its ring disagreement,
  ``ẽ_i = e_i + c_i⁻¹ z_i``, ``z_i = ρ_i (L x)_i / 2``, ``ρ_i = ρ |c_i|^p`` per axis, ``x = c e`` and
  ``(L x)_i = Δε_i``; ``z_i`` is bounded by ``coupling_bound`` as above. A tracker that drives ``ẽ_i``
  to zero drives the team to ``(I + R L / 2) x = 0``: disagreement modes are weakened by
  ``1/(1 + ρ_i λ/2)`` and the common mode is untouched. The shift goes through the realisation's own
  steering (the robot *faces* the shifted target), so the coupling is realised in the direction it asks
  for, unlike a coupling force pushed along the heading. ``ρ = 0`` is the uncoupled law exactly.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from sync_formation_env.config import EnvConfig
from sync_formation_env.observation import OBS_INDEX

from .controller_settings import REALISATIONS, SATURATIONS, ControllerSettings
from .gains import SyncGains
from .policy import action_bounds, check_obs, reset_ids

__all__ = ["SynchronousController", "ControllerSettings", "ControllerState", "REALISATIONS", "SATURATIONS", "WorldObs",
           "forward_acceleration", "reverse_flags", "world_obs"]  # fmt: skip

_I = OBS_INDEX
_BODY_PAIRS = ("e_fwd", "e_dot_fwd", "qd_dot_fwd", "qd_ddot_fwd")  # consecutive (fwd, lat) pairs


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def reverse_flags(backwards: np.ndarray, off: np.ndarray, hysteresis: float) -> np.ndarray:
    """Which robots drive backwards, ``(B, N)``: a robot switches to reverse when the direction it should move
    in is more than ``π/2 + hysteresis`` from its heading, and back when it is less than ``π/2 − hysteresis``.

    :param backwards: the current flags ``(B, N)``.
    :param off: ``|angle|`` [rad] from the heading to the wanted direction, in ``[0, π]``, ``(B, N)``.
    :param hysteresis: [rad], in ``[0, π/2)``.
    """
    half = 0.5 * np.pi
    return np.where(backwards, off > half - hysteresis, off > half + hysteresis)


def forward_acceleration(
    a: np.ndarray, c: np.ndarray, cos_t: np.ndarray, sin_t: np.ndarray, scaled: bool
) -> np.ndarray:
    """The forward acceleration ``v̇`` [m/s²] with which a heading realisation pushes.

    :param a: demanded world-frame acceleration ``f_i/m`` ``(B, N, 2)`` [m/s²].
    :param c: diagonal of ``c_i`` ``(B, N, 2)``.
    :param cos_t: ``cos θ_i`` ``(B, N)``; :param sin_t: ``sin θ_i`` ``(B, N)``.
    :param scaled: ``False``: ``a·h`` (the paper's ``F = f·h``, least squares in metres);
        ``True``: ``(g·c a)/‖g‖²`` with ``g = c h`` (least squares in the scaled coordinates
        ``c_i e_i`` in which the coupling is defined; ``‖g‖ >= 1`` since ``|c| >= 1``).
    :returns: ``(B, N)`` [m/s²].
    """
    if not scaled:
        return a[..., 0] * cos_t + a[..., 1] * sin_t
    gx, gy = c[..., 0] * cos_t, c[..., 1] * sin_t
    return (gx * c[..., 0] * a[..., 0] + gy * c[..., 1] * a[..., 1]) / (gx * gx + gy * gy)


class WorldObs:
    """One robot-batch of observations with the body-frame vectors rotated into the world frame.

    Attributes are arrays of shape ``(B, N, 2)`` (vectors) or ``(B, N)`` (scalars): ``e``, ``e_dot``,
    ``qd_dot``, ``qd_ddot``, ``q_dot`` (= v h), ``c``, ``c_dot``, ``c_ddot``, ``sync``, ``sync_prev``,
    ``sync_dot``, ``sync_prev_dot``; ``cos``, ``sin``, ``theta``, ``v``, ``omega``.
    """

    def __init__(self, obs: np.ndarray) -> None:
        self.cos = obs[..., _I["cos_theta"]]
        self.sin = obs[..., _I["sin_theta"]]
        self.theta = np.arctan2(self.sin, self.cos)
        self.v = obs[..., _I["v"]]
        self.omega = obs[..., _I["omega"]]
        idx = np.array([_I[n] for n in _BODY_PAIRS])
        fwd, lat = obs[..., idx], obs[..., idx + 1]  # (B, N, 4) each
        c, s = self.cos[..., None], self.sin[..., None]
        wx, wy = c * fwd - s * lat, s * fwd + c * lat
        world = np.stack([wx, wy], axis=-1)  # (B, N, 4, 2)
        self.e, self.e_dot, self.qd_dot, self.qd_ddot = (world[..., k, :] for k in range(4))
        self.q_dot = np.stack([self.v * self.cos, self.v * self.sin], axis=-1)

        def pair(name: str) -> np.ndarray:
            k = _I[name]
            return obs[..., k : k + 2]

        self.c, self.c_dot, self.c_ddot = pair("c_x"), pair("c_dot_x"), pair("c_ddot_x")
        self.sync, self.sync_prev = pair("sync_x"), pair("sync_prev_x")
        self.sync_dot, self.sync_prev_dot = pair("sync_dot_x"), pair("sync_prev_dot_x")


def world_obs(obs: np.ndarray) -> WorldObs:
    """:class:`WorldObs` of a float64 observation batch ``(B, N, OBS_DIM)``."""
    return WorldObs(obs)


class ControllerState:
    """The state both controllers keep per robot, batched over ``(B, N)``: ``integral`` ∫ Δε dt ``(B, N, 2)``
    [m·s], ``backwards`` (driving in reverse) and ``saturated`` (the last command was cut by the limit)."""

    n_robots: int

    def _allocate_state(self, batch_size: int) -> None:
        self.integral = np.zeros((batch_size, self.n_robots, 2))
        self.backwards = np.zeros((batch_size, self.n_robots), dtype=bool)
        self.saturated = np.zeros((batch_size, self.n_robots), dtype=bool)

    def reset(self, batch_size: int, env_ids: np.ndarray | None = None) -> None:
        """Zero the integral and the flags of ``env_ids`` (all if ``None``); a new ``batch_size`` resets all."""
        ids = reset_ids(batch_size, env_ids)
        if self.integral.shape[0] != batch_size:
            self._allocate_state(batch_size)
            return
        self.integral[ids] = 0.0
        self.backwards[ids] = False
        self.saturated[ids] = False


class SynchronousController(ControllerState):
    """The synchronous controller as a batched policy over ``(B, N)``.

    :param config: the environment settings: the *nominal* robot parameters ``config.robot``, the
        control step ``config.control_dt`` (the integrator's step), the torque limit and action units.
    :param gains: controller gains (:class:`SyncGains`; default: the paper's values).
    :param settings: every option below as one :class:`ControllerSettings`; or pass the options as
        keywords (``SynchronousController(config, realisation="heading")``), not both.
    :param options: the fields of :class:`ControllerSettings` as keywords (realisation, reverse, hold
        radius, velocity hold, reverse hysteresis, off-axle distance, anti-windup, integral leak, steering
        feed-forward, coupling bound, saturation; their meaning is documented there).
    """

    def __init__(
        self,
        config: EnvConfig,
        gains: SyncGains | None = None,
        settings: ControllerSettings | None = None,
        **options: Any,
    ) -> None:
        if gains is not None and not isinstance(gains, SyncGains):
            raise ValueError(f"gains must be a SyncGains, got {type(gains).__name__}")
        if settings is None:
            settings = ControllerSettings(**options)  # the loose keywords: any ControllerSettings field
        elif not isinstance(settings, ControllerSettings):
            raise ValueError(f"settings must be a ControllerSettings, got {type(settings).__name__}")
        elif options:
            raise ValueError(f"pass the options inside settings=, not beside it: {sorted(options)}")
        if settings.integral_leak * config.control_dt >= 1.0:
            raise ValueError(
                f"integral_leak must be < 1/control_dt = {1 / config.control_dt:g} 1/s, got {settings.integral_leak!r}"
            )
        self.settings = settings.resolved()  #: the settings in force (feed-forward decided)
        self.config = config
        self.gains = gains if gains is not None else SyncGains()
        for f in dataclasses.fields(self.settings):  # each option also as an attribute (ctl.realisation, …)
            setattr(self, f.name, getattr(self.settings, f.name))
        self.n_robots = config.n_robots
        self.dt = config.control_dt
        p = config.robot.broadcast(1, config.n_robots)
        self._m = p.m[0][None, :, None]  # (1, N, 1) nominal mass [kg]
        self._m_eff, self._i_eff, self._b, self._r = p.mass_eff[0], p.inertia_eff[0], p.b[0], p.r[0]
        self._low, self._high, self._unit = action_bounds(config)
        self._beta = np.asarray(self.gains.beta)
        self._lam = np.asarray(self.gains.lam)
        self._k_r = np.asarray(self.gains.k_r)
        self._k_sync = np.asarray(self.gains.k_sync)
        self._allocate_state(0)

    # ------------------------------------------------------------------------------------------
    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Actions ``(B, N, 2)`` float32 for observations ``(B, N, OBS_DIM)``; advances the integral one step.

        A batch size other than the current one re-sizes (and clears) the state.
        """
        x = check_obs(obs, self.n_robots)
        if self.integral.shape[0] != x.shape[0]:
            self.reset(x.shape[0])
        torque, d_sync = self.torques(x)
        limit = self._limit if self.saturation == "priority" else self._limit_scaled
        torque, cut = limit(torque, self.config.torque_limit)
        self.saturated = cut
        step = self.dt * d_sync
        if self.anti_windup:
            step = np.where(cut[..., None], 0.0, step)
        self.integral = (1.0 - self.integral_leak * self.dt) * self.integral + step
        # finite even with an unlimited torque (a diverging state must not hand the env an inf)
        big = float(np.finfo(np.float32).max)
        return np.clip(torque / self._unit, max(self._low, -big), min(self._high, big)).astype(np.float32)

    # ------------------------------------------------------------------------------------------
    def law(self, w: WorldObs, e: np.ndarray, e_dot: np.ndarray, q_dot: np.ndarray) -> tuple[np.ndarray, ...]:
        """The law of SPEC §4 with the current integral (not changed here).

        :param w: the observation in the world frame (coupling terms, feed-forward, ε's).
        :param e: own position error ``(B, N, 2)`` [m] (the axle's, or the off-axle point's).
        :param e_dot: its rate [m/s].
        :param q_dot: the velocity of the controlled point [m/s].
        :returns: ``(f, Δε, velocity_ref)``: the force [N], ``ε_i − ε_{i−1}`` [m] and ``c⁻¹ u`` [m/s].
        """
        d_sync, d_sync_dot = self._bounded(w.sync - w.sync_prev, w.sync_dot - w.sync_prev_dot)
        beta, lam = self._beta, self._lam
        c, c_dot = w.c, w.c_dot
        big_e = c * e + beta * self.integral
        big_e_dot = c_dot * e + c * e_dot + beta * d_sync
        u = c * w.qd_dot + c_dot * e + beta * d_sync + lam * big_e
        r = u - c * q_dot
        u_dot = c_dot * w.qd_dot + c * w.qd_ddot + w.c_ddot * e + c_dot * e_dot + beta * d_sync_dot + lam * big_e_dot
        f = (self._m * (u_dot - c_dot * q_dot) + self._k_r * r + self._k_sync * d_sync) / c
        return f, d_sync, u / c

    def desired_force(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The law's world-frame force ``f_i`` [N] and ``Δε_i`` [m], ``(B, N, 2)``, from float64 observations."""
        w = WorldObs(obs)
        f, d_sync, _ = self.law(w, w.e, w.e_dot, w.q_dot)
        return f, d_sync

    def torques(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Unsaturated wheel torques ``(B, N, 2)`` [N·m] and ``Δε`` ``(B, N, 2)`` from float64 observations.

        Updates the forward/reverse flag of the heading realisations, not the integral.
        """
        w = WorldObs(obs)
        if self.gains.k_ref > 0:
            self._shift_reference(w)
        if self.realisation == "offaxle":
            v_dot, w_dot, d_sync = self._offaxle(w)
        else:
            f, d_sync, vel = self.law(w, w.e, w.e_dot, w.q_dot)
            v_dot, w_dot = self._heading(w, f / self._m, vel)
        common = 0.5 * self._r * self._m_eff * v_dot
        diff = 0.5 * self._r * self._i_eff * w_dot / self._b
        return np.stack([common + diff, common - diff], axis=-1), d_sync

    # ------------------------------------------------------------------------------------------
    def _bounded(self, x: np.ndarray, x_dot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``b·tanh(x/b)`` and its rate ``sech²(x/b)·ẋ`` (``x`` itself when the bound is infinite)."""
        b = self.coupling_bound
        if math.isinf(b):
            return x, x_dot
        th = np.tanh(x / b)
        return b * th, (1.0 - th * th) * x_dot

    def _shift_reference(self, w: WorldObs) -> None:
        """Reference-shift coupling: ``e ← e + c⁻¹ z``, ``ė ← ė + d/dt(c⁻¹ z)``, ``z = ρ |c|^p (L x) / 2`` (bounded)."""
        g = self.gains
        c, c_dot = w.c, w.c_dot
        abs_c = np.abs(c)
        rho = 0.5 * g.k_ref * abs_c**g.k_ref_power
        # d/dt |c|^p = p |c|^(p-1) sign(c) ċ = p |c|^p ċ / c
        rho_dot = rho * g.k_ref_power * c_dot / c
        lx, lx_dot = w.sync - w.sync_prev, w.sync_dot - w.sync_prev_dot
        z, z_dot = self._bounded(rho * lx, rho * lx_dot + rho_dot * lx)
        w.e = w.e + z / c
        w.e_dot = w.e_dot + z_dot / c - z * c_dot / (c * c)

    def _facing(self, bearing: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """``θ^d`` from a bearing: the bearing itself, or the bearing + π while driving backwards."""
        if not self.reverse:
            return bearing
        self.backwards = reverse_flags(self.backwards, np.abs(_wrap(bearing - theta)), self.reverse_hysteresis)
        return np.where(self.backwards, bearing + np.pi, bearing)

    def _heading(self, w: WorldObs, a: np.ndarray, vel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        g = self.gains
        v_dot = forward_acceleration(a, w.c, w.cos, w.sin, scaled=self.realisation == "heading_scaled")
        if self.realisation == "heading_velocity":
            s2 = np.sum(vel * vel, axis=-1)
            blend = s2 / (s2 + self.velocity_hold**2)
            theta_d = self._facing(np.arctan2(vel[..., 1], vel[..., 0]), w.theta)
            return v_dot, blend * g.k_p * _wrap(theta_d - w.theta) - g.k_v * w.omega
        e, e_dot = w.e, w.e_dot
        theta_d = self._facing(np.arctan2(e[..., 1], e[..., 0]), w.theta)
        e2 = e[..., 0] ** 2 + e[..., 1] ** 2
        blend = e2 / (e2 + self.hold_radius**2)
        if not self.steering_feedforward:
            return v_dot, blend * g.k_p * _wrap(theta_d - w.theta) - g.k_v * w.omega
        safe = np.maximum(e2, 1e-12)
        theta_d_dot = (e[..., 0] * e_dot[..., 1] - e[..., 1] * e_dot[..., 0]) / safe
        # ë = q̈^d − q̈ with the robot's acceleration as commanded now: q̈ = v̇ h + v ω n
        vw = w.v * w.omega
        e_ddot_x = w.qd_ddot[..., 0] - (v_dot * w.cos - vw * w.sin)
        e_ddot_y = w.qd_ddot[..., 1] - (v_dot * w.sin + vw * w.cos)
        e_e_dot = e[..., 0] * e_dot[..., 0] + e[..., 1] * e_dot[..., 1]
        theta_d_ddot = (e[..., 0] * e_ddot_y - e[..., 1] * e_ddot_x - 2.0 * theta_d_dot * e_e_dot) / safe
        steer = theta_d_ddot + g.k_v * theta_d_dot + g.k_p * _wrap(theta_d - w.theta)
        return v_dot, blend * steer - g.k_v * w.omega

    def _offaxle(self, w: WorldObs) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        L = self.offaxle_distance
        h = np.stack([w.cos, w.sin], axis=-1)
        n_lw = np.stack([-w.sin, w.cos], axis=-1) * (L * w.omega)[..., None]  # L ω n
        f, d_sync, _ = self.law(w, w.e - L * h, w.e_dot - n_lw, w.q_dot + n_lw)
        a = f / self._m
        a_fwd = a[..., 0] * w.cos + a[..., 1] * w.sin
        a_lat = -a[..., 0] * w.sin + a[..., 1] * w.cos
        return a_fwd + L * w.omega**2, (a_lat - w.v * w.omega) / L, d_sync

    @staticmethod
    def _limit_scaled(torque: np.ndarray, limit: float) -> tuple[np.ndarray, np.ndarray]:
        """Both wheels scaled by one factor so that the larger meets the limit; the 'was cut' mask ``(B, N)``."""
        if math.isinf(limit):
            return torque, np.zeros(torque.shape[:2], dtype=bool)
        peak = np.max(np.abs(torque), axis=-1)
        cut = peak > limit
        factor = np.where(cut, limit / np.where(cut, peak, 1.0), 1.0)
        return torque * factor[..., None], cut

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
