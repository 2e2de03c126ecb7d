"""RLlib on the environment: its PettingZoo wrapper sees the spaces and agents, and PPO trains one iteration."""

import math

import numpy as np
import pytest

ray = pytest.importorskip("ray", reason="Ray is not installed (pip install 'sync-formation-env[ray]')")
pytest.importorskip("ray.rllib", reason="RLlib is not installed (pip install 'sync-formation-env[ray]')")
pytest.importorskip("torch")

from sync_formation_env import parallel_env  # noqa: E402
from training.rllib_example import POLICY_ID, build_config, make_rllib_env, train_rllib  # noqa: E402


def test_wrapper_exposes_the_env_agents_and_spaces():
    env = make_rllib_env({"scenario": "paper", "horizon": 0.05})
    raw = parallel_env(scenario="paper")
    assert sorted(env.get_agent_ids()) == sorted(raw.possible_agents)
    for a in raw.possible_agents:
        assert env.observation_space[a] == raw.observation_space(a)
        assert env.action_space[a] == raw.action_space(a)
    obs, infos = env.reset(seed=3)
    assert set(obs) == set(raw.possible_agents)
    steps, done = 0, False
    while not done:
        obs, rew, term, trunc, infos = env.step({a: np.zeros(2, np.float32) for a in obs})
        steps += 1
        done = term["__all__"] or trunc["__all__"]
        assert all(math.isfinite(r) for r in rew.values())
    assert steps == 10  # 0.05 s at the default 5 ms control step


def test_ppo_trains_one_iteration_with_a_shared_policy(tmp_path):
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        config = build_config("paper", horizon=0.1, train_batch_size=64, minibatch_size=32, num_epochs=1)
        assert set(config.policies) == {POLICY_ID}
        (row,) = train_rllib(config, 1, checkpoint=str(tmp_path / "ck"), verbose=False)
    finally:
        ray.shutdown()
    assert row["env_steps"] >= 64
    assert row["episodes"] >= 1 and math.isfinite(row["episode_return_mean"])  # 20-step episodes ended
    assert any((tmp_path / "ck").iterdir())


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"scenario": "nope"}, "unknown scenario"),
        ({"train_batch_size": 0}, "train_batch_size"),
        ({"train_batch_size": 32, "minibatch_size": 64}, "minibatch_size"),
        ({"horizon": -1.0}, "horizon"),
        ({"num_env_runners": -1}, "num_env_runners"),
    ],
)
def test_bad_settings_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        build_config(**kwargs)
