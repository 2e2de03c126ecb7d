"""The policy registry (``evaluation.registry``): model loaders are plug-ins."""

from __future__ import annotations

import subprocess
import sys
from importlib import metadata
from pathlib import Path

import pytest

from baselines import make_policy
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


def test_importing_evaluation_does_not_import_training():
    code = (
        "import sys, evaluation, evaluation.evaluate, evaluation.task_eval, evaluation.sync_study, evaluation.oracle; "
        "print(any(m.split('.')[0] == 'training' for m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.stdout.strip() == "False", out.stderr


def test_a_submitted_policy_gets_a_leaderboard_row_in_the_leaderboards_schema(tmp_path, monkeypatch):
    """docs/submit.md's example: a ``module:function`` policy, one command, a row with every field the leaderboard
    writes for a learner (evaluation.rows), its ratios to the law on the same episodes."""
    import json
    import re
    from pathlib import Path

    from evaluation import task_eval
    from evaluation.rows import EVENT_ROW_METRICS, ROW_METRICS

    page = (Path(__file__).resolve().parents[1] / "docs" / "submit.md").read_text()
    code = re.search(r"```python\n(# my_policy\.py\n.*?)```", page, re.S).group(1)
    assert len(code.strip().splitlines()) <= 22  # a short example
    (tmp_path / "my_policy.py").write_text(code)
    monkeypatch.syspath_prepend(str(tmp_path))
    row_file = tmp_path / "row.json"
    argv = ["--task", "formation-vel-50ms-v0", "--policy", "my_policy:make_policy", "--max-episodes", "2",
            "--best-law", "synchronous-cascade-swept", "--row", str(row_file)]  # fmt: skip
    assert task_eval.main(argv) == 0
    (row,) = json.loads(row_file.read_text())
    assert row["learner"] == "submitted" and row["policy"] == "my_policy:make_policy" and row["n_episodes"] == 2
    for m in ROW_METRICS + EVENT_ROW_METRICS:
        assert m in row and f"{m}_ci95" in row, m
    assert row["ranking_metric"] == "formation_cost" and row["ratio_to_best_analytic"] > 0
    assert {"e_ratio_to_best_analytic", "sync_ratio_to_best_analytic"} <= set(row)


def test_bad_policies_and_outputs_are_refused_before_any_episode(tmp_path, monkeypatch, capsys):
    """A folder, a garbage or truncated model file, a misspelt name, an output path under a file: one clear line each,
    before the evaluation starts (so no result is lost)."""
    from evaluation import task_eval

    ran = []
    monkeypatch.setattr(task_eval, "evaluate_on_task", lambda *a, **k: ran.append(a) or {})
    garbage = tmp_path / "g.mappo"
    garbage.write_bytes(b"\x00\x01 not a torch file" * 10)
    real = Path(__file__).resolve().parents[1] / "models" / "mappo_mirror_shaped_paper_vel" / "policy.mappo"
    truncated = tmp_path / "t.mappo"
    truncated.write_bytes(real.read_bytes()[:1000])
    afile = tmp_path / "afile"
    afile.write_text("x")
    cases = [
        (["--policy", str(real.parent)], "is a folder, not a policy: pass the model file"),
        (["--policy", str(garbage)], "is not a model file: expected the policy.mappo"),
        (["--policy", str(truncated)], "is not a model file"),
        (["--policy", "syncronous"], "did you mean synchronous"),
        (["--policy", "nosuchmodule:make"], "cannot import module 'nosuchmodule'"),
        (["--policy", "zero", "--json", str(afile / "out.json")], "is a file, not a folder"),
        (["--policy", "zero", "--row", str(tmp_path)], "is a folder; give a file path"),
        (["--policy", "zero", "--split", "generalisation"], "does not exist on paper-vel-50ms-v0"),
    ]
    for extra, match in cases:
        with pytest.raises(SystemExit) as exc:
            task_eval.main(["--task", "paper-vel-50ms-v0", *extra])
        err = capsys.readouterr().err
        assert exc.value.code == 2 and match in err and "Traceback" not in err, (extra, err)
    assert not ran
