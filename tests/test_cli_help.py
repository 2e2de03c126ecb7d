"""Every command-line script's ``--help`` shows the default of every option that has one.

The scripts are found, not listed: every module of the project that runs ``main`` under
``if __name__ == "__main__"``, so a script added later is checked too.
"""

from __future__ import annotations

import argparse
import importlib
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("sync_formation_env", "baselines", "evaluation", "training", "benchmarks")
OPTIONAL = {"training": "stable_baselines3", "benchmarks": "tqdm"}  # extras a package's scripts import


def _script_modules() -> list[str]:
    """The script modules, as ``python -m`` names them (a package's ``__main__`` by the package's name)."""
    found = []
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):  # subpackages too (training.sb3, training.mappo)
            if re.search(r"^if __name__ == .__main__.:", path.read_text(), flags=re.M):
                parts = path.relative_to(ROOT).with_suffix("").parts
                found.append(".".join(parts[:-1] if parts[-1] == "__main__" else parts))
    return found


class _Captured(Exception):
    def __init__(self, parser: argparse.ArgumentParser) -> None:
        self.parser = parser


def _parser_of(module: str, monkeypatch) -> argparse.ArgumentParser:
    pkg = module.split(".")[0]
    if pkg in OPTIONAL:
        pytest.importorskip(OPTIONAL[pkg])
    main_file = ROOT.joinpath(*module.split("."), "__main__.py")
    mod = importlib.import_module(f"{module}.__main__" if main_file.is_file() else module)

    def capture(self, *args, **kwargs):
        raise _Captured(self)

    monkeypatch.setattr(argparse.ArgumentParser, "parse_args", capture)
    with pytest.raises(_Captured) as info:
        mod.main([])
    return info.value.parser


def test_every_script_is_found():
    assert {"evaluation.evaluate", "training.train", "sync_formation_env", "baselines.coupling_analysis",
            "training.mappo", "training.mappo.results", "training.sb3.initial_policy"} <= set(_script_modules())  # fmt: skip


@pytest.mark.parametrize("module", _script_modules())
def test_help_shows_every_default(module, monkeypatch):
    parser = _parser_of(module, monkeypatch)
    formatter = parser._get_formatter()
    missing = []
    for action in parser._actions:
        if isinstance(action, argparse._HelpAction) or action.nargs == 0 or action.default is argparse.SUPPRESS:
            continue  # -h and on/off flags (off unless given)
        if not action.option_strings and action.required:
            continue  # a required positional argument has no default to show
        text = formatter._expand_help(action) if action.help else ""
        if "default:" not in text:
            missing.append(action.dest)
    assert not missing, f"{module} --help shows no default for {missing}"
    parser.format_help()  # renders without a formatting error
