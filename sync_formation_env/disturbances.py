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

**Configuration.** ``EnvConfig(disturbances=DisturbanceSpec(pushes=(Disturbance(...), ...)))``. A bare
tuple of :class:`Disturbance` (the earlier form) is still accepted and converted, with a
``DeprecationWarning``; a :class:`DisturbanceSpec` iterates over its pushes like that tuple did.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ._validate import check_finite, check_positive_or_inf
from .dynamics import THETA
from .options import EngineOption, PhysicsStep
from .params import PhysicalParams

if TYPE_CHECKING:  # pragma: no cover - typing only
    from .config import EnvConfig

__all__ = [
    "Disturbance", "DisturbanceSpec", "DisturbanceOption", "DISTURBANCE_KINDS", "external_wrench",
    "equivalent_wheel_torque", "check_disturbances",
]  # fmt: skip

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
        check_finite("Disturbance.start", self.start, "a finite time >= 0 s")
        if self.start < 0:
            raise ValueError(f"Disturbance.start must be a finite time >= 0 s, got {self.start!r}")
        if isinstance(self.force, (str, bytes)) or any(isinstance(f, bool) for f in _items(self.force)):
            raise ValueError(f"Disturbance.force must be a pair (F_x, F_y) of numbers in N, got {self.force!r}")
        try:
            fx, fy = (float(f) for f in self.force)
        except (TypeError, ValueError):
            raise ValueError(f"Disturbance.force must be a pair (F_x, F_y) in N, got {self.force!r}") from None
        if not (math.isfinite(fx) and math.isfinite(fy)):
            raise ValueError(f"Disturbance.force must be finite, got {self.force!r}")
        object.__setattr__(self, "force", (fx, fy))
        check_finite("Disturbance.torque", self.torque, "a finite number in N·m")
        check_positive_or_inf("Disturbance.duration", self.duration, "s")
        check_finite("Disturbance.period", self.period, "finite and > 0 s")
        if self.period <= 0:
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


def _items(value: object) -> tuple:
    """The items of ``value`` if it is iterable, else ``()``."""
    try:
        return tuple(value)  # type: ignore[call-overload]
    except TypeError:
        return ()


@dataclass(frozen=True)
class DisturbanceSpec:
    """The external pushes of an environment (none by default).

    :param pushes: the disturbances, which add up (a tuple of :class:`Disturbance`; a list is converted).
    """

    pushes: tuple[Disturbance, ...] = ()

    def __post_init__(self) -> None:
        if isinstance(self.pushes, Disturbance) or not isinstance(self.pushes, (tuple, list)):
            raise ValueError(f"disturbances.pushes must be a tuple of Disturbance, got {self.pushes!r}")
        for k, d in enumerate(self.pushes):
            if not isinstance(d, Disturbance):
                raise ValueError(f"disturbances.pushes[{k}] must be a Disturbance, got {type(d).__name__}")
        object.__setattr__(self, "pushes", tuple(self.pushes))

    @property
    def enabled(self) -> bool:
        """Whether there is any push."""
        return bool(self.pushes)

    def __iter__(self) -> Iterator[Disturbance]:
        return iter(self.pushes)

    def __len__(self) -> int:
        return len(self.pushes)

    def __getitem__(self, index: int) -> Disturbance:
        return self.pushes[index]

    def check_config(self, config: EnvConfig) -> None:
        """Every robot index must exist among ``config.n_robots`` robots.

        :param config: the environment settings.
        """
        check_disturbances(self.pushes, config.n_robots)

    def make_option(self, config: EnvConfig, batch_size: int) -> DisturbanceOption | None:
        """The engine option (``None`` without pushes).

        :param config: the environment settings.
        :param batch_size: ``B``.
        """
        return DisturbanceOption(self, batch_size, config.n_robots) if self.enabled else None


class DisturbanceOption(EngineOption):
    """The pushes inside the engine: at every physics step, ``F·h`` and ``τ_z`` as equivalent wheel torques,
    ``F·n`` as a lateral force (taken by the lateral constraint force ``λ1``, or by the slip model).

    :param spec: the pushes.
    :param batch_size: ``B``.
    :param n_robots: ``N``.
    """

    def __init__(self, spec: DisturbanceSpec, batch_size: int, n_robots: int) -> None:
        super().__init__(batch_size, n_robots)
        self.spec = spec

    def forces(self, step: PhysicsStep) -> None:
        force, tau_z = external_wrench(self.spec.pushes, step.time, self.n_robots, step.control_dt)  # type: ignore[arg-type]
        theta = step.state[..., THETA]
        c, sn = np.cos(theta), np.sin(theta)
        self._lateral = -sn * force[..., 0] + c * force[..., 1]
        step.add_lateral_force(self._lateral)
        step.add_wheel_torque(equivalent_wheel_torque(c * force[..., 0] + sn * force[..., 1], tau_z, step.params))

    def finish(self, step: PhysicsStep, lagrange: np.ndarray) -> None:
        lagrange[..., 0] -= self._lateral  # the constraint takes the lateral push: λ1 = m v ω − F·n


def check_disturbances(disturbances: Sequence[Disturbance], n_robots: int) -> tuple[Disturbance, ...]:
    """Validate a sequence of disturbances for ``n_robots``; return it as a tuple.

    :param disturbances: the pushes.
    :param n_robots: ``N``.
    """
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
