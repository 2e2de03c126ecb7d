"""Property-based tests over random configurations and extreme actions.

Invariants: nothing non-finite leaves the engine, a run is a function of its seeds, and without a
friction limit a robot never moves sideways.
"""

import dataclasses
import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sync_formation_env import Engine, make_config, scenario_names
from sync_formation_env.actuators import ActuatorSpec
from sync_formation_env.disturbances import DISTURBANCE_KINDS, Disturbance, DisturbanceSpec
from sync_formation_env.randomisation import DomainRandomisation
from sync_formation_env.sensing import SensingSpec
from sync_formation_env.slip import SlipSpec

SETTINGS = settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
STEPS = 60


def _range(lo, hi):
    return st.tuples(st.floats(lo, 1.0), st.floats(1.0, hi))


@st.composite
def configs(draw, slip=None):
    n = draw(st.integers(3, 9))
    kw = dict(
        n_robots=n,
        frame_skip=draw(st.integers(1, 3)),
        integrator=draw(st.sampled_from(["rk4", "euler"])),
        torque_limit=draw(st.floats(1.0, 500.0)),
        init_position_noise=draw(st.floats(0.0, 0.5)),
        init_heading_noise=draw(st.floats(0.0, 1.0)),
        max_position_error=math.inf,
    )
    if draw(st.booleans()):
        kw["randomisation"] = DomainRandomisation(
            mass=draw(_range(0.3, 3.0)),
            inertia=draw(_range(0.3, 3.0)),
            wheel_radius=draw(_range(0.5, 2.0)),
            half_axle=draw(_range(0.5, 2.0)),
        )
    if draw(st.booleans()):
        kw["actuators"] = ActuatorSpec(draw(st.floats(0.0, 0.5)), draw(st.integers(0, 5)))
    if draw(st.booleans()):
        kw["sensing"] = SensingSpec(
            *(draw(st.floats(0.0, 0.5)) for _ in range(4)), draw(st.integers(0, 6)), draw(st.floats(0.0, 0.95))
        )
    if draw(st.booleans()):
        kw["disturbances"] = DisturbanceSpec(
            tuple(
                Disturbance(
                    kind=draw(st.sampled_from(DISTURBANCE_KINDS)),
                    start=draw(st.floats(0.0, 0.2)),
                    force=(draw(st.floats(-1e4, 1e4)), draw(st.floats(-1e4, 1e4))),
                    torque=draw(st.floats(-1e3, 1e3)),
                    period=draw(st.floats(0.01, 1.0)),
                )
                for _ in range(draw(st.integers(1, 3)))
            )
        )
    use_slip = draw(st.booleans()) if slip is None else slip
    kw["slip"] = SlipSpec(draw(st.floats(0.01, 2.0)) if use_slip else None)  # also overrides a preset's
    scenario = draw(st.sampled_from(scenario_names()))
    base = make_config(scenario).formation
    if n != make_config(scenario).n_robots and base.phi is not None:
        kw["formation"] = dataclasses.replace(base, phi=None)  # even spacing for the drawn N, asked for explicitly
    return make_config(scenario, **kw)


def _actions(rng, kind, shape):
    if kind == "saturated":
        return np.sign(rng.uniform(-1, 1, shape))
    if kind == "extreme":
        return rng.choice([-1e9, -1.0, 0.0, 1.0, 1e9], size=shape)  # clipped to the box
    return rng.uniform(-1, 1, shape)


def _rollout(cfg, seed, kind, batch=2):
    eng = Engine(cfg, batch)
    out = [eng.reset([np.random.default_rng(seed + j) for j in range(batch)])]
    rng = np.random.default_rng(seed)
    for _ in range(STEPS):
        out.append(eng.step(_actions(rng, kind, (batch, cfg.n_robots, 2))))
    return eng, out


@SETTINGS
@given(cfg=configs(), seed=st.integers(0, 2**31), kind=st.sampled_from(["random", "saturated", "extreme"]))
def test_nothing_non_finite_leaves_the_engine(cfg, seed, kind):
    eng, out = _rollout(cfg, seed, kind)
    for res in out:
        for x in (res.obs, res.reward, res.torque, res.lagrange, res.errors.e, res.errors.sync, *res.reward_terms):
            assert np.all(np.isfinite(x))
        assert np.all(np.abs(res.torque) <= cfg.torque_limit)
    assert np.all(np.isfinite(eng.robot_state)) and np.all(np.isfinite(eng.lateral_velocity))
    assert np.all(np.isfinite(eng.global_state()))


@SETTINGS
@given(cfg=configs(), seed=st.integers(0, 2**31))
def test_runs_are_reproducible_from_the_seeds(cfg, seed):
    _, a = _rollout(cfg, seed, "random")
    _, b = _rollout(cfg, seed, "random")
    for ra, rb in zip(a, b, strict=True):
        np.testing.assert_array_equal(ra.obs, rb.obs)
        np.testing.assert_array_equal(ra.reward, rb.reward)
        np.testing.assert_array_equal(ra.lagrange, rb.lagrange)


@SETTINGS
@given(cfg=configs(slip=False), seed=st.integers(0, 2**31), kind=st.sampled_from(["random", "saturated"]))
def test_without_a_friction_limit_robots_never_move_sideways(cfg, seed, kind):
    eng = Engine(cfg, 2)
    eng.reset([np.random.default_rng(seed), np.random.default_rng(seed + 1)])
    rng = np.random.default_rng(seed)
    for _ in range(STEPS):
        res = eng.step(_actions(rng, kind, (2, cfg.n_robots, 2)))
        assert np.all(eng.lateral_velocity == 0.0) and not eng.slipping.any()
        theta = eng.robot_state[..., 2]
        normal = np.stack([-np.sin(theta), np.cos(theta)], axis=-1)
        lateral = np.sum(res.errors.q_dot * normal, axis=-1)  # q̇ · n
        assert np.all(np.abs(lateral) <= 1e-12 * (1.0 + np.abs(eng.robot_state[..., 3])))
