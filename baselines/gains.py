"""Gains of the synchronous controller (SPEC §4) and the sampled-data stability estimate.

All matrix gains are diagonal 2×2 and stored as their diagonals ``(x, y)`` in the shape's (world)
frame, where the coupling parameters ``c_i`` are diagonal too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from sync_formation_env._validate import check_positive

__all__ = ["SyncGains", "GAIN_PRESETS", "gain_preset", "ring_laplacian_max_eigenvalue", "sampled_step_bound"]


def _diag(name: str, value: tuple[float, float], allow_zero: bool) -> tuple[float, float]:
    v = tuple(float(x) for x in value)
    ok = len(v) == 2 and all(math.isfinite(x) and (x >= 0 if allow_zero else x > 0) for x in v)
    if not ok:
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"SyncGains.{name} must be two finite numbers {bound} (the diagonal (x, y)), got {value!r}")
    return v  # type: ignore[return-value]


@dataclass(frozen=True)
class SyncGains:
    """Gains of the synchronous controller.

    :param beta: ``β`` [1/s], weight of the synchronisation error inside ``u_i`` and ``E_i`` (>= 0;
        0 switches the coupling off).
    :param lam: ``Λ`` [1/s], convergence rate of the coupled error ``E_i`` (> 0).
    :param k_r: ``K_r`` [N·s/m], damping of ``r_i`` (> 0); with the robot mass ``m`` the sliding
        variable decays at the rate ``K_r / m``.
    :param k_sync: ``K_ε`` [N/m], direct synchronisation force (>= 0; 0 switches it off).
    :param k_p: ``k_p`` [1/s²], orientation stiffness of the heading realisation (> 0).
    :param k_v: ``k_v`` [1/s], orientation damping of the heading realisation (> 0).
    :param k_ref: ``ρ`` (dimensionless, >= 0), gain of the *reference-shift* coupling: robot i tracks
        its target shifted so that its scaled error is driven toward ``x_i + ρ_i (L x)_i / 2 = 0``
        (``x = c e``, ``L`` the ring Laplacian, ``ρ_i = ρ |c_i|^p`` per axis); 0 (default) switches it off.
        See :class:`~baselines.synchronous.SynchronousController`.
    :param k_ref_power: ``p`` (>= 0), the exponent of that schedule on ``|c_i|``.
    """

    beta: tuple[float, float] = (200.0, 250.0)
    lam: tuple[float, float] = (45.0, 45.0)
    k_r: tuple[float, float] = (10.0, 10.0)
    k_sync: tuple[float, float] = (100.0, 100.0)
    k_p: float = 10.0
    k_v: float = 15.0
    k_ref: float = 0.0
    k_ref_power: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "beta", _diag("beta", self.beta, allow_zero=True))
        object.__setattr__(self, "lam", _diag("lam", self.lam, allow_zero=False))
        object.__setattr__(self, "k_r", _diag("k_r", self.k_r, allow_zero=False))
        object.__setattr__(self, "k_sync", _diag("k_sync", self.k_sync, allow_zero=True))
        for name in ("k_p", "k_v"):
            x = getattr(self, name)
            check_positive(f"SyncGains.{name}", x)
        for name in ("k_ref", "k_ref_power"):
            x = getattr(self, name)
            if isinstance(x, bool) or not (isinstance(x, (int, float)) and math.isfinite(x) and x >= 0):
                raise ValueError(f"SyncGains.{name} must be a finite number >= 0, got {x!r}")

    def uncoupled(self) -> SyncGains:
        """The same tracking gains with the coupling switched off (``β = 0``, ``K_ε = 0``, ``k_ref = 0``)."""
        return replace(self, beta=(0.0, 0.0), k_sync=(0.0, 0.0), k_ref=0.0)


#: ``paper``: the values of SPEC §4. ``default``: the paper's structure with ``β`` scaled down so that
#: the synchronisation mode stays well inside the sampled-data bound at the environment's 5 ms step
#: (``dt·λ_max·β_max = 0.005·4·50 = 1`` against the limit 2), and a larger ``K_r`` so that the
#: sliding variable settles in about a second (``K_r/m = 160/32 = 5 /s``) instead of 3 s. ``tuned``:
#: ``default`` with tracking gains chosen on validation episodes (its comment below).
GAIN_PRESETS: dict[str, SyncGains] = {
    "paper": SyncGains(),
    "default": SyncGains(
        beta=(40.0, 50.0), lam=(10.0, 10.0), k_r=(160.0, 160.0), k_sync=(100.0, 100.0), k_p=25.0, k_v=10.0
    ),
    # `default`'s coupling with tracking gains chosen by `python -m evaluation.gain_sweep` for the uncoupled
    # heading_velocity law on the validation episodes of the paper, mismatch, noisy and slippery torque tasks
    # (the lowest mean RMS position error among the 54 grid points whose RMS ε is no higher than `default`'s on
    # every one of them: 0.83 / 0.92 / 0.82 / 0.85 × `default`'s RMS e there; docs/baseline.md)
    "tuned": SyncGains(
        beta=(40.0, 50.0), lam=(5.0, 5.0), k_r=(320.0, 320.0), k_sync=(100.0, 100.0), k_p=50.0, k_v=15.0
    ),
}


def gain_preset(name: str) -> SyncGains:
    """A named gain preset (``GAIN_PRESETS``); unknown names raise ``ValueError``."""
    if name not in GAIN_PRESETS:
        raise ValueError(f"unknown gain preset {name!r}; available: {', '.join(GAIN_PRESETS)}")
    return GAIN_PRESETS[name]


def ring_laplacian_max_eigenvalue(n_robots: int) -> float:
    """Largest eigenvalue of the ring Laplacian ``2 − 2 cos(2πk/n)`` (4 for an even ring)."""
    if n_robots < 3:
        raise ValueError(f"n_robots must be >= 3, got {n_robots}")
    k = np.arange(n_robots)
    return float(np.max(2.0 - 2.0 * np.cos(2.0 * np.pi * k / n_robots)))


def sampled_step_bound(gains: SyncGains, n_robots: int) -> float:
    """The estimate ``2 / (λ_max β_max)`` [s] of the largest stable control step (``inf`` when β = 0).

    The synchronisation mode of the ring is as fast as ``λ_max(L)·β``; a zero-order-hold controller
    of a mode ``ẋ = −k x`` is stable for ``dt·k < 2``.
    """
    b = max(gains.beta)
    return math.inf if b == 0 else 2.0 / (ring_laplacian_max_eigenvalue(n_robots) * b)
