"""The documentation site builds with warnings as errors (``mkdocs build --strict``, ``mkdocs.yml``).

Strict mode fails on a broken link or anchor between pages, a page under ``docs/`` left out of the
navigation, and a docstring that the API reference (mkdocstrings) cannot parse. Needs the ``docs``
extra (``pip install -e ".[docs]"``); skipped without it.
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
NEEDED = ("mkdocs", "material", "mkdocstrings", "mkdocstrings_handlers.python")


def _missing() -> list[str]:
    missing = []
    for name in NEEDED:
        try:
            found = importlib.util.find_spec(name) is not None
        except ModuleNotFoundError:
            found = False
        if not found:
            missing.append(name)
    return missing


@pytest.mark.skipif(bool(_missing()), reason=f"the docs extra is not installed (missing: {', '.join(_missing())})")
def test_the_site_builds_with_warnings_as_errors(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path / "site")],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-6000:]
    site = tmp_path / "site"
    for page in ("index.html", "api/index.html", "environment/index.html", "tasks/index.html"):
        assert (site / page).is_file(), page
    assert "sync_formation_env.parallel_env" in (site / "api" / "index.html").read_text(encoding="utf-8")
