"""Physical parameters of the differential-drive wheeled mobile robot (SPEC §1).

Defaults are the standard benchmark WMR of Fukao, Nakagawa & Adachi (2000). Every field accepts a
scalar (the same value for all robots) or an array of shape ``(N,)`` (one value per robot), so that
heterogeneous teams and domain randomisation share one code path.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

ArrayOrFloat = float | np.ndarray

__all__ = ["RobotParams", "PhysicalParams"]


@dataclass(frozen=True)
class RobotParams:
    """Inertial and geometric parameters of one differential-drive robot (SI units).

    :param half_axle: ``b`` — half the distance between the driving wheels [m].
    :param wheel_radius: ``r`` — radius of a driving wheel [m].
    :param body_mass: ``m_c`` — body mass without wheels and rotors [kg].
    :param wheel_mass: ``m_w`` — mass of one wheel with its rotor [kg].
    :param body_inertia: ``I_c`` — body yaw inertia about the centre [kg·m²].
    :param wheel_inertia: ``I_w`` — one wheel + rotor about the wheel axis [kg·m²].
    :param wheel_diameter_inertia: ``I_m`` — one wheel + rotor about a wheel diameter [kg·m²].

    Each value is a positive finite float, or an array of shape ``(N,)`` of them.
    """

    half_axle: ArrayOrFloat = 0.75
    wheel_radius: ArrayOrFloat = 0.15
    body_mass: ArrayOrFloat = 30.0
    wheel_mass: ArrayOrFloat = 1.0
    body_inertia: ArrayOrFloat = 15.625
    wheel_inertia: ArrayOrFloat = 0.005
    wheel_diameter_inertia: ArrayOrFloat = 0.0025

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = np.asarray(getattr(self, f.name), dtype=float)
            if value.ndim > 1:
                raise ValueError(f"RobotParams.{f.name} must be a float or a 1-D array, got shape {value.shape}")
            if not np.all(np.isfinite(value)) or np.any(value <= 0):
                raise ValueError(f"RobotParams.{f.name} must be finite and > 0, got {getattr(self, f.name)!r}")

    # --- derived quantities (SPEC §1) ---------------------------------------------------------
    @property
    def mass(self) -> ArrayOrFloat:
        """Total mass ``m = m_c + 2 m_w`` [kg]."""
        return np.asarray(self.body_mass) + 2.0 * np.asarray(self.wheel_mass)

    @property
    def inertia(self) -> ArrayOrFloat:
        """Total yaw inertia ``I = I_c + 2 m_w b² + 2 I_m`` [kg·m²]."""
        b = np.asarray(self.half_axle)
        return (
            np.asarray(self.body_inertia)
            + 2.0 * np.asarray(self.wheel_mass) * b**2
            + 2.0 * np.asarray(self.wheel_diameter_inertia)
        )

    def check_size(self, n_robots: int) -> None:
        """Raise ``ValueError`` if a per-robot array does not have ``n_robots`` entries."""
        for f in dataclasses.fields(self):
            value = np.asarray(getattr(self, f.name))
            if value.ndim == 1 and value.shape[0] != n_robots:
                raise ValueError(f"RobotParams.{f.name} has {value.shape[0]} entries but there are {n_robots} robots")

    def broadcast(self, batch_size: int, n_robots: int, scale: dict[str, np.ndarray] | None = None) -> PhysicalParams:
        """Arrays of shape ``(B, N)`` for the engine, optionally scaled per field.

        :param scale: optional multiplicative factors per field name, each broadcastable to ``(B, N)``.
        """
        self.check_size(n_robots)
        scale = scale or {}
        unknown = set(scale) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise ValueError(f"unknown RobotParams field(s) in scale: {sorted(unknown)}")
        shape = (batch_size, n_robots)
        vals = {
            f.name: np.broadcast_to(
                np.asarray(getattr(self, f.name), dtype=float) * scale.get(f.name, 1.0), shape
            ).copy()
            for f in dataclasses.fields(self)
        }
        return PhysicalParams.from_fields(**vals)


class PhysicalParams(NamedTuple):
    """Resolved parameters, each an array of shape ``(B, N)``, with the derived terms the engine needs."""

    b: np.ndarray  #: half axle [m]
    r: np.ndarray  #: wheel radius [m]
    m: np.ndarray  #: total mass [kg]
    inertia: np.ndarray  #: total yaw inertia I [kg·m²]
    wheel_inertia: np.ndarray  #: I_w [kg·m²]
    mass_eff: np.ndarray  #: m + 2 I_w / r² [kg]
    inertia_eff: np.ndarray  #: I + 2 b² I_w / r² [kg·m²]

    @classmethod
    def from_fields(
        cls,
        *,
        half_axle: np.ndarray,
        wheel_radius: np.ndarray,
        body_mass: np.ndarray,
        wheel_mass: np.ndarray,
        body_inertia: np.ndarray,
        wheel_inertia: np.ndarray,
        wheel_diameter_inertia: np.ndarray,
    ) -> PhysicalParams:
        b, r, iw = half_axle, wheel_radius, wheel_inertia
        m = body_mass + 2.0 * wheel_mass
        inertia = body_inertia + 2.0 * wheel_mass * b**2 + 2.0 * wheel_diameter_inertia
        return cls(
            b=b,
            r=r,
            m=m,
            inertia=inertia,
            wheel_inertia=iw,
            mass_eff=m + 2.0 * iw / r**2,
            inertia_eff=inertia + 2.0 * b**2 * iw / r**2,
        )
