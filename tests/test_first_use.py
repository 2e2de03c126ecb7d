"""What a new user meets first: every mistake is one clear line, before any work, and help is fast."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _py(code: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], cwd=cwd, capture_output=True, text=True, timeout=120,
                          env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin", "MPLBACKEND": "Agg"})  # fmt: skip


def test_training_help_is_answered_before_torch_is_imported(tmp_path):
    code = ("import runpy, sys\nsys.argv = ['training.train', '--help']\n"
            "try:\n    runpy.run_module('training.train', run_name='__main__')\nexcept SystemExit:\n    pass\n"
            "print('torch imported:', 'torch' in sys.modules)")  # fmt: skip
    proc = _py(code, tmp_path)
    assert "usage:" in proc.stdout and "torch imported: False" in proc.stdout, proc.stderr[-2000:]


BLOCK = "import sys\nfor m in {mods!r}:\n    sys.modules[m] = None\n"


def test_the_train_console_script_without_the_train_extra(tmp_path):
    """`sync-formation-train --help` works on a core install; a run says which extra it needs, in one line."""
    call = "from sync_formation_env.companions import train\ntrain({argv!r})"
    proc = _py(BLOCK.format(mods=["torch", "stable_baselines3"]) + call.format(argv=["--help"]), tmp_path)
    assert proc.returncode == 0 and "usage:" in proc.stdout, proc.stderr[-2000:]
    proc = _py(BLOCK.format(mods=["torch", "stable_baselines3"]) + call.format(argv=["--total-timesteps", "64"]), tmp_path)
    assert proc.returncode == 1 and "Traceback" not in proc.stderr
    assert "needs torch, stable_baselines3: pip install 'sync-formation-env[train]'" in proc.stderr


@pytest.mark.parametrize(("argv", "match"), [
    (["--scenario", "nosuch"], "unknown scenario 'nosuch'"),
    (["--out-dir", "afile"], "'afile' is a file, not a folder"),
    (["--out-dir", "afile/below"], "'afile' is a file, not a folder"),
])  # fmt: skip
def test_training_refuses_bad_settings_before_writing_anything(tmp_path, argv, match):
    (tmp_path / "afile").write_text("x")
    proc = subprocess.run([sys.executable, "-m", "training.train", *argv], cwd=tmp_path, capture_output=True,
                          text=True, timeout=120, env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})  # fmt: skip
    assert proc.returncode == 2 and match in proc.stderr and "Traceback" not in proc.stderr, proc.stderr[-2000:]
    assert not (tmp_path / "runs").exists()


def test_the_leaderboard_names_the_ray_extra_before_any_work(tmp_path):
    code = BLOCK.format(mods=["ray"]) + (
        "import time\nt = time.time()\nfrom training.leaderboard import main\n"
        f"try:\n    main(['--grid', 'smoke', '--out', {str(tmp_path / 'lb')!r}])\n"
        "except SystemExit as e:\n    print('exit', e.code, round(time.time() - t))\n")  # fmt: skip
    proc = _py(code, tmp_path)
    assert "needs ray: pip install 'sync-formation-env[ray]'" in proc.stdout + proc.stderr, proc.stderr[-2000:]
    assert not (tmp_path / "lb").exists()


def test_model_files_without_their_extra_are_refused_before_the_first_episode(tmp_path):
    model = ROOT / "models" / "residual_annealed_over_cascade_noisy_5ms" / "model.zip"
    code = BLOCK.format(mods=["stable_baselines3"]) + (
        "from evaluation.evaluate import main\n"
        f"sys.exit(main(['--policy', {str(model)!r}, '--out', 'res', '--no-progress', '--no-figures']))")  # fmt: skip
    proc = _py(code, tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "needs stable_baselines3: pip install 'sync-formation-env[train]'" in proc.stderr
    assert not (tmp_path / "res" / "summary.md").exists()


def test_negative_seeds_get_the_seeds_message(tmp_path, capsys):
    from evaluation.evaluate import main

    assert main(["--seeds", "-3,-2", "--out", str(tmp_path / "r")]) == 2
    assert "--seeds must name seeds >= 0" in capsys.readouterr().err


def test_console_scripts_show_their_own_name_in_usage(monkeypatch):
    from sync_formation_env._cli import prog_name

    monkeypatch.setattr(sys, "argv", ["/venv/bin/sync-formation-evaluate", "--help"])
    assert prog_name("python -m evaluation.evaluate") == "sync-formation-evaluate"
    monkeypatch.setattr(sys, "argv", ["-m", "--help"])
    assert prog_name("python -m evaluation.evaluate") == "python -m evaluation.evaluate"
