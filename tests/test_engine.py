"""The batched engine: B environments at once equal B separate runs, bit for bit."""

import numpy as np
import pytest

from sync_formation_env import Engine, make_config
from sync_formation_env.actuators import ActuatorSpec
from sync_formation_env.disturbances import Disturbance, DisturbanceSpec
from sync_formation_env.randomisation import DomainRandomisation
from sync_formation_env.sensing import SensingSpec
from sync_formation_env.slip import SlipSpec

ALL_OPTIONS = dict(
    randomisation=DomainRandomisation(
        mass=(0.7, 1.3), inertia=(0.6, 1.4), wheel_radius=(0.9, 1.1), half_axle=(0.9, 1.1)
    ),
    actuators=ActuatorSpec(motor_time_constant=0.03, control_delay=2),
    sensing=SensingSpec(0.02, 0.02, 0.05, 0.05, message_delay=3, message_drop_prob=0.3),
    disturbances=DisturbanceSpec(
        (
            Disturbance("impulse", start=0.3, force=(0.0, 5000.0), robots=(1,)),
            Disturbance("periodic", start=0.1, force=(80.0, -40.0), torque=15.0, period=0.4),
        )
    ),
    slip=SlipSpec(0.3),
    frame_skip=2,
)


@pytest.mark.parametrize("options", [{}, ALL_OPTIONS], ids=["default", "all_options"])
def test_batched_equals_separate_runs_bit_for_bit(options):
    cfg = make_config("asymmetric", init_position_noise=0.2, init_heading_noise=0.4, **options)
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
        np.testing.assert_array_equal(single.lateral_velocity[0], batched.lateral_velocity[j])
        for name, f in single.param_factors.items():
            np.testing.assert_array_equal(f[0], batched.param_factors[name][j])
    if options:  # the options really acted
        assert batched.slipping.any() or np.any(batched.lateral_velocity != 0)
        assert np.unique(batched.param_factors["mass"]).size == B * cfg.n_robots


def test_partial_reset_with_all_options_matches_a_fresh_engine():
    cfg = make_config("paper", **ALL_OPTIONS)
    eng = Engine(cfg, 3)
    eng.reset([np.random.default_rng(i) for i in range(3)])
    rng = np.random.default_rng(5)
    for _ in range(40):
        eng.step(rng.uniform(-1, 1, (3, 4, 2)))
    eng.reset([np.random.default_rng(9)], env_ids=[1])
    fresh = Engine(cfg, 1)
    fresh.reset([np.random.default_rng(9)])
    for _ in range(60):
        a = rng.uniform(-1, 1, (3, 4, 2))
        res = eng.step(a)
        ref = fresh.step(a[1:2])
        np.testing.assert_array_equal(res.obs[1], ref.obs[0])
        np.testing.assert_array_equal(res.torque[1], ref.torque[0])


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


@pytest.mark.parametrize("scenario,over", [("paper", {}), ("noisy", {}), ("slippery", {}), ("mismatch", {}),
                                           ("paper", {"action_interface": "velocity", "frame_skip": 10})])  # fmt: skip
def test_a_partial_reset_evaluates_only_its_rows_and_matches_a_whole_batch_evaluation(scenario, over):
    import copy

    from sync_formation_env.config import EnvConfig
    from sync_formation_env.scenarios import make_config

    cfg = EnvConfig.from_kwargs(make_config(scenario), **over)
    eng = Engine(cfg, 5)
    eng.reset([np.random.default_rng(s) for s in range(5)])
    rng = np.random.default_rng(1)
    for _ in range(7):
        before = eng.step(rng.uniform(-1, 1, (5, cfg.n_robots, 2)))
    ids = np.array([1, 3])
    whole = copy.deepcopy(eng)
    whole._last = None  # makes reset() evaluate the whole batch, as it always did
    gens = [np.random.default_rng(100 + k) for k in ids]
    new = eng.reset(copy.deepcopy(gens), env_ids=ids)
    ref = whole.reset(copy.deepcopy(gens), env_ids=ids)
    for name in ("obs", "reward", "terminated", "truncated", "reason", "time"):
        np.testing.assert_array_equal(getattr(new, name)[ids], getattr(ref, name)[ids], err_msg=name)
    np.testing.assert_array_equal(new.errors.e[ids], ref.errors.e[ids])
    np.testing.assert_array_equal(new.targets.q[ids], ref.targets.q[ids])
    keep = np.array([0, 2, 4])
    for name in ("obs", "reward", "torque", "lagrange"):  # the other rows keep their latest step's result
        np.testing.assert_array_equal(getattr(new, name)[keep], getattr(before, name)[keep], err_msg=name)
    assert new.obs is not before.obs and before.obs[1].tolist() != new.obs[1].tolist()  # a copy, not an overwrite
    a = rng.uniform(-1, 1, (5, cfg.n_robots, 2))
    np.testing.assert_array_equal(eng.step(a).obs, whole.step(a).obs)  # and the engines go on identically
