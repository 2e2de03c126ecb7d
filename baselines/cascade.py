"""The synchronous law at the velocity level, tracked by the inner wheel loop: a two-layer cascade.

The torque-level synchronous controller (:mod:`baselines.synchronous`) asks for a world-frame *force*
that a differential-drive robot can only produce along its heading. This law moves the coupling up one
level, where the SPEC's own definitions already say what the robot should do: the sliding variable
``r_i = u_i − c_i q̇_i`` vanishes when the robot moves with the velocity ``w_i = c_i⁻¹ u_i``, so the
outer layer commands that velocity (per axis, diagonal gains; ``Δε_i = ε_i − ε_{i−1}`` observed)::

    E_i = c_i e_i + β I_i,   İ_i = Δε_i − κ I_i
    u_i = c_i q̇_i^d + ċ_i e_i + β Δε_i + Λ E_i,   w_i = c_i⁻¹ u_i

With an exactly realised ``q̇_i = w_i`` the scaled errors ``x = c e`` obey ``ẋ = −β L x − Λ (x + β I)``:
disagreement modes of the ring Laplacian ``L`` (eigenvalue λ) decay at ``Λ + βλ``, while the common mode
decays at ``Λ``. Besides this SPEC coupling (``β``) the law takes the *reference-shift* coupling of
:class:`~baselines.SyncGains` (``k_ref`` ``ρ``) and an own-gain schedule (``k_self`` ``σ``): it runs on

    ẽ_i = (1 + σ_i) e_i + c_i⁻¹ ρ_i Δε_i / 2,   σ_i = σ |c_i|^p,   ρ_i = ρ |c_i|^p   (per axis)

in place of ``e_i``. Since ``Δε_i / 2 = x_i − (x_{i−1} + x_{i+1}) / 2``, the shift holds a term in the
robot's own error too: ``ρ`` alone raises the own gain of the robots with a large ``|c_i|`` by
``(1 + ρ_i)`` as well as pulling them toward their neighbours. ``σ = ρ`` with ``ρ = 0`` is that own-gain
part alone, without any neighbour information (docs/synchronisation.md measures both).
``uncoupled-cascade`` sets the coupling terms to zero (``β = 0``, ``ρ = 0``) and keeps ``σ``.

The unicycle realises ``w_i`` by facing it: ``v_c = w_i·h_i`` and ``ω_c = k_θ b wrap(θ^d − θ)``, with
``θ^d`` the direction of ``w_i`` — or that direction + π while the robot drives backwards, switched with
the hysteresis ``reverse_hysteresis`` around ±90° (as the heading realisations of
:mod:`baselines.synchronous` do) — and ``b = ‖w‖²/(‖w‖² + w_h²)`` fading the steering out below the
speed ``w_h`` (where the direction of ``w`` is undefined); both commands limited to the velocity loop's
limits. The coupling therefore acts through the steering, in the direction it asks for, rather than as a
force pushed along the heading; and because ``w → Λ e`` as a target comes to rest, the robot faces its
target and drives onto it, leaving a residual of about ``w_h / Λ``.

The inner layer is the velocity interface's own firmware (:func:`~sync_formation_env.velocity.velocity_loop_torque`,
nominal parameters, bandwidth ``config.velocity_loop.bandwidth``, the whole wheel pair scaled under the
torque limit). On a torque task this policy runs both layers every control step and returns wheel
torques; on a velocity task (``action_interface="velocity"``) it returns the ``(v_c, ω_c)`` commands and
the environment runs the inner loop. While a robot's torque is cut by the limit its integral is frozen
(conditional integration); on a velocity task the policy cannot see the cut and integrates always.

Gains (:class:`CascadeGains`): ``Λ = 2 /s``, ``κ = 1 /s``, ``k_θ = 5 /s``, ``w_h = 0.02 m/s``, hysteresis 0.2 rad,
set from the robots' scale like the look-ahead law's; the coupling ``β = 0``, ``ρ = 0.5``, ``p = 1``, ``σ = 0``,
chosen among ``β = 2`` and ``ρ`` ∈ {0.3, 0.5, 0.7, 1} on formations of the *train* split of formation seeds
(``python -m evaluation.sync_study --split train``), never on the study's test draws or a task's episodes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from sync_formation_env._validate import check_nonneg, check_positive
from sync_formation_env.config import EnvConfig, is_normalised
from sync_formation_env.dynamics import OMEGA, V
from sync_formation_env.observation import OBS_INDEX
from sync_formation_env.velocity import velocity_loop_torque

from .policy import action_bounds, check_obs
from .synchronous import ControllerState, WorldObs, reverse_flags

__all__ = ["CascadeGains", "CascadeController"]

_OBS_V, _OBS_OMEGA = OBS_INDEX["v"], OBS_INDEX["omega"]


@dataclass(frozen=True)
class CascadeGains:
    """Gains of :class:`CascadeController` (module docstring).

    :param lam: ``Λ`` [1/s], convergence rate of the coupled error (> 0).
    :param beta: ``β`` [1/s], weight of the synchronisation error in ``u`` and ``E`` (>= 0; 0: uncoupled).
    :param integral_leak: ``κ`` [1/s] of the integral (>= 0; see :class:`~baselines.ControllerSettings`).
    :param k_theta: steering gain ``k_θ`` [1/s] (> 0).
    :param velocity_hold: ``w_h`` [m/s], below about this commanded speed the heading is held (> 0).
    :param reverse_hysteresis: [rad] of the forward/reverse switch around ±90°, in [0, π/2).
    :param k_ref: ``ρ`` (>= 0) of the reference-shift coupling ``c_i⁻¹ ρ_i Δε_i / 2``, ``ρ_i = ρ |c_i|^p``
        (as :class:`~baselines.SyncGains`' ``k_ref``); 0: off.
    :param k_self: ``σ`` (>= 0) of the own-gain schedule ``(1 + σ_i) e_i``, ``σ_i = σ |c_i|^p``: part of
        the tracker, not of the coupling (kept by :meth:`uncoupled`); 0 (default): off.
    :param k_ref_power: ``p`` (>= 0), the exponent of both schedules on ``|c_i|``.
    """

    lam: float = 2.0
    beta: float = 0.0
    integral_leak: float = 1.0
    k_theta: float = 5.0
    velocity_hold: float = 0.02
    reverse_hysteresis: float = 0.2
    k_ref: float = 0.5
    k_self: float = 0.0
    k_ref_power: float = 1.0

    def __post_init__(self) -> None:
        for name in ("lam", "k_theta", "velocity_hold"):
            check_positive(f"CascadeGains.{name}", getattr(self, name))
        h = self.reverse_hysteresis
        if isinstance(h, bool) or not (isinstance(h, (int, float)) and 0 <= h < math.pi / 2):
            raise ValueError(f"CascadeGains.reverse_hysteresis must be in [0, pi/2) rad, got {h!r}")
        for name in ("beta", "integral_leak", "k_ref", "k_self", "k_ref_power"):
            check_nonneg(f"CascadeGains.{name}", getattr(self, name))

    def uncoupled(self) -> CascadeGains:
        """The same gains with the coupling terms at zero (``β = 0``, ``ρ = 0``; the own-gain schedule ``σ`` stays)."""
        return replace(self, beta=0.0, k_ref=0.0)


class CascadeController(ControllerState):
    """The velocity-level synchronous law with the inner wheel loop (module docstring), batched over ``(B, N)``.

    :param config: the environment settings: nominal robot, control step, velocity loop, torque limit, action units.
    :param gains: the law's gains (default :class:`CascadeGains`).
    """

    def __init__(self, config: EnvConfig, gains: CascadeGains | None = None) -> None:
        if gains is not None and not isinstance(gains, CascadeGains):
            raise ValueError(f"gains must be a CascadeGains, got {type(gains).__name__}")
        self.gains = gains if gains is not None else CascadeGains()
        if self.gains.integral_leak * config.control_dt >= 1.0:
            raise ValueError(
                f"CascadeGains.integral_leak must be < 1/control_dt = {1 / config.control_dt:g} 1/s, "
                f"got {self.gains.integral_leak!r}"
            )
        self.config = config
        self.n_robots = config.n_robots
        self.dt = config.control_dt
        self.velocity_actions = config.action_interface == "velocity"
        self.limits = np.array(config.velocity_loop.limits(config.robot))
        if self.velocity_actions:
            self.normalised = is_normalised(config.action_mode)
        else:
            self._low, self._high, self._unit = action_bounds(config)
            self._nominal = config.robot.broadcast(1, config.n_robots)
        self._allocate_state(0)

    def commands(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The outer layer: ``(v_c, ω_c)`` ``(B, N, 2)`` within the limits and ``Δε`` ``(B, N, 2)``, from float64
        observations, with the current integral (not changed here); updates the forward/reverse flag."""
        if self.integral.shape[0] != obs.shape[0]:
            self.reset(obs.shape[0])
        g = self.gains
        w = WorldObs(obs)
        d_sync = w.sync - w.sync_prev
        e = w.e
        if g.k_ref > 0 or g.k_self > 0:
            sched = np.abs(w.c) ** g.k_ref_power
            e = (1.0 + g.k_self * sched) * e + 0.5 * g.k_ref * sched * d_sync / w.c
        big_e = w.c * e + g.beta * self.integral
        vel = (w.c * w.qd_dot + w.c_dot * e + g.beta * d_sync + g.lam * big_e) / w.c
        fwd = vel[..., 0] * w.cos + vel[..., 1] * w.sin
        off = np.arctan2(-vel[..., 0] * w.sin + vel[..., 1] * w.cos, fwd)  # direction of w from the heading
        self.backwards = reverse_flags(self.backwards, np.abs(off), g.reverse_hysteresis)
        off = np.where(self.backwards, off - np.copysign(np.pi, off), off)  # the back faces w
        s2 = np.sum(vel * vel, axis=-1)
        turn = g.k_theta * off * s2 / (s2 + g.velocity_hold**2)
        cmd = np.clip(np.stack((fwd, turn), axis=-1), -self.limits, self.limits)
        return cmd, d_sync

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Actions ``(B, N, 2)`` float32 (torques, or velocity commands on a velocity task); advances the integral.

        A batch size other than the current one re-sizes (and clears) the state.
        """
        x = check_obs(obs, self.n_robots)
        cmd, d_sync = self.commands(x)
        if self.velocity_actions:
            out, cut = (cmd / self.limits if self.normalised else cmd), np.zeros(x.shape[:2], dtype=bool)
        else:
            state = np.zeros(x.shape[:2] + (5,))
            state[..., V], state[..., OMEGA] = x[..., _OBS_V], x[..., _OBS_OMEGA]
            limit = self.config.torque_limit
            out = velocity_loop_torque(state, cmd, self._nominal, self.config.velocity_loop.bandwidth, limit)
            cut = np.max(np.abs(out), axis=-1) >= limit * (1.0 - 1e-9)  # scaled onto the limit (never for inf)
            big = float(np.finfo(np.float32).max)
            out = np.clip(out / self._unit, max(self._low, -big), min(self._high, big))
        self.saturated = cut
        step = np.where(cut[..., None], 0.0, self.dt * d_sync)
        self.integral = (1.0 - self.gains.integral_leak * self.dt) * self.integral + step
        return out.astype(np.float32)
