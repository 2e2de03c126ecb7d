"""Models trained on a task act in that task's units when loaded for evaluation."""

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from evaluation import load_policy  # noqa: E402
from sync_formation_env.tasks import make_task  # noqa: E402
from training.config import TrainConfig  # noqa: E402
from training.train import train  # noqa: E402


@pytest.mark.parametrize("task_id", ["paper-vel-50ms-v0", "noisy-torque-5ms-v0"])
def test_a_task_model_acts_exactly_as_its_network_says(tmp_path, task_id):
    """The loader takes the training settings from the run's task: a scenario default (mismatch, 30 N·m)
    must not rescale the actions of a model trained on a task with other limits (it did, by 30/50)."""
    from stable_baselines3 import PPO

    cfg = TrainConfig(task=task_id, mode="scratch", num_envs=2, n_steps=16, batch_size=64, total_timesteps=128,
                      out_dir=str(tmp_path), name="m", progress=False, checkpoint_every=0, log_every=64)  # fmt: skip
    run = train(cfg)
    task = make_task(task_id)
    pol = load_policy(str(run / "model.zip"), task.config)
    env = task.batched_env(2)
    obs, _ = env.reset(seed=list(task.validation_seeds[:2]))
    pol.reset(2)
    got = pol(obs)
    model = PPO.load(str(run / "model.zip"), device="cpu")
    with np.load(run / "obs_rms.npz") as z:
        x = np.clip((obs.reshape(-1, obs.shape[-1]) - z["mean"]) / np.sqrt(z["var"] + z["epsilon"]), -10, 10)
    want = np.clip(model.predict(x.astype(np.float32), deterministic=True)[0], -1, 1).reshape(got.shape)
    np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-7)


def test_a_velocity_model_refuses_a_torque_environment(tmp_path):
    cfg = TrainConfig(task="paper-vel-50ms-v0", mode="scratch", num_envs=1, n_steps=16, batch_size=32,
                      total_timesteps=32, out_dir=str(tmp_path), name="v", progress=False, checkpoint_every=0)  # fmt: skip
    run = train(cfg)
    with pytest.raises(ValueError, match="trained with velocity actions"):
        load_policy(str(run / "model.zip"), make_task("paper-torque-5ms-v0").config)


#: the shipped models (models/README.md): the seed-0 model of each headline row, every seed of the formation rows
SHIPPED = [
    "mappo_mirror_shaped_paper_vel",
    "mappo_mirror_shaped_procedural",
    "mappo_mirror_shaped_mismatch_vel",
    "mappo_mirror_shaped_noisy_vel",
    "mappo_mirror_shaped_slippery_vel",
    "residual_annealed_over_tuned_slippery_5ms",
    "residual_annealed_over_cascade_noisy_5ms",
    *(f"ippo_mirror_shaped_formation_vel/s{k}" for k in range(3)),
    *(f"residual_annealed_formation_torque/s{k}" for k in range(3)),
]


def _headline_rows() -> dict[str, dict]:
    """task -> the README headline table's learner row (the best learner row of the shipped result files)."""
    from training.headline import HEADLINE_TASKS, load_rows

    rows = load_rows()
    out = {}
    for task in HEADLINE_TASKS:
        learned = [r for _, r in rows if r["task"] == task and r["learner"] != "analytic"]
        out[task] = min(learned, key=lambda r: r["ratio_to_best_analytic"])
    return out


def test_models_holds_exactly_the_headline_rows_models_and_lists_them():
    """Every model folder is in SHIPPED and in models/README.md's table, and is its task's headline row: the same
    learner over the same base law."""
    import json
    from pathlib import Path

    models = Path(__file__).resolve().parent.parent / "models"
    found = sorted(f.parent.relative_to(models).as_posix() for f in models.rglob("summary.json"))
    assert found == sorted(SHIPPED)
    readme = (models / "README.md").read_text(encoding="utf-8")
    headline = _headline_rows()
    for name in SHIPPED:
        assert f"| `{name}` |" in readme, name
        rec = json.loads((models / name / "summary.json").read_text())
        cfg = json.loads((models / name / "config.json").read_text())
        row = headline[rec["task"]]
        assert rec["learner"] == row["learner"], name
        base = cfg["base_policy"] if cfg.get("mode") == "residual" else None
        assert base == row.get("base_policy"), (name, base, row.get("base_policy"))


@pytest.mark.parametrize("name", SHIPPED)
def test_a_shipped_leaderboard_model_reproduces_its_recorded_validation_error(name):
    """``models/<name>`` is a headline row's checkpoint chosen on validation (its seed 0; each seed for the formation
    rows); loaded by path it must give the validation score recorded when it was chosen."""
    import json
    from pathlib import Path

    from evaluation.task_eval import evaluate_on_task

    d = Path(__file__).resolve().parent.parent / "models" / name
    rec = json.loads((d / "summary.json").read_text())
    metric = rec.get("ranking_metric", "rms_position_error")  # the formation models were chosen on J
    by_checkpoint = rec.get("validation_by_checkpoint", rec.get("validation_rms_position_error_by_checkpoint"))
    kept = dict(map(tuple, by_checkpoint))[rec["kept_checkpoint_robot_steps"]]
    model = d / "model.zip" if (d / "model.zip").is_file() else d / "policy.mappo"  # SB3 or TorchRL MAPPO
    if model.suffix == ".mappo":
        pytest.importorskip("torchrl")
    got = evaluate_on_task(rec["task"], str(model), "validation")
    assert got["summary"][metric]["mean"] == pytest.approx(kept, rel=1e-3)
    assert got["summary"]["terminated"]["mean"] == 0.0
