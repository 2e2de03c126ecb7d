"""BatchedEnv: equals B separate PettingZoo environments, auto-reset keeps the final obs/info, validation."""

import numpy as np
import pytest

from sync_formation_env import FormationSpec, parallel_env
from sync_formation_env.vector import EPISODE_KEYS, BatchedEnv, episode_seeds

NOISY = {"init_position_noise": 0.2, "init_heading_noise": 0.4}


def _pz_obs(obs):
    return np.stack([obs[f"robot_{k}"] for k in range(len(obs))])


def test_each_environment_equals_a_pettingzoo_env_through_auto_resets():
    B, T, seed = 3, 50, 11
    kw = dict(scenario="asymmetric", horizon=0.1, **NOISY)  # 20 steps per episode: two auto-resets
    venv = BatchedEnv(B, **kw)
    obs, _ = venv.reset(seed=seed)
    actions = np.random.default_rng(0).uniform(-1.2, 1.2, (T, B, venv.n_robots, 2))
    record = [(obs.copy(), None)]
    for t in range(T):
        record.append(venv_step(venv, actions[t]))
    for j in range(B):
        env = parallel_env(**kw)
        o, _ = env.reset(seed=seed + j)
        np.testing.assert_array_equal(_pz_obs(o), record[0][0][j])
        resets = 0
        for t in range(T):
            o, r, term, trunc, info = env.step({a: actions[t, j, i] for i, a in enumerate(env.agents)})
            b_obs, (b_rew, b_term, b_trunc, b_info) = record[t + 1]
            np.testing.assert_array_equal(np.array(list(r.values())), b_rew[j])
            np.testing.assert_array_equal(
                np.stack([info[f"robot_{k}"]["position_error"] for k in range(venv.n_robots)]),
                b_info["position_error"][j],
            )
            np.testing.assert_array_equal(
                np.stack([info[f"robot_{k}"]["pose"] for k in range(venv.n_robots)]), b_info["pose"][j]
            )
            assert bool(b_term[j]) == any(term.values()) and bool(b_trunc[j]) == any(trunc.values())
            if not env.agents:  # the PettingZoo episode ended: BatchedEnv kept the final obs, returned a new one
                resets += 1
                assert b_info["reset_mask"][j]
                np.testing.assert_array_equal(_pz_obs(o), b_info["final_observation"][j])
                o, _ = env.reset()  # unseeded: continues the environment's generator, as the auto-reset does
                assert not np.array_equal(_pz_obs(o), b_info["final_observation"][j])
            else:
                assert not b_info["reset_mask"][j]
                np.testing.assert_array_equal(b_info["final_observation"][j], b_obs[j])
            np.testing.assert_array_equal(_pz_obs(o), b_obs[j])
        assert resets == 2


def venv_step(venv, action):
    obs, rew, term, trunc, info = venv.step(action)
    return obs.copy(), (rew.copy(), term.copy(), trunc.copy(), info)


def test_seed_list_and_unseeded_reset():
    venv = BatchedEnv(2, **NOISY)
    o_list, _ = venv.reset(seed=[7, 3])
    o_int, _ = venv.reset(seed=3)  # env 0 gets 3
    np.testing.assert_array_equal(o_list[1], o_int[0])
    o_next, _ = venv.reset()
    assert not np.array_equal(o_next, o_int)
    assert episode_seeds(5, 3) == [5, 6, 7] and episode_seeds(None, 2) == [None, None]


def test_episode_statistics_match_the_step_stream():
    venv = BatchedEnv(2, horizon=0.05, **NOISY)  # 10 steps
    venv.reset(seed=0)
    rng = np.random.default_rng(1)
    ret, err, errs, sync = np.zeros((2, 4)), [], np.zeros((2, 4)), np.zeros((2, 4))
    for t in range(10):
        _, rew, term, trunc, info = venv.step(rng.uniform(-1, 1, (2, 4, 2)))
        ret += rew
        n = np.linalg.norm(info["position_error"], axis=-1)
        errs += n
        err.append(n)
        sync += np.linalg.norm(info["sync_error"], axis=-1)
        assert info["reset_mask"].tolist() == [t == 9] * 2
    ep = info["episode"]
    assert set(ep) == set(EPISODE_KEYS)
    assert trunc.all() and not term.any()
    np.testing.assert_array_equal(ep["length"], [10, 10])
    np.testing.assert_allclose(ep["return"], ret)
    np.testing.assert_allclose(ep["mean_position_error"], errs / 10)
    np.testing.assert_allclose(ep["mean_sync_error"], sync / 10)
    np.testing.assert_allclose(ep["max_position_error"], np.max(err, axis=0))
    np.testing.assert_allclose(ep["final_position_error"], err[-1])
    np.testing.assert_allclose(ep["team_return"], ret.mean(axis=1))
    _, _, _, _, info = venv.step(np.zeros((2, 4, 2)))  # the new episode's statistics start from zero
    np.testing.assert_allclose(info["episode"]["return"], 0.0)
    assert not info["reset_mask"].any()


