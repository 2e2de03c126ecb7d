"""The bounded reward and the termination penalty: ending an episode early never pays."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sync_formation_env import Engine, RewardWeights, make_config
from sync_formation_env.errors import FormationErrors
from sync_formation_env.reward import compute_reward


def _episode_return(cfg, action):
    eng = Engine(cfg, 1)
    eng.reset(np.random.default_rng(0))
    total, steps = 0.0, 0
    while True:
        res = eng.step(np.broadcast_to(action, (1, cfg.n_robots, 2)))
        total += float(res.reward.sum())
        steps += 1
        if res.terminated[0] or res.truncated[0]:
            return total, bool(res.terminated[0]), steps


@settings(max_examples=60, deadline=None)
@given(
    e=st.floats(0, 1e6),
    eps=st.floats(0, 1e6),
    tau=st.floats(0, 1e4),
)
def test_the_bounded_reward_stays_in_its_bounds(e, eps, tau):
    w = RewardWeights.bounded()
    err = FormationErrors(**{k: np.zeros((1, 4, 2)) for k in FormationErrors._fields})
    err = err._replace(e=np.full((1, 4, 2), e), sync=np.full((1, 4, 2), eps))
    r = compute_reward(err, np.full((1, 4, 2), tau), w, 10.0).total
    assert np.all(r <= 0) and np.all(r >= w.worst_step_reward() - 1e-12)


def test_worst_step_reward_is_reached_far_away():
    w = RewardWeights.bounded()
    err = FormationErrors(**{k: np.full((1, 4, 2), 1e3) for k in FormationErrors._fields})
    r = compute_reward(err, np.full((1, 4, 2), 1e3), w, 10.0).total
    np.testing.assert_allclose(r, w.worst_step_reward())


def test_quadratic_reward_stays_reachable_and_is_the_default():
    assert RewardWeights().kind == "quadratic"
    assert make_config("paper").reward == RewardWeights()
    with pytest.raises(ValueError, match="termination_penalty needs kind='bounded'"):
        RewardWeights(termination_penalty=True)
    with pytest.raises(ValueError, match="reward.kind"):
        RewardWeights(kind="exp")


def test_with_the_quadratic_reward_running_into_the_bound_pays():
    """The trap the bounded reward removes, shown on the old reward (50 ms control steps)."""
    cfg = make_config("paper", control_dt=0.05)
    full, term_full, _ = _episode_return(cfg, np.array([1.0, 1.0]))  # straight ahead: leaves the 10 m bound
    arc, term_arc, _ = _episode_return(cfg, np.array([0.3, 0.2]))  # a constant arc: never terminates
    assert term_full and not term_arc
    assert full > arc


def test_with_the_termination_penalty_running_into_the_bound_never_pays():
    cfg = make_config("paper", control_dt=0.05, reward=RewardWeights.bounded())
    full, term_full, n = _episode_return(cfg, np.array([1.0, 1.0]))
    arc, term_arc, _ = _episode_return(cfg, np.array([0.3, 0.2]))
    zero, term_zero, _ = _episode_return(cfg, np.array([0.0, 0.0]))
    assert term_full and not term_arc and not term_zero
    assert full < arc and full < zero
    # the penalty charges every step left at the worst rate: the return is at most that of the worst run
    worst = cfg.reward.worst_step_reward() * cfg.max_steps * cfg.n_robots
    assert full <= worst * (1 - (n - 1) / cfg.max_steps) + 1e-6


def test_termination_penalty_is_reported_as_its_own_term():
    cfg = make_config("paper", control_dt=0.05, reward=RewardWeights.bounded())
    eng = Engine(cfg, 1)
    eng.reset(np.random.default_rng(0))
    while True:
        res = eng.step(np.ones((1, 4, 2)))
        if res.terminated[0]:
            break
        assert np.all(res.reward_terms.termination == 0)
    left = cfg.max_steps - int(eng.step_count[0])
    np.testing.assert_allclose(res.reward_terms.termination, cfg.reward.worst_step_reward() * left)
    parts = res.reward_terms.position + res.reward_terms.sync + res.reward_terms.effort + res.reward_terms.termination
    np.testing.assert_allclose(res.reward, parts)
