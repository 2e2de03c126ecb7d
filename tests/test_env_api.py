"""PettingZoo API conformance, seeding, truncation, rendering and the info contract."""

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, render_test

from sync_formation_env import OBS_NAMES, TERMINATION_REASONS, parallel_env, sync_formation_v0
from sync_formation_env.observation import state_names

CONFIGS = [
    {},
    {"scenario": "asymmetric"},
    {"n_robots": 3, "integrator": "euler", "frame_skip": 4},
    {"n_robots": 7, "action_mode": "physical", "torque_limit": float("inf")},
    {"scenario": "mismatch"},
    {"scenario": "noisy"},
    {"scenario": "slippery", "frame_skip": 2},
]


@pytest.mark.parametrize("kwargs", CONFIGS)
def test_parallel_api(kwargs):
    parallel_api_test(parallel_env(**kwargs), num_cycles=300)


def test_versioned_module_and_aec():
    from pettingzoo.test import api_test

    assert sync_formation_v0.raw_env is type(sync_formation_v0.parallel_env())
    api_test(sync_formation_v0.env(horizon=0.5), num_cycles=200)


def test_render_through_parallel_to_aec():
    render_test(lambda render_mode=None: sync_formation_v0.env(render_mode=render_mode, horizon=0.2))
    env = parallel_env(render_mode="rgb_array", render_size=200)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (200, 200, 3) and frame.dtype == np.uint8
    assert (frame != 255).any(axis=-1).mean() > 0.02  # something was drawn
    with pytest.warns(UserWarning, match="without a render mode"):
        assert parallel_env().render() is None


def _rollout(seed, steps, kwargs=None):
    env = parallel_env(**(kwargs or {"init_position_noise": 0.2, "init_heading_noise": 0.5}))
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed + 1000)
    traj = [np.stack(list(obs.values()))]
    for _ in range(steps):
        obs, rew, *_ = env.step({a: rng.uniform(-1, 1, 2) for a in env.agents})
        traj.append(np.stack(list(obs.values())))
        traj.append(np.array(list(rew.values()))[:, None].repeat(29, 1).astype(np.float32))
    return np.stack(traj)


def test_seed_determinism_over_500_steps():
    a, b = _rollout(3, 600), _rollout(3, 600)
    np.testing.assert_array_equal(a, b)
    c = _rollout(4, 600)
    assert not np.array_equal(a[0], c[0])  # noisy start: a different seed gives a different episode


def test_reset_reseeds_and_unseeded_reset_continues_stream():
    env = parallel_env(init_position_noise=0.3)
    o1, _ = env.reset(seed=5)
    o2, _ = env.reset()
    o3, _ = env.reset(seed=5)
    np.testing.assert_array_equal(o1["robot_0"], o3["robot_0"])
    assert not np.array_equal(o1["robot_0"], o2["robot_0"])


def test_truncation_at_horizon_and_spaces_every_step():
    env = parallel_env(horizon=0.25, frame_skip=2, n_robots=5)  # 25 steps of 10 ms
    obs, _ = env.reset(seed=0)
    steps = 0
    while env.agents:
        for a, o in obs.items():
            assert env.observation_space(a).contains(o), (a, o)
        assert env.state_space.contains(env.state())
        obs, _, term, trunc, infos = env.step({a: env.action_space(a).sample() for a in env.agents})
        steps += 1
    assert steps == 25
    assert all(trunc.values()) and not any(term.values())
    assert infos["robot_0"]["time"] == pytest.approx(0.25)
    with pytest.raises(RuntimeError, match="reset"):
        env.step({})


def test_info_contract_and_names():
    env = parallel_env()
    env.reset(seed=0)
    _, rew, _, _, infos = env.step({a: np.array([0.5, 0.2]) for a in env.agents})
    shapes = {"pose": 3, "velocity": 2, "wheel_torque": 2, "position_error": 2, "sync_error": 2,
              "desired_position": 2, "lagrange_multipliers": 3}  # fmt: skip
    for a, info in infos.items():
        for k, n in shapes.items():
            assert info[k].shape == (n,) and info[k].dtype == np.float64, k
        np.testing.assert_allclose(info["wheel_torque"], [25.0, 10.0])  # 50 N·m × action
        total = info["reward_position"] + info["reward_sync"] + info["reward_effort"]
        assert rew[a] == pytest.approx(total)
        assert info["reward_effort"] < 0
        np.testing.assert_allclose(info["position_error"], info["desired_position"] - info["pose"][:2])
    assert len(OBS_NAMES) == env.observation_space("robot_0").shape[0]
    assert len(state_names(4)) == env.state_space.shape[0]
    assert env.observation_space("robot_1") is env.observation_space("robot_1")


def test_out_of_range_actions_are_clipped():
    env = parallel_env()
    env.reset(seed=0)
    *_, infos = env.step({a: np.array([7.0, -3.0]) for a in env.agents})
    np.testing.assert_array_equal(infos["robot_2"]["wheel_torque"], [50.0, -50.0])


def test_physical_action_mode_reaches_unscaled_torques():
    env = parallel_env(action_mode="physical", torque_limit=80.0)
    env.reset(seed=0)
    assert env.action_space("robot_0").high.tolist() == [80.0, 80.0]
    *_, infos = env.step({a: np.array([60.0, -20.0]) for a in env.agents})
    np.testing.assert_array_equal(infos["robot_0"]["wheel_torque"], [60.0, -20.0])


def test_early_termination_on_error_bound_with_reason():
    env = parallel_env(max_position_error=0.05)
    env.reset(seed=0)
    done, steps = False, 0
    while not done:
        _, _, term, trunc, infos = env.step({a: np.array([1.0, 1.0]) for a in env.agents})
        done = any(term.values()) or any(trunc.values())
        steps += 1
    assert all(term.values()) and steps < 2000
    assert TERMINATION_REASONS[infos["robot_0"]["termination_reason"]] == "position_error_bound"
    assert max(np.linalg.norm(i["position_error"]) for i in infos.values()) > 0.05
    assert env.agents == []


def test_pettingzoo_max_cycles_test_passes_and_infos_are_writable():
    """``max_cycles`` (PettingZoo's episode length in steps) is an alias of ``horizon = max_cycles · control_dt``;
    every array in an agent's info is a writable copy (tensor libraries warn on read-only arrays)."""
    from pettingzoo.test import max_cycles_test

    import sync_formation_env.sync_formation_v0 as mod
    from sync_formation_env import parallel_env

    max_cycles_test(mod)
    env = parallel_env("mismatch", max_cycles=7)
    assert env.config.max_steps == 7
    _, infos = env.reset(seed=0)
    for _ in range(2):
        for info in infos.values():
            for k, v in info.items():
                if isinstance(v, np.ndarray):
                    assert v.flags.writeable, k
        infos = env.step({a: env.action_space(a).sample() for a in env.agents})[4]
    infos["robot_0"]["robot_params"][0] = -1.0  # a user's change stays in that dict
    assert env.step({a: env.action_space(a).sample() for a in env.agents})[4]["robot_0"]["robot_params"][0] > 0
    for bad, match in ((0, "max_cycles must be an integer >= 1"), (2.5, "max_cycles must be an integer >= 1")):
        with pytest.raises(ValueError, match=match):
            parallel_env(max_cycles=bad)
    with pytest.raises(ValueError, match="not both"):
        parallel_env(max_cycles=5, horizon=2.0)
