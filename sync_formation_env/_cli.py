"""Shared pieces of the project's command-line scripts: a help formatter that shows every default."""

from __future__ import annotations

import argparse
import os
import sys

__all__ = ["DefaultsHelpFormatter", "prog_name"]


def prog_name(module_form: str) -> str:
    """The program name for a script's usage line: the console script's name when it was started as one
    (``sync-formation-evaluate``), else ``module_form`` (``python -m evaluation.evaluate``)."""
    started = os.path.basename(sys.argv[0]) if sys.argv and sys.argv[0] else ""
    return started if started.startswith("sync-formation-") else module_form


class DefaultsHelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Like :class:`argparse.ArgumentDefaultsHelpFormatter`, with readable defaults.

    A list default is shown space-separated, as it is typed (``default: synchronous uncoupled``); flags
    (``store_true``) and options whose help already says ``default:`` are left as written; the description
    keeps its line breaks.
    """

    def _get_help_string(self, action: argparse.Action) -> str:
        help_ = action.help or ""
        if "default:" in help_ or action.default is argparse.SUPPRESS or action.nargs == 0:
            return help_
        if not action.option_strings and action.nargs not in (argparse.OPTIONAL, argparse.ZERO_OR_MORE):
            return help_
        d = action.default
        shown = (" ".join(str(x) for x in d) if isinstance(d, (list, tuple)) else str(d)).replace("%", "%%")
        return f"{help_} (default: {shown})" if help_ else f"default: {shown}"

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        return "".join(indent + line for line in text.splitlines(keepends=True))
