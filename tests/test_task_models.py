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


@pytest.mark.parametrize(
    "name",
    [
        "ippo_paper_vel",
        "ippo_mirror_paper_vel",
        "ippo_mirror_paper_vel_20m",
        "ippo_mirror_shaped_paper_vel",
        "ippo_paper_torque",
        "ippo_e5_paper_vel",
        "mappo_paper_vel",
        "mappo_mirror_paper_vel",
        "mappo_mirror_paper_vel_20m",
        "mappo_mirror_shaped_paper_vel",
        "mappo_mirror_shaped_procedural",
        "mappo_mirror_shaped_mismatch_vel",
        "mappo_mirror_shaped_noisy_vel",
        "mappo_mirror_shaped_slippery_vel",
        "residual_annealed_noisy_5ms",
        "residual_annealed_mismatch_5ms",
        "residual_annealed_slippery_5ms",
        "residual_annealed_over_tuned_noisy_5ms",
        "residual_annealed_over_tuned_mismatch_5ms",
        "residual_annealed_over_tuned_slippery_5ms",
        "residual_annealed_over_cascade_noisy_5ms",
        *(f"ippo_mirror_shaped_formation_vel/s{k}" for k in range(3)),
        *(f"residual_annealed_formation_torque/s{k}" for k in range(3)),
    ],
)
def test_a_shipped_leaderboard_model_reproduces_its_recorded_validation_error(name):
    """``models/<name>`` is a leaderboard row's seed-0 checkpoint chosen on validation; loaded by path it must
    give the validation RMS position error recorded when it was chosen."""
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
