"""The deprecated import paths and commands of ``baselines``, forwarded to where the code lives now.

Version 0.1 moved everything but the analytic laws out of ``baselines``: rollouts, metrics, the evaluation
scripts and the policy registry to :mod:`evaluation`, the residual composition and the trained-model
loaders to ``training``. The old paths keep working until 0.2, with a :class:`DeprecationWarning` that
names the new one:

* each module of :data:`MODULES` is a file of three lines calling :func:`forward`: imported, it holds the
  names of its new home(s); run with ``python -m``, it runs the new module as the script;
* the names of :data:`NAMES` resolve on the package ``baselines`` itself (its ``__getattr__``).

This is the one list of them; the import-graph test exempts exactly these modules from the one-way rule.
"""

from __future__ import annotations

import importlib
import runpy
import warnings
from typing import Any

__all__ = ["REMOVAL", "MODULES", "NAMES", "forward", "moved"]

REMOVAL = "0.2"  #: the version that removes the forwarders
#: deprecated module -> its new home(s); a module run with ``python -m`` runs the first
MODULES: dict[str, tuple[str, ...]] = {
    "baselines.rollout": ("evaluation.rollout",),
    "baselines.metrics": ("evaluation.metrics",),
    "baselines.evaluate": ("evaluation.evaluate",),
    "baselines.task_eval": ("evaluation.task_eval",),
    "baselines.figures": ("evaluation.figures",),
    "baselines.sync_study": ("evaluation.sync_study",),
    "baselines.oracle": ("evaluation.oracle",),
    "baselines.residual": ("training.residual", "training.model_policy"),
    "baselines.mappo_policy": ("training.mappo_policy",),
}
#: deprecated attribute of ``baselines`` -> the module that holds it now
NAMES: dict[str, str] = {
    "load_policy": "evaluation",
    "register_policy_loader": "evaluation",
    "POLICY_LOADERS": "evaluation",
}


def _warn(old: str, new: str) -> None:
    warnings.warn(f"{old} is deprecated and will be removed in {REMOVAL}: use {new}", DeprecationWarning, stacklevel=3)


def forward(namespace: dict[str, Any]) -> None:
    """Make the deprecated module whose globals are ``namespace`` forward to its new home(s).

    :param namespace: the forwarding module's ``globals()``.
    :raises KeyError: the module is not in :data:`MODULES`.
    """
    spec = namespace.get("__spec__")
    name = spec.name if spec is not None else namespace["__name__"]
    targets = MODULES[name]
    if namespace["__name__"] == "__main__":  # python -m <old>: the new module is the script
        _warn(f"python -m {name}", f"python -m {targets[0]}")
        runpy.run_module(targets[0], run_name="__main__", alter_sys=True)
        return
    _warn(name, " and ".join(targets))
    names: list[str] = []
    for target in targets:
        module = importlib.import_module(target)
        namespace.update({k: v for k, v in vars(module).items() if not k.startswith("__")})
        names += getattr(module, "__all__", ())
    namespace["__all__"] = names


def moved(package: str, name: str) -> Any:
    """The attribute ``name`` that moved out of ``package`` (with a :class:`DeprecationWarning`).

    :raises AttributeError: ``name`` is not one of :data:`NAMES`.
    """
    if name not in NAMES:
        raise AttributeError(f"module {package!r} has no attribute {name!r}")
    _warn(f"{package}.{name}", f"{NAMES[name]}.{name}")
    return getattr(importlib.import_module(NAMES[name]), name)
