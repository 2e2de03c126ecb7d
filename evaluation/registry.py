"""The policy registry: any policy by name or by model file, with model loaders as plug-ins.

:func:`load_policy` accepts

* a name of :data:`baselines.POLICY_NAMES` (the analytic laws, built by :func:`baselines.make_policy`);
* a path to a model file whose suffix has a **loader**: ``loader(path, config) -> Policy``;
* ``module:function`` — a user's own policy (:func:`is_factory_spec`): ``function(config)`` returns either a
  :class:`~baselines.Policy` (``reset`` and ``__call__``) or a plain callable ``obs -> action`` (``(B, N, OBS_DIM)``
  float32 -> ``(B, N, 2)`` in the environment's action units), which :class:`CallablePolicy` wraps.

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

import difflib
import importlib
import importlib.util
import os
import re
import zipfile
from collections.abc import Callable
from importlib import metadata
from typing import Any

from baselines import POLICY_NAMES, Policy, make_policy
from sync_formation_env.config import EnvConfig

__all__ = [
    "ENTRY_POINT_GROUP", "DEFAULT_LOADERS", "POLICY_LOADERS", "PolicyLoader", "load_policy", "register_policy_loader", "model_suffixes",
    "policy_loader", "check_policy_spec", "is_factory_spec", "CallablePolicy",
]  # fmt: skip

_FACTORY = re.compile(r"^[A-Za-z_][\w.]*:[A-Za-z_]\w*$")


def is_factory_spec(spec: str) -> bool:
    """Whether ``spec`` names a policy factory ``module:function`` (not a file path)."""
    return isinstance(spec, str) and bool(_FACTORY.match(spec)) and not os.path.exists(spec)


def _factory(spec: str) -> Callable[[EnvConfig], Any]:
    """The function of a ``module:function`` spec, or a ``ValueError`` saying what could not be found."""
    module, _, attr = spec.partition(":")
    try:
        mod = importlib.import_module(module)
    except ImportError as exc:
        raise ValueError(f"--policy {spec!r}: cannot import module {module!r} ({exc}); is it on the path "
                         "(run from its folder, or set PYTHONPATH)?") from None  # fmt: skip
    fn = getattr(mod, attr, None)
    if not callable(fn):
        raise ValueError(f"--policy {spec!r}: module {module!r} has no callable {attr!r}")
    return fn


class CallablePolicy:
    """A plain callable ``obs -> action`` as a :class:`~baselines.Policy` (no state to reset); every output is checked.

    :param fn: ``obs`` ``(B, N, OBS_DIM)`` float32 -> actions ``(B, N, 2)`` in the environment's action units.
    :param config: the environment settings (the robot count).
    :param name: how errors name the policy.
    """

    def __init__(self, fn: Callable[[Any], Any], config: EnvConfig, name: str = "policy") -> None:
        self.fn, self.n_robots, self.name = fn, config.n_robots, name

    def reset(self, batch_size: int, env_ids: Any = None) -> None:
        """Nothing to clear."""

    def __call__(self, obs: Any) -> Any:
        import numpy as np

        a = np.asarray(self.fn(obs), dtype=np.float32)
        want = (obs.shape[0], self.n_robots, 2)
        if a.shape != want:
            raise ValueError(f"policy {self.name!r} returned actions of shape {a.shape}, expected {want}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"policy {self.name!r} returned non-finite actions")
        return a

#: the entry-point group whose entries load model files: name = suffix without the dot, value = ``module:function``
ENTRY_POINT_GROUP = "sync_formation_env.policy_loaders"
#: this distribution's loaders (``pyproject.toml``'s entry points), used where its installed metadata has none
DEFAULT_LOADERS: dict[str, str] = {
    "zip": "training.sb3.model_policy:load_model_policy",
    "mappo": "training.mappo.policy:load_mappo_policy",
}
_OWN_LOADERS = dict(DEFAULT_LOADERS)  # the loaders whose files this module knows how to check
#: what to install for each of this distribution's loaders
_EXTRAS = {"zip": "train", "mappo": "marl"}
#: the packages each of this distribution's loaders imports when it loads a file (checked before any work)
_REQUIRES = {"zip": ("stable_baselines3", "torch"), "mappo": ("torch", "torchrl")}
#: what each of this distribution's model files is, for the error that a file is not one
_WHAT = {"zip": "the model.zip a training.train run writes (a zip archive with 'data' and 'policy.pth')",
         "mappo": "the policy.mappo a training.mappo run writes (the zip archive of torch.save)"}  # fmt: skip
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
    if is_factory_spec(spec):
        _factory(spec)
        return
    if os.path.isdir(spec):
        inside = sorted(f for f in os.listdir(spec) if os.path.splitext(f)[1].lower() in model_suffixes())
        hint = f"pass the model file inside it: {os.path.join(spec, inside[0])}" if inside else (
            f"it holds no model file ({', '.join(model_suffixes())})")
        raise ValueError(f"--policy {spec!r} is a folder, not a policy: {hint}")
    suffix = os.path.splitext(spec)[1].lower()
    if not suffix:
        close = difflib.get_close_matches(spec, POLICY_NAMES, n=3)
        hint = f"; did you mean {', '.join(close)}?" if close else ""
        raise ValueError(f"unknown policy {spec!r}{hint} (a name of baselines.POLICY_NAMES, e.g. synchronous, "
                         "uncoupled, synchronous-cascade, or a model file path)")  # fmt: skip
    if suffix not in model_suffixes():
        known = ", ".join(model_suffixes()) or "none registered yet"
        raise ValueError(f"no loader for model files {suffix!r} ({spec!r}); loaders: {known}")
    if not os.path.isfile(spec):
        raise ValueError(f"model file {spec!r} does not exist")
    if suffix in POLICY_LOADERS or _plugins().get(suffix) != _OWN_LOADERS.get(suffix[1:]):
        return  # someone else's loader: its own checks
    from sync_formation_env.companions import module_available

    missing = [m for m in _REQUIRES.get(suffix[1:], ()) if not module_available(m)]
    if missing:
        raise ValueError(f"loading {suffix!r} model files needs {', '.join(missing)}: "
                         f"pip install 'sync-formation-env[{_EXTRAS[suffix[1:]]}]'")  # fmt: skip
    _check_model_file(spec, suffix[1:])


def _check_model_file(path: str, kind: str) -> None:
    """Refuse a file that cannot be one of this distribution's model files, saying what it is and what was expected."""
    size = os.path.getsize(path)
    if not zipfile.is_zipfile(path):
        with open(path, "rb") as f:
            head = f.read(8)
        raise ValueError(f"{path!r} ({size} bytes, starting {head!r}) is not a model file: expected {_WHAT[kind]}; "
                         "it is not a zip archive (truncated, or another format)")  # fmt: skip
    try:
        with zipfile.ZipFile(path) as z:
            names = z.namelist()
            bad = z.testzip()
    except (zipfile.BadZipFile, OSError, EOFError) as exc:
        raise ValueError(f"{path!r} ({size} bytes) is a damaged zip archive ({exc}): expected {_WHAT[kind]}") from None
    if bad is not None:
        raise ValueError(f"{path!r} is a damaged zip archive (member {bad!r} fails its check): expected {_WHAT[kind]}")
    if kind == "zip" and not {"data", "policy.pth"} <= set(names):
        raise ValueError(f"{path!r} is a zip archive without 'data' and 'policy.pth': expected {_WHAT[kind]}")
    if kind == "mappo" and not any(n.endswith("data.pkl") for n in names):
        raise ValueError(f"{path!r} is a zip archive without a torch.save payload (data.pkl): expected {_WHAT[kind]}")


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
    if is_factory_spec(spec):
        made = _factory(spec)(config)
        if callable(getattr(made, "reset", None)) and callable(made):
            return made
        if callable(made):
            return CallablePolicy(made, config, spec)
        raise ValueError(f"--policy {spec!r} returned {type(made).__name__}: expected a Policy or a callable obs -> action")
    return policy_loader(os.path.splitext(spec)[1])(spec, config)
