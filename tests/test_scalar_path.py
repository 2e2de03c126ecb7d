"""The single-environment scalar path (``sync_formation_env.scalar``) equals the numpy fast path and the reference
path bit for bit, is taken exactly where it applies, and hands every step that is not finite (or ends an episode)
to the numpy path without changing the engine."""

import math

import numpy as np
import pytest
from test_small_batch_path import CONFIGS, _same  # the same configurations and bit-for-bit comparison

from sync_formation_env import Engine, make_config, parallel_env, scalar
from sync_formation_env.config import RewardWeights
from sync_formation_env.engine import TERMINATION_REASONS
from sync_formation_env.events import EventFamily, EventSpec
from sync_formation_env.randomisation import DomainRandomisation
from sync_formation_env.sensing import SensingSpec
from sync_formation_env.slip import SlipSpec
from sync_formation_env.tasks import make_task

AGREES = scalar.scalar_math_agrees()

#: configurations the scalar path takes (on a CPU whose math functions equal numpy's)
PLAIN = {
    **{name: CONFIGS[name] for name in ("paper", "asymmetric_moving", "bounded_velocity_50ms", "procedural",
                                        "lemniscate_frame_skip", "error_bound", "unlimited_torque")},  # fmt: skip
    "velocity_unlimited": lambda: make_config("paper", action_interface="velocity", torque_limit=math.inf),
    "quadratic": lambda: make_config("paper", reward=RewardWeights()),
    "events_short": lambda: make_config(  # every kind of event, and a new draw every 40 steps
        "paper",
        horizon=0.2,
        reward=RewardWeights.bounded(),
        events=EventSpec(
            families=(
                EventFamily("kick", (50.0, 200.0)),
                EventFamily("wheel_fault", (0.0, 0.6)),
                EventFamily("frozen"),
                EventFamily("held_back", (100.0, 200.0)),
            ),
            count=(2, 3),
            window=(0.0, 0.15),
        ),
    ),  # fmt: skip
    "formation_vel_task": lambda: make_task("formation-vel-50ms-v0").config,
    "randomised_short": lambda: make_config(
        "paper", randomisation=DomainRandomisation(mass=(0.7, 1.3), wheel_radius=(0.9, 1.1)), horizon=0.2
    ),
}
#: configurations it does not take (an option that observes, one that acts on the physics, the Euler integrator)
OTHER = {
    "slip": lambda: make_config("paper", slip=SlipSpec(friction_coefficient=0.4)),
    "noisy_sensing": lambda: make_config("noisy", sensing=SensingSpec(position_noise=0.02, message_drop_prob=0.3)),
    "euler": lambda: make_config("paper", integrator="euler"),
}


def _three(cfg):
    """The engine's own choice, the numpy fast path and the reference path, all reset alike."""
    engines = Engine(cfg, 1), Engine(cfg, 1, scalar_path=False), Engine(cfg, 1, fast_path=False)
    for eng in engines:
        eng.reset([np.random.default_rng(0)])
    return engines


@pytest.mark.parametrize("name", sorted(PLAIN))
def test_scalar_path_equals_the_numpy_paths(name):
    cfg = PLAIN[name]()
    auto, numpy_fast, ref = _three(cfg)
    assert (auto._scalar is not None) == AGREES and numpy_fast._scalar is None and ref._scalar is None
    scale = 200.0 if name == "unlimited_torque" else 1.5  # out-of-box actions are clipped
    rng = np.random.default_rng(1)
    episodes = 0
    for k in range(150):
        a = rng.uniform(-scale, scale, (1, cfg.n_robots, 2))
        results = [eng.step(a) for eng in (auto, numpy_fast, ref)]
        for other in results[1:]:
            _same(results[0], other, f"step {k}")
        _same(auto.robot_state, ref.robot_state, f"state {k}")
        _same(auto.global_state(), ref.global_state(), f"global state {k}")
        if results[0].terminated[0] or results[0].truncated[0]:
            episodes += 1
            for eng in (auto, numpy_fast, ref):
                eng.reset([np.random.default_rng(100 + k)])
            _same(auto.last, ref.last, f"reset at {k}")
            _same(auto.params, ref.params, f"parameters at {k}")
    if name in ("error_bound", "randomised_short", "events_short"):
        assert episodes >= 2  # the episode's end (and new parameters or events) were crossed


@pytest.mark.skipif(not AGREES, reason="this CPU's math functions differ from numpy's: no scalar path")
@pytest.mark.parametrize("task_id", ["formation-vel-50ms-v0", "formation-torque-5ms-v0"])
def test_event_steps_go_to_the_numpy_path_and_the_rest_stay_scalar(task_id, monkeypatch):
    cfg = make_task(task_id).config
    auto, _, ref = _three(cfg)
    near = []
    real = type(auto._scalar)._near_event
    monkeypatch.setattr(type(auto._scalar), "_near_event", lambda self, t0: near.append(real(self, t0)) or near[-1])
    rng = np.random.default_rng(2)
    a = np.zeros((1, 4, 2))
    for k in range(cfg.max_steps):
        a = 0.9 * a + 0.1 * rng.uniform(-1, 1, a.shape)
        _same(auto.step(a), ref.step(a), f"step {k}")
        if auto.last.terminated[0] or auto.last.truncated[0]:
            break
    assert any(near) and not all(near)  # both kinds of step were taken


def test_a_whole_episode_equals_the_reference():
    cfg = make_config("paper")
    auto, _, ref = _three(cfg)
    rng = np.random.default_rng(3)
    a = np.zeros((1, 4, 2))
    for k in range(cfg.max_steps):
        a = 0.9 * a + 0.1 * rng.uniform(-1, 1, a.shape)  # smooth actions keep the errors within their bound
        _same(auto.step(a), ref.step(a), f"step {k}")
    assert auto.last.truncated[0] and not auto.last.terminated[0]


