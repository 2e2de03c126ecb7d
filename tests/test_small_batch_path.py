"""The engine's small-batch fast path (``sync_formation_env.fastpath``) equals the reference path bit for bit."""

import math

import numpy as np
import pytest

from sync_formation_env import Engine, EnvConfig, fastpath, make_config, parallel_env
from sync_formation_env.config import RewardWeights
from sync_formation_env.dynamics import accelerations, integrate, lagrange_multipliers
from sync_formation_env.events import EventFamily, EventSpec
from sync_formation_env.formation import (
    CircleCentre,
    ExponentialApproach,
    FormationSpec,
    LemniscateCentre,
    LineCentre,
    Sinusoid,
    evaluate_formation,
)
from sync_formation_env.procedural import generate_formation
from sync_formation_env.sensing import SensingSpec
from sync_formation_env.velocity import velocity_loop_torque

EVENTS = EventSpec(
    families=(EventFamily("kick", (50.0, 200.0)), EventFamily("wheel_fault", (0.3, 0.6)), EventFamily("frozen")),
    count=(2, 3),
    window=(0.02, 0.3),
)

#: name -> config factory: options and formations that take every branch of the fast path
CONFIGS = {
    "paper": lambda: make_config("paper"),
    "asymmetric_moving": lambda: make_config(
        "asymmetric",
        init_position_noise=0.3,
        init_heading_noise=0.5,
        formation=FormationSpec(
            power=Sinusoid(1.5, 0.8, 3.0),
            a=Sinusoid(3.0, 0.5, 2.0),
            b=2.0,
            centre=CircleCentre(),
            phi=make_config("asymmetric").formation.phi,
        ),
    ),  # fmt: skip
    "bounded_velocity_50ms": lambda: make_config(
        "paper", reward=RewardWeights.bounded(), action_interface="velocity", frame_skip=10
    ),
    "euler_quadratic": lambda: make_config("paper", integrator="euler", reward=RewardWeights()),
    "events": lambda: make_config("paper", events=EVENTS, reward=RewardWeights.bounded()),
    "noisy_sensing": lambda: make_config(
        "noisy", sensing=SensingSpec(position_noise=0.02, heading_noise=0.02, message_drop_prob=0.3)
    ),
    "procedural": lambda: generate_formation(1_000_003),
    "procedural_line": lambda: make_config(
        generate_formation(1_000_011),
        formation=FormationSpec(power=ExponentialApproach(2.0, 1.0, 0.5), centre=LineCentre()),
    ),
    "lemniscate_frame_skip": lambda: make_config(
        "paper", formation=FormationSpec(centre=LemniscateCentre()), frame_skip=3
    ),
    "error_bound": lambda: make_config("paper", max_position_error=0.05, reward=RewardWeights.bounded()),
    "unlimited_torque": lambda: make_config("paper", torque_limit=math.inf, action_mode="physical"),
}


def _same(a, b, where=""):
    """Nested results equal bit for bit (values, NaN positions, dtypes, shapes)."""
    if isinstance(a, tuple):
        assert type(a) is type(b), where
        for name, x, y in zip(getattr(a, "_fields", range(len(a))), a, b, strict=True):
            _same(x, y, f"{where}.{name}")
        return
    a, b = np.asarray(a), np.asarray(b)
    assert a.dtype == b.dtype and a.shape == b.shape, where
    assert a.tobytes() == b.tobytes() or np.array_equal(a, b, equal_nan=True), where


def _actions(rng, shape, scale):
    return rng.uniform(-scale, scale, shape)


