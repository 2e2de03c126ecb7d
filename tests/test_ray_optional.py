"""Ray stays optional: the core, training.train and the experiment modules import without it, and the Ray
entry points fail with a message that names the extra when it is missing (simulated by blocking the import)."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BLOCK_RAY = "import sys; sys.modules['ray'] = None; "  # any 'import ray' now raises ImportError


def _python(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)


def test_core_and_training_modules_do_not_import_ray():
    pytest.importorskip("stable_baselines3")
    code = ("import sys, sync_formation_env, baselines, training.train, training.experiment, training.tune_runner, "
            "training.rllib_example; print(sorted(m for m in sys.modules if m == 'ray' or m.startswith('ray.')))")  # fmt: skip
    res = _python(code)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "[]"


@pytest.mark.parametrize(
    "module, args",
    [
        ("training.tune_runner", ["grid", "--out", "unused"]),
        ("training.experiment", ["--out", "unused"]),
        ("training.rllib_example", []),
    ],
)
def test_ray_entry_points_without_ray_name_the_extra(module, args, tmp_path):
    pytest.importorskip("stable_baselines3")
    args = [a if a != "unused" else str(tmp_path / "out") for a in args]
    code = (
        BLOCK_RAY
        + f"import runpy; sys.argv = ['{module}', *{args!r}]; runpy.run_module('{module}', run_name='__main__')"
    )
    res = _python(code)
    assert res.returncode == 2, res.stderr[-2000:]
    assert "sync-formation-env[ray]" in res.stderr and "Traceback" not in res.stderr
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


def test_train_runs_without_ray(tmp_path):
    pytest.importorskip("stable_baselines3")
    code = BLOCK_RAY + (
        "from training.train import main; "
        f"main(['--out-dir', {str(tmp_path)!r}, '--name', 'r', '--total-timesteps', '64', '--num-envs', '1', "
        "'--n-steps', '16', '--batch-size', '16', '--n-epochs', '1', '--progress', 'false'])"
    )
    res = _python(code)
    assert res.returncode == 0, res.stderr[-2000:]
    assert (tmp_path / "r" / "model.zip").is_file()
