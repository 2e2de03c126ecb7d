"""External disturbances: a force and a torque on chosen robots, as an impulse, a step or a periodic push.

A :class:`Disturbance` acts on the robots listed in ``robots`` (all when ``None``) with a world-frame
force ``F = (F_x, F_y)`` [N] applied at the centre of mass and a yaw torque ``τ_z`` [N·m]. Its time
profile ``s(t)`` multiplies both:

| ``kind`` | ``s(t)`` |
|---|---|
| ``"impulse"`` | 1 during the one environment step that starts at the first step time ``>= start``, else 0 (so it delivers the momentum ``F·Δt``) |
| ``"step"`` | 1 for ``start <= t < start + duration``, else 0 (``duration = inf``: for ever) |
| ``"periodic"`` | ``sin(2π (t − start) / period)`` for ``start <= t < start + duration``, else 0 |

``t`` is the time at the start of each physics step; the value is held over that step (zero-order
hold, like the torques). Several disturbances add up.

**Effect on a nonholonomic robot.** Only the components that the constraints let through move the
robot: the longitudinal part ``F·h`` adds to the forward dynamics, ``τ_z`` to the yaw dynamics,

    (m + 2 I_w/r²) v̇ = (τ_R + τ_L)/r + F·h,      (I + 2 b² I_w/r²) ω̇ = b (τ_R − τ_L)/r + τ_z,

and the lateral part ``F·n`` is taken by the lateral constraint force, ``λ1 = m v ω − F·n``. With a
friction limit (:mod:`sync_formation_env.slip`) a large enough ``F·n`` makes the robot skid. The engine
feeds ``F·h`` and ``τ_z`` to the single dynamics implementation as the equivalent wheel torques of
:func:`equivalent_wheel_torque`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .params import PhysicalParams

__all__ = ["Disturbance", "DISTURBANCE_KINDS", "external_wrench", "equivalent_wheel_torque", "check_disturbances"]

DISTURBANCE_KINDS = ("impulse", "step", "periodic")


@dataclass(frozen=True)
class Disturbance:
    """One external push.

    :param kind: ``"impulse"``, ``"step"`` or ``"periodic"`` (see the module table).
    :param start: time it begins [s], finite and >= 0.
    :param force: world-frame force ``(F_x, F_y)`` [N], finite.
    :param torque: yaw torque ``τ_z`` [N·m], finite.
    :param duration: how long a step or periodic disturbance lasts [s], > 0 (``inf`` allowed); unused by impulses.
    :param period: period of a periodic disturbance [s], > 0.
    :param robots: indices of the robots it acts on; ``None``: every robot.
    """

    kind: str = "step"
    start: float = 0.0
    force: tuple[float, float] = (0.0, 0.0)
    torque: float = 0.0
    duration: float = math.inf
    period: float = 1.0
    robots: tuple[int, ...] | None = None

    def __post_init__(self) -> None:
        if self.kind not in DISTURBANCE_KINDS:
            raise ValueError(f"Disturbance.kind must be one of {DISTURBANCE_KINDS}, got {self.kind!r}")
        if not (isinstance(self.start, (int, float)) and math.isfinite(self.start) and self.start >= 0):
            raise ValueError(f"Disturbance.start must be a finite time >= 0 s, got {self.start!r}")
        try:
            fx, fy = (float(f) for f in self.force)
        except (TypeError, ValueError):
            raise ValueError(f"Disturbance.force must be a pair (F_x, F_y) in N, got {self.force!r}") from None
        if not (math.isfinite(fx) and math.isfinite(fy)):
            raise ValueError(f"Disturbance.force must be finite, got {self.force!r}")
        object.__setattr__(self, "force", (fx, fy))
        if not (isinstance(self.torque, (int, float)) and math.isfinite(self.torque)):
            raise ValueError(f"Disturbance.torque must be a finite number in N·m, got {self.torque!r}")
        if not (isinstance(self.duration, (int, float)) and self.duration > 0) or math.isnan(self.duration):
            raise ValueError(f"Disturbance.duration must be > 0 s (inf allowed), got {self.duration!r}")
        if not (isinstance(self.period, (int, float)) and math.isfinite(self.period) and self.period > 0):
            raise ValueError(f"Disturbance.period must be finite and > 0 s, got {self.period!r}")
        if self.robots is not None:
            robots = tuple(self.robots)
            if not robots or not all(isinstance(i, int) and not isinstance(i, bool) and i >= 0 for i in robots):
                raise ValueError(
                    f"Disturbance.robots must be None or a non-empty tuple of indices >= 0, got {self.robots!r}"
                )
            object.__setattr__(self, "robots", robots)

    def profile(self, t: np.ndarray, control_dt: float) -> np.ndarray:
        """``s(t)`` for times ``t`` of shape ``(B,)``."""
        t = np.asarray(t, dtype=float)
        if self.kind == "impulse":
            first = math.ceil(self.start / control_dt - 1e-9) * control_dt  # first step start >= start
            return ((t >= first - 1e-9 * control_dt) & (t < first + control_dt * (1 - 1e-9))).astype(float)
        active = (t >= self.start) & (t < self.start + self.duration)
        if self.kind == "step":
            return active.astype(float)
        return np.where(active, np.sin(2.0 * math.pi * (t - self.start) / self.period), 0.0)


def check_disturbances(disturbances: Sequence[Disturbance], n_robots: int) -> tuple[Disturbance, ...]:
    """Validate a sequence of disturbances for ``n_robots``; return it as a tuple."""
    out = tuple(disturbances)
    for k, d in enumerate(out):
        if not isinstance(d, Disturbance):
            raise ValueError(f"disturbances[{k}] must be a Disturbance, got {type(d).__name__}")
        if d.robots is not None and max(d.robots) >= n_robots:
            raise ValueError(f"disturbances[{k}].robots has index {max(d.robots)} but there are {n_robots} robots")
    return out


def external_wrench(
    disturbances: Sequence[Disturbance], t: np.ndarray, n_robots: int, control_dt: float
) -> tuple[np.ndarray, np.ndarray]:
    """Total world-frame force ``(B, N, 2)`` [N] and yaw torque ``(B, N)`` [N·m] at times ``t`` ``(B,)``."""
    t = np.asarray(t, dtype=float)
    force = np.zeros((t.shape[0], n_robots, 2))
    torque = np.zeros((t.shape[0], n_robots))
    for d in disturbances:
        s = d.profile(t, control_dt)[:, None]  # (B, 1)
        mask = np.ones(n_robots) if d.robots is None else np.isin(np.arange(n_robots), d.robots).astype(float)
        w = s * mask  # (B, N)
        force += w[..., None] * np.asarray(d.force)
        torque += w * d.torque
    return force, torque


def equivalent_wheel_torque(f_long: np.ndarray, tau_z: np.ndarray, p: PhysicalParams) -> np.ndarray:
    """Wheel torques ``(B, N, 2)`` whose effect on ``(v̇, ω̇)`` equals a longitudinal force and a yaw torque.

    ``Δτ_R + Δτ_L = r F_long`` and ``b (Δτ_R − Δτ_L)/r = τ_z``.
    """
    out = np.empty(f_long.shape + (2,))
    s = p.r * f_long
    d = p.r * tau_z / p.b
    out[..., 0] = 0.5 * (s + d)
    out[..., 1] = 0.5 * (s - d)
    return out