def test_termination_resets_only_that_environment():
    venv = BatchedEnv(2, max_position_error=0.05, formation=FormationSpec(power=1.0))  # static targets
    venv.reset(seed=0)
    a = np.zeros((2, 4, 2))
    a[0] = 1.0  # env 0 drives off, env 1 stays
    for _ in range(400):
        obs, _, term, _, info = venv.step(a)
        if term[0]:
            break
    assert term[0] and not term[1]
    assert info["episode"]["termination_reason"][0] == 1 and info["episode"]["length"][0] > 0
    assert venv.engine.step_count.tolist()[0] == 0 and venv.engine.step_count[1] > 0
    np.testing.assert_array_equal(obs[0, :, 0], 0.0)  # at rest again


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"num_envs": 0}, "num_envs"),
        ({"num_envs": 2, "render_env": 2}, "render_env"),
        ({"num_envs": 2, "render_mode": "human"}, "render_mode"),
        ({"num_envs": 2, "torque_limit": -1.0}, "torque_limit"),
    ],
)
def test_constructor_validation(kwargs, match):
    with pytest.raises(ValueError, match=match):
        BatchedEnv(**kwargs)


def test_bad_input_raises_and_leaves_env_usable():
    venv = BatchedEnv(2)
    with pytest.raises(RuntimeError, match="reset"):
        venv.step(np.zeros((2, 4, 2)))
    with pytest.raises(ValueError, match="seed"):
        venv.reset(seed=[1, 2, 3])
    obs, _ = venv.reset(seed=0)
    state = venv.engine.robot_state.copy()
    with pytest.raises(ValueError, match="shape"):
        venv.step(np.zeros((2, 4)))
    bad = np.zeros((2, 4, 2))
    bad[1, 2, 0] = np.nan
    with pytest.raises(ValueError, match="finite"):
        venv.step(bad)
    np.testing.assert_array_equal(venv.engine.robot_state, state)
    obs2, *_ = venv.step(np.zeros((2, 4, 2)))
    assert np.all(np.isfinite(obs2))


def test_render_chosen_environment():
    assert BatchedEnv(2).render() is None
    venv = BatchedEnv(3, render_mode="rgb_array", render_env=2, render_size=128, **NOISY)
    venv.reset(seed=0)
    frame = venv.render()
    assert frame.shape == (128, 128, 3) and frame.dtype == np.uint8
    env = parallel_env(render_mode="rgb_array", render_size=128, **NOISY)
    env.reset(seed=2)
    np.testing.assert_array_equal(frame, env.render())


@pytest.mark.filterwarnings("error")
def test_diverged_environment_is_reset_and_the_others_stay_finite():
    env = BatchedEnv(2, action_mode="physical", torque_limit=float("inf"), max_position_error=float("inf"))
    env.reset(seed=0)
    a = np.zeros((2, 4, 2))
    a[0] = 1e300  # env 0's observation overflows float32 at once (its float64 state is still finite)
    obs, rew, term, _, info = env.step(a)
    assert term.tolist() == [True, False] and info["episode"]["termination_reason"].tolist() == [3, 0]
    assert np.all(np.isfinite(obs)) and np.all(np.isfinite(rew))
    obs, rew, term, _, info = env.step(np.zeros((2, 4, 2)))
    assert not term.any() and np.all(np.isfinite(obs)) and np.all(np.isfinite(env._ep_err_sum))


def test_restart_starts_a_new_episode_in_the_chosen_environments_only():
    env = BatchedEnv(2, horizon=0.5)
    first, _ = env.reset(seed=0)
    for _ in range(3):
        obs, *_ = env.step(np.full((2, 4, 2), 0.3))
    again = env.restart([0])
    np.testing.assert_array_equal(again[0], first[0])  # paper: no reset noise, the same initial observation
    np.testing.assert_array_equal(again[1], obs[1])
    assert env.engine.step_count.tolist() == [0, 3]
    with pytest.raises(ValueError, match="env_ids"):
        env.restart([2])


