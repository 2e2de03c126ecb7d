"""The project's companion packages ``baselines``, ``evaluation`` and ``training``, and a clear error when another
shadows them.

The distribution installs four top-level packages: ``sync_formation_env`` (a distinct name) and the
companions ``baselines`` (analytic controllers), ``evaluation`` (rollouts, metrics, the evaluation
scripts) and ``training`` (RL training). Their names are common: OpenAI's ``baselines`` distribution uses
the first, and many projects have a folder named ``evaluation`` or ``training``. Python imports the first
one it finds on ``sys.path`` — with ``python -m`` or ``python -c`` the current folder comes first — so a
foreign package can stand in for ours. Each
companion carries ``__distribution__ = "sync-formation-env"``; :func:`check_companion` imports one and
raises :class:`ImportError` naming the file that was found instead.

The console scripts (``sync-formation-evaluate``, ``sync-formation-train``, …) start here: they check
the companions, then run the command. A console script does not put the current folder on
``sys.path``, so it runs this project's command even from a folder that holds a ``training/`` of its
own, where ``python -m training.train`` would run that folder's module.
"""

from __future__ import annotations

import importlib
import sys
from types import ModuleType

__all__ = [
    "DISTRIBUTION", "COMPANIONS", "check_companion", "require_extra", "module_available", "evaluate", "train", "experiment", "tune",
]  # fmt: skip

DISTRIBUTION = "sync-formation-env"
#: the companion packages, each after the ones it imports
COMPANIONS = ("baselines", "evaluation", "training")


def check_companion(name: str) -> ModuleType:
    """Import the companion package ``name`` and check that it is this distribution's.

    :raises ValueError: ``name`` is not a companion package.
    :raises ImportError: the package found under that name belongs to something else, with where it lives.
    """
    if name not in COMPANIONS:
        raise ValueError(f"companion package must be one of {COMPANIONS}, got {name!r}")
    module = importlib.import_module(name)
    if getattr(module, "__distribution__", None) != DISTRIBUTION:
        where = getattr(module, "__file__", None) or ", ".join(getattr(module, "__path__", [])) or "an unknown place"
        raise ImportError(
            f"the package {name!r} imported from {where} is not the one of {DISTRIBUTION}: another package or a "
            f"folder named {name!r} earlier on sys.path shadows it (e.g. OpenAI's 'baselines' distribution, or a "
            f"'{name}/' folder in the current directory). Run the console scripts (sync-formation-evaluate, "
            f"sync-formation-train, ...), which do not search the current directory, run from another folder, or "
            f"uninstall the other distribution."
        )
    return module


def require_extra(extra: str, modules: tuple[str, ...], what: str) -> None:
    """Exit with one line naming the extra to install when any of ``modules`` is not importable (checked before any
    work: nothing is computed, written or imported first).

    :param extra: the extra of this distribution that provides them.
    :param modules: top-level module names.
    :param what: the command, for the message.
    """

    missing = [m for m in modules if not module_available(m)]
    if missing:
        sys.exit(f"error: {what} needs {', '.join(missing)}: pip install '{DISTRIBUTION}[{extra}]'")


def module_available(module: str) -> bool:
    """Whether ``module`` can be imported (a module set to ``None`` in ``sys.modules`` counts as missing)."""
    import importlib.util

    if module in sys.modules:
        return sys.modules[module] is not None
    try:
        return importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):
        return False


def _run(companion: str, module: str, argv: list[str] | None) -> None:
    for name in COMPANIONS[: COMPANIONS.index(companion) + 1]:  # the companion and those it imports
        try:
            check_companion(name)
        except ImportError as exc:
            sys.exit(f"error: {exc}")
    importlib.import_module(module).main(argv)


def evaluate(argv: list[str] | None = None) -> None:
    """``sync-formation-evaluate``: ``python -m evaluation.evaluate``, after checking the companions."""
    _run("evaluation", "evaluation.evaluate", argv)


def train(argv: list[str] | None = None) -> None:
    """``sync-formation-train``: ``python -m training.train``, after checking the companions; the command line is
    parsed (``--help`` answered) before torch is imported, and a missing ``train`` extra is one line."""
    _run("training", "training.cli", argv)  # its main parses before torch is imported


def experiment(argv: list[str] | None = None) -> None:
    """``sync-formation-experiment``: ``python -m training.experiment``, after checking the companions."""
    _run("training", "training.experiment", argv)


def tune(argv: list[str] | None = None) -> None:
    """``sync-formation-tune``: ``python -m training.tune_runner``, after checking the companions."""
    _run("training", "training.tune_runner", argv)
