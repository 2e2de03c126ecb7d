"""The SB3 VecEnv: slot equivalence with the PettingZoo env, the SB3 contract, PPO end to end."""

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.evaluation import evaluate_policy  # noqa: E402
from stable_baselines3.common.monitor import Monitor  # noqa: E402
from stable_baselines3.common.vec_env import VecMonitor, VecNormalize  # noqa: E402

from sync_formation_env import parallel_env  # noqa: E402
from sync_formation_env.vector import BatchedEnv  # noqa: E402
from training.sb3.vec_env import SyncFormationVecEnv, make_vec_env  # noqa: E402

NOISY = {"init_position_noise": 0.2, "init_heading_noise": 0.4}


def test_slot_sees_what_the_pettingzoo_robot_sees():
    B, T, seed, kw = 3, 45, 21, dict(horizon=0.1, **NOISY)  # episodes of 20 steps
    venv = make_vec_env(B, **kw)
    n = venv.n_robots
    venv.seed(seed)
    obs = venv.reset()
    acts = np.random.default_rng(5).uniform(-1, 1, (T, B * n, 2)).astype(np.float32)
    stream = [obs]
    for t in range(T):
        stream.append(venv.step(acts[t]))
    for j in range(B):
        env = parallel_env(**kw)
        o, _ = env.reset(seed=seed + j)
        for k in range(n):
            np.testing.assert_array_equal(stream[0][j * n + k], o[f"robot_{k}"])
        for t in range(T):
            o, r, term, trunc, _ = env.step({f"robot_{k}": acts[t, j * n + k] for k in range(n)})
            v_obs, v_rew, v_done, v_infos = stream[t + 1]
            ended = not env.agents
            for k in range(n):
                s = j * n + k
                assert v_done[s] == ended
                assert v_rew[s] == np.float32(r[f"robot_{k}"])
                if ended:
                    np.testing.assert_array_equal(v_infos[s]["terminal_observation"], o[f"robot_{k}"])
                    assert v_infos[s]["TimeLimit.truncated"] is True
                    assert v_infos[s]["episode"]["l"] == 20
                else:
                    assert v_infos[s] == {}
            if ended:
                o, _ = env.reset()
            for k in range(n):
                np.testing.assert_array_equal(v_obs[j * n + k], o[f"robot_{k}"])


def test_sb3_contract_pieces():
    venv = make_vec_env(2, horizon=0.05, render_mode="rgb_array", render_size=96)
    assert venv.num_envs == 8
    assert venv.env_is_wrapped(Monitor) == [False] * 8
    assert venv.get_attr("n_robots") == [4] * 8 and venv.get_attr("render_mode", [0, 3]) == ["rgb_array"] * 2
    venv.set_attr("render_env", 1)
    assert venv.batched_env.render_env == 1
    with pytest.raises(ValueError, match="indices"):
        venv.set_attr("render_env", 0, indices=[0])
    assert venv.seed(3)[:5] == [3, 3, 3, 3, 4]
    o1 = venv.reset()
    assert venv.env_method("state")[0].shape == (2, 12 * 4 + 5)
    venv.seed(3)
    np.testing.assert_array_equal(venv.reset(), o1)
    assert venv.render().shape == (96, 96, 3)
    with pytest.raises(ValueError, match="shape"):
        venv.step(np.zeros((7, 2)))
    for _ in range(10):
        _, _, dones, infos = venv.step(np.zeros((8, 2), dtype=np.float32))
    assert dones.all()
    ep_stats = infos[5]["episode_stats"]
    assert ep_stats["length"] == 10 and "team_mean_sync_error" in ep_stats and "mean_position_error" in ep_stats
    assert venv.last_infos["reset_mask"].all()
    np.testing.assert_allclose(infos[5]["episode"]["r"], venv.last_infos["episode"]["return"][1, 1])


def test_spaces_and_dtypes_like_sb3s_env_checker():
    venv = make_vec_env(3, scenario="asymmetric", horizon=0.05, **NOISY)
    obs = venv.reset()
    assert venv.observation_space.shape == (29,) and venv.action_space.shape == (2,)
    assert obs.shape == (15, 29) and obs.dtype == np.float32
    for _ in range(12):
        assert all(venv.observation_space.contains(o) for o in obs)
        acts = np.stack([venv.action_space.sample() for _ in range(venv.num_envs)])
        obs, rew, dones, infos = venv.step(acts)
        assert rew.shape == (15,) and rew.dtype == np.float32 and dones.dtype == bool
        assert isinstance(infos, list) and len(infos) == 15 and all(isinstance(i, dict) for i in infos)


def test_wrappers_and_evaluate_policy():
    venv = VecNormalize(VecMonitor(make_vec_env(2, horizon=0.05)), norm_reward=True)
    venv.seed(0)
    obs = venv.reset()
    assert obs.shape == (8, 29)
    for _ in range(12):
        obs, rew, dones, infos = venv.step(np.zeros((8, 2), dtype=np.float32))
        assert np.all(np.isfinite(obs)) and np.all(np.isfinite(rew))
        if dones.any():
            assert infos[0]["episode"]["l"] == 10 and "episode_stats" in infos[0]
            assert infos[0]["terminal_observation"].shape == (29,)

    class Zero:
        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            return np.zeros((len(obs), 2), dtype=np.float32), None

    mean, std = evaluate_policy(Zero(), VecMonitor(make_vec_env(1, horizon=0.05)), n_eval_episodes=4)
    assert np.isfinite(mean) and mean < 0


def test_a_wrapper_can_sit_between_batched_env_and_vec_env():
    class CountingWrapper:
        """Adds nothing to the action; counts steps per environment and clears them on reset_mask."""

        def __init__(self, env):
            self.env = env
            self.count = np.zeros(env.num_envs, dtype=int)

        def __getattr__(self, name):
            return getattr(self.env, name)

        def reset(self, seed=None):
            self.count[:] = 0
            return self.env.reset(seed=seed)

        def step(self, actions):
            out = self.env.step(actions)
            self.count += 1
            self.count[out[4]["reset_mask"]] = 0
            return out

    w = CountingWrapper(BatchedEnv(2, horizon=0.05))
    venv = SyncFormationVecEnv(w)
    venv.reset()
    for _ in range(13):
        venv.step(np.zeros((8, 2)))
    assert w.count.tolist() == [3, 3]


def test_ppo_trains_end_to_end():
    venv = VecMonitor(make_vec_env(4, horizon=0.5))  # 16 slots, episodes of 100 steps
    venv.seed(0)
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=256, n_epochs=2, seed=0, device="cpu")
    model.learn(total_timesteps=4096)
    assert model.num_timesteps >= 4096
    assert len(model.ep_info_buffer) > 0 and np.isfinite(np.mean([e["r"] for e in model.ep_info_buffer]))
