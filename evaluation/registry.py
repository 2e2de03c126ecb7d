"""The policy registry: any policy by name or by model file, with model loaders as plug-ins.

:func:`load_policy` accepts

* a name of :data:`baselines.POLICY_NAMES` (the analytic laws, built by :func:`baselines.make_policy`);
* a path to a model file whose suffix has a **loader**: ``loader(path, config) -> Policy``.

Loaders are plug-ins, so that this package never imports the packages that train models (``training``
depends on ``evaluation``, not the reverse). They come from two places:

* the entry-point group :data:`ENTRY_POINT_GROUP` (``sync_formation_env.policy_loaders``) of any installed
  distribution: the entry point's name is the suffix without its dot, its value ``module:function``. This
  distribution declares ``zip`` (stable-baselines3 runs of ``training.train``) and ``mappo`` (MAPPO actors of
  ``training.mappo``) in ``pyproject.toml``. A loader's module is imported only when a file of its suffix is
  loaded.
* :func:`register_policy_loader`, at run time.

The entry points are read from the installed metadata. A source checkout put on ``PYTHONPATH`` without an
install, or an install made before the group existed, has none of this distribution's; then the registry
falls back to :data:`DEFAULT_LOADERS`, the same table as ``pyproject.toml``'s (a test keeps them equal).

A suffix without a loader, or a loader whose module cannot be imported (the ``training`` package left out,
the ``train`` or ``marl`` extra not installed), is a :class:`ValueError` naming the suffix and how to get
the loader.
"""

from __future__ import annotations

import importlib
import os
from collections.abc import Callable
from importlib import metadata
from typing import Any

from baselines import POLICY_NAMES, Policy, make_policy
from sync_formation_env.config import EnvConfig

__all__ = [
    "ENTRY_POINT_GROUP", "DEFAULT_LOADERS", "POLICY_LOADERS", "PolicyLoader", "load_policy", "register_policy_loader", "model_suffixes",
    "policy_loader", "check_policy_spec",
]  # fmt: skip

#: the entry-point group whose entries load model files: name = suffix without the dot, value = ``module:function``
ENTRY_POINT_GROUP = "sync_formation_env.policy_loaders"
#: this distribution's loaders (``pyproject.toml``'s entry points), used where its installed metadata has none
DEFAULT_LOADERS: dict[str, str] = {
    "zip": "training.model_policy:load_model_policy",
    "mappo": "training.mappo_policy:load_mappo_policy",
}
#: what to install for each of this distribution's loaders
_EXTRAS = {"zip": "train", "mappo": "marl"}
_DISTRIBUTION = "sync-formation-env"

#: ``loader(path, config) -> Policy``
PolicyLoader = Callable[[str, EnvConfig], Policy]

#: loaders registered at run time (:func:`register_policy_loader`): suffix with its dot -> loader
POLICY_LOADERS: dict[str, PolicyLoader] = {}


def _check_suffix(suffix: str) -> str:
    if not isinstance(suffix, str) or not suffix.startswith(".") or len(suffix) < 2:
        raise ValueError(f"suffix must be a string starting with '.', e.g. '.zip', got {suffix!r}")
    return suffix.lower()


def register_policy_loader(suffix: str, loader: PolicyLoader) -> None:
    """Let :func:`load_policy` open model files ending in ``suffix`` (e.g. ``".zip"``) with ``loader``.

    :param suffix: the file suffix, with its dot (case is ignored).
    :param loader: ``loader(path, config) -> Policy``; it takes precedence over an entry point of the same suffix.
    :raises ValueError: ``suffix`` does not start with a dot, or ``loader`` is not callable.
    """
    if not callable(loader):
        raise ValueError(f"loader must be callable, got {loader!r}")
    POLICY_LOADERS[_check_suffix(suffix)] = loader


def _plugins() -> dict[str, str]:
    """The entry points of :data:`ENTRY_POINT_GROUP`: suffix -> ``module:function`` (with the fallback)."""
    found: dict[str, str] = {}
    ours = False
    for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
        found["." + ep.name.lower()] = ep.value
        dist = getattr(ep, "dist", None)
        ours |= dist is not None and dist.metadata["Name"] == _DISTRIBUTION
    if not ours:
        for name, value in DEFAULT_LOADERS.items():
            found.setdefault("." + name, value)
    return found


def model_suffixes() -> tuple[str, ...]:
    """The model-file suffixes that have a loader (registered or a plug-in), sorted, e.g. ``(".mappo", ".zip")``."""
    return tuple(sorted({*POLICY_LOADERS, *_plugins()}))


def policy_loader(suffix: str) -> PolicyLoader:
    """The loader of model files ending in ``suffix``.

    :raises ValueError: no loader for ``suffix``, or its module cannot be imported (with what to install).
    """
    suffix = _check_suffix(suffix)
    if suffix in POLICY_LOADERS:
        return POLICY_LOADERS[suffix]
    plugins = _plugins()
    if suffix not in plugins:
        raise ValueError(
            f"no loader for model files {suffix!r}; loaders: {', '.join(model_suffixes()) or 'none'} "
            f"(plug-ins of the entry-point group {ENTRY_POINT_GROUP!r}, or evaluation.register_policy_loader)"
        )
    module, _, attr = plugins[suffix].partition(":")
    try:
        loader = getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError) as exc:
        extra = _EXTRAS.get(suffix[1:])
        hint = f"pip install 'sync-formation-env[{extra}]'" if extra else "install the distribution that provides it"
        raise ValueError(
            f"the loader of {suffix!r} model files ({plugins[suffix]}) is not available: {exc}; {hint}"
        ) from exc
    return loader


def check_policy_spec(spec: str) -> None:
    """Check a policy spec without loading it: a known name, or an existing file whose suffix has a loader.

    :raises ValueError: the reason :func:`load_policy` would reject ``spec``.
    """
    if spec in POLICY_NAMES:
        return
    suffix = os.path.splitext(spec)[1].lower()
    if not suffix:
        raise ValueError(f"unknown policy {spec!r}; named policies: {', '.join(POLICY_NAMES)}, or a model file path")
    if suffix not in model_suffixes():
        known = ", ".join(model_suffixes()) or "none registered yet"
        raise ValueError(f"no loader for model files {suffix!r} ({spec!r}); loaders: {known}")
    if not os.path.isfile(spec):
        raise ValueError(f"model file {spec!r} does not exist")


def load_policy(spec: str, config: EnvConfig, **kwargs: Any) -> Policy:
    """A named policy, or a model file whose suffix has a loader.

    :param spec: a name of :data:`baselines.POLICY_NAMES`, or a model file path.
    :param config: the settings of the environments the policy will act in.
    :param kwargs: passed to :func:`baselines.make_policy` (named policies only).
    :raises ValueError: neither a policy name nor a loadable file, with what would be accepted.
    """
    if spec in POLICY_NAMES:
        return make_policy(spec, config, **kwargs)
    check_policy_spec(spec)
    return policy_loader(os.path.splitext(spec)[1])(spec, config)
