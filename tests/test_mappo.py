"""MAPPO through TorchRL (``training.mappo``, ``training.mappo.policy``): the TorchRL environment, a smoke
training whose saved policy loads and evaluates on a task, and the CLI's errors."""

from __future__ import annotations

import csv
import dataclasses
import json
import math

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="MAPPO needs the marl extra (torch, torchrl)")
pytest.importorskip("torchrl", reason="MAPPO needs the marl extra: pip install 'sync-formation-env[marl]'")

from evaluation import load_policy  # noqa: E402
from evaluation.task_eval import evaluate_on_task  # noqa: E402
from sync_formation_env.tasks import make_task  # noqa: E402
from training.mappo.policy import GROUP  # noqa: E402
from training.mappo.train import TRAIN_SEED_OFFSET, MappoConfig, TaskTorchRLEnv, main, train  # noqa: E402

TASK = "paper-vel-50ms-v0"


def _actions(rng: np.random.Generator, b: int, n: int) -> np.ndarray:
    return rng.uniform(-1, 1, (b, n, 2)).astype(np.float32)


def test_env_matches_pettingzoo_wrapper():
    """Environment 0 of the batched TorchRL env is TorchRL's PettingZooWrapper on parallel_env(), step for step."""
    from torchrl.envs import PettingZooWrapper

    task = make_task(TASK)
    ours = TaskTorchRLEnv(task, 2)
    ref = PettingZooWrapper(task.parallel_env(), return_state=True, use_mask=False, categorical_actions=False)
    assert set(ref.group_map) == {GROUP}
    seed = TRAIN_SEED_OFFSET + 7
    a, b = ours.reset(seed=seed), ref.reset(seed=seed)
    ours.set_seed(seed)  # set_seed: the same first episode
    np.testing.assert_array_equal(ours.reset()[GROUP, "observation"].numpy(), a[GROUP, "observation"].numpy())
    np.testing.assert_array_equal(a[GROUP, "observation"][0].numpy(), b[GROUP, "observation"].numpy())
    np.testing.assert_array_equal(a["state"][0].numpy(), b["state"].numpy())
    rng = np.random.default_rng(0)
    for _ in range(5):
        act = _actions(rng, 2, 4)
        a.set((GROUP, "action"), torch.as_tensor(act))
        b.set((GROUP, "action"), torch.as_tensor(act[0]))
        a, b = ours.step(a)["next"], ref.step(b)["next"]
        np.testing.assert_allclose(a[GROUP, "observation"][0].numpy(), b[GROUP, "observation"].numpy(), atol=1e-6)
        np.testing.assert_allclose(a["state"][0].numpy(), b["state"].numpy(), atol=1e-6)
        np.testing.assert_allclose(a[GROUP, "reward"][0].numpy(), b[GROUP, "reward"].numpy(), atol=1e-6)


def test_truncation_reports_last_state_then_new_episode():
    """At the horizon, ``next`` holds the ended episode's last step (time fraction 1), the next reset the new one."""
    task = make_task(TASK, horizon=0.15)  # 3 control steps
    env = TaskTorchRLEnv(task, 3)
    env.set_seed(TRAIN_SEED_OFFSET)
    td = env.reset()
    first = td[GROUP, "observation"].clone()
    rng = np.random.default_rng(1)
    for k in range(3):
        td.set((GROUP, "action"), torch.as_tensor(_actions(rng, 3, 4)))
        out, td = env.step_and_maybe_reset(td)
        nxt = out["next"]
        assert bool(nxt["truncated"].all()) == (k == 2)
    assert np.allclose(nxt["state"][:, -5].numpy(), 1.0)  # time fraction of the ended episodes' last step
    assert np.allclose(td["state"][:, -5].numpy(), 0.0)  # the new episodes start
    assert not torch.equal(td[GROUP, "observation"], nxt[GROUP, "observation"])
    assert not torch.equal(td[GROUP, "observation"], first)  # the stream continued, not re-seeded
    assert len(env.finished_episodes) == 3


def _smoke_cfg(tmp_path, **kw) -> MappoConfig:
    base = dict(task=TASK, seed=0, total_timesteps=800, num_envs=2, rollout_steps=50, minibatch_size=50, epochs=1,
                norm_steps=10, out=str(tmp_path), progress=False)  # fmt: skip
    return MappoConfig(**{**base, **kw})


