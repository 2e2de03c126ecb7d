"""Bad input: clear ValueErrors, the environment left untouched and usable after reset()."""

import numpy as np
import pytest

from sync_formation_env import TERMINATION_REASONS, FormationSpec, RobotParams, parallel_env


@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"n_robots": 2}, "n_robots must be an integer >= 3, got 2"),
        ({"robot": RobotParams(body_mass=np.array([30.0, 31.0]))}, "2 entries but there are 4"),
        ({"dt": 0.0}, "dt must be"),
        ({"dt": float("nan")}, "dt must be"),
        ({"frame_skip": 0}, "frame_skip"),
        ({"integrator": "rk45"}, "integrator"),
        ({"torque_limit": -1.0}, "torque_limit"),
        ({"torque_limit": float("inf")}, "action_mode='physical'"),
        ({"horizon": 0.001}, "horizon"),
        ({"max_position_error": 0.0}, "max_position_error"),
        ({"init_position_noise": -0.1}, "init_position_noise"),
        ({"action_mode": "torques"}, "action_mode"),
        ({"n_robot": 5}, "did you mean 'n_robots'"),
        ({"scenario": "nope"}, "unknown scenario"),
        ({"render_mode": "ansi"}, "render_mode"),
        ({"scenario": "asymmetric", "formation": FormationSpec(phi=(0.3, 1.0, 2.0))}, "3 angles but n_robots=5"),
    ],
)
def test_invalid_configuration_raises_value_error(kwargs, match):
    with pytest.raises(ValueError, match=match):
        parallel_env(**kwargs)


@pytest.mark.parametrize(
    "make,match",
    [
        (lambda: RobotParams(body_mass=-3.0), "body_mass must be finite and > 0"),
        (lambda: RobotParams(wheel_radius=float("nan")), "wheel_radius"),
        (lambda: FormationSpec(phi=(0.2, 1.0, 3.141592653589793)), "lies on an axis"),
    ],
)
def test_invalid_parameters_raise_value_error(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def _snapshot(env):
    return env.engine.robot_state.copy(), env.engine.step_count.copy(), env.state().copy()


@pytest.mark.parametrize(
    "bad,match",
    [
        (lambda agents: {a: np.zeros(2) for a in agents[:-1]}, "missing"),
        (lambda agents: {**{a: np.zeros(2) for a in agents}, "robot_99": np.zeros(2)}, "unexpected"),
        (lambda agents: {a: np.zeros(3) for a in agents}, "shape"),
        (lambda agents: {a: np.array([0.0, np.nan]) for a in agents}, "finite"),
        (lambda agents: {a: np.array([np.inf, 0.0]) for a in agents}, "finite"),
        (lambda agents: {a: "fast" for a in agents}, "numeric"),
        (lambda agents: [np.zeros(2)] * 4, "dict"),
    ],
)
def test_bad_actions_raise_and_leave_state_untouched(bad, match):
    env = parallel_env()
    env.reset(seed=0)
    for _ in range(10):
        env.step({a: np.array([0.4, -0.1]) for a in env.agents})
    before = _snapshot(env)
    with pytest.raises(ValueError, match=match):
        env.step(bad(list(env.agents)))
    after = _snapshot(env)
    for x, y in zip(before, after, strict=False):
        np.testing.assert_array_equal(x, y)
    # still steps normally, and is usable after reset()
    env.step({a: np.zeros(2) for a in env.agents})
    obs, _ = env.reset(seed=1)
    assert all(np.isfinite(o).all() for o in obs.values())


def test_unknown_agent_space():
    env = parallel_env()
    with pytest.raises(ValueError, match="unknown agent"):
        env.observation_space("robot_4")


def test_unlimited_torques_terminate_cleanly_when_state_blows_up():
    env = parallel_env(action_mode="physical", torque_limit=float("inf"), max_position_error=float("inf"))
    env.reset(seed=0)
    done = False
    for _ in range(50):
        obs, _, term, _, infos = env.step({a: np.array([1e305, -1e305]) for a in env.agents})
        for a, o in obs.items():
            assert env.observation_space(a).contains(o)
        if any(term.values()):
            done = True
            break
    assert done and TERMINATION_REASONS[infos["robot_0"]["termination_reason"]] == "non_finite_state"
    obs, _ = env.reset(seed=0)
    assert all(np.isfinite(o).all() for o in obs.values())
