"""A shipped residual model (the ``noisy-torque-5ms-v0`` headline row's seed 0, models/README.md) loads through the
evaluation's policy lookup and runs."""

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from evaluation import load_policy  # noqa: E402
from evaluation.metrics import episode_metrics  # noqa: E402
from evaluation.rollout import run_episodes  # noqa: E402
from sync_formation_env import make_config  # noqa: E402
from sync_formation_env.tasks import make_task  # noqa: E402
from training.sb3.model_policy import ModelPolicy  # noqa: E402

MODEL = Path(__file__).resolve().parents[1] / "models" / "residual_annealed_over_cascade_noisy_5ms" / "model.zip"
TASK = "noisy-torque-5ms-v0"


def test_shipped_residual_model_runs_one_episode():
    task = make_task(TASK)
    cfg = task.config
    policy = load_policy(str(MODEL), cfg)
    assert isinstance(policy, ModelPolicy) and policy.base is not None and policy.alpha == pytest.approx(0.5)
    seed = task.validation_seeds[0]
    trace = run_episodes(cfg, policy, [seed])
    assert trace.valid.all() and not trace.terminated.any()  # ran to the horizon
    assert np.isfinite(trace.position_error).all() and np.all(np.abs(trace.torque) <= cfg.torque_limit + 1e-9)
    m = episode_metrics(trace)[0]
    assert m["final_position_error"] < 0.1  # it still reaches the formation (models/README.md: RMS e 0.0441 m)
    again = run_episodes(cfg, load_policy(str(MODEL), cfg), [seed])
    np.testing.assert_array_equal(trace.position_error, again.position_error)  # deterministic


def test_shipped_model_acts_the_same_in_physical_action_mode():
    """Unlimited torques in N·m: the same torques as in normalised mode (not a correction scaled by the limit)."""
    base = make_task(TASK).config
    normalised = make_config(base, horizon=0.5)
    physical = make_config(base, horizon=0.5, action_mode="physical", torque_limit=float("inf"))
    a = run_episodes(normalised, load_policy(str(MODEL), normalised), [101])
    b = run_episodes(physical, load_policy(str(MODEL), physical), [101])
    np.testing.assert_array_equal(a.torque, b.torque)
