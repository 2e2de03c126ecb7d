"""The policy registry (``evaluation.registry``): model loaders are plug-ins, and the old paths forward with a warning."""

from __future__ import annotations

import importlib
import subprocess
import sys
from importlib import metadata
from pathlib import Path

import pytest

from baselines import make_policy
from baselines._forwarders import MODULES, NAMES
from evaluation import registry
from sync_formation_env import make_config

ROOT = Path(__file__).resolve().parents[1]


def test_the_default_loaders_are_the_entry_points_of_pyproject():
    tomllib = pytest.importorskip("tomllib")
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert project["entry-points"][registry.ENTRY_POINT_GROUP] == registry.DEFAULT_LOADERS


def test_the_loaders_of_this_distribution_are_found():
    assert {".zip", ".mappo"} <= set(registry.model_suffixes())


def test_an_entry_point_of_another_distribution_adds_a_suffix(monkeypatch, tmp_path):
    ep = metadata.EntryPoint(name="zeropol", value="tests_plugin_zero:load", group=registry.ENTRY_POINT_GROUP)
    (tmp_path / "tests_plugin_zero.py").write_text(
        "from baselines import make_policy\n\ndef load(path, config):\n    return make_policy('zero', config)\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    real = metadata.entry_points
    monkeypatch.setattr(
        registry.metadata,
        "entry_points",
        lambda **kw: [ep] if kw.get("group") == registry.ENTRY_POINT_GROUP else real(**kw),
    )
    assert ".zeropol" in registry.model_suffixes() and ".zip" in registry.model_suffixes()  # ours: the fallback
    model = tmp_path / "m.zeropol"
    model.write_text("")
    cfg = make_config("paper")
    assert type(registry.load_policy(str(model), cfg)).__name__ == "ZeroPolicy"


@pytest.mark.parametrize("source", ["entry point", "fallback table"])
def test_a_loader_whose_module_is_missing_names_the_extra(monkeypatch, tmp_path, source):
    """Installed (the distribution's entry points) or from a checkout (the fallback table), a loader whose
    module cannot be imported gives one error naming the extra to install."""
    missing = "no_such_training_module:load_model_policy"
    real = metadata.entry_points
    if source == "entry point":
        ep = metadata.EntryPoint(name="zip", value=missing, group=registry.ENTRY_POINT_GROUP)
        eps = [ep]
    else:
        monkeypatch.setitem(registry.DEFAULT_LOADERS, "zip", missing)
        eps = []  # no entry point found: the fallback table is used
    monkeypatch.setattr(
        registry.metadata,
        "entry_points",
        lambda **kw: eps if kw.get("group") == registry.ENTRY_POINT_GROUP else real(**kw),
    )
    model = tmp_path / "model.zip"
    model.write_text("")
    with pytest.raises(
        ValueError, match=r"loader of '\.zip' model files .* not available.*sync-formation-env\[train\]"
    ):
        registry.load_policy(str(model), make_config("paper"))


def test_an_unknown_suffix_and_a_bad_registration_are_refused(tmp_path):
    model = tmp_path / "model.xyz"
    model.write_text("")
    with pytest.raises(ValueError, match=r"no loader for model files '\.xyz'.*loaders: \.mappo, \.zip"):
        registry.load_policy(str(model), make_config("paper"))
    with pytest.raises(ValueError, match="suffix must be a string starting with '.'"):
        registry.register_policy_loader("zip", lambda path, config: make_policy("zero", config))
    with pytest.raises(ValueError, match="loader must be callable"):
        registry.register_policy_loader(".x", "not a function")  # type: ignore[arg-type]


@pytest.mark.parametrize("old", sorted(MODULES))
def test_a_deprecated_module_warns_and_holds_the_new_objects(old):
    sys.modules.pop(old, None)
    with pytest.warns(DeprecationWarning, match=rf"{old} is deprecated and will be removed in 0\.2: use"):
        module = importlib.import_module(old)
    for new in MODULES[old]:
        target = importlib.import_module(new)
        for name in target.__all__:
            assert getattr(module, name) is getattr(target, name), f"{old}.{name}"


@pytest.mark.parametrize("name", sorted(NAMES))
def test_a_deprecated_name_of_baselines_warns_and_forwards(name):
    import baselines
    import evaluation

    with pytest.warns(DeprecationWarning, match=rf"baselines\.{name} is deprecated .* use evaluation\.{name}"):
        assert getattr(baselines, name) is getattr(evaluation, name)
    with pytest.raises(AttributeError, match="has no attribute 'nothing_here'"):
        baselines.nothing_here  # noqa: B018


def test_a_deprecated_command_runs_the_new_one():
    proc = subprocess.run([sys.executable, "-W", "default", "-m", "baselines.task_eval", "--help"], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    assert proc.returncode == 0 and proc.stdout.startswith("usage: python -m evaluation.task_eval"), proc.stderr
    assert "python -m baselines.task_eval is deprecated" in proc.stderr


def test_importing_evaluation_does_not_import_training():
    code = (
        "import sys, evaluation, evaluation.evaluate, evaluation.task_eval, evaluation.sync_study, evaluation.oracle; "
        "print(any(m.split('.')[0] == 'training' for m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.stdout.strip() == "False", out.stderr
