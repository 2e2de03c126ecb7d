"""The synchronous controller's settings besides its gains: one frozen, validated dataclass.

``ControllerSettings`` holds what :class:`~baselines.synchronous.SynchronousController` used to take as
loose keyword arguments (they still work: ``SynchronousController(config, realisation="heading")`` builds
the settings from them). It is checked when built, each bad value named in a ``ValueError``, and it
round-trips through ``to_dict``/``from_dict`` (JSON-ready) so that runs and evaluations can record the
exact controller they used.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

__all__ = ["ControllerSettings", "REALISATIONS", "SATURATIONS"]

REALISATIONS = ("heading", "heading_scaled", "heading_velocity", "offaxle")
SATURATIONS = ("priority", "scale")


def _positive(name: str, val: Any, unit: str) -> float:
    if isinstance(val, bool) or not (isinstance(val, (int, float)) and math.isfinite(val) and val > 0):
        raise ValueError(f"{name} must be a finite number > 0 {unit}, got {val!r}")
    return float(val)


def _flag(name: str, val: Any) -> bool:
    if not isinstance(val, (bool, int)) or isinstance(val, int) and val not in (0, 1):
        raise ValueError(f"{name} must be true or false, got {val!r}")
    return bool(val)


@dataclass(frozen=True)
class ControllerSettings:
    """Realisation and options of the synchronous controller (:class:`~baselines.synchronous.SynchronousController`).

    :param realisation: one of :data:`REALISATIONS` (see :mod:`baselines.synchronous`).
    :param reverse: heading realisations: drive backwards to a target (direction) behind the robot.
    :param hold_radius: ``δ`` [m], ``heading``: below about this error the heading is held (> 0).
    :param velocity_hold: [m/s], ``heading_velocity``: below about this speed the heading is held (> 0).
    :param reverse_hysteresis: [rad] hysteresis of the forward/reverse switch around ±90°, in [0, π/2).
    :param offaxle_distance: ``L`` [m] of the off-axle point (> 0).
    :param anti_windup: freeze the integral of a robot while its command saturates.
    :param integral_leak: ``κ`` [1/s] (>= 0): the integral obeys ``İ_i = Δε_i − κ I_i``. Over the ring
        ``Σ_i Δε_i = 0``, so without a leak ``Σ_i I_i`` is conserved — until anti-windup freezes some
        robots and not their neighbours, or delayed/dropped messages make the two ends of a link see
        different ε: then ``Σ_i I_i`` drifts and the team settles with a common offset
        ``c_i e_i = −β Σ I / N ≠ 0``. The leak returns ``Σ_i I_i`` to zero (equilibrium
        ``(I + (β/κ) L) x = 0`` has only ``x = 0``). Default 1 /s.
    :param steering_feedforward: ``heading``, ``heading_scaled``: include ``θ̈^d`` and ``θ̇^d`` in the
        steering law (the paper's computed torque); ``False`` steers with ``k_p wrap(θ^d − θ) − k_v ω``.
        ``None`` (default): on for ``heading`` (the paper's law), off for the other realisations.
    :param coupling_bound: ``b`` [m] (> 0, ``inf`` = unbounded, the default): tanh bound of every coupling
        term (:mod:`baselines.synchronous`).
    :param saturation: ``"priority"`` (default: steering first) or ``"scale"`` (the whole wheel pair
        scaled by one factor), see :mod:`baselines.synchronous`.
    """

    realisation: str = "heading_scaled"
    reverse: bool = True
    hold_radius: float = 0.02
    velocity_hold: float = 0.05
    reverse_hysteresis: float = 0.2
    offaxle_distance: float = 0.3
    anti_windup: bool = True
    integral_leak: float = 1.0
    steering_feedforward: bool | None = None
    coupling_bound: float = math.inf
    saturation: str = "priority"

    def __post_init__(self) -> None:
        if self.realisation not in REALISATIONS:
            raise ValueError(f"realisation must be one of {REALISATIONS}, got {self.realisation!r}")
        set_ = lambda k, v: object.__setattr__(self, k, v)
        for name, unit in (("hold_radius", "m"), ("velocity_hold", "m/s"), ("offaxle_distance", "m")):
            set_(name, _positive(name, getattr(self, name), unit))
        h = self.reverse_hysteresis
        if isinstance(h, bool) or not (isinstance(h, (int, float)) and 0 <= h < math.pi / 2):
            raise ValueError(f"reverse_hysteresis must be in [0, pi/2) rad, got {h!r}")
        set_("reverse_hysteresis", float(h))
        k = self.integral_leak
        if isinstance(k, bool) or not (isinstance(k, (int, float)) and math.isfinite(k) and k >= 0):
            raise ValueError(f"integral_leak must be a finite number >= 0 1/s, got {k!r}")
        set_("integral_leak", float(k))
        b = self.coupling_bound
        if isinstance(b, bool) or not (isinstance(b, (int, float)) and b > 0) or math.isnan(b):
            raise ValueError(f"coupling_bound must be a number > 0 m (inf: unbounded), got {b!r}")
        set_("coupling_bound", float(b))
        if self.saturation not in SATURATIONS:
            raise ValueError(f"saturation must be one of {SATURATIONS}, got {self.saturation!r}")
        set_("reverse", _flag("reverse", self.reverse))
        set_("anti_windup", _flag("anti_windup", self.anti_windup))
        if self.steering_feedforward is not None:
            set_("steering_feedforward", _flag("steering_feedforward", self.steering_feedforward))

    def resolved(self) -> ControllerSettings:
        """These settings with ``steering_feedforward`` decided (on for ``heading`` only, unless set)."""
        if self.steering_feedforward is not None:
            return self
        return dataclasses.replace(self, steering_feedforward=self.realisation == "heading")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready fields (an unbounded ``coupling_bound`` as ``None``)."""
        d = dataclasses.asdict(self)
        if math.isinf(d["coupling_bound"]):
            d["coupling_bound"] = None
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ControllerSettings:
        """The inverse of :meth:`to_dict`; unknown keys raise ``ValueError``."""
        unknown = set(d) - {f.name for f in dataclasses.fields(cls)}
        if unknown:
            raise ValueError(f"unknown controller setting(s) {sorted(unknown)}")
        d = dict(d)
        if d.get("coupling_bound", 0) is None:
            d["coupling_bound"] = math.inf
        return cls(**d)
