"""Shared pieces of the project's command-line scripts: a help formatter that shows every default."""

from __future__ import annotations

import argparse

__all__ = ["DefaultsHelpFormatter"]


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
