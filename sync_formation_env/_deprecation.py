"""Deprecated names: a module keeps an old spelling working through ``__getattr__``, with a ``DeprecationWarning``."""

from __future__ import annotations

import sys
import warnings
from typing import Any

__all__ = ["deprecated_alias", "warn_deprecated"]

_PACKAGE = __name__.rpartition(".")[0]


def _internal(module: str) -> bool:
    return module == "dataclasses" or module == _PACKAGE or module.startswith(_PACKAGE + ".")


def warn_deprecated(message: str) -> None:
    """Issue a ``DeprecationWarning`` attributed to the first caller outside this package (and ``dataclasses``).

    :param message: what is deprecated and what to use instead.
    """
    level, frame = 1, sys._getframe(1)
    while frame is not None and _internal(frame.f_globals.get("__name__", "")):
        frame, level = frame.f_back, level + 1
    warnings.warn(message, DeprecationWarning, stacklevel=level + 1)


def deprecated_alias(module: str, name: str, aliases: dict[str, str], namespace: dict[str, Any]) -> Any:
    """The object a deprecated name stands for, with a ``DeprecationWarning`` (for a module's ``__getattr__``).

    :param module: the module's name, for the error message.
    :param name: the name looked up.
    :param aliases: deprecated name -> canonical name.
    :param namespace: the module's globals.
    :raises AttributeError: ``name`` is not a deprecated alias.
    """
    if name not in aliases:
        raise AttributeError(f"module {module!r} has no attribute {name!r}")
    new = aliases[name]
    warn_deprecated(f"{name} is deprecated; use {new} (the same object)")
    return namespace[new]