def test_final_state_is_the_state_before_the_automatic_reset():
    """``final_state()`` is to ``state()`` what ``final_observation`` is to ``obs``: the ended episode's last
    global state, equal to a twin environment's whose episode goes on, except the time fraction."""
    short = BatchedEnv(2, "paper", horizon=0.01)  # 2 physics steps per episode
    long_ = BatchedEnv(2, "paper", horizon=0.02)
    short.reset(seed=3)
    long_.reset(seed=3)
    np.testing.assert_array_equal(short.final_state(), short.state())
    rng = np.random.default_rng(0)
    for _ in range(2):
        a = rng.uniform(-1, 1, (2, short.n_robots, 2)).astype(np.float32)
        _, _, _, trunc, _ = short.step(a)
        long_.step(a)
    assert trunc.all()
    fin, ref = short.final_state(), long_.state()
    np.testing.assert_array_equal(fin[:, -5], 1.0)  # the ended episode's last step
    np.testing.assert_array_equal(np.delete(fin, -5, axis=1), np.delete(ref, -5, axis=1))
    np.testing.assert_array_equal(short.state()[:, -5], 0.0)  # state() is the new episode's
    assert not np.array_equal(short.state(), fin)


def test_episode_steps_cuts_episodes_as_truncations_and_keeps_the_time_feature():
    from sync_formation_env.observation import OBS_INDEX

    full, cut = BatchedEnv(2, "paper"), BatchedEnv(2, "paper", episode_steps=5)
    o_full, _ = full.reset(seed=3)
    o_cut, _ = cut.reset(seed=3)
    a = np.zeros((2, 4, 2), np.float32)
    for k in range(1, 6):
        o_full, _, _, tr_full, _ = full.step(a)
        o_cut, _, term, tr_cut, info = cut.step(a)
        if k < 5:
            np.testing.assert_array_equal(o_cut, o_full)  # the same episode until the cut
            assert not tr_cut.any()
    assert tr_cut.all() and not term.any() and not tr_full.any()
    assert info["reset_mask"].all() and (info["episode"]["length"] == 5).all()
    np.testing.assert_array_equal(info["final_observation"], o_full)
    t_feature = OBS_INDEX["time_fraction"]
    assert np.allclose(info["final_observation"][..., t_feature], 5 / cut.config.max_steps)  # horizon unchanged
    assert np.allclose(o_cut[..., t_feature], 0.0)  # the new episode starts at t = 0
    for bad in (0, -1, True, 2.5):
        with pytest.raises(ValueError, match="episode_steps"):
            BatchedEnv(1, "paper", episode_steps=bad)


def test_stagger_starts_cuts_only_the_first_episodes_at_seeded_random_steps_and_keeps_the_episodes():
    kw = {"control_dt": 0.05}  # 200-step episodes
    plain, stag = BatchedEnv(6, "paper", **kw), BatchedEnv(6, "paper", stagger_starts=True, **kw)
    o_plain, _ = plain.reset(seed=3)
    o_stag, _ = stag.reset(seed=3)
    np.testing.assert_array_equal(o_stag, o_plain)  # the same first episodes, only cut
    horizon = stag.config.max_steps
    a = np.zeros((6, 4, 2), np.float32)
    lengths: list[list[int]] = [[] for _ in range(6)]
    second_start: dict[int, np.ndarray] = {}
    for _ in range(horizon + 1):
        obs, _, term, trunc, info = stag.step(a)
        for j in np.flatnonzero(info["reset_mask"]):
            assert trunc[j] and not term[j]  # a cut is a truncation
            lengths[j].append(int(info["episode"]["length"][j]))
            second_start.setdefault(int(j), obs[j].copy())
    first = [ls[0] for ls in lengths]
    assert all(1 <= n <= horizon for n in first) and len(set(first)) > 3  # out of phase
    assert all(len(ls) == 1 for ls in lengths)  # the second episodes are not cut: none ends within a horizon
    for _ in range(horizon):
        obs_plain, _, _, _, info = plain.step(a)
    assert info["reset_mask"].all()  # the plain episodes end together, at the horizon
    for j, o in second_start.items():  # ... and their second episodes are the staggered ones' second episodes
        np.testing.assert_array_equal(o, obs_plain[j])
    again = BatchedEnv(6, "paper", stagger_starts=True, **kw)
    again.reset(seed=3)
    ends = []
    for _ in range(horizon):
        ends.append(again.step(a)[4]["reset_mask"].copy())
    first_again = [int(np.flatnonzero(np.array(ends)[:, j])[0]) + 1 for j in range(6)]
    assert first_again == first  # the draw is a function of the reset's seeds
    with pytest.raises(ValueError, match="stagger_starts"):
        BatchedEnv(1, "paper", stagger_starts=1)