@pytest.mark.parametrize("name", sorted(OTHER))
def test_the_scalar_path_is_taken_only_where_it_applies(name):
    assert Engine(OTHER[name](), 1)._scalar is None
    with pytest.raises(ValueError, match="scalar_path=True"):
        Engine(OTHER[name](), 1, scalar_path=True)
    cfg = make_config("paper")
    assert Engine(cfg, 2)._scalar is None and Engine(cfg, 1, fast_path=False)._scalar is None
    with pytest.raises(ValueError, match="scalar_path must be"):
        Engine(cfg, 1, scalar_path="yes")


def test_a_cpu_whose_math_differs_from_numpy_keeps_the_numpy_path(monkeypatch):
    monkeypatch.setattr(scalar, "scalar_math_agrees", lambda: False)
    assert Engine(make_config("paper"), 1)._scalar is None
    with pytest.raises(ValueError, match="scalar_path=True"):
        Engine(make_config("paper"), 1, scalar_path=True)


def test_the_probe_compares_bit_patterns(monkeypatch):
    real = np.expm1
    scalar.scalar_math_agrees.cache_clear()
    try:
        assert scalar.scalar_math_agrees() == AGREES
        monkeypatch.setattr(np, "expm1", lambda x: np.nextafter(real(x), 0.0))  # one ulp off
        scalar.scalar_math_agrees.cache_clear()
        assert not scalar.scalar_math_agrees()
    finally:
        monkeypatch.undo()
        scalar.scalar_math_agrees.cache_clear()
    assert scalar.scalar_math_agrees() == AGREES


@pytest.mark.skipif(not AGREES, reason="this CPU's math functions differ from numpy's: no scalar path")
def test_steps_that_are_not_finite_or_end_the_episode_go_to_the_numpy_path():
    unbounded = make_config("paper", max_position_error=math.inf)
    cases = {  # the reason the step ends with -> configuration, state entry set before the step, its value
        "observation_overflow": (unbounded, (0, 0, 3), 1e39),  # finite in float64, not in float32
        "non_finite_state": (unbounded, (0, 1, 2), math.inf),  # math.sin(inf) raises
        "position_error_bound": (make_config("paper"), (0, 2, 0), 50.0),
    }
    for reason, (cfg, where, value) in cases.items():
        auto, _, ref = _three(cfg)
        for eng in (auto, ref):
            eng.robot_state[where] = value
        before, count = auto.robot_state.copy(), auto.step_count.copy()
        a = np.full((1, 4, 2), 0.2)
        assert auto._scalar.step(auto.check_action(a)) is None, reason  # handed on, nothing changed
        _same(auto.robot_state, before, reason)
        _same(auto.step_count, count, reason)
        res = auto.step(a)
        _same(res, ref.step(a), reason)
        assert TERMINATION_REASONS[res.reason[0]] == reason


@pytest.mark.skipif(not AGREES, reason="this CPU's math functions differ from numpy's: no scalar path")
def test_each_step_hands_out_new_arrays():
    auto, _, _ = _three(make_config("paper"))
    first = auto.step(np.full((1, 4, 2), 0.3))
    kept = [np.array(x, copy=True) for x in (first.obs, first.errors.e, first.targets.q, first.lagrange)]
    auto.robot_state[...] = 0.0  # writing the state changes no field handed out
    first.errors.e[...] = 7.0  # writing one field changes no other
    auto.step(np.full((1, 4, 2), -0.3))
    for x, y in zip((first.obs, first.targets.q, first.lagrange), (kept[0], kept[2], kept[3]), strict=True):
        np.testing.assert_array_equal(x, y)


def test_the_pettingzoo_environment_takes_the_scalar_path():
    env = parallel_env("paper")
    env.reset(seed=0)
    assert (env.engine._scalar is not None) == AGREES


@pytest.mark.skipif(not AGREES, reason="this CPU's math functions differ from numpy's: no scalar path")
def test_bad_actions_raise_on_the_scalar_path_and_leave_the_engine_usable():
    auto, _, ref = _three(make_config("paper"))
    fresh = Engine(make_config("paper"), 1)
    with pytest.raises(RuntimeError, match="reset"):
        fresh.step(np.zeros((1, 4, 2)))
    before = auto.robot_state.copy()
    for bad, match in ((np.inf, "finite"), (-np.inf, "finite"), (np.nan, "finite")):
        a = np.zeros((1, 4, 2))
        a[0, 2, 1] = bad
        with pytest.raises(ValueError, match=match):
            auto.step(a)
    with pytest.raises(ValueError, match="shape"):
        auto.step(np.zeros((1, 3, 2)))
    _same(auto.robot_state, before, "untouched")
    a = np.full((1, 4, 2), 0.4)
    _same(auto.step(a), ref.step(a), "after the errors")


def test_an_environment_on_the_scalar_path_pickles_and_copies():
    import copy
    import pickle

    env = parallel_env("paper")
    env.reset(seed=0)
    a = {k: np.full(2, 0.3, dtype=np.float32) for k in env.agents}
    env.step(a)
    for make in (lambda e: pickle.loads(pickle.dumps(e)), copy.deepcopy):
        twin = make(env)
        assert (twin.engine._scalar is not None) == AGREES
        for _ in range(3):
            mine, theirs = env.step(a)[0], twin.step(a)[0]
        for k in mine:
            _same(mine[k], theirs[k], k)
