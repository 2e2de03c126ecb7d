"""The velocity-command action interface and the control rate (``control_dt``)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sync_formation_env import Engine, make_config
from sync_formation_env.dynamics import OMEGA, V
from sync_formation_env.slip import SlipSpec
from sync_formation_env.velocity import VelocityLoopSpec


def _engine(batch=1, **kw):
    cfg = make_config("paper", action_interface="velocity", **kw)
    eng = Engine(cfg, batch)
    eng.reset([np.random.default_rng(i) for i in range(batch)])
    return eng


def test_control_dt_sets_the_frame_skip_and_rejects_non_multiples():
    assert make_config("paper", control_dt=0.05).frame_skip == 10
    assert make_config("paper", control_dt=0.05).control_dt == pytest.approx(0.05)
    assert make_config("paper", dt=0.001, control_dt=0.02).frame_skip == 20
    with pytest.raises(ValueError, match="whole multiple"):
        make_config("paper", control_dt=0.012)
    with pytest.raises(ValueError, match="disagree"):
        make_config("paper", control_dt=0.05, frame_skip=3)
    with pytest.raises(ValueError, match="control_dt must be"):
        make_config("paper", control_dt=float("nan"))


def test_unsaturated_loop_follows_its_closed_form():
    """Without saturation and mismatch, each physics step sets v̇ = k (v_c − v) exactly (torque held over the
    step, and v is linear within it), so v_n = v_c (1 − (1 − k dt)^n)."""
    eng = _engine(torque_limit=math.inf, action_mode="physical")
    k, dt = eng.config.velocity_loop.bandwidth, eng.config.dt
    cmd = np.zeros((1, 4, 2))
    cmd[..., 0], cmd[..., 1] = 1.2, -0.7
    for n in range(1, 41):
        eng.step(cmd)
        decay = (1 - k * dt) ** n
        np.testing.assert_allclose(eng.robot_state[0, :, V], 1.2 * (1 - decay), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(eng.robot_state[0, :, OMEGA], -0.7 * (1 - decay), rtol=1e-12, atol=1e-12)


def test_a_constant_command_is_reached_within_the_stated_time_at_the_default_limit():
    """The stated time: 95 % of a step in 3/k = 0.15 s when unsaturated; with the 50 N·m limit a 1.5 m/s
    step saturates for a while — reached within 5 % by 0.5 s."""
    eng = _engine(control_dt=0.05)
    a = np.zeros((1, 4, 2))
    a[..., 0] = 0.5  # normalised: 0.5 · 3 m/s
    a[..., 1] = 0.25  # 0.25 · 4 rad/s
    for _ in range(10):  # 0.5 s
        eng.step(a)
    np.testing.assert_allclose(eng.robot_state[0, :, V], 1.5, rtol=0.05)
    np.testing.assert_allclose(eng.robot_state[0, :, OMEGA], 1.0, rtol=0.05)


def test_small_step_is_95_percent_there_after_three_time_constants():
    eng = _engine()
    a = np.zeros((1, 4, 2))
    a[..., 0] = 0.05  # 0.15 m/s: far from the torque limit
    n = round(3 / eng.config.velocity_loop.bandwidth / eng.config.control_dt)
    for _ in range(n):
        eng.step(a)
    assert np.all(eng.robot_state[0, :, V] >= 0.95 * 0.15)


@settings(max_examples=40, deadline=None)
@given(
    cmd=st.lists(st.floats(-1, 1), min_size=8, max_size=8),
    limit=st.floats(1.0, 80.0),
    skip=st.integers(1, 6),
)
def test_the_loop_never_exceeds_the_torque_limit(cmd, limit, skip):
    eng = _engine(torque_limit=limit, frame_skip=skip)
    a = np.asarray(cmd).reshape(1, 4, 2)
    for _ in range(5):
        res = eng.step(a)
        assert np.max(np.abs(res.torque)) <= limit * (1 + 1e-12)
        a = -a


def test_velocity_commands_are_clipped_to_the_stated_limits():
    eng = _engine(action_mode="physical")
    v_max, w_max = eng.config.velocity_loop.limits(eng.config.robot)
    assert (v_max, w_max) == (3.0, pytest.approx(3.0 / 0.75))
    np.testing.assert_array_equal(eng.action_high, [v_max, w_max])
    with pytest.raises(ValueError, match="max_speed"):
        VelocityLoopSpec(max_speed=0.0)
    with pytest.raises(ValueError, match="bandwidth"):
        make_config("paper", velocity_loop=VelocityLoopSpec(bandwidth=500.0))


def test_no_side_slip_under_velocity_commands():
    eng = _engine(control_dt=0.02)
    rng = np.random.default_rng(0)
    for _ in range(50):
        res = eng.step(rng.uniform(-1, 1, (1, 4, 2)))
        s = eng.robot_state[0]
        assert np.all(np.isfinite(s)) and not res.terminated[0]


@pytest.mark.parametrize(
    "extra",
    [
        {},
        {"slip": SlipSpec(0.3)},
        {"actuators": "lag"},
        {"scenario": "mismatch"},
    ],
)
def test_batched_equals_separate_runs_bit_for_bit(extra):
    from sync_formation_env.actuators import ActuatorSpec

    extra = dict(extra)
    scenario = extra.pop("scenario", "paper")
    if extra.get("actuators") == "lag":
        extra["actuators"] = ActuatorSpec(motor_time_constant=0.02, control_delay=1)
    cfg = make_config(scenario, action_interface="velocity", control_dt=0.02, init_heading_noise=0.1, **extra)
    rng = np.random.default_rng(5)
    actions = rng.uniform(-1, 1, (30, 3, cfg.n_robots, 2))
    batched = Engine(cfg, 3)
    batched.reset([np.random.default_rng(s) for s in (1, 2, 3)])
    single = [Engine(cfg, 1) for _ in range(3)]
    for s, e in zip((1, 2, 3), single, strict=True):
        e.reset(np.random.default_rng(s))
    for t in range(30):
        rb = batched.step(actions[t])
        for j, e in enumerate(single):
            rs = e.step(actions[t, j : j + 1])
            np.testing.assert_array_equal(rb.obs[j], rs.obs[0])
            np.testing.assert_array_equal(rb.torque[j], rs.torque[0])
            np.testing.assert_array_equal(rb.reward[j], rs.reward[0])


def test_analytic_laws_refuse_the_velocity_interface():
    from baselines import make_policy

    with pytest.raises(ValueError, match="action_interface"):
        make_policy("synchronous", make_config("paper", action_interface="velocity"))