def test_smoke_training_outputs_load_and_evaluate(tmp_path):
    cfg = _smoke_cfg(tmp_path)
    run = train(cfg)
    assert run == tmp_path / "mappo_paper-vel-50ms-v0_s0"
    assert json.loads((run / "config.json").read_text())["total_timesteps"] == 800
    rows = list(csv.DictReader((run / "progress.csv").open()))
    assert [int(r["robot_steps"]) for r in rows] == [400, 800]  # 2 envs × 50 steps × 4 robots per update
    assert all(float(r["wall_s"]) >= 0 for r in rows)
    summary = json.loads((run / "summary.json").read_text())
    assert summary["robot_steps"] == 800 and summary["wall_s"] >= 0
    task = make_task(TASK)
    pol = load_policy(str(run / "policy.mappo"), task.config)
    obs, _ = task.batched_env(3).reset(seed=5)
    act = pol(obs)
    assert act.shape == (3, 4, 2) and act.dtype == np.float32
    assert np.all(np.abs(act) <= 1.0)
    np.testing.assert_array_equal(act, pol(obs))  # deterministic
    res = evaluate_on_task(TASK, str(run / "policy.mappo"), "validation", max_episodes=2)
    assert res["seeds"] == list(task.validation_seeds[:2])
    assert len(res["episodes"]) == 2
    assert np.isfinite(res["summary"]["rms_position_error"]["mean"])
    with pytest.raises(ValueError, match="already holds a trained policy"):
        train(cfg)


def test_saved_policy_is_the_trained_actor_mean(tmp_path):
    """The loader's action is the trained actor's deterministic output (tanh of the mean, on the box)."""
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    run = train(_smoke_cfg(tmp_path, name="a"))
    pol = load_policy(str(run / "policy.mappo"), make_task(TASK).config)
    x = np.random.default_rng(2).normal(size=(2, 4, 29)).astype(np.float32)
    from tensordict import TensorDict

    td = TensorDict({GROUP: TensorDict({"observation": torch.as_tensor(x)}, batch_size=(2, 4))}, batch_size=(2,))
    with torch.no_grad():
        pol.actor.module[0](td)
        loc = td[GROUP, "loc"].numpy()
        with set_exploration_type(ExplorationType.RANDOM):
            sampled = pol.actor(td.clone())[GROUP, "action"].numpy()
    np.testing.assert_allclose(pol(x), np.tanh(loc), atol=1e-5)
    assert not np.allclose(sampled, pol(x))  # exploration noise exists, and evaluation turns it off


def test_loader_rejects_another_robot_count(tmp_path):
    run = train(_smoke_cfg(tmp_path, name="b"))
    other = make_task("asymmetric-vel-50ms-v0").config  # 5 robots
    with pytest.raises(ValueError, match="n_robots"):
        load_policy(str(run / "policy.mappo"), other)
    torque = make_task("paper-torque-50ms-v0").config
    with pytest.raises(ValueError, match="action_interface"):
        load_policy(str(run / "policy.mappo"), torque)
    bad = tmp_path / "junk.mappo"
    bad.write_bytes(b"not a policy")
    with pytest.raises(ValueError, match="is not a model file"):
        load_policy(str(bad), make_task(TASK).config)


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (["--task", "paper-v9"], "unknown task"),
        (["--total-timesteps", "0"], "total_timesteps must be an integer >= 1"),
        (["--minibatch-size", "100000"], "minibatch_size"),
        (["--gamma", "1.5"], "gamma must be in"),
        (["--backend", "ray"], "invalid choice"),
        (["--learning-rate", "nan"], "learning_rate must be a number > 0"),
        (["--checkpoint-every", "-1"], "checkpoint_every must be an integer >= 0"),
    ],
)
def test_cli_rejects_bad_values(flags, message, capsys):
    with pytest.raises(SystemExit) as info:
        main(flags)
    assert info.value.code == 2
    assert message in capsys.readouterr().err


def test_shipped_seed0_policy_loads_and_tracks():
    """A shipped MAPPO policy (models/README.md) loads and evaluates; an untrained actor is metres off."""
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "models" / "mappo_mirror_shaped_paper_vel" / "policy.mappo"
    res = evaluate_on_task(TASK, str(path), "validation", max_episodes=2)
    assert len(res["episodes"]) == 2
    assert res["summary"]["rms_position_error"]["mean"] < 0.2  # models/README.md: 0.0416 m on 16 validation episodes