def _run_pair(cfg: EnvConfig, B: int, steps: int, scale: float = 1.0, seed: int = 0):
    fast, ref = Engine(cfg, B, fast_path=True), Engine(cfg, B, fast_path=False)
    assert fast.fast_path and not ref.fast_path
    for eng in (fast, ref):
        eng.reset([np.random.default_rng(seed + j) for j in range(B)])
    _same(fast.last, ref.last, "reset")
    rng = np.random.default_rng(seed)
    for k in range(steps):
        a = _actions(rng, (B, cfg.n_robots, 2), scale)
        _same(fast.step(a), ref.step(a), f"step {k}")
        _same(fast.robot_state, ref.robot_state, f"state {k}")
        ended = np.flatnonzero(fast.last.terminated | fast.last.truncated)
        if ended.size:  # partial resets of the ended environments, as BatchedEnv does
            for eng in (fast, ref):
                eng.reset([np.random.default_rng(100 + k + int(j)) for j in ended], env_ids=ended)
            _same(fast.last, ref.last, f"reset at {k}")
        _same(fast.global_state(), ref.global_state(), f"global state {k}")
    return fast, ref


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_fast_path_equals_reference_at_B1(name):
    cfg = CONFIGS[name]()
    scale = 200.0 if name == "unlimited_torque" else 1.5  # out-of-box actions are clipped
    _run_pair(cfg, 1, 90, scale=scale)


@pytest.mark.parametrize("name", ["asymmetric_moving", "events", "error_bound"])
def test_fast_path_equals_reference_batched(name):
    _run_pair(CONFIGS[name](), 3, 70, scale=1.5, seed=3)


def test_fast_path_equals_reference_at_its_largest_batch():
    cfg = CONFIGS["error_bound"]()  # environments end at different steps: the formation rows span blocks
    B = fastpath.FAST_PATH_MAX_ROBOTS // cfg.n_robots
    fast, _ = _run_pair(cfg, B, 30, scale=1.5, seed=9)
    assert fast.fast_path and len(set(fast.step_count.tolist())) > 1


def test_non_finite_state_takes_the_reference_tail():
    cfg = make_config("paper", torque_limit=math.inf, action_mode="physical", max_position_error=math.inf)
    fast, ref = Engine(cfg, 1, fast_path=True), Engine(cfg, 1, fast_path=False)
    for eng in (fast, ref):
        eng.reset([np.random.default_rng(0)])
    for k in range(6):
        a = np.full((1, 4, 2), 1e300 * (k + 1))
        a[..., 1] *= -1.0
        _same(fast.step(a), ref.step(a), f"step {k}")
    assert fast.last.reason[0] != 0


def test_batched_fast_path_equals_separate_environments():
    cfg = CONFIGS["events"]()
    B = 3
    batch = Engine(cfg, B)
    singles = [Engine(cfg, 1) for _ in range(B)]
    assert batch.fast_path and all(e.fast_path for e in singles)
    batch.reset([np.random.default_rng(j) for j in range(B)])
    for j, e in enumerate(singles):
        e.reset([np.random.default_rng(j)])
    rng = np.random.default_rng(5)
    for _ in range(60):
        a = rng.uniform(-1, 1, (B, 4, 2))
        res = batch.step(a)
        for j, e in enumerate(singles):
            one = e.step(a[j : j + 1])
            _same(res.obs[j : j + 1], one.obs, "obs")
            _same(res.reward[j : j + 1], one.reward, "reward")
            _same(res.errors.sync[j : j + 1], one.errors.sync, "sync")


