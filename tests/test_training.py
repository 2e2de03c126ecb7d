"""Residual RL: the residual wrapper, the trainer (smoke runs) and trained-model evaluation."""

import dataclasses
import json
import math
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from baselines import make_policy  # noqa: E402
from evaluation import load_policy  # noqa: E402
from evaluation.rollout import run_episodes  # noqa: E402
from sync_formation_env.vector import BatchedEnv  # noqa: E402
from training.config import TrainConfig, build_parser, parse_args  # noqa: E402
from training.sb3.residual import compose_residual  # noqa: E402
from training.sb3.residual_env import ResidualBatchedEnv  # noqa: E402
from training.train import train  # noqa: E402


@pytest.mark.parametrize("hold", [1, 5])
def test_zero_residual_reproduces_the_baseline_exactly(hold):
    env = BatchedEnv(2, "mismatch", horizon=1.0)
    res = ResidualBatchedEnv(env, make_policy("synchronous", env.config), alpha=0.3, hold=hold)
    obs, info = res.reset(seed=[7, 8])
    assert obs.shape == (2, 4, 31) and res.observation_space.contains(obs[0, 0])
    errors = [info["position_error"].copy()]
    for _ in range(env.config.max_steps // hold - 1):
        obs, *_, info = res.step(np.zeros((2, 4, 2)))
        errors.append(info["position_error"].copy())
    trace = run_episodes(env.config, make_policy("synchronous", env.config), [7, 8])
    np.testing.assert_array_equal(np.array(errors), trace.position_error[: len(errors) * hold : hold])


def test_held_residual_sums_rewards_over_the_held_steps():
    plain = BatchedEnv(1, "paper", horizon=0.1)
    held = ResidualBatchedEnv(BatchedEnv(1, "paper", horizon=0.1), make_policy("synchronous", plain.config), hold=4)
    base = make_policy("synchronous", plain.config)
    obs, _ = plain.reset(seed=3)
    base.reset(1)
    held.reset(seed=3)
    a_res = np.full((1, 4, 2), 0.5)
    total = np.zeros((1, 4))
    for _ in range(4):
        obs, r, *_ = plain.step(compose_residual(base(obs), a_res, 0.2, -1.0, 1.0))
        total += r
    _, r_held, *_ = held.step(a_res)
    np.testing.assert_allclose(r_held, total)


def test_residual_composition_clips_and_scales():
    base = np.array([[[0.9, -0.2]]], dtype=np.float32)
    out = compose_residual(base, np.array([[[1.0, 5.0]]]), alpha=0.25, low=-1.0, high=1.0)
    np.testing.assert_allclose(out, [[[1.0, 0.05]]], atol=1e-7)


def test_residual_resets_controller_state_on_auto_reset():
    env = BatchedEnv(2, "paper", horizon=0.05)  # 10 steps
    res = ResidualBatchedEnv(env, make_policy("synchronous", env.config), alpha=0.2)
    res.reset(seed=0)
    for _ in range(10):
        *_, info = res.step(np.zeros((2, 4, 2)))
    assert info["reset_mask"].all()
    assert not np.any(res.base.integral)  # cleared for the new episodes, then one step of integration at zero error


def test_train_config_validation_and_help():
    with pytest.raises(ValueError, match="algo"):
        TrainConfig(algo="dqn")
    with pytest.raises(ValueError, match="alpha"):
        TrainConfig(alpha=0.0)
    with pytest.raises(SystemExit):
        parse_args(["--num-envs", "0"])
    helptext = build_parser().format_help()
    for name in ("--alpha", "--time-budget-s", "--observe-base-action", "--mode", "--net-arch"):
        assert name in helptext


@pytest.mark.parametrize("algo", ["ppo", "sac"])
@pytest.mark.parametrize("mode", ["residual", "scratch"])
def test_smoke_training_saves_a_loadable_model(tmp_path, algo, mode):
    cfg = TrainConfig(
        name=f"{algo}_{mode}", out_dir=str(tmp_path), scenario="mismatch", algo=algo, mode=mode,
        total_timesteps=512, num_envs=2, n_steps=32, batch_size=64, learning_starts=64, buffer_size=2000,
        gradient_steps=1, log_every=128, checkpoint_every=256, progress=False,
    )  # fmt: skip
    run = train(cfg)
    for f in ("model.zip", "config.json", "obs_rms.npz", "progress.csv", "summary.json"):
        assert (run / f).is_file(), f
    assert TrainConfig.from_json((run / "config.json").read_text()) == cfg
    assert json.loads((run / "summary.json").read_text())["timesteps"] >= 512
    assert list((run / "checkpoints").glob("model_*.zip"))
    env_cfg = BatchedEnv(1, "mismatch", horizon=0.2).config
    policy = load_policy(str(run / "model.zip"), env_cfg)
    trace = run_episodes(env_cfg, policy, [100])
    assert trace.position_error.shape[0] == env_cfg.max_steps + 1 and np.isfinite(trace.position_error).all()
    assert np.all(np.abs(trace.torque) <= env_cfg.torque_limit + 1e-9)
    if algo == "ppo" and mode == "scratch":  # norm_obs=True without its statistics: refused, never run un-normalised
        (run / "obs_rms.npz").unlink()
        with pytest.raises(ValueError, match="norm_obs=True.*obs_rms.npz is missing"):
            load_policy(str(run / "model.zip"), env_cfg)


def test_residual_model_starts_at_the_baseline(tmp_path):
    """The residual network's last layer starts at zero: before learning, the policy is the baseline."""
    cfg = TrainConfig(name="zero", out_dir=str(tmp_path), scenario="mismatch", total_timesteps=1, num_envs=1,
                      n_steps=8, batch_size=8, n_epochs=1, learning_rate=1e-12, progress=False)  # fmt: skip
    run = train(cfg)
    env_cfg = BatchedEnv(1, "mismatch", horizon=0.5).config
    learned = run_episodes(env_cfg, load_policy(str(run / "model.zip"), env_cfg), [3])
    base = run_episodes(env_cfg, make_policy("synchronous", env_cfg), [3])
    np.testing.assert_allclose(learned.position_error, base.position_error, atol=1e-6)


def test_train_cli_help_runs():
    out = subprocess.run([sys.executable, "-m", "training.train", "--help"], capture_output=True, text=True, check=True)
    assert "residual" in out.stdout and "--total-timesteps" in out.stdout


@pytest.mark.parametrize("mode", ["residual", "scratch"])
def test_sac_warm_up_acts_with_the_initial_actor_not_uniform_actions(tmp_path, monkeypatch, mode):
    """Before ``learning_starts`` SAC collects with its initial actor: zero residual (tiny std) = the baseline."""
    from training.sb3.vec_env import SyncFormationVecEnv

    actions = []
    original = SyncFormationVecEnv.step_async

    def recording(self, a):
        actions.append(np.array(a, dtype=np.float64))
        return original(self, a)

    monkeypatch.setattr(SyncFormationVecEnv, "step_async", recording)
    cfg = TrainConfig(name="sac", out_dir=str(tmp_path), algo="sac", mode=mode, total_timesteps=64, num_envs=1,
                      learning_starts=10_000, buffer_size=500, batch_size=16, gradient_steps=1, log_std_init=-20.0,
                      checkpoint_every=0, progress=False)  # fmt: skip
    train(cfg)
    assert len(actions) >= 16
    a = np.concatenate(actions)
    if mode == "residual":
        np.testing.assert_allclose(a, 0.0, atol=1e-6)  # the zero-initialised actor's residual
    else:  # from scratch: the initial actor's mean with a tiny std, identical at identical observations...
        assert np.all(np.abs(a) < 1.0)  # ...and never the uniform warm-up's spread over the whole box
        assert np.std(a, axis=0).max() < 0.2


def test_learning_curve_reports_episode_length_and_early_end_rate(tmp_path):
    """progress.csv and TensorBoard carry the mean episode length and the early-end fraction."""
    import csv
    from types import SimpleNamespace

    from training.sb3.train import TrainingMonitor

    cfg = TrainConfig(name="m", out_dir=str(tmp_path), log_every=1, progress=False)
    cfg.run_dir.mkdir(parents=True)
    monitor = TrainingMonitor(cfg, None, n_robots=2)
    recorded = {}
    monitor.model = SimpleNamespace(logger=SimpleNamespace(record=lambda k, v: recorded.__setitem__(k, v)))

    def team(length, reason):
        stats = {"length": float(length), "team_return": -1.0, "team_mean_position_error": 0.1,
                 "team_mean_sync_error": 0.2, "team_final_position_error": 0.3}  # fmt: skip
        return {"episode_stats": stats, "termination_reason": reason}

    infos = [team(100, "position_error_bound"), {}, team(2000, ""), {}]
    monitor.locals = {"infos": infos}
    monitor.num_timesteps = 4
    assert monitor._on_step()
    monitor._on_training_end()
    with (cfg.run_dir / "progress.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert float(rows[0]["episode_length"]) == 1050.0 and float(rows[0]["early_end_rate"]) == 0.5
    assert recorded["formation/episode_length"] == 1050.0 and recorded["formation/early_end_rate"] == 0.5


def _state_policy(x):
    """A deterministic stand-in for a trained network: the residual depends on the observation."""
    return np.tanh(3.0 * x[:, :2])


def _hold_setting():
    from training.sb3.model_policy import ModelPolicy

    cfg = BatchedEnv(1, "paper", horizon=0.5, init_position_noise=0.05, max_position_error=0.34).config

    def evaluation_policy():
        return ModelPolicy(_state_policy, obs_mean=None, obs_var=None, clip_obs=10.0, epsilon=1e-8,
                           base=make_policy("synchronous", cfg), alpha=0.2, observe_base_action=True,
                           train_torque_limit=cfg.torque_limit, env_action_mode="normalized",
                           env_torque_limit=cfg.torque_limit, hold=4)  # fmt: skip

    trace = run_episodes(cfg, evaluation_policy(), list(range(12)))
    steps = trace.valid.sum(axis=0) - 1
    ended_mid_hold = [s for s in range(12) if trace.terminated[s] and steps[s] % 4 != 0]
    never_ended = [s for s in range(12) if not trace.terminated[s]]
    assert ended_mid_hold and never_ended  # the setting exercises both cases
    return cfg, evaluation_policy, ended_mid_hold[0], never_ended[0]


def test_residual_hold_keeps_each_environments_phase_through_a_partial_reset():
    """An environment ending mid-hold must not pull the others out of phase; training = evaluation."""
    cfg, evaluation_policy, a, b = _hold_setting()
    env = BatchedEnv(2, cfg)
    res = ResidualBatchedEnv(env, make_policy("synchronous", cfg), alpha=0.2, hold=4)
    inner_errors, phases = [], []
    original = env.step

    def recording_step(actions):
        out = original(actions)
        inner_errors.append(out[-1]["position_error"][1].copy())  # env b, before any reset
        return out

    env.step = recording_step
    obs, _ = res.reset(seed=[a, b])
    ended_a = False
    for _ in range(cfg.max_steps // 4):
        phases.append(env.engine.step_count.copy())
        obs, rew, term, trunc, info = res.step(_state_policy(obs.reshape(8, -1)).reshape(2, 4, 2))
        ended_a |= bool(term[0])
        assert np.array_equal(info["final_observation"][~info["reset_mask"]], obs[~info["reset_mask"]])
    assert ended_a
    assert all(np.all(p % 4 == 0) for p in phases), phases  # every learner step starts at phase 0, per env
    reference = run_episodes(cfg, evaluation_policy(), [b]).position_error[1:, 0]
    np.testing.assert_array_equal(np.array(inner_errors), reference[: len(inner_errors)])
    assert res.robot_steps < len(inner_errors) * 2 * 4  # the idle steps of the env that ended are not counted


def test_final_observation_keeps_the_batched_env_contract():
    """Not reset: equal to obs. Reset: the last observation with the controller's action on it."""
    env = BatchedEnv(2, "paper", horizon=0.05)  # 10 steps
    res = ResidualBatchedEnv(env, make_policy("synchronous", env.config), alpha=0.2)
    probe = make_policy("synchronous", env.config)
    obs, _ = res.reset(seed=0)
    probe.reset(2)
    probe(obs[..., :29])
    for k in range(10):
        obs, _, _, _, info = res.step(np.zeros((2, 4, 2)))
        if k < 9:
            np.testing.assert_array_equal(info["final_observation"], obs)
            probe(obs[..., :29])
    assert info["reset_mask"].all()
    final = info["final_observation"]
    np.testing.assert_array_equal(final[..., 29:], probe(final[..., :29]))  # a_base of the final observation
    assert not np.array_equal(final[..., 29:], info["base_action"])  # not the previous step's


@pytest.mark.parametrize("mode", ["residual", "scratch"])
def test_a_model_applies_the_same_torques_in_normalised_and_physical_action_mode(tmp_path, mode):
    cfg = TrainConfig(name=mode, out_dir=str(tmp_path), mode=mode, total_timesteps=256, num_envs=1, n_steps=32,
                      batch_size=64, n_epochs=1, checkpoint_every=0, progress=False)  # fmt: skip
    model = str(train(cfg) / "model.zip")
    normalised = BatchedEnv(1, "mismatch", horizon=0.5).config

    def loaded(env_cfg):
        policy = load_policy(model, env_cfg)
        if mode == "residual":  # a non-zero residual (the freshly trained one is still ~0)
            policy._predict = lambda x: np.tanh(x[:, :2])
        return policy

    runs = [run_episodes(normalised, loaded(normalised), [101])]
    for limit in (float("inf"), normalised.torque_limit):
        physical = BatchedEnv(1, "mismatch", horizon=0.5, action_mode="physical", torque_limit=limit).config
        runs.append(run_episodes(physical, loaded(physical), [101]))
    for other in runs[1:]:
        np.testing.assert_array_equal(other.torque, runs[0].torque)
        np.testing.assert_array_equal(other.position_error, runs[0].position_error)
    assert np.abs(runs[0].torque).max() > 0.1  # the models do act


def test_scratch_exploration_is_scaled_to_the_plant():
    """From scratch the initial policy is zero torques plus small noise, not a constant torque bias plus
    noise of 0.37 of the torque limit that loses 15-30x the return of doing nothing."""
    import math

    import torch

    from sync_formation_env.seeds import VALIDATION_SEEDS
    from training.sb3.initial_policy import _analytic_return, initial_policy_return
    from training.sb3.train import _make_model, make_training_env

    cfg = TrainConfig(scenario="paper", mode="scratch", num_envs=1, batch_size=128, progress=False)
    assert cfg.log_std_init == -3.0 and TrainConfig().log_std_init == -1.0  # residual unchanged
    venv = make_training_env(cfg)
    model = _make_model(cfg, venv)
    obs = venv.reset()
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], 0.0)
    std = model.policy.get_distribution(torch.as_tensor(obs)).distribution.stddev
    np.testing.assert_allclose(std.detach().numpy(), math.exp(-3.0), rtol=1e-6)
    seeds = list(VALIDATION_SEEDS[:1])
    zero = _analytic_return("paper", "zero", seeds)
    assert initial_policy_return(cfg, seeds) > 4.0 * zero  # returns are negative: at most 4x worse


def test_gsde_noise_is_calibrated_to_log_std_init_and_held_between_redraws():
    """gSDE (``sde_sample_freq``): the initial noise has std ``exp(log_std_init)`` on normalised observations,
    the mean starts at zero, and the same noise is applied until the exploration matrix is redrawn."""
    import torch

    from training.sb3.train import _make_model, make_training_env

    cfg = TrainConfig(scenario="paper", mode="scratch", num_envs=4, batch_size=128, sde_sample_freq=10,
                      log_std_init=-1.0, progress=False)  # fmt: skip
    venv = make_training_env(cfg)
    model = _make_model(cfg, venv)
    obs = torch.randn(4096, *model.policy.observation_space.shape, generator=torch.Generator().manual_seed(1))
    std = model.policy.get_distribution(obs).distribution.stddev.detach().numpy()
    assert abs(float(np.sqrt(np.mean(std**2))) / math.exp(-1.0) - 1.0) < 0.1  # (calibrated on another sample)
    o = venv.reset()
    np.testing.assert_array_equal(model.predict(o, deterministic=True)[0], 0.0)
    first, again = (model.predict(o, deterministic=False)[0] for _ in range(2))
    np.testing.assert_array_equal(first, again)  # held: the same observation gets the same noise
    model.policy.reset_noise(o.shape[0])
    assert not np.array_equal(model.predict(o, deterministic=False)[0], first)  # redrawn
    venv.close()


def test_squashed_gaussian_keeps_every_action_inside_the_limits(tmp_path):
    """``squash_output``: the sampled actions pass through tanh (never clipped), the deterministic action starts at
    zero, and the saved model reloads with its squashing."""
    import torch
    from stable_baselines3 import PPO

    from sync_formation_env.observation import OBS_DIM
    from sync_formation_env.tasks import make_task
    from training.sb3.model_policy import load_model_policy
    from training.sb3.train import _make_model, make_training_env

    cfg = TrainConfig(task="paper-vel-50ms-v0", mode="scratch", num_envs=4, n_steps=8, batch_size=64, n_epochs=1,
                      sde_sample_freq=1, squash_output=True, log_std_init=1.0, total_timesteps=128,
                      out_dir=str(tmp_path), name="sq", progress=False)  # fmt: skip
    venv = make_training_env(cfg)
    model = _make_model(cfg, venv)
    assert model.policy.squash_output
    obs = torch.randn(2048, *model.policy.observation_space.shape, generator=torch.Generator().manual_seed(2))
    with torch.no_grad():
        a = model.policy.get_distribution(obs).sample().numpy()
    # σ = e ≈ 2.7 before the tanh: a clipped Gaussian would put ~70 % of its draws on the limits
    assert np.all(np.abs(a) < 1.0) and np.mean(np.abs(a) > 0.9) > 0.2
    np.testing.assert_array_equal(model.predict(venv.reset(), deterministic=True)[0], 0.0)
    venv.close()
    run = train(cfg)
    pol = load_model_policy(run / "model.zip", make_task("paper-vel-50ms-v0").config)
    reloaded = PPO.load(str(run / "model.zip"), device="cpu")
    assert reloaded.policy.squash_output and TrainConfig.from_json((run / "config.json").read_text()).squash_output
    pol.reset(1)
    act = pol(np.zeros((1, 4, OBS_DIM), dtype=np.float32))
    assert act.shape == (1, 4, 2) and np.all(np.abs(act) <= 1.0)


def test_squash_output_needs_ppo_with_gsde():
    with pytest.raises(ValueError, match="needs gSDE"):
        TrainConfig(squash_output=True)
    with pytest.raises(ValueError, match="needs gSDE"):
        TrainConfig(algo="sac", squash_output=True)
    with pytest.raises(ValueError, match="squash_output must be True or False"):
        TrainConfig(squash_output=1, sde_sample_freq=1)


def test_gsde_is_refused_for_sac_and_for_negative_frequencies():
    with pytest.raises(ValueError, match="gSDE"):
        TrainConfig(algo="sac", sde_sample_freq=10)
    with pytest.raises(ValueError, match="sde_sample_freq"):
        TrainConfig(sde_sample_freq=-1)


def test_train_episode_s_cuts_training_episodes_only(tmp_path):
    from training.config import TrainConfig as TC
    from training.sb3.train import make_training_env

    cfg = TC(task="mismatch-torque-5ms-v0", mode="residual", base_policy="uncoupled", residual_hold=10,
             train_episode_s=0.5, num_envs=2, out_dir=str(tmp_path), progress=False)  # fmt: skip
    assert TC.from_json(cfg.to_json()) == cfg and json.loads(TC().to_json())["train_episode_s"] is None
    venv = make_training_env(cfg)
    assert venv.venv.batched_env.env.episode_steps == 100  # 0.5 s of 5 ms steps
    venv.close()
    with pytest.raises(ValueError, match="train_episode_s"):
        TC(train_episode_s=0.0)


def test_stagger_starts_reaches_the_training_environments(tmp_path):
    from training.config import TrainConfig as TC
    from training.sb3.train import make_training_env

    cfg = TC(task="paper-vel-50ms-v0", mode="scratch", stagger_starts=True, num_envs=8, out_dir=str(tmp_path),
             progress=False)  # fmt: skip
    assert TC.from_json(cfg.to_json()) == cfg
    venv = make_training_env(cfg)
    venv.reset()
    batched = venv.venv.batched_env
    assert batched.stagger_starts and len(set(batched._cut.tolist())) > 1  # first episodes cut at different steps
    venv.close()
    plain = make_training_env(TC(task="paper-vel-50ms-v0", mode="scratch", num_envs=2, out_dir=str(tmp_path)))
    assert not plain.venv.batched_env.stagger_starts
    plain.close()
    with pytest.raises(ValueError, match="stagger_starts"):
        TC(stagger_starts=1)


@pytest.mark.parametrize("task", ["noisy-torque-5ms-v0", "procedural-vel-50ms-v0"])
def test_train_sync_weight_changes_only_the_training_rewards_sync_term(task):
    from sync_formation_env.tasks import make_task
    from training.sb3.train import make_training_env

    residual = task.startswith("noisy")
    kw = dict(mode="residual", base_policy="uncoupled", residual_hold=10) if residual else dict(mode="scratch")
    venv = make_training_env(TrainConfig(task=task, num_envs=2, train_sync_weight=2.0, progress=False, **kw))
    inner = venv.venv.batched_env.env if residual else venv.venv.batched_env
    parts = getattr(inner, "parts", [inner])  # a procedural task: one BatchedEnv per training formation
    want = make_task(task).config.reward
    for part in parts:
        got = part.config.reward
        assert got.sync == 2.0 and got.position == want.position and got.kind == want.kind
    assert len(parts) == (1 if residual else 2)
    venv.close()
    cfg = TrainConfig(train_sync_weight=2.0, learning_rate_schedule="linear")
    assert TrainConfig.from_json(cfg.to_json()) == cfg
    for bad in (-1.0, math.nan, math.inf, True):
        with pytest.raises(ValueError, match="train_sync_weight"):
            TrainConfig(train_sync_weight=bad)
    with pytest.raises(ValueError, match="learning_rate_schedule"):
        TrainConfig(learning_rate_schedule="cosine")


def test_train_reward_scale_changes_only_the_training_rewards_scales():
    from sync_formation_env.tasks import make_task
    from training.sb3.train import make_training_env

    task = "paper-vel-50ms-v0"
    venv = make_training_env(TrainConfig(task=task, mode="scratch", num_envs=2, train_reward_scale=0.1, progress=False))
    got, want = venv.venv.batched_env.config.reward, make_task(task).config.reward
    assert (got.position_scale, got.sync_scale) == (0.1, 0.1) and want.position_scale == 0.5
    assert (got.position, got.sync, got.far_field, got.kind) == (want.position, want.sync, want.far_field, want.kind)
    venv.close()
    both = TrainConfig(task=task, mode="scratch", train_reward_scale=0.2, train_sync_weight=1.0)
    assert TrainConfig.from_json(both.to_json()) == both
    venv = make_training_env(dataclasses.replace(both, num_envs=1, progress=False))
    got = venv.venv.batched_env.config.reward
    assert (got.position_scale, got.sync, got.position) == (0.2, 1.0, want.position)
    venv.close()
    for bad in (0.0, -1.0, math.nan, math.inf, True):
        with pytest.raises(ValueError, match="train_reward_scale"):
            TrainConfig(train_reward_scale=bad)
    with pytest.raises(ValueError, match="needs a bounded reward"):  # a scenario's default reward is quadratic
        TrainConfig(scenario="paper", num_envs=1, train_reward_scale=0.1)
    with pytest.raises(ValueError, match="does not take"):
        TrainConfig(algo="mappo", task=task, mode="scratch", train_reward_scale=0.1)


def test_train_far_field_changes_only_the_training_rewards_far_field_weight():
    from sync_formation_env.tasks import make_task
    from training.sb3.train import make_training_env

    task = "paper-vel-50ms-v0"
    venv = make_training_env(TrainConfig(task=task, mode="scratch", num_envs=2, train_far_field=10.0, progress=False))
    got, want = venv.venv.batched_env.config.reward, make_task(task).config.reward
    assert got.far_field == 10.0 and want.far_field == 1.0
    assert (got.position, got.sync, got.position_scale, got.kind) == (
        want.position, want.sync, want.position_scale, want.kind
    )  # fmt: skip
    venv.close()
    for bad in (-1.0, math.nan, math.inf, True):
        with pytest.raises(ValueError, match="train_far_field"):
            TrainConfig(train_far_field=bad)
    with pytest.raises(ValueError, match="train_far_field needs a bounded reward"):
        TrainConfig(scenario="paper", num_envs=1, train_far_field=2.0)
    with pytest.raises(ValueError, match="does not take"):
        TrainConfig(algo="mappo", task=task, mode="scratch", train_far_field=2.0)


def test_linear_learning_rate_schedule_decays_to_zero_over_the_budget(tmp_path):
    from stable_baselines3 import PPO

    cfg = TrainConfig(scenario="paper", mode="scratch", num_envs=1, n_steps=8, batch_size=32, n_epochs=1,
                      total_timesteps=64, learning_rate_schedule="linear", out_dir=str(tmp_path), progress=False)  # fmt: skip
    train(cfg)
    model = PPO.load(cfg.run_dir / "model.zip")
    assert model.lr_schedule(1.0) == pytest.approx(3e-4) and model.lr_schedule(0.5) == pytest.approx(1.5e-4)
    assert model.policy.optimizer.param_groups[0]["lr"] < 3e-4  # it was decayed during the run


def test_the_residual_scale_refuses_a_bool():
    from training.config import TrainConfig
    from training.sb3.residual_env import ResidualBatchedEnv

    with pytest.raises(ValueError, match="alpha must be finite and > 0"):
        TrainConfig(alpha=True)
    env = BatchedEnv(1, "paper", horizon=0.1)
    with pytest.raises(ValueError, match="alpha must be finite and > 0"):
        ResidualBatchedEnv(env, make_policy("synchronous", env.config), alpha=True)


def test_the_yaw_rate_term_changes_only_the_training_reward_by_its_formula():
    """``train_yaw_rate_weight``: each slot's reward drops by w·(ω/ω_max)², ω read after the step (from the final
    observation where the episode ended); refused for MAPPO, negative or non-finite weights."""
    from sync_formation_env.observation import OBS_INDEX
    from training.sb3.train import make_training_env
    from training.sb3.vec_env import YawRatePenalty

    common = dict(task="paper-vel-50ms-v0", mode="scratch", num_envs=2, norm_reward=False, norm_obs=False,
                  train_episode_s=0.15, progress=False)  # fmt: skip
    plain = make_training_env(TrainConfig(**common))
    shaped = make_training_env(TrainConfig(**common, train_yaw_rate_weight=0.3))
    assert isinstance(shaped.venv, YawRatePenalty) and shaped.venv.omega_ref == pytest.approx(4.0)
    plain.reset(), shaped.reset()
    act = np.tile([0.2, 0.8], (8, 1)).astype(np.float32)
    ended = False
    for _ in range(4):  # three steps a training episode: the fourth step's data comes from a reset environment
        _, r0, done, infos = plain.step(act)
        obs, r1, done1, infos1 = shaped.step(act)
        omega = obs[:, OBS_INDEX["omega"]].astype(np.float64)
        for k in np.flatnonzero(done1):
            omega[k] = infos1[k]["terminal_observation"][OBS_INDEX["omega"]]
            ended = True
        assert np.all(np.abs(omega) > 0.1)  # the robots turn, so the term is not zero
        np.testing.assert_allclose(r1, r0 - 0.3 * (omega / 4.0) ** 2, rtol=1e-5, atol=1e-6)
        np.testing.assert_array_equal(done, done1)
    assert ended
    with pytest.raises(ValueError, match="train_yaw_rate_weight must be a finite number >= 0"):
        TrainConfig(train_yaw_rate_weight=-1.0)
    with pytest.raises(ValueError, match="does not take"):
        TrainConfig(algo="mappo", task="paper-vel-50ms-v0", mode="scratch", batch_size=256, train_yaw_rate_weight=0.1)
    with pytest.raises(ValueError, match="yaw-rate penalty needs"):
        YawRatePenalty(plain.venv, float("nan"), 4.0)


def test_the_potential_shaping_adds_its_formula_to_the_training_reward_of_ppo():
    """``potential_shaping``: each slot's reward gains c·(‖e_t‖ − γ‖e_t+1‖), e_t from the observation acted on (the
    new episode's first after a reset), e_t+1 after the step (the final observation where the episode ended)."""
    from sync_formation_env.observation import OBS_INDEX
    from training.sb3.train import make_training_env
    from training.sb3.vec_env import PotentialShaping

    cols = slice(OBS_INDEX["e_fwd"], OBS_INDEX["e_lat"] + 1)
    common = dict(task="paper-vel-50ms-v0", mode="scratch", num_envs=2, norm_reward=False, norm_obs=False,
                  train_episode_s=0.15, progress=False, gamma=0.9)  # fmt: skip
    plain = make_training_env(TrainConfig(**common))
    shaped = make_training_env(TrainConfig(**common, potential_shaping=4.0))
    assert isinstance(shaped.venv, PotentialShaping)
    plain.reset()
    obs = shaped.reset()
    act = np.tile([0.6, 0.3], (8, 1)).astype(np.float32)
    ended = False
    for _ in range(5):  # three steps a training episode: the fourth and fifth start from reset environments
        e_now = np.linalg.norm(obs[:, cols].astype(np.float64), axis=-1)
        _, r0, done, _ = plain.step(act)
        obs, r1, done1, infos1 = shaped.step(act)
        e_next = obs[:, cols].astype(np.float64)
        for k in np.flatnonzero(done1):
            e_next[k] = infos1[k]["terminal_observation"][cols]
            ended = True
        f = 4.0 * (e_now - 0.9 * np.linalg.norm(e_next, axis=-1))
        assert np.all(np.abs(f) > 1e-3)
        np.testing.assert_allclose(r1, r0 + f, rtol=1e-5, atol=1e-5)
        np.testing.assert_array_equal(done, done1)
    assert ended
    with pytest.raises(ValueError, match="potential shaping needs"):
        PotentialShaping(plain.venv, 1.0, 0.0)
    with pytest.raises(RuntimeError, match="before reset"):
        PotentialShaping(make_training_env(TrainConfig(**common)).venv, 1.0, 0.9).step(act)