def test_mappo_is_a_learner_of_the_leaderboard(tmp_path):
    """A ``TrainConfig(algo="mappo")`` trains through training.train (skipped when done), and the leaderboard's
    selection evaluates its actor on validation then once on test, like a stable-baselines3 run."""
    import dataclasses

    from training import leaderboard as lb
    from training.config import TrainConfig
    from training.mappo.run import mappo_config
    from training.train import train as train_any

    [cfg] = lb.trial_configs(lb.Cell(TASK, "mappo", (0,), 1200), tmp_path, "uncoupled")
    assert cfg.algo == "mappo" and cfg.gamma == pytest.approx(0.99) and cfg.gae_lambda == pytest.approx(0.95)
    small = dataclasses.replace(cfg, num_envs=2, n_steps=50, batch_size=50, n_epochs=1, progress=False)
    m = mappo_config(small)
    assert (m.num_envs, m.rollout_steps, m.minibatch_size, m.epochs, m.hidden, m.depth) == (2, 50, 50, 1, 64, 2)
    assert m.checkpoint_every == cfg.checkpoint_every == 150  # the cell's: an eighth of the budget
    run = train_any(small)
    assert (run / "policy.mappo").is_file() and TrainConfig.from_json((run / "config.json").read_text()) == small
    assert json.loads((run / "summary.json").read_text())["timesteps"] == 1200
    assert json.loads((run / "mappo_config.json").read_text())["rollout_steps"] == 50
    # 400 robot-steps an update: a checkpoint after the first two updates, the final actor after the third
    assert sorted(p.name for p in (run / "checkpoints").iterdir()) == ["policy_400.mappo", "policy_800.mappo"]
    assert train_any(small) == run  # done: skipped, not trained again
    out = lb.select_and_test(run, TASK, max_episodes=2)
    # every actor scored on validation, the best (ties: the later) tested
    assert [s for s, _ in out["validation"]] == [400, 800, 1200]
    best = min(out["validation"], key=lambda v: (v[1], -v[0]))
    assert out["robot_steps"] == best[0] and len(out["test"]["episodes"]) == 2


@pytest.mark.parametrize(
    "change, message",
    [
        ({"mode": "residual"}, "from scratch|needs a torque task"),
        ({"task": ""}, "trains on a task"),
        ({"net_arch": [64, 32]}, "equal hidden widths"),
        ({"stagger_starts": True}, "does not take"),
    ],  # fmt: skip
)
def test_mappo_training_configuration_refuses_what_it_cannot_do(change, message):
    from training.config import TrainConfig

    with pytest.raises(ValueError, match=message):
        TrainConfig(**{"algo": "mappo", "task": TASK, "mode": "scratch", **change})


def test_mappo_takes_the_linear_learning_rate_schedule():
    from training.config import TrainConfig
    from training.mappo.run import mappo_config
    from training.mappo.train import MappoConfig, scheduled_learning_rate

    cfg = TrainConfig(algo="mappo", task=TASK, mode="scratch", batch_size=256, learning_rate=2e-4,
                      learning_rate_schedule="linear")  # fmt: skip
    m = mappo_config(cfg)
    assert m.learning_rate_schedule == "linear"
    assert [scheduled_learning_rate(m, d, 100) for d in (0, 25, 100, 120)] == pytest.approx([2e-4, 1.5e-4, 0.0, 0.0])
    const = MappoConfig(task=TASK, learning_rate=2e-4)
    assert scheduled_learning_rate(const, 90, 100) == pytest.approx(2e-4)
    with pytest.raises(ValueError, match="learning_rate_schedule must be one of"):
        MappoConfig(task=TASK, learning_rate_schedule="cosine")


