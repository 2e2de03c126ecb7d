"""The experiment runner chooses on validation seeds only and looks at the test seeds once, for the final table."""

import json
import shutil
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")

import training.experiment as experiment  # noqa: E402
from evaluation.rollout import run_episodes as real_run_episodes  # noqa: E402

#: a shipped residual model, copied in as the experiment's trained run
SHIPPED = Path(__file__).resolve().parents[1] / "models" / "residual_annealed_over_cascade_noisy_5ms"
VAL, TEST = [3_000_000, 3_000_001], [2_000_000, 2_000_001, 2_000_002]


@pytest.fixture
def experiment_dir(tmp_path):
    run = tmp_path / "exp" / "ppo_residual_mismatch_s0"
    shutil.copytree(SHIPPED, run)
    # the shipped record is the leaderboard's; a direct training run's summary.json is what the experiment reads
    (run / "summary.json").write_text(json.dumps({"timesteps": 1000, "wall_s": 1.0}))
    (run / "checkpoints").mkdir()
    shutil.copyfile(run / "model.zip", run / "checkpoints" / "model_1000.zip")
    shutil.copyfile(run / "obs_rms.npz", run / "checkpoints" / "obs_rms_1000.npz")
    return tmp_path / "exp"


def test_no_selection_reads_the_test_seeds_and_the_test_is_used_once(experiment_dir, monkeypatch):
    calls = []  # (stage, seeds)
    stage = {"now": "outside"}

    def recording_run_episodes(cfg, policy, seeds, *args, **kwargs):
        calls.append((stage["now"], tuple(seeds)))
        return real_run_episodes(cfg, policy, seeds, max_steps=30)

    def staged(name, fn):
        def wrapper(*args, **kwargs):
            stage["now"] = name if name != "evaluate" else f"evaluate {tuple(args[3])}"
            try:
                return fn(*args, **kwargs)
            finally:
                stage["now"] = "outside"

        return wrapper

    monkeypatch.setattr(experiment, "run_episodes", recording_run_episodes)
    monkeypatch.setattr(experiment, "_select_models", staged("select", experiment._select_models))
    monkeypatch.setattr(experiment, "_evaluate_all", staged("evaluate", experiment._evaluate_all))
    argv = ["--out", str(experiment_dir), "--scenarios", "mismatch", "--modes", "residual", "--seeds", "0",
            "--skip-training", "--select-checkpoint", "--validation-seeds", ",".join(map(str, VAL)),
            "--test-seeds", ",".join(map(str, TEST))]  # fmt: skip
    experiment.main(argv)  # validation only
    assert calls and all(set(seeds) == set(VAL) for _, seeds in calls)
    assert any(st == "select" for st, _ in calls)  # the checkpoint choice ran, on validation seeds
    assert not (experiment_dir / "results.md").exists()

    calls.clear()
    experiment.main([*argv, "--final-test"])
    test_calls = [(st, s) for st, s in calls if set(s) & set(TEST)]
    assert [s for _, s in test_calls] == [tuple(TEST)] * 3  # synchronous, uncoupled, the model: once each
    assert all(st == f"evaluate {tuple(TEST)}" for st, _ in test_calls)  # only in the final evaluation
    assert all(set(s) == set(VAL) for st, s in calls if st == "select")
    table = (experiment_dir / "results.md").read_text()
    assert "| mismatch | ppo-residual | synchronous |" in table and "| mismatch | ppo-residual | uncoupled |" in table
    paired = json.loads((experiment_dir / "results.json").read_text())["scenarios"]["mismatch"]["ppo-residual"]
    assert set(paired["paired"]) == {"synchronous", "uncoupled"}
    assert paired["paired"]["synchronous"]["rms_position_error"]["n"] == len(TEST)

    with pytest.raises(SystemExit):  # the test set is used once
        experiment.main([*argv, "--final-test"])


def test_runner_refuses_overlapping_seed_sets(experiment_dir):
    base = ["--out", str(experiment_dir), "--skip-training", "--scenarios", "mismatch"]
    with pytest.raises(SystemExit):
        experiment.main([*base, "--validation-seeds", "5,6", "--test-seeds", "6,7"])
    with pytest.raises(SystemExit):
        experiment.main([*base, "--test-seeds", "1000005"])  # a training stream
