"""Domain randomisation of the robots' inertial and geometric parameters, drawn at reset.

At every reset each robot of each environment gets its own multiplicative factors, drawn uniformly
from the configured ranges with that environment's generator:

| factor | scales | default range |
|---|---|---|
| ``mass`` | body mass ``m_c`` and wheel mass ``m_w`` | (1, 1): off |
| ``inertia`` | body yaw inertia ``I_c`` | (1, 1): off |
| ``wheel_radius`` | wheel radius ``r`` | (1, 1): off |
| ``half_axle`` | half axle width ``b`` | (1, 1): off |

The simulated robot uses the scaled values; a controller built from ``config.robot`` keeps the
nominal ones — that difference is the model mismatch. A range ``(1, 1)`` draws nothing, so an
environment without randomisation consumes no random numbers for it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ._deprecation import deprecated_alias
from ._validate import check_range_pair

__all__ = ["DomainRandomisation", "RANDOMISED_FIELDS", "field_scales", "sample_scales"]

#: factor name -> the :class:`~sync_formation_env.params.RobotParams` fields it multiplies.
RANDOMISED_FIELDS: dict[str, tuple[str, ...]] = {
    "mass": ("body_mass", "wheel_mass"),
    "inertia": ("body_inertia",),
    "wheel_radius": ("wheel_radius",),
    "half_axle": ("half_axle",),
}
_FACTOR_BOUNDS = (0.1, 10.0)


@dataclass(frozen=True)
class DomainRandomisation:
    """Ranges ``(low, high)`` of the per-robot multiplicative factors, each within [0.1, 10].

    :param mass: factor on ``m_c`` and ``m_w``.
    :param inertia: factor on ``I_c``.
    :param wheel_radius: factor on ``r``.
    :param half_axle: factor on ``b``.
    """

    mass: tuple[float, float] = (1.0, 1.0)
    inertia: tuple[float, float] = (1.0, 1.0)
    wheel_radius: tuple[float, float] = (1.0, 1.0)
    half_axle: tuple[float, float] = (1.0, 1.0)

    def __post_init__(self) -> None:
        for name in RANDOMISED_FIELDS:
            pair = check_range_pair(f"randomisation.{name}", getattr(self, name), *_FACTOR_BOUNDS)
            object.__setattr__(self, name, pair)

    @property
    def enabled(self) -> bool:
        """Whether any range is wider than a point or differs from 1."""
        return any(getattr(self, n) != (1.0, 1.0) for n in RANDOMISED_FIELDS)


def sample_scales(spec: DomainRandomisation, rng: np.random.Generator, n_robots: int) -> dict[str, np.ndarray]:
    """Draw one factor per robot for every factor whose range is not ``(1, 1)``.

    :param spec: the ranges.
    :param rng: the environment's generator.
    :param n_robots: ``N``.

    :returns: factor name -> array of shape ``(N,)`` (absent names mean factor 1).
    """
    out: dict[str, np.ndarray] = {}
    for name in RANDOMISED_FIELDS:
        low, high = getattr(spec, name)
        if (low, high) != (1.0, 1.0):
            out[name] = rng.uniform(low, high, size=n_robots)
    return out


def field_scales(factors: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Factors by name -> factors by :class:`RobotParams` field name.

    :param factors: factor name -> per-robot factors.
    """
    return {f: v for name, v in factors.items() for f in RANDOMISED_FIELDS[name]}


#: deprecated American spellings -> the names they stand for (same objects)
_DEPRECATED = {"DomainRandomization": "DomainRandomisation", "RANDOMIZED_FIELDS": "RANDOMISED_FIELDS"}


def __getattr__(name: str) -> Any:
    return deprecated_alias(__name__, name, _DEPRECATED, globals())
