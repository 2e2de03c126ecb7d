"""The batched engine: B environments at once equal B separate runs, bit for bit."""

import numpy as np

from sync_formation_env import Engine, make_config


def test_batched_equals_separate_runs_bit_for_bit():
    cfg = make_config("asymmetric", init_position_noise=0.2, init_heading_noise=0.4)
    B, T = 6, 300
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1.3, 1.3, (T, B, cfg.n_robots, 2))
    batched = Engine(cfg, B)
    outs = [batched.reset([np.random.default_rng(100 + j) for j in range(B)])]
    for k in range(T):
        outs.append(batched.step(actions[k]))
    for j in range(B):
        single = Engine(cfg, 1)
        res = single.reset([np.random.default_rng(100 + j)])
        for k in range(T + 1):
            if k:
                res = single.step(actions[k - 1, j : j + 1])
            for field in ("obs", "reward", "torque", "lagrange", "terminated", "truncated"):
                np.testing.assert_array_equal(getattr(res, field)[0], getattr(outs[k], field)[j], err_msg=field)
        np.testing.assert_array_equal(single.robot_state[0], batched.robot_state[j])


def test_partial_reset_leaves_other_environments_alone():
    cfg = make_config("paper")
    eng = Engine(cfg, 3)
    eng.reset([np.random.default_rng(i) for i in range(3)])
    for _ in range(50):
        eng.step(np.full((3, 4, 2), 0.3))
    before = eng.robot_state.copy()
    eng.reset([np.random.default_rng(9)], env_ids=[1])
    np.testing.assert_array_equal(eng.robot_state[[0, 2]], before[[0, 2]])
    assert eng.step_count.tolist() == [50, 0, 50]
    np.testing.assert_array_equal(eng.last.torque[1], 0.0)


def test_engine_errors_match_definitions():
    cfg = make_config("asymmetric")
    eng = Engine(cfg, 2)
    eng.reset([np.random.default_rng(0), np.random.default_rng(1)])
    for _ in range(200):
        res = eng.step(np.random.default_rng(2).uniform(-1, 1, (2, 5, 2)))
    e = res.targets.q - eng.robot_state[..., :2]
    np.testing.assert_allclose(res.errors.e, e)
    ce = res.targets.c * e
    np.testing.assert_allclose(res.errors.sync[:, 2], ce[:, 2] - ce[:, 3])
    np.testing.assert_allclose(res.errors.sync[:, 4], ce[:, 4] - ce[:, 0])
    np.testing.assert_allclose(res.errors.sync.sum(axis=1), 0.0, atol=1e-9)  # ring: Σ ε_i = 0