def test_the_engine_chooses_the_fast_path_for_small_batches_only():
    cfg = make_config("paper")
    assert Engine(cfg, 1).fast_path
    assert Engine(cfg, fastpath.FAST_PATH_MAX_ROBOTS // cfg.n_robots).fast_path
    assert not Engine(cfg, fastpath.FAST_PATH_MAX_ROBOTS // cfg.n_robots + 1).fast_path
    with pytest.raises(ValueError, match="fast_path"):
        Engine(cfg, 1, fast_path="yes")


def test_bad_action_raises_and_the_environment_stays_usable():
    env, ref = parallel_env("paper"), Engine(make_config("paper"), 1, fast_path=False)
    obs, _ = env.reset(seed=4)
    ref.reset([np.random.default_rng(4)])  # parallel_env's generator of seed 4 is default_rng(4)
    good = {a: np.full(2, 0.3, dtype=np.float32) for a in env.agents}
    same_action = np.full((1, 4, 2), np.float32(0.3), dtype=np.float64)  # what the environment passes on
    env.step(good)
    ref.step(same_action)
    before = env.engine.robot_state.copy()
    with pytest.raises(ValueError, match="finite"):
        env.step({**good, "robot_1": np.array([np.nan, 0.0])})
    with pytest.raises(ValueError, match="shape"):
        env.engine.step(np.zeros((1, 3, 2)))
    np.testing.assert_array_equal(env.engine.robot_state, before)  # untouched
    obs, *_ = env.step(good)
    res = ref.step(same_action)
    _same(np.stack([obs[a] for a in env.possible_agents]), res.obs[0], "after the error")
    env.reset(seed=4)
    ref.reset([np.random.default_rng(4)])
    obs, *_ = env.step(good)
    _same(np.stack([obs[a] for a in env.possible_agents]), ref.step(same_action).obs[0], "after reset")


def test_kernels_equal_the_reference_on_extreme_states():
    rng = np.random.default_rng(2)
    cfg = make_config("asymmetric")
    B, N = 2, cfg.n_robots
    p = cfg.robot.broadcast(B, N)
    rows = fastpath.RowParams(p, p)
    state = rng.normal(0, 3, (B, N, 5))
    state[0, 1, 2] = 1e6
    state[1, 2, 3] = np.inf
    state[1, 0, 4] = np.nan
    torque = rng.normal(0, 40, (B, N, 2))
    command = rng.normal(0, 3, (B, N, 2))
    with np.errstate(all="ignore"):
        acc = fastpath.accelerations(fastpath.to_rows(torque), rows)
        v_dot, w_dot = accelerations(torque, p)
        _same(acc, np.stack([v_dot.reshape(-1), w_dot.reshape(-1)]), "accelerations")
        new = fastpath.rk4_rows(fastpath.to_rows(state), acc, 0.005)
        _same(fastpath.from_rows(new, B, N), integrate(state, torque, p, 0.005), "rk4")
        _same(
            fastpath.lagrange_multipliers(state, torque, acc, p),
            lagrange_multipliers(state, torque, v_dot, w_dot, p),
            "lagrange",
        )
        for limit in (50.0, math.inf):
            tau = fastpath.velocity_loop_torque(fastpath.to_rows(state), fastpath.to_rows(command), rows, 20.0, limit)
            _same(
                fastpath.from_rows(tau, B, N), velocity_loop_torque(state, command, p, 20.0, limit), f"velocity {limit}"
            )


def test_formation_table_rows_equal_single_evaluations():
    spec = FormationSpec(power=Sinusoid(1.5, 0.8, 3.0), a=Sinusoid(3.0, 0.5, 2.0), b=2.0, centre=LemniscateCentre())
    phi = make_config("paper").formation.resolve_phi(4)
    table = fastpath.FormationTable(spec, phi, 0.05)
    for k in (0, 63, 64, 1000, 12345):
        _same(table.targets(np.array([k])), evaluate_formation(spec, phi, np.array([k]) * 0.05), f"step {k}")
    steps = np.array([130, 129, 140])
    _same(table.targets(steps), evaluate_formation(spec, phi, steps * 0.05), "same block")
    assert table.targets(np.array([10, 70])) is None  # different blocks: evaluated directly
    rows = table.targets(np.array([5]))
    rows.q[...] = 1e9  # fresh arrays: writing into one result changes no other
    assert table.targets(np.array([5])).q[0, 0, 0] != 1e9


def test_user_schedules_are_not_tabulated():
    class Ramp:
        def evaluate(self, t):
            t = np.asarray(t, dtype=float)
            return 1.0 + 0.1 * t, 0.1 + 0 * t, 0 * t

        def bounds(self):
            return (1.0, 3.0)

    spec = FormationSpec(power=Ramp())
    assert not fastpath.tabulable(spec)
    with pytest.raises(ValueError, match="built-in"):
        fastpath.FormationTable(spec, np.array([0.3, 2.0]), 0.005)
    eng = Engine(make_config("paper", formation=spec), 1)
    assert eng.fast_path and eng._table is None
    _run_pair(make_config("paper", formation=spec), 1, 20)
