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


#: the most a documentation page may weigh: one page per thing a user looks up
MAX_PAGE_BYTES = 15_500


def test_every_docs_page_is_at_most_15_kb():
    """Every page under docs/ (not the generated tables under docs/results/) stays under the bound; split a page
    that grows past it by what a user looks up."""
    pages = sorted((ROOT / "docs").glob("*.md"))
    assert len(pages) >= 20  # the pages exist where the test looks
    sizes = {p.name: p.stat().st_size for p in pages}
    over = {name: size for name, size in sizes.items() if size > MAX_PAGE_BYTES}
    assert not over, f"pages over {MAX_PAGE_BYTES} bytes: {over}"


def test_every_docs_page_is_in_the_navigation():
    """A page left out of mkdocs.yml's nav is not reachable from the site's menu."""
    import re

    nav = (
        (ROOT / "mkdocs.yml").read_text(encoding="utf-8").split("\nnav:\n", 1)[1].split("\nmarkdown_extensions:", 1)[0]
    )
    listed = set(re.findall(r":\s*\"?([\w./-]+\.md)\"?\s*$", nav, flags=re.M))
    missing = sorted(p.name for p in (ROOT / "docs").glob("*.md") if p.name not in listed)
    assert not missing, f"add to mkdocs.yml's nav: {missing}"
