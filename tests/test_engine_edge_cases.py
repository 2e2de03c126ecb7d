"""Edge cases of the engine: infos on auto-reset steps, diverged states, λ1 with slip."""

import warnings

import numpy as np
import pytest

from sync_formation_env import Engine, make_config
from sync_formation_env.actuators import ActuatorSpec
from sync_formation_env.config import RewardWeights
from sync_formation_env.engine import TERMINATION_REASONS
from sync_formation_env.env import parallel_env
from sync_formation_env.reward import NON_FINITE_TERM_REWARD
from sync_formation_env.slip import SlipSpec
from sync_formation_env.vector import BatchedEnv


@pytest.mark.parametrize(
    "settings",
    [{}, {"actuators": ActuatorSpec(motor_time_constant=0.02)}, {"actuators": ActuatorSpec(control_delay=1)}],
    ids=["slippery", "lag", "delay"],
)
def test_wheel_torque_info_of_the_auto_reset_step_is_the_applied_torque(settings):
    """The perturbed physics path must not hand out the actuator's array, which a reset zeroes in place."""
    cfg = make_config("slippery", horizon=0.02, **settings)  # 4 steps: the 4th auto-resets
    batched = BatchedEnv(1, cfg)
    env = parallel_env(scenario=cfg)
    batched.reset(seed=0)
    env.reset(seed=0)
    for _ in range(4):
        *_, info = batched.step(np.full((1, 4, 2), 0.5))
        _, _, _, _, pz_info = env.step({a: np.full(2, 0.5, np.float32) for a in env.agents})
    assert info["reset_mask"].all()
    expected = np.array([pz_info[a]["wheel_torque"] for a in sorted(pz_info, key=env.possible_agents.index)])
    np.testing.assert_array_equal(info["wheel_torque"][0], expected)
    assert np.all(info["wheel_torque"] > 0)


def _diverged_engine(value: float) -> Engine:
    eng = Engine(make_config("paper", max_position_error=float("inf")), 2)
    eng.reset([np.random.default_rng(0), np.random.default_rng(1)])
    eng.robot_state[0, 1, 0] = value  # env 0, robot 1: x
    return eng


def test_a_non_finite_state_gets_the_worst_reward_never_the_best():
    eng = _diverged_engine(np.nan)
    res = eng.step(np.zeros((2, 4, 2)))
    assert TERMINATION_REASONS[res.reason[0]] == "non_finite_state" and res.reason[1] == 0
    for term in (res.reward_terms.position, res.reward_terms.sync, res.reward_terms.effort):
        np.testing.assert_array_equal(term[0], NON_FINITE_TERM_REWARD)  # every robot of the diverged env
    np.testing.assert_array_equal(res.reward[0], 3 * NON_FINITE_TERM_REWARD)
    assert np.all(np.isfinite(res.reward)) and np.all(res.reward[1] > -1.0)  # the other env is untouched
    assert res.reward[0].max() < res.reward[1].min()


def test_a_non_finite_state_gets_the_bounded_rewards_lowest_value_and_the_termination_penalty():
    cfg = make_config("paper", reward=RewardWeights.bounded())
    eng = Engine(cfg, 1)
    eng.reset([np.random.default_rng(0)])
    eng.robot_state[0, 0, 3] = np.nan
    res = eng.step(np.zeros((1, 4, 2)))
    w = cfg.reward
    np.testing.assert_array_equal(res.reward_terms.position, -w.position * (1 + w.far_field))
    np.testing.assert_array_equal(res.reward_terms.sync, -w.sync * (1 + w.far_field))
    np.testing.assert_array_equal(res.reward_terms.effort, -w.effort)
    left = cfg.max_steps - 1
    np.testing.assert_allclose(res.reward, w.worst_step_reward() * (1 + left))


def test_weight_zero_terms_stay_zero_in_a_diverged_state():
    cfg = make_config("paper", max_position_error=float("inf"), reward=RewardWeights(effort=0.0))
    eng = Engine(cfg, 1)
    eng.reset([np.random.default_rng(0)])
    eng.robot_state[0, 0, 3] = np.inf
    res = eng.step(np.zeros((1, 4, 2)))
    np.testing.assert_array_equal(res.reward_terms.effort, 0.0)
    np.testing.assert_array_equal(res.reward_terms.position, NON_FINITE_TERM_REWARD)


def test_an_overflowed_observation_of_a_finite_state_is_named_as_such():
    eng = _diverged_engine(1e39)  # finite float64, beyond float32
    res = eng.step(np.zeros((2, 4, 2)))
    assert np.all(np.isfinite(eng.robot_state))
    assert TERMINATION_REASONS[res.reason[0]] == "observation_overflow" and res.reason[1] == 0
    assert np.all(np.isfinite(res.obs)) and np.all(np.isfinite(res.reward)) and res.reward[0, 1] < -1e5


def test_state_after_divergence_is_clamped_without_warnings():
    env = BatchedEnv(1, action_mode="physical", torque_limit=float("inf"), max_position_error=float("inf"))
    env.reset(seed=0)
    env.engine.robot_state[0, :, 0] = 1e300
    env.engine.step(np.zeros((1, 4, 2)))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        s = env.state()
    assert np.all(np.isfinite(s))


@pytest.mark.parametrize("frame_skip", [1, 3])
def test_lambda1_with_ample_grip_equals_the_no_slip_one(frame_skip):
    """With μ so large that the robot always grips, λ1 is reported at the same instant as without slip."""
    actions = np.random.default_rng(2).uniform(-1, 1, (200, 1, 4, 2))
    ref = Engine(make_config("paper", frame_skip=frame_skip), 1)
    grip = Engine(make_config("paper", frame_skip=frame_skip, slip=SlipSpec(1e6)), 1)
    for e in (ref, grip):
        e.reset([np.random.default_rng(0)])
    worst = 0.0
    for a in actions:
        r1, r2 = ref.step(a), grip.step(a)
        np.testing.assert_array_equal(r1.obs, r2.obs)
        np.testing.assert_allclose(r2.lagrange, r1.lagrange, rtol=1e-9, atol=1e-9)
        worst = max(worst, float(np.abs(r1.lagrange[..., 0]).max()))
    assert worst > 1.0  # the check is not vacuous: λ1 is far from zero
