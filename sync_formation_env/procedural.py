"""Seeded procedural formations: one formation seed → one ordinary, validated :class:`EnvConfig`.

A formation seed fixes the *task* (number of robots, parameter angles, shape schedule, half-axes and
centre path); the reset seed of the environment still fixes the episode's noise. Every draw comes from
its own ``numpy.random.default_rng(seed)`` stream, in a fixed order, so a seed means the same formation
on every machine and in every process, whatever else was drawn before.

What is drawn (all uniform within the ranges of :class:`FormationRanges`, bounds included):

| quantity | range (default) | unit |
|---|---|---|
| N robots | integer in ``n_robots`` (4 … 6) | — |
| half-axes a, b (their means when they oscillate) | ``a``, ``b`` (2 … 5) | m |
| shape power m(t) = m_f + (m_0 − m_f) e^{−t/T} | m_0 in ``power_start`` (0.8 … 1.5), m_f in ``power_final`` (1 … 3), T in ``power_time_constant`` (0.5 … 2) | —, —, s |
| oscillation of a(t), b(t) (each its own sine, random phase) | amplitude / mean in ``axis_variation`` (0 … 0.2), period in ``axis_period`` (8 … 20) | —, s |
| centre path | one of ``centre_paths`` (fixed at the origin, straight line from the origin, circle through the origin) | — |
| centre speed (line and circle), circle radius | ``centre_speed`` (0.1 … 0.5), ``circle_radius`` (1 … 3) | m/s, m |
| parameter angles ϕ_i (sorted: the ring follows the curve) | every ϕ_i at least ``axis_clearance`` (0.25) from the axes, neighbours at least ``min_angle_gap`` (0.35) apart | rad |

``asymmetric=True`` also rejects angle sets that are symmetric or evenly spaced (:func:`is_symmetric`).
Angle sets are drawn by rejection (at most ``max_tries`` tries); ranges that leave no room for N
angles are refused when the ranges are built.

Formation seeds are split in three disjoint, named ranges, one per role, so that generalisation to unseen
formations is measurable and no choice is made on a formation trained on: :data:`TRAIN_FORMATION_SEEDS`
(0 … 499 999), :data:`VALIDATION_FORMATION_SEEDS` (500 000 … 999 999) and :data:`TEST_FORMATION_SEEDS`
(1 000 000 … 1 009 999); :func:`formation_seeds` gives the first ``count`` of any.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ._validate import check_range_pair, is_real
from .config import EnvConfig
from .formation import CircleCentre, Constant, ExponentialApproach, FixedCentre, FormationSpec, LineCentre, Sinusoid

__all__ = [
    "CENTRE_PATHS",
    "FormationRanges",
    "FINAL_FORMATION_SEEDS",
    "FORMATION_SEED_RANGES",
    "TEST_FORMATION_SEEDS",
    "TRAIN_FORMATION_SEEDS",
    "VALIDATION_FORMATION_SEEDS",
    "formation_seeds",
    "generate_formation",
    "is_symmetric",
    "shape_symmetries",
]

CENTRE_PATHS = ("fixed", "line", "circle")

TRAIN_FORMATION_SEEDS = range(0, 500_000)
"""Formation seeds for training (disjoint from the validation and test ranges)."""

VALIDATION_FORMATION_SEEDS = range(500_000, 1_000_000)
"""Formation seeds of validation episodes: every choice is made on these, none is trained on."""

TEST_FORMATION_SEEDS = range(1_000_000, 1_010_000)
"""Formation seeds held out for testing generalisation to unseen formations."""

FINAL_FORMATION_SEEDS = range(1_010_000, 1_020_000)
"""Formation seeds of the sealed final split: never used before the final scoring."""

FORMATION_SEED_RANGES = {
    "train": TRAIN_FORMATION_SEEDS, "validation": VALIDATION_FORMATION_SEEDS, "test": TEST_FORMATION_SEEDS,
    "final": FINAL_FORMATION_SEEDS,
}  # fmt: skip
"""Role -> its formation seeds; the ranges are pairwise disjoint (``tests/test_seeds.py``)."""
_SPLITS = FORMATION_SEED_RANGES
_MAX_ROBOTS = 32


def _is_real(value: object) -> bool:
    return is_real(value) and math.isfinite(value)  # type: ignore[arg-type]


def _check_int_pair(name: str, value: object, lo: int, hi: int) -> tuple[int, int]:
    try:
        low, high = value  # type: ignore[misc]
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a pair (low, high) of integers, got {value!r}") from None
    ok = all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) for v in (low, high))
    if not ok or not lo <= low <= high <= hi:
        raise ValueError(f"{name} must be integers with {lo} <= low <= high <= {hi}, got {value!r}")
    return (int(low), int(high))


@dataclass(frozen=True)
class FormationRanges:
    """The ranges a procedural formation is drawn from (each a pair ``(low, high)``, bounds included).

    :param n_robots: number of robots N, integers (3 <= low <= high <= 32).
    :param a: x half-axis [m] (its mean when it oscillates), > 0.
    :param b: y half-axis [m] (its mean when it oscillates), > 0.
    :param power_start: shape power m_0 at t = 0 (1: ellipse), > 0.
    :param power_final: shape power m_f as t → ∞ (3: the paper's pinched diamond), > 0.
    :param power_time_constant: time constant T of m(t) [s], > 0.
    :param axis_variation: amplitude of a(t) and b(t) as a fraction of their mean, in [0, 0.9]; a drawn
        value of 0 gives a constant half-axis. ``(0, 0)`` turns the oscillation off.
    :param axis_period: period of the oscillation of a(t) and b(t) [s], > 0.
    :param centre_paths: the centre-path kinds drawn from, uniformly: any of ``"fixed"`` (the origin),
        ``"line"`` (from the origin, uniformly random direction) and ``"circle"`` (a circle through the
        origin, random direction of its centre and of travel).
    :param centre_speed: speed of the centre on a line or a circle [m/s], >= 0.
    :param circle_radius: radius of a circular centre path [m], > 0.
    :param axis_clearance: least angular distance of every ϕ_i from the shape's axes [rad], in
        [0.01, π/4): ``c_i = A_i⁻¹`` has entries ``|cos ϕ_i|^{−m}``, ``|sin ϕ_i|^{−m}`` that blow up there.
    :param min_angle_gap: least angular distance between two robots' ϕ [rad], > 0.
    :param asymmetric: reject angle sets that :func:`is_symmetric` calls symmetric.
    :param symmetry_tolerance: the tolerance of that test [rad], > 0.
    :param max_tries: rejection-sampling tries for the angles before ``ValueError``.
    """

    n_robots: tuple[int, int] = (4, 6)
    a: tuple[float, float] = (2.0, 5.0)
    b: tuple[float, float] = (2.0, 5.0)
    power_start: tuple[float, float] = (0.8, 1.5)
    power_final: tuple[float, float] = (1.0, 3.0)
    power_time_constant: tuple[float, float] = (0.5, 2.0)
    axis_variation: tuple[float, float] = (0.0, 0.2)
    axis_period: tuple[float, float] = (8.0, 20.0)
    centre_paths: tuple[str, ...] = CENTRE_PATHS
    centre_speed: tuple[float, float] = (0.1, 0.5)
    circle_radius: tuple[float, float] = (1.0, 3.0)
    axis_clearance: float = 0.25
    min_angle_gap: float = 0.35
    asymmetric: bool = False
    symmetry_tolerance: float = 0.1
    max_tries: int = 10_000

    def __post_init__(self) -> None:
        p = "FormationRanges."
        object.__setattr__(self, "n_robots", _check_int_pair(p + "n_robots", self.n_robots, 3, _MAX_ROBOTS))
        inf = math.inf
        for name in ("a", "b", "power_start", "power_final", "power_time_constant", "axis_period", "circle_radius"):
            pair = check_range_pair(p + name, getattr(self, name), 0.0, inf)
            if pair[0] <= 0:
                raise ValueError(f"{p}{name} must be > 0, got {getattr(self, name)!r}")
            object.__setattr__(self, name, pair)
        object.__setattr__(self, "axis_variation", check_range_pair(p + "axis_variation", self.axis_variation, 0, 0.9))
        object.__setattr__(self, "centre_speed", check_range_pair(p + "centre_speed", self.centre_speed, 0.0, inf))
        paths = self.centre_paths
        if isinstance(paths, str) or not isinstance(paths, (tuple, list)) or not paths:
            raise ValueError(f"{p}centre_paths must be a non-empty tuple of {CENTRE_PATHS}, got {paths!r}")
        bad = [k for k in paths if k not in CENTRE_PATHS]
        if bad:
            raise ValueError(f"{p}centre_paths: unknown kind(s) {bad}; allowed: {CENTRE_PATHS}")
        object.__setattr__(self, "centre_paths", tuple(paths))
        clear, gap = self.axis_clearance, self.min_angle_gap
        if not (_is_real(clear) and 0.01 <= clear < math.pi / 4):
            raise ValueError(f"{p}axis_clearance must be a number in [0.01, pi/4) rad, got {clear!r}")
        if not (_is_real(gap) and 0 < gap < math.pi):
            raise ValueError(f"{p}min_angle_gap must be a number in (0, pi) rad, got {gap!r}")
        if not isinstance(self.asymmetric, bool):
            raise ValueError(f"{p}asymmetric must be a bool, got {self.asymmetric!r}")
        tol = self.symmetry_tolerance
        if not (_is_real(tol) and 0 < tol < math.pi / 4):
            raise ValueError(f"{p}symmetry_tolerance must be a number in (0, pi/4) rad, got {tol!r}")
        if isinstance(self.max_tries, bool) or not isinstance(self.max_tries, int) or self.max_tries < 1:
            raise ValueError(f"{p}max_tries must be an integer >= 1, got {self.max_tries!r}")
        # A necessary condition for room: N gaps of at least min_angle_gap round the circle, and at most
        # 1 + floor(arc / gap) angles in each quadrant's admissible arc of π/2 − 2·clearance.
        n_max = self.n_robots[1]
        per_quadrant = 1 + math.floor((math.pi / 2 - 2 * clear) / gap + 1e-12)
        if n_max * gap > 2 * math.pi or n_max > 4 * per_quadrant:
            raise ValueError(
                f"{p}n_robots up to {n_max} do not fit with axis_clearance={clear} and min_angle_gap={gap}; "
                "lower the clearance, the gap or n_robots"
            )


# --------------------------------------------------------------------------------------------
# Symmetry of an angle set
# --------------------------------------------------------------------------------------------
def shape_symmetries() -> tuple[tuple[str, int, float], ...]:
    """The seven non-identity symmetries of a super-ellipse with a = b, as maps ``ϕ ↦ s·ϕ + k``.

    Returned as ``(name, s, k)``. A super-ellipse ``|x/a|^{2/m} + |y/b|^{2/m} = 1`` is mapped onto
    itself by the reflections in its axes and the half turn (for every a, b) and, when a = b, by the
    quarter turns and the reflections in its diagonals: the dihedral group of the square, which the
    symmetry test uses whatever a and b are (a drawn a(t), b(t) may cross each other).
    """
    h = math.pi / 2
    return (
        ("reflect x-axis", -1, 0.0),
        ("reflect y-axis", -1, math.pi),
        ("half turn", 1, math.pi),
        ("quarter turn", 1, h),
        ("three-quarter turn", 1, 3 * h),
        ("reflect diagonal y=x", -1, h),
        ("reflect diagonal y=-x", -1, 3 * h),
    )


def _circ(d: np.ndarray) -> np.ndarray:
    """Circular distance of angle differences, in [0, π]."""
    return np.abs((d + math.pi) % (2 * math.pi) - math.pi)


def is_symmetric(phi: np.ndarray | tuple[float, ...], tolerance: float = 0.1) -> bool:
    """Whether an angle set is symmetric or evenly spaced within ``tolerance`` [rad].

    Precisely: ``True`` when (a) some non-identity symmetry g of the square (:func:`shape_symmetries`)
    maps the set onto itself to within the tolerance — every g(ϕ_i) lies within ``tolerance`` of some
    ϕ_j, and the map is one-to-one — or (b) the largest and the smallest gap between neighbouring
    angles around the circle differ by at most ``tolerance`` (evenly spaced, at any rotation).
    Under (a) the robots' errors c_i e_i can be equal by symmetry alone, so the coupling is never
    exercised; (b) is rejected too, as index-space symmetry.

    :param phi: parameter angles [rad], shape ``(N,)``.
    :param tolerance: the tolerance [rad], > 0.
    """
    phi = np.asarray(phi, dtype=float).ravel()
    if not (is_real(tolerance) and tolerance > 0):  # type: ignore[operator]
        raise ValueError(f"tolerance must be > 0 rad, got {tolerance!r}")
    w = np.sort(np.mod(phi, 2 * math.pi))
    gaps = np.diff(np.concatenate([w, w[:1] + 2 * math.pi]))
    if gaps.max() - gaps.min() <= tolerance:
        return True
    for _, s, k in shape_symmetries():
        image = s * phi + k
        dist = _circ(image[:, None] - phi[None, :])  # (N, N)
        nearest = np.argmin(dist, axis=1)
        if np.all(dist[np.arange(phi.size), nearest] <= tolerance) and np.unique(nearest).size == phi.size:
            return True
    return False


# --------------------------------------------------------------------------------------------
# The generator
# --------------------------------------------------------------------------------------------
def _uniform(rng: np.random.Generator, pair: tuple[float, float]) -> float:
    lo, hi = pair
    return float(lo + (hi - lo) * rng.random())


def _draw_angles(rng: np.random.Generator, n: int, ranges: FormationRanges) -> tuple[float, ...]:
    clear, arc = ranges.axis_clearance, math.pi / 2 - 2 * ranges.axis_clearance
    for _ in range(ranges.max_tries):
        quadrant = rng.integers(0, 4, size=n)
        phi = np.sort(quadrant * (math.pi / 2) + clear + arc * rng.random(n))
        gaps = np.diff(np.concatenate([phi, phi[:1] + 2 * math.pi]))
        if gaps.min() < ranges.min_angle_gap:
            continue
        if ranges.asymmetric and is_symmetric(phi, ranges.symmetry_tolerance):
            continue
        return tuple(float(p) for p in phi)
    raise ValueError(
        f"no admissible angle set for N={n} in {ranges.max_tries} tries (axis_clearance="
        f"{ranges.axis_clearance}, min_angle_gap={ranges.min_angle_gap}, asymmetric={ranges.asymmetric}); "
        "loosen the ranges or raise max_tries"
    )


def _draw_axis(
    rng: np.random.Generator, mean_range: tuple[float, float], ranges: FormationRanges
) -> Constant | Sinusoid:
    mean = _uniform(rng, mean_range)
    rel = _uniform(rng, ranges.axis_variation)
    period = _uniform(rng, ranges.axis_period)
    phase = 2 * math.pi * float(rng.random())
    if rel == 0.0:
        return Constant(mean)
    return Sinusoid(mean=mean, amplitude=rel * mean, period=period, phase=phase)


def _draw_centre(rng: np.random.Generator, ranges: FormationRanges) -> FixedCentre | LineCentre | CircleCentre:
    kind = ranges.centre_paths[int(rng.integers(0, len(ranges.centre_paths)))]
    speed = _uniform(rng, ranges.centre_speed)
    radius = _uniform(rng, ranges.circle_radius)
    direction = 2 * math.pi * float(rng.random())
    if kind == "fixed" or speed == 0.0:
        return FixedCentre(0.0, 0.0)
    if kind == "line":
        return LineCentre(start=(0.0, 0.0), velocity=(speed * math.cos(direction), speed * math.sin(direction)))
    # A circle through the origin, travelled counter-clockwise from the origin: its centre lies at
    # distance `radius` in `direction` (so every initial direction of travel can occur).
    centre = (radius * math.cos(direction), radius * math.sin(direction))
    return CircleCentre(radius=radius, period=2 * math.pi * radius / speed, centre=centre, phase=direction + math.pi)


def generate_formation(
    seed: int, ranges: FormationRanges = FormationRanges(), *, base: EnvConfig | None = None
) -> EnvConfig:
    """The formation of ``seed``, drawn from ``ranges``, as a validated :class:`EnvConfig`.

    Deterministic per seed: the draws use ``numpy.random.default_rng(seed)`` only, in a fixed order
    (N, angles, a, b, power schedule, centre), never the global random state.

    :param seed: the formation seed, an integer >= 0 (see :data:`TRAIN_FORMATION_SEEDS`,
        :data:`TEST_FORMATION_SEEDS`).
    :param ranges: the ranges to draw from (:class:`FormationRanges`).
    :param base: every setting other than ``n_robots`` and ``formation`` (torque limit, horizon,
        options, ...); default the ``paper`` preset. Per-robot parameter arrays in ``base.robot`` must
        fit the drawn N.
    :returns: ``base`` with the drawn ``n_robots`` and ``formation``.
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    if not isinstance(ranges, FormationRanges):
        raise ValueError(f"ranges must be a FormationRanges, got {type(ranges).__name__}")
    if base is None:
        from .scenarios import make_config

        base = make_config("paper")
    elif not isinstance(base, EnvConfig):
        raise ValueError(f"base must be an EnvConfig or None, got {type(base).__name__}")
    rng = np.random.default_rng(int(seed))
    n = int(rng.integers(ranges.n_robots[0], ranges.n_robots[1] + 1))
    phi = _draw_angles(rng, n, ranges)
    a = _draw_axis(rng, ranges.a, ranges)
    b = _draw_axis(rng, ranges.b, ranges)
    power = ExponentialApproach(
        start=_uniform(rng, ranges.power_start),
        final=_uniform(rng, ranges.power_final),
        time_constant=_uniform(rng, ranges.power_time_constant),
    )
    centre = _draw_centre(rng, ranges)
    formation = FormationSpec(power=power, a=a, b=b, centre=centre, phi=phi)
    return dataclasses.replace(base, n_robots=n, formation=formation)


def formation_seeds(split: str, count: int) -> tuple[int, ...]:
    """The first ``count`` formation seeds of ``split``.

    :param split: ``"train"``, ``"validation"`` or ``"test"`` (:data:`FORMATION_SEED_RANGES`).
    :param count: how many, 1 … the size of the split.
    """
    if split not in _SPLITS:
        raise ValueError(f"split must be one of {tuple(_SPLITS)}, got {split!r}")
    seeds = _SPLITS[split]
    if isinstance(count, bool) or not isinstance(count, int) or not 1 <= count <= len(seeds):
        raise ValueError(f"count must be an integer in [1, {len(seeds)}] for split {split!r}, got {count!r}")
    return tuple(seeds[:count])
