"""Deprecated module name: the domain randomisation lives in :mod:`sync_formation_env.randomisation`.

Importing this module, or a name from it, warns (``DeprecationWarning``) and gives the same objects.
"""

from __future__ import annotations

from typing import Any

from . import randomisation as _new
from ._deprecation import warn_deprecated

__all__: list[str] = []

warn_deprecated("the module sync_formation_env.randomization is deprecated; use sync_formation_env.randomisation")

#: every public name of the new module, and the American spellings of two of them
_NAMES = {
    **{n: n for n in _new.__all__},
    "DomainRandomization": "DomainRandomisation",
    "RANDOMIZED_FIELDS": "RANDOMISED_FIELDS",
}


def __getattr__(name: str) -> Any:
    if name not in _NAMES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    warn_deprecated(f"{__name__}.{name} is deprecated; use sync_formation_env.randomisation.{_NAMES[name]}")
    return getattr(_new, _NAMES[name])
