"""Limited grip: a Coulomb friction limit on the lateral constraint force, beyond which the robot skids.

Configured by ``EnvConfig(slip=SlipSpec(friction_coefficient=μ))``; the earlier bare field
``EnvConfig.friction_coefficient`` is still accepted (converted into ``slip``, with a
``DeprecationWarning``) and always reads the same ``μ`` as ``slip.friction_coefficient``.

Without the option (``friction_coefficient = None``, the default) the robot never slips: the lateral
constraint ``−sin θ ẋ + cos θ ẏ = 0`` is exact and the state stays ``(x, y, θ, v, ω)``.

With a friction coefficient ``μ`` the robot gets a lateral velocity ``u`` (kept by the engine in a
separate ``(B, N)`` array), its world velocity is ``q̇ = v h + u n``, and Newton's law in the body frame
(``h`` heading, ``n`` left normal, external force ``F``, lateral ground force ``λ1``) reads

    (m + 2 I_w/r²) v̇ = (τ_R + τ_L)/r + F·h + m u ω          (wheels still roll without slipping)
    m u̇              = λ1 + F·n − m v ω,        |λ1| <= μ m g
    (I + 2 b² I_w/r²) ω̇ = b (τ_R − τ_L)/r + τ_z            (λ1 acts on the axle line: no yaw moment)

``λ1`` is the ground's reaction, found each physics step ``dt`` by a velocity-level projection (as in
rigid-body simulators): the force that would bring ``u`` to zero within the step,

    λ1* = m (v ω − u/dt) − F·n,         λ1 = clip(λ1*, −μ m g, μ m g).

If ``|λ1*| <= μ m g`` the wheels grip: ``u`` is set to exactly 0 (stiction). Otherwise the robot skids:
``u ← u + dt (λ1 + F·n − m v ω)/m``. The step is split: the nonholonomic part (x, y, θ, v, ω) is
advanced by the engine's integrator with the ``m u ω`` term held over the step, and the position then
moves sideways by ``dt (u_old + u_new)/2`` along the normal at the mid-step heading. This is first
order in ``dt`` on the lateral channel. A robot that grips (``u = 0`` throughout) follows exactly the
no-slip trajectory. The engine reports λ1 at the end of a control step: this projection evaluated on
the end state (the instant of the no-slip ``λ1 = m v ω``). Only the lateral force is limited (no friction ellipse coupling it to traction).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from .disturbances import equivalent_wheel_torque
from .dynamics import OMEGA, THETA, V, X, Y
from .options import EngineOption, PhysicsStep
from .params import PhysicalParams

if TYPE_CHECKING:  # pragma: no cover - typing only
    from .config import EnvConfig

__all__ = [
    "GRAVITY", "SlipSpec", "SlipOption", "SlipForces", "check_friction", "lateral_force", "apply_lateral_motion",
]  # fmt: skip

GRAVITY = 9.81  #: [m/s²]


def check_friction(mu: float | None) -> None:
    """``mu`` must be ``None`` (no slip) or a finite number > 0."""
    if mu is None:
        return
    if isinstance(mu, bool) or not isinstance(mu, (int, float)) or not (math.isfinite(mu) and mu > 0):
        raise ValueError(f"friction_coefficient must be None (never slip) or a finite number > 0, got {mu!r}")


@dataclass(frozen=True)
class SlipSpec:
    """The lateral friction limit.

    :param friction_coefficient: ``μ`` of ``|λ1| <= μ m g`` (a finite number > 0), or ``None`` (the
        default): the robot never slips.
    """

    friction_coefficient: float | None = None

    def __post_init__(self) -> None:
        check_friction(self.friction_coefficient)

    @property
    def enabled(self) -> bool:
        """Whether the grip is limited."""
        return self.friction_coefficient is not None

    def check_config(self, config: EnvConfig) -> None:
        """Nothing to check against the rest of the settings.

        :param config: the environment settings.
        """

    def make_option(self, config: EnvConfig, batch_size: int) -> SlipOption | None:
        """The engine option (``None`` without a friction limit).

        :param config: the environment settings.
        :param batch_size: ``B``.
        """
        return SlipOption(self, batch_size, config.n_robots) if self.enabled else None


class SlipOption(EngineOption):
    """The friction limit inside the engine: the lateral channel of every physics step (module docstring).

    It comes after the pushes (config field order), whose lateral force it takes into account.

    :param spec: the friction limit.
    :param batch_size: ``B``.
    :param n_robots: ``N``.
    """

    lateral_motion = True

    def __init__(self, spec: SlipSpec, batch_size: int, n_robots: int) -> None:
        super().__init__(batch_size, n_robots)
        self.mu: float = spec.friction_coefficient  # type: ignore[assignment]
        self._slip: SlipForces | None = None
        self._theta0: np.ndarray | None = None

    def _lateral_force(self, step: PhysicsStep) -> np.ndarray:
        lat = step.lateral_force
        return np.zeros_like(step.lateral_velocity) if lat is None else lat

    def forces(self, step: PhysicsStep) -> None:
        state, u, p = step.state, step.lateral_velocity, step.params
        self._slip = lateral_force(state, u, self._lateral_force(step), p, self.mu, step.dt)
        step.add_wheel_torque(equivalent_wheel_torque(p.m * u * state[..., OMEGA], np.zeros_like(u), p))
        self._theta0 = state[..., THETA].copy()

    def after_physics(self, step: PhysicsStep) -> None:
        slip = self._slip
        apply_lateral_motion(step.state, self._theta0, step.lateral_velocity, slip.u_next, step.dt)  # type: ignore[union-attr, arg-type]
        step.lateral_velocity = slip.u_next  # type: ignore[union-attr]
        step.slipping |= slip.slipping  # type: ignore[union-attr]

    def finish(self, step: PhysicsStep, lagrange: np.ndarray) -> None:
        # λ1 at the end of the step, the instant of the no-slip λ1 = m v ω
        f_lat = self._lateral_force(step)
        lagrange[..., 0] = lateral_force(
            step.state, step.lateral_velocity, f_lat, step.params, self.mu, step.dt
        ).friction


class SlipForces(NamedTuple):
    """The lateral channel over one physics step, each ``(B, N)``."""

    friction: np.ndarray  #: λ1 actually applied [N]
    slipping: np.ndarray  #: bool, the friction limit was reached (the robot skids)
    u_next: np.ndarray  #: lateral velocity at the end of the step [m/s]


def lateral_force(
    state: np.ndarray, u: np.ndarray, f_lat: np.ndarray, p: PhysicalParams, mu: float, dt: float
) -> SlipForces:
    """Friction force and lateral velocity update for one physics step (see the module docstring).

    :param state: robot states ``(B, N, 5)`` at the start of the step.
    :param u: lateral velocities ``(B, N)`` [m/s].
    :param f_lat: lateral external force ``F·n`` ``(B, N)`` [N].
    :param p: the robots' physical parameters.
    :param mu: friction coefficient.
    :param dt: physics step [s].
    """
    vw = state[..., V] * state[..., OMEGA]
    limit = mu * p.m * GRAVITY
    required = p.m * (vw - u / dt) - f_lat
    slipping = np.abs(required) > limit
    friction = np.clip(required, -limit, limit)
    u_next = np.where(slipping, u + dt * ((friction + f_lat) / p.m - vw), 0.0)
    return SlipForces(friction, slipping, u_next)


def apply_lateral_motion(
    state: np.ndarray, theta_start: np.ndarray, u: np.ndarray, u_next: np.ndarray, dt: float
) -> None:
    """Move the positions of ``state`` (in place) sideways by ``dt (u + u_next)/2`` along the mid-step normal."""
    moved = (u != 0) | (u_next != 0)
    if not np.any(moved):
        return
    mid = 0.5 * (theta_start + state[..., THETA])
    d = np.where(moved, 0.5 * dt * (u + u_next), 0.0)
    state[..., X] -= d * np.sin(mid)
    state[..., Y] += d * np.cos(mid)
