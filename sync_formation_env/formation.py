"""The time-varying super-ellipse formation (SPEC §2), with analytic derivatives.

Robot ``i`` keeps a fixed parameter angle ``ϕ_i`` on the curve ``|x/a|^{2/m} + |y/b|^{2/m} = 1``:

    A_i(t)   = diag(spow(cos ϕ_i, m(t)), spow(sin ϕ_i, m(t))),   spow(s, p) = sign(s)·|s|^p
    q_i^d(t) = q_c(t) + A_i(t) (a(t), b(t))ᵀ
    c_i(t)   = A_i(t)⁻¹                     so that c_i (q_i^d − q_c) = (a, b)ᵀ

``m = 1`` is an ellipse, ``m = 2`` a diamond, ``m > 2`` a pinched diamond. Every schedule (``m``,
``a``, ``b``) and every centre path returns its value with first and second time derivatives, so
the velocity and acceleration feed-forward and ``ċ_i``, ``c̈_i`` are exact.

All evaluation is batched: times are arrays of shape ``(B,)``; outputs carry ``(B, N, 2)``, with the
diagonal matrices ``A_i`` and ``c_i`` stored as their diagonals.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np

from ._validate import is_real

__all__ = [
    "Schedule",
    "Constant",
    "ExponentialApproach",
    "Sinusoid",
    "CentrePath",
    "FixedCentre",
    "LineCentre",
    "CircleCentre",
    "LemniscateCentre",
    "FormationSpec",
    "FormationTargets",
    "default_phi",
    "evaluate_formation",
    "shape_curve",
    "spow",
]

ScheduleValue = tuple[np.ndarray, np.ndarray, np.ndarray]


def spow(s: np.ndarray | float, p: np.ndarray | float) -> np.ndarray:
    """Signed power ``sign(s)·|s|^p``."""
    s = np.asarray(s, dtype=float)
    return np.sign(s) * np.abs(s) ** p


def _pos(name: str, value: float) -> None:
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be finite and > 0, got {value!r}")


def _finite(name: str, value: float) -> None:
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value!r}")


# --------------------------------------------------------------------------------------------
# Scalar schedules s(t) -> (s, ṡ, s̈)
# --------------------------------------------------------------------------------------------
@runtime_checkable
class Schedule(Protocol):
    """A scalar function of time with analytic first and second derivatives."""

    def evaluate(self, t: np.ndarray) -> ScheduleValue:  # pragma: no cover - protocol
        """Value and its first and second derivatives at times ``t`` (shape ``(B,)``)."""
        ...

    def bounds(self) -> tuple[float, float]:  # pragma: no cover - protocol
        """Lower and upper bound of the value over all ``t >= 0``."""
        ...


@dataclass(frozen=True)
class Constant:
    """``s(t) = value``."""

    value: float

    def __post_init__(self) -> None:
        _finite("Constant.value", self.value)

    def evaluate(self, t: np.ndarray) -> ScheduleValue:
        z = np.zeros_like(t, dtype=float)
        return z + self.value, z, z.copy()

    def bounds(self) -> tuple[float, float]:
        return (self.value, self.value)


@dataclass(frozen=True)
class ExponentialApproach:
    """``s(t) = final + (start − final)·exp(−t/time_constant)`` — the paper's shape schedule.

    :param start: value at ``t = 0``.
    :param final: value as ``t → ∞``.
    :param time_constant: ``T`` [s], > 0.
    """

    start: float
    final: float
    time_constant: float

    def __post_init__(self) -> None:
        _finite("ExponentialApproach.start", self.start)
        _finite("ExponentialApproach.final", self.final)
        _pos("ExponentialApproach.time_constant", self.time_constant)

    def evaluate(self, t: np.ndarray) -> ScheduleValue:
        k = (self.start - self.final) * np.exp(-np.asarray(t, dtype=float) / self.time_constant)
        return self.final + k, -k / self.time_constant, k / self.time_constant**2

    def bounds(self) -> tuple[float, float]:
        return (min(self.start, self.final), max(self.start, self.final))


@dataclass(frozen=True)
class Sinusoid:
    """``s(t) = mean + amplitude·sin(2π t / period + phase)``."""

    mean: float
    amplitude: float
    period: float
    phase: float = 0.0

    def __post_init__(self) -> None:
        _finite("Sinusoid.mean", self.mean)
        _finite("Sinusoid.amplitude", self.amplitude)
        _pos("Sinusoid.period", self.period)
        _finite("Sinusoid.phase", self.phase)

    def evaluate(self, t: np.ndarray) -> ScheduleValue:
        w = 2.0 * math.pi / self.period
        arg = w * np.asarray(t, dtype=float) + self.phase
        s, c = np.sin(arg), np.cos(arg)
        return self.mean + self.amplitude * s, self.amplitude * w * c, -self.amplitude * w * w * s

    def bounds(self) -> tuple[float, float]:
        a = abs(self.amplitude)
        return (self.mean - a, self.mean + a)


def as_schedule(name: str, value: float | Schedule) -> Schedule:
    """Accept a float (a :class:`Constant`) or a schedule object."""
    if is_real(value):
        return Constant(float(value))
    if isinstance(value, Schedule):
        return value
    raise ValueError(f"{name} must be a float or a Schedule (Constant, ExponentialApproach, Sinusoid), got {value!r}")


# --------------------------------------------------------------------------------------------
# Centre paths q_c(t) -> (q_c, q̇_c, q̈_c), each (B, 2)
# --------------------------------------------------------------------------------------------
@runtime_checkable
class CentrePath(Protocol):
    """A planar path of the formation centre with analytic first and second derivatives."""

    def evaluate(self, t: np.ndarray) -> ScheduleValue:  # pragma: no cover - protocol
        """Position, velocity and acceleration, each of shape ``(B, 2)``."""
        ...


@dataclass(frozen=True)
class FixedCentre:
    """The centre stays at ``(x, y)`` (the paper's case, at the origin)."""

    x: float = 0.0
    y: float = 0.0

    def __post_init__(self) -> None:
        _finite("FixedCentre.x", self.x)
        _finite("FixedCentre.y", self.y)

    def evaluate(self, t: np.ndarray) -> ScheduleValue:
        p = np.zeros(np.shape(t) + (2,))
        p[..., 0] = self.x
        p[..., 1] = self.y
        z = np.zeros_like(p)
        return p, z, z.copy()


@dataclass(frozen=True)
class LineCentre:
    """``q_c(t) = start + velocity·t`` — a straight line at constant velocity [m, m/s]."""

    start: tuple[float, float] = (0.0, 0.0)
    velocity: tuple[float, float] = (0.5, 0.0)

    def __post_init__(self) -> None:
        for k, v in (("start", self.start), ("velocity", self.velocity)):
            if len(v) != 2 or not all(math.isfinite(x) for x in v):
                raise ValueError(f"LineCentre.{k} must be two finite numbers, got {v!r}")

    def evaluate(self, t: np.ndarray) -> ScheduleValue:
        t = np.asarray(t, dtype=float)[..., None]
        vel = np.asarray(self.velocity, dtype=float)
        p = np.asarray(self.start, dtype=float) + vel * t
        return p, np.broadcast_to(vel, p.shape).copy(), np.zeros_like(p)


@dataclass(frozen=True)
class CircleCentre:
    """The centre goes round a circle: ``q_c = centre + radius·(cos(w t + phase), sin(w t + phase))``."""

    radius: float = 2.0
    period: float = 20.0
    centre: tuple[float, float] = (0.0, 0.0)
    phase: float = 0.0

    def __post_init__(self) -> None:
        _pos("CircleCentre.radius", self.radius)
        _pos("CircleCentre.period", self.period)
        _finite("CircleCentre.phase", self.phase)

    def evaluate(self, t: np.ndarray) -> ScheduleValue:
        w = 2.0 * math.pi / self.period
        arg = w * np.asarray(t, dtype=float) + self.phase
        c, s = np.cos(arg), np.sin(arg)
        r = self.radius
        p = np.stack([self.centre[0] + r * c, self.centre[1] + r * s], axis=-1)
        pd = np.stack([-r * w * s, r * w * c], axis=-1)
        pdd = np.stack([-r * w * w * c, -r * w * w * s], axis=-1)
        return p, pd, pdd


@dataclass(frozen=True)
class LemniscateCentre:
    """A figure-eight (lemniscate of Gerono): ``q_c = (A sin(w t), (A/2) sin(2 w t))``."""

    scale: float = 3.0
    period: float = 20.0

    def __post_init__(self) -> None:
        _pos("LemniscateCentre.scale", self.scale)
        _pos("LemniscateCentre.period", self.period)

    def evaluate(self, t: np.ndarray) -> ScheduleValue:
        w = 2.0 * math.pi / self.period
        t = np.asarray(t, dtype=float)
        a = self.scale
        s1, c1 = np.sin(w * t), np.cos(w * t)
        s2, c2 = np.sin(2 * w * t), np.cos(2 * w * t)
        p = np.stack([a * s1, 0.5 * a * s2], axis=-1)
        pd = np.stack([a * w * c1, a * w * c2], axis=-1)
        pdd = np.stack([-a * w * w * s1, -2.0 * a * w * w * s2], axis=-1)
        return p, pd, pdd


# --------------------------------------------------------------------------------------------
# Formation specification
# --------------------------------------------------------------------------------------------
_AXIS_MARGIN = 1e-2  # rad: minimum distance of every ϕ_i from the shape's axes


def default_phi(n_robots: int) -> np.ndarray:
    """``ϕ_i = π/4 + 2π i / n`` — evenly spaced; none lies on an axis unless 8 divides n.

    When 8 divides ``n`` that spacing puts robots on the axes (``c_i`` would not exist), so the ring is
    turned by half a spacing, ``ϕ_i = π/4 + π/n + 2π i / n``, which keeps every robot ``π/n`` from an axis.
    Either way the clearance from the axes is ``π / lcm(n, 4)``, the best an evenly spaced ring can do;
    it is at least the required 0.01 rad for every ``n <= 78`` (larger odd ``n`` need explicit angles).
    """
    offset = math.pi / 4 + (math.pi / n_robots if n_robots % 8 == 0 else 0.0)
    return offset + 2.0 * math.pi * np.arange(n_robots) / n_robots


@dataclass(frozen=True)
class FormationSpec:
    """The formation's shape schedule, centre path and the robots' parameter angles.

    :param power: the super-ellipse exponent ``m(t)`` (> 0 for all t). Paper: ``ExponentialApproach(1, 3, 1)``.
    :param a: x half-axis ``a(t)`` [m] (> 0); a float is a constant.
    :param b: y half-axis ``b(t)`` [m] (> 0); a float is a constant.
    :param centre: the centre path ``q_c(t)``; default fixed at the origin.
    :param phi: parameter angle per robot [rad]; ``None`` means :func:`default_phi`. No angle may lie
        within 0.01 rad of an axis (``c_i = A_i⁻¹`` would not exist), and angles must be distinct.
    """

    power: Schedule = field(default_factory=lambda: ExponentialApproach(1.0, 3.0, 1.0))
    a: float | Schedule = 3.0
    b: float | Schedule = 3.0
    centre: CentrePath = field(default_factory=FixedCentre)
    phi: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        power = as_schedule("FormationSpec.power", self.power)
        object.__setattr__(self, "power", power)
        object.__setattr__(self, "a", as_schedule("FormationSpec.a", self.a))
        object.__setattr__(self, "b", as_schedule("FormationSpec.b", self.b))
        lo, _ = power.bounds()
        if lo <= 0:
            raise ValueError(f"FormationSpec.power m(t) must stay > 0, but its lower bound is {lo}")
        for k in ("a", "b"):
            lo_k, _ = getattr(self, k).bounds()
            if lo_k <= 0:
                raise ValueError(f"FormationSpec.{k}(t) must stay > 0 m, but its lower bound is {lo_k}")
        if not isinstance(self.centre, CentrePath):
            raise ValueError(f"FormationSpec.centre must be a CentrePath, got {self.centre!r}")
        if self.phi is not None:
            phi = tuple(float(p) for p in np.asarray(self.phi, dtype=float).ravel())
            object.__setattr__(self, "phi", phi)
            check_phi(np.asarray(phi))

    def resolve_phi(self, n_robots: int) -> np.ndarray:
        """The parameter angles for ``n_robots`` robots, validated."""
        if self.phi is None:
            phi = default_phi(n_robots)
        else:
            phi = np.asarray(self.phi, dtype=float)
            if phi.shape[0] != n_robots:
                raise ValueError(f"FormationSpec.phi has {phi.shape[0]} angles but n_robots={n_robots}")
        check_phi(phi)
        return phi

    def max_extent(self) -> float:
        """An upper bound of ``max(a, b)`` over time [m]."""
        return max(self.a.bounds()[1], self.b.bounds()[1])


def check_phi(phi: np.ndarray) -> None:
    """Reject angles on (or within 0.01 rad of) an axis, non-finite or repeated angles."""
    if not np.all(np.isfinite(phi)):
        raise ValueError(f"FormationSpec.phi must be finite, got {phi.tolist()}")
    wrapped = np.mod(phi, math.pi / 2)
    dist = np.minimum(wrapped, math.pi / 2 - wrapped)
    bad = np.flatnonzero(dist < _AXIS_MARGIN)
    if bad.size:
        raise ValueError(
            f"FormationSpec.phi[{int(bad[0])}] = {phi[bad[0]]:.6g} rad lies on an axis of the shape "
            f"(it must be at least {_AXIS_MARGIN} rad away from every multiple of pi/2, "
            "otherwise the coupling c_i = A_i^-1 does not exist)"
        )
    w = np.sort(np.mod(phi, 2 * math.pi))
    gaps = np.diff(np.concatenate([w, w[:1] + 2 * math.pi]))
    if phi.size > 1 and np.min(gaps) < 1e-6:
        raise ValueError(f"FormationSpec.phi must hold distinct angles, got {phi.tolist()}")


class FormationTargets(NamedTuple):
    """Desired positions and coupling terms at given times. Shapes ``(B, N, 2)`` unless noted."""

    q: np.ndarray  #: desired position q_i^d [m]
    q_dot: np.ndarray  #: q̇_i^d [m/s]
    q_ddot: np.ndarray  #: q̈_i^d [m/s²]
    c: np.ndarray  #: diagonal of c_i
    c_dot: np.ndarray  #: diagonal of ċ_i
    c_ddot: np.ndarray  #: diagonal of c̈_i
    centre: np.ndarray  #: q_c, shape (B, 2)
    power: np.ndarray  #: m(t), shape (B,)
    power_dot: np.ndarray  #: ṁ(t), shape (B,)
    axes: np.ndarray  #: (a(t), b(t)), shape (B, 2)


_PHI_TERMS: dict[tuple[bytes, int], tuple[np.ndarray, np.ndarray]] = {}
_PHI_TERMS_MAX = 16
_TILE_FROM = 256  # B·N from which per-environment values are tiled rather than broadcast


def _phi_terms(phi: np.ndarray, batch: int) -> tuple[np.ndarray, np.ndarray]:
    """``log|(cos ϕ_i, sin ϕ_i)|`` and ``sign(cos ϕ_i, sin ϕ_i)``, tiled to ``(B, N, 2)`` (cached, read-only)."""
    phi = np.asarray(phi, dtype=float)
    key = (phi.tobytes(), batch)
    hit = _PHI_TERMS.get(key)
    if hit is None:
        cs = np.stack([np.cos(phi), np.sin(phi)], axis=-1)  # (N, 2)
        tiled = []
        for x in (np.log(np.abs(cs)), np.sign(cs)):
            x = np.ascontiguousarray(np.broadcast_to(x, (batch,) + cs.shape))
            x.flags.writeable = False
            tiled.append(x)
        if len(_PHI_TERMS) >= _PHI_TERMS_MAX:
            _PHI_TERMS.clear()
        hit = _PHI_TERMS[key] = (tiled[0], tiled[1])
    return hit


def evaluate_formation(spec: FormationSpec, phi: np.ndarray, t: np.ndarray) -> FormationTargets:
    """Desired positions, their derivatives and the coupling parameters at times ``t``.

    :param spec: the formation.
    :param phi: parameter angles, shape ``(N,)``.
    :param t: times, shape ``(B,)`` [s].

    For large batches every per-environment value is first tiled to a contiguous ``(B, N, 2)`` array,
    so that the arithmetic runs over whole arrays (numpy is slow on broadcasts whose inner axis is
    short); small batches broadcast instead. Both give the same numbers, bit for bit.
    """
    t = np.asarray(t, dtype=float)
    B, N = t.shape[0], np.shape(phi)[0]
    tile = B * N >= _TILE_FROM
    log_abs, sgn = _phi_terms(phi, B if tile else 1)
    m, md, mdd = spec.power.evaluate(t)
    a, ad, add = spec.a.evaluate(t)
    b, bd, bdd = spec.b.evaluate(t)
    qc, qcd, qcdd = spec.centre.evaluate(t)

    def per_env(x: np.ndarray) -> np.ndarray:  # (B,) -> (B, N, 2), or a broadcastable view for small B
        x = np.asarray(x, dtype=float)
        x = x if x.shape == (B,) else np.broadcast_to(x, (B,))
        return np.repeat(x, 2 * N).reshape(B, N, 2) if tile else x[:, None, None]

    def per_env_xy(x: np.ndarray) -> np.ndarray:  # (B, 2) -> (B, N, 2), or a broadcastable view
        x = np.asarray(x, dtype=float)
        x = (x if x.shape == (B, 2) else np.broadcast_to(x, (B, 2)))[:, None, :]
        return np.repeat(x, N, axis=1) if tile else x

    mag = np.exp(per_env(m) * log_abs)  # |s|^m
    dlog = per_env(md) * log_abs  # d/dt log|g|
    dlog_sq = dlog * dlog
    mdd_log = per_env(mdd) * log_abs
    g = sgn * mag  # diag of A_i
    g_d = g * dlog
    g_dd = dlog_sq + mdd_log
    g_dd *= g

    ab_flat = np.stack([a, b], axis=-1)
    ab = per_env_xy(ab_flat)
    ab_d = per_env_xy(np.stack([ad, bd], axis=-1))
    ab_dd = per_env_xy(np.stack([add, bdd], axis=-1))

    q = g * ab
    q += per_env_xy(qc)
    q_dot = g_d * ab
    q_dot += per_env_xy(qcd)
    q_dot += g * ab_d
    q_ddot = g_dd * ab
    q_ddot += per_env_xy(qcdd)
    tmp = 2.0 * g_d
    tmp *= ab_d
    q_ddot += tmp
    np.multiply(g, ab_dd, out=tmp)
    q_ddot += tmp

    c = sgn / mag
    c_dot = -c
    c_dot *= dlog
    c_ddot = dlog_sq
    c_ddot -= mdd_log
    c_ddot *= c
    return FormationTargets(q, q_dot, q_ddot, c, c_dot, c_ddot, qc, m, md, ab_flat)


def shape_curve(
    power: float, a: float, b: float, centre: tuple[float, float] = (0.0, 0.0), n_points: int = 400
) -> np.ndarray:
    """Points of the closed curve ``|x/a|^{2/m} + |y/b|^{2/m} = 1``, shape ``(n_points, 2)``."""
    s = np.linspace(0.0, 2.0 * math.pi, n_points)
    return np.stack([centre[0] + a * spow(np.cos(s), power), centre[1] + b * spow(np.sin(s), power)], axis=-1)