def test_a_mirror_symmetric_mappo_actor_is_equivariant_after_training_and_reloading(tmp_path):
    """``mirror_symmetry``: the actor is averaged over the heading-reversal symmetry, its input statistics commute
    with the mirror map, and the saved file reloads as the same equivariant policy."""
    from sync_formation_env.symmetry import mirror_action_matrix, mirror_observation_signs
    from training.config import TrainConfig
    from training.mappo.policy import build_actor
    from training.mappo.run import mappo_config

    signs = mirror_observation_signs()
    m = mirror_action_matrix("velocity")
    cfg = dataclasses.replace(_smoke_cfg(tmp_path, name="mirror"), mirror_symmetry=True, learning_rate=1e-2)
    run = train(cfg)
    pol = load_policy(str(run / "policy.mappo"), make_task(TASK).config)
    np.testing.assert_array_equal(pol.actor.module[0].module[0].loc.numpy()[signs < 0], 0.0)
    obs, _ = make_task(TASK).batched_env(3).reset(seed=5)
    act, act_m = pol(obs), pol(obs * signs)
    assert np.abs(act).max() > 1e-3
    np.testing.assert_allclose(act_m, act @ m.T, atol=1e-5)
    # the plain actor with the same weights inside would not be equivariant: the averaging is what makes it so
    plain = build_actor(4, np.zeros(29), np.ones(29), [-1, -1], [1, 1])
    inner = pol.actor.module[0].module[1].net.state_dict()
    plain.module[0].module[1].load_state_dict(inner)
    td_in = {"observation": torch.as_tensor(obs * signs)}
    from tensordict import TensorDict

    with torch.no_grad():
        a = plain.module[0](TensorDict({GROUP: TensorDict(td_in, batch_size=(3, 4))}, batch_size=(3,)))[GROUP, "loc"]
        b = plain.module[0](TensorDict({GROUP: TensorDict({"observation": torch.as_tensor(obs)}, batch_size=(3, 4))},
                                       batch_size=(3,)))[GROUP, "loc"]  # fmt: skip
    assert not np.allclose(a.numpy(), b.numpy() @ m.T, atol=1e-3)
    assert mappo_config(
        TrainConfig(algo="mappo", task=TASK, mode="scratch", batch_size=256, mirror_symmetry=True)
    ).mirror_symmetry
    with pytest.raises(ValueError, match="mirror_symmetry must be True or False"):
        MappoConfig(task=TASK, mirror_symmetry=1)
    with pytest.raises(ValueError, match="symmetric action limits"):
        build_actor(4, np.zeros(29), np.ones(29), [0, -1], [1, 1], mirror_interface="velocity")


def test_the_potential_shaping_telescopes_and_reads_the_position_error():
    """``potential_shaping``: per robot ``c(‖e_t‖ − γ‖e_t+1‖)``, whose discounted sum over an episode is
    ``Φ(s_0)·… − γ^T Φ(s_T)`` with ``Φ = −c‖e‖`` (a reduced error pays, the path between does not matter), read
    from the observation's position-error columns, whose norm is the engine's ‖e_i‖."""
    from training.mappo.train import E_COLUMNS, potential_shaping

    rng = np.random.default_rng(3)
    e = torch.as_tensor(rng.normal(size=(11, 4, 2)))  # 10 steps of 4 robots
    c, gamma = 10.0, 0.99
    f = potential_shaping(e[:-1], e[1:], gamma, c)
    assert f.shape == (10, 4, 1)
    disc = gamma ** torch.arange(10, dtype=e.dtype).reshape(10, 1, 1)
    phi = -c * e.norm(dim=-1, keepdim=True)
    torch.testing.assert_close((disc * f).sum(0), gamma**10 * phi[-1] - phi[0])
    small, large = torch.tensor([[0.1, 0.0]]), torch.tensor([[1.0, 0.0]])
    assert float(potential_shaping(large, small, 1.0, c)) == pytest.approx(9.0)  # closing 0.9 m pays c·0.9
    assert float(potential_shaping(small, large, 1.0, c)) == pytest.approx(-9.0)
    env = make_task(TASK).batched_env(2)
    obs, info = env.reset(seed=11)
    obs, *_, info = env.step(_actions(np.random.default_rng(0), 2, 4))
    np.testing.assert_allclose(np.linalg.norm(obs[..., E_COLUMNS], axis=-1),
                               np.linalg.norm(info["position_error"], axis=-1), rtol=1e-6)  # fmt: skip


def test_potential_shaping_changes_the_training_signal(tmp_path):
    """The same seed trains the same twice (the control), and with the shaping on its critic fits other returns;
    the configuration checks the weight."""
    from training.config import TrainConfig
    from training.mappo.run import mappo_config

    losses = {}
    for name, c in (("a", 0.0), ("b", 0.0), ("shaped", 10.0)):
        run = train(_smoke_cfg(tmp_path, name=name, total_timesteps=400, potential_shaping=c))
        losses[name] = float(next(csv.DictReader((run / "progress.csv").open()))["loss_critic"])
    assert losses["a"] == losses["b"]
    assert losses["shaped"] != losses["a"]
    assert mappo_config(TrainConfig(algo="mappo", task=TASK, mode="scratch", batch_size=256,
                                    potential_shaping=5.0)).potential_shaping == 5.0  # fmt: skip
    for bad in (-1.0, math.inf, math.nan, True):
        with pytest.raises(ValueError, match="potential_shaping must be a finite number >= 0"):
            MappoConfig(task=TASK, potential_shaping=bad)
        with pytest.raises(ValueError, match="potential_shaping must be a finite number >= 0"):
            TrainConfig(algo="mappo", task=TASK, mode="scratch", batch_size=256, potential_shaping=bad)
