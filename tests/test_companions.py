"""The companion packages are checked: a foreign ``baselines`` or ``training`` gives a clear error."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from sync_formation_env.companions import COMPANIONS, DISTRIBUTION, check_companion

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("name", COMPANIONS)
def test_our_companions_pass_the_check(name):
    assert check_companion(name).__distribution__ == DISTRIBUTION


def test_an_unknown_name_is_refused():
    with pytest.raises(ValueError, match="companion package must be one of"):
        check_companion("numpy")


def _shadowed(tmp_path: Path, name: str, code: str) -> subprocess.CompletedProcess:
    """Run ``code`` with ``python -c`` from a folder that holds a foreign package ``name``."""
    (tmp_path / name).mkdir()
    (tmp_path / name / "__init__.py").write_text("# someone else's package\n")
    env = {"PYTHONPATH": str(ROOT), "PATH": str(Path(sys.executable).parent)}
    return subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=120)  # fmt: skip


def test_a_foreign_baselines_in_the_current_folder_is_named(tmp_path):
    proc = _shadowed(tmp_path, "baselines", "import training")
    assert proc.returncode != 0
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("ImportError: the package 'baselines' imported from") and str(tmp_path) in last, last


def test_the_console_entry_exits_with_one_error_line_when_shadowed(tmp_path):
    proc = _shadowed(tmp_path, "training", "from sync_formation_env.companions import train; train(['--help'])")
    assert proc.returncode != 0
    assert proc.stderr.startswith("error: the package 'training' imported from"), proc.stderr
    assert "Traceback" not in proc.stderr


def test_the_console_entry_runs_the_command():
    proc = subprocess.run([sys.executable, "-c", "from sync_formation_env.companions import evaluate; evaluate(['--help'])"],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)  # fmt: skip
    assert proc.returncode == 0 and proc.stdout.startswith("usage:"), proc.stderr


def test_a_foreign_evaluation_in_the_current_folder_is_named(tmp_path):
    proc = _shadowed(tmp_path, "evaluation", "import training")
    assert proc.returncode != 0
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("ImportError: the package 'evaluation' imported from") and str(tmp_path) in last, last


def test_the_evaluation_entry_checks_evaluation_too(tmp_path):
    proc = _shadowed(tmp_path, "evaluation", "from sync_formation_env.companions import evaluate; evaluate(['--help'])")
    assert proc.returncode != 0
    assert proc.stderr.startswith("error: the package 'evaluation' imported from"), proc.stderr
