"""Reference baseline policies for sync_formation_env: the synchronous controller and its ablations.

Named policies (:data:`POLICY_NAMES`):

* ``synchronous`` — the controller with the default realisation (``heading_scaled``, without steering
  feed-forward), gains (``default``) and integral leak (1 /s);
* ``uncoupled`` — the same with ``β = 0``, ``K_ε = 0`` (each robot tracks alone);
* ``zero`` — zero torques; ``random`` — uniform random actions;
* ``velocity_tracking`` — an uncoupled look-ahead law that commands ``(v, ω)``, for tasks with the
  velocity interface (:mod:`baselines.velocity_law`);
* ``synchronous-cascade`` — the synchronous law at the velocity level, tracked by the velocity
  interface's inner wheel loop (:mod:`baselines.cascade`): wheel torques on a torque task, ``(v, ω)``
  commands on a velocity task; ``uncoupled-cascade`` is its ablation (``β = 0``, ``ρ = 0``), and
  ``uncoupled-cascade-scheduled`` the ablation that keeps the reference shift's own-gain part
  (``σ = 0.5``: each robot's gain raised by ``1 + 0.5 |c_i|``, no neighbour information);
* ``synchronous-<realisation>-<gains>`` and ``uncoupled-<realisation>-<gains>`` for every
  realisation in :data:`~baselines.synchronous.REALISATIONS` and gain preset in
  :data:`~baselines.gains.GAIN_PRESETS`, e.g. ``synchronous-heading-default`` (the paper's realisation,
  with its feed-forward) or ``synchronous-offaxle-paper``; each keeps the realisation's own
  feed-forward default and the integral leak unless passed explicitly.

Loading any policy by name or model file (trained models included) is :func:`evaluation.load_policy`;
this package holds only the analytic laws.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sync_formation_env.config import EnvConfig

from .gains import GAIN_PRESETS, SyncGains, gain_preset
from .policy import Policy, RandomPolicy, ZeroPolicy
from .synchronous import REALISATIONS, SynchronousController

__all__ = [
    "CASCADE_POLICY_NAMES",
    "POLICY_NAMES",
    "VELOCITY_POLICY_NAMES",
    "Policy",
    "SyncGains",
    "SynchronousController",
    "make_policy",
]

#: marks this package as the sync-formation-env one (:mod:`sync_formation_env.companions`)
__distribution__ = "sync-formation-env"

DEFAULT_REALISATION = "heading_scaled"
DEFAULT_GAINS = "default"

#: named policies that command ``(v, ω)`` (they need ``action_interface="velocity"``); the others command torques
VELOCITY_POLICY_NAMES: tuple[str, ...] = ("velocity_tracking",)

#: the velocity-level cascade and its ablation (:mod:`baselines.cascade`; either interface)
#: cascade laws whose gains the formation sweep (``evaluation.formation_sweep``) found on the formation tasks'
#: validation episodes, each with its ablation that keeps the same own gain ``1 + s|c_i|`` and drops the neighbours:
#: ``-swept`` is the best point on ``formation-vel-50ms-v0`` (Λ = 2, s = 1, κ = 0.5), ``-swept-fast`` on
#: ``formation-torque-5ms-v0`` (Λ = 4, s = 0.5, κ = 0.5); keywords of :class:`~baselines.cascade.CascadeGains`
SWEPT_CASCADE_GAINS: dict[str, dict[str, float]] = {
    "synchronous-cascade-swept": {"lam": 2.0, "k_ref": 0.5, "k_self": 0.5},
    "uncoupled-cascade-swept": {"lam": 2.0, "k_ref": 0.0, "k_self": 1.0},
    "synchronous-cascade-swept-fast": {"lam": 4.0, "k_ref": 0.5, "k_self": 0.0},
    "uncoupled-cascade-swept-fast": {"lam": 4.0, "k_ref": 0.0, "k_self": 0.5},
}
CASCADE_POLICY_NAMES: tuple[str, ...] = (
    "synchronous-cascade", "uncoupled-cascade", "uncoupled-cascade-scheduled", *SWEPT_CASCADE_GAINS,
)  # fmt: skip

POLICY_NAMES: tuple[str, ...] = (
    ("synchronous", "uncoupled", "zero", "random", *VELOCITY_POLICY_NAMES)
    + tuple(
        f"{kind}-{real}-{gains}"
        for kind in ("synchronous", "uncoupled")
        for real in REALISATIONS
        for gains in GAIN_PRESETS
    )
    + CASCADE_POLICY_NAMES
)


def make_policy(name: str, config: EnvConfig, **kwargs: Any) -> Policy:
    """A named policy for environments with settings ``config``.

    :param name: one of :data:`POLICY_NAMES`.
    :param config: the environment's settings (nominal robot parameters, control step, action units).
    :param kwargs: passed to the policy: for the controllers any :class:`SynchronousController`
        keyword (``gains`` overrides the preset); for the cascade laws ``gains`` (a
        :class:`~baselines.cascade.CascadeGains`); for ``random`` the generator ``rng``.
    :raises ValueError: unknown name.
    """
    if name == "zero":
        return ZeroPolicy(config, **kwargs)
    if name == "velocity_tracking":
        from .velocity_law import VelocityTrackingPolicy

        return VelocityTrackingPolicy(config, **kwargs)
    if name in CASCADE_POLICY_NAMES:
        from .cascade import CascadeController, CascadeGains

        gains = kwargs.pop("gains", None) or (
            CascadeGains(**SWEPT_CASCADE_GAINS[name]) if name in SWEPT_CASCADE_GAINS
            else CascadeGains(k_self=0.5 if name.endswith("-scheduled") else 0.0)
        )  # fmt: skip
        if kwargs:
            raise ValueError(f"the cascade laws take only gains=, got {sorted(kwargs)}")
        return CascadeController(config, gains.uncoupled() if name.startswith("uncoupled") else gains)
    if name == "random":
        rng = kwargs.pop("rng", None)
        if kwargs:
            raise ValueError(f"the random policy takes only rng=, got {sorted(kwargs)}")
        return RandomPolicy(config, rng if rng is not None else np.random.default_rng(0))
    parts = name.split("-")
    if parts[0] in ("synchronous", "uncoupled") and len(parts) in (1, 3):
        real, preset = (parts[1], parts[2]) if len(parts) == 3 else (DEFAULT_REALISATION, DEFAULT_GAINS)
        if real in REALISATIONS and preset in GAIN_PRESETS:
            gains = kwargs.pop("gains", None) or gain_preset(preset)
            if parts[0] == "uncoupled":
                gains = gains.uncoupled()
            kwargs.setdefault("realisation", real)
            return SynchronousController(config, gains=gains, **kwargs)
    raise ValueError(f"unknown policy {name!r}; named policies: {', '.join(POLICY_NAMES)}")

