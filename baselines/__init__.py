"""Reference baseline policies for sync_formation_env: the synchronous controller and its ablations.

Named policies (:data:`POLICY_NAMES`):

* ``synchronous`` — the controller with the default realisation (``heading_scaled``, without steering
  feed-forward), gains (``default``) and integral leak (1 /s);
* ``uncoupled`` — the same with ``β = 0``, ``K_ε = 0`` (each robot tracks alone);
* ``zero`` — zero torques; ``random`` — uniform random actions;
* ``velocity_tracking`` — an uncoupled look-ahead law that commands ``(v, ω)``, for tasks with the
  velocity interface (:mod:`baselines.velocity_law`);
* ``synchronous-<realisation>-<gains>`` and ``uncoupled-<realisation>-<gains>`` for every
  realisation in :data:`~baselines.synchronous.REALISATIONS` and gain preset in
  :data:`~baselines.gains.GAIN_PRESETS`, e.g. ``synchronous-heading-default`` (the paper's realisation,
  with its feed-forward) or ``synchronous-offaxle-paper``; each keeps the realisation's own
  feed-forward default and the integral leak unless passed explicitly.

Model files: :func:`load_policy` accepts a path whose suffix has a loader registered with
:func:`register_policy_loader`; ``.zip`` files trained by ``training.train`` are registered here
(:func:`baselines.residual.load_model_policy`, which imports stable-baselines3 only when a model is loaded), and
``.mappo`` files trained by ``training.mappo`` (:func:`baselines.mappo_policy.load_mappo_policy`, which needs
the ``marl`` extra).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

import numpy as np

from sync_formation_env.config import EnvConfig

from .gains import GAIN_PRESETS, SyncGains, gain_preset
from .policy import Policy, RandomPolicy, ZeroPolicy
from .synchronous import REALISATIONS, SynchronousController

__all__ = [
    "POLICY_NAMES", "VELOCITY_POLICY_NAMES", "Policy", "SyncGains", "SynchronousController", "make_policy", "load_policy",
    "register_policy_loader", "POLICY_LOADERS",
]  # fmt: skip

#: marks this package as the sync-formation-env one (:mod:`sync_formation_env.companions`)
__distribution__ = "sync-formation-env"

DEFAULT_REALISATION = "heading_scaled"
DEFAULT_GAINS = "default"

#: named policies that command ``(v, ω)`` (they need ``action_interface="velocity"``); the others command torques
VELOCITY_POLICY_NAMES: tuple[str, ...] = ("velocity_tracking",)

POLICY_NAMES: tuple[str, ...] = ("synchronous", "uncoupled", "zero", "random", *VELOCITY_POLICY_NAMES) + tuple(
    f"{kind}-{real}-{gains}" for kind in ("synchronous", "uncoupled") for real in REALISATIONS for gains in GAIN_PRESETS
)

#: model-file loaders by file suffix: ``loader(path, config) -> Policy``.
POLICY_LOADERS: dict[str, Callable[[str, EnvConfig], Policy]] = {}


def register_policy_loader(suffix: str, loader: Callable[[str, EnvConfig], Policy]) -> None:
    """Let :func:`load_policy` open model files ending in ``suffix`` (e.g. ``".zip"``) with ``loader``."""
    if not suffix.startswith("."):
        raise ValueError(f"suffix must start with '.', got {suffix!r}")
    POLICY_LOADERS[suffix.lower()] = loader


def make_policy(name: str, config: EnvConfig, **kwargs: Any) -> Policy:
    """A named policy for environments with settings ``config``.

    :param name: one of :data:`POLICY_NAMES`.
    :param config: the environment's settings (nominal robot parameters, control step, action units).
    :param kwargs: passed to the policy: for the controllers any :class:`SynchronousController`
        keyword (``gains`` overrides the preset); for ``random`` the generator ``rng``.
    :raises ValueError: unknown name.
    """
    if name == "zero":
        return ZeroPolicy(config, **kwargs)
    if name == "velocity_tracking":
        from .velocity_law import VelocityTrackingPolicy

        return VelocityTrackingPolicy(config, **kwargs)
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


def load_policy(spec: str, config: EnvConfig, **kwargs: Any) -> Policy:
    """A named policy, or a model file whose suffix has a registered loader.

    :raises ValueError: neither a policy name nor a loadable file, with what would be accepted.
    """
    if spec in POLICY_NAMES:
        return make_policy(spec, config, **kwargs)
    suffix = os.path.splitext(spec)[1].lower()
    if suffix:
        if suffix not in POLICY_LOADERS:
            known = ", ".join(POLICY_LOADERS) or "none registered yet"
            raise ValueError(f"no loader for model files {suffix!r} ({spec!r}); loaders: {known}")
        if not os.path.isfile(spec):
            raise ValueError(f"model file {spec!r} does not exist")
        return POLICY_LOADERS[suffix](spec, config)
    raise ValueError(f"unknown policy {spec!r}; named policies: {', '.join(POLICY_NAMES)}, or a model file path")


def _load_sb3_model(path: str, config: EnvConfig) -> Policy:
    from .residual import load_model_policy

    return load_model_policy(path, config)


register_policy_loader(".zip", _load_sb3_model)


def _load_mappo(path: str, config: EnvConfig) -> Policy:
    from .mappo_policy import load_mappo_policy

    return load_mappo_policy(path, config)


register_policy_loader(".mappo", _load_mappo)
