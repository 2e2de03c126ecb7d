"""The task suite: ids, versions, seeds, the three faces, and a golden rollout per task id."""

import hashlib

import numpy as np
import pytest

from sync_formation_env.tasks import TASKS, TEST_SEEDS, VALIDATION_SEEDS, TaskSpec, make_task, register_task, task_ids

#: sha256 (first 16 hex digits) of a fixed-seed rollout of every task id; a change that alters what a
#: task does (dynamics, observation, reward, termination, seeds -> initial states) changes its hash and
#: needs a new task version, not a new hash.
GOLDEN = {
    "paper-torque-5ms-v0": "3820e57354853fe8",
    "paper-vel-50ms-v0": "aceca569ffea8307",
    "asymmetric-torque-5ms-v0": "924df7d7607041f7",
    "asymmetric-vel-50ms-v0": "0283d0d526b8066b",
    "mismatch-torque-5ms-v0": "74fdf9631c7319d2",
    "mismatch-vel-50ms-v0": "ea736ffc27dac819",
    "noisy-torque-5ms-v0": "9dfb4f10f20a2668",
    "noisy-vel-50ms-v0": "a87acb97abe07882",
    "slippery-torque-5ms-v0": "5ebd1c0fb36aa181",
    "slippery-vel-50ms-v0": "90cb98ead9b4381e",
    "procedural-vel-50ms-v0": "fa16dd13f0fe9f42",
    "paper-torque-50ms-v0": "fed3a8bbcd97b683",
    "formation-torque-5ms-v0": "71b24513d1530de7",
    "formation-vel-50ms-v0": "52f3463b48514096",
    "formation-procedural-vel-50ms-v0": "42f2371993614336",
}


def rollout_hash(task_id: str, seconds: float | None = None) -> str:
    """Two episodes (the first two test seeds), random actions from a fixed generator, 3.5 s (past the
    first pushes of ``slippery``); 8 s on a task with drawn events (past the last start of the window)."""
    task = make_task(task_id)
    if seconds is None:
        seconds = 8.0 if task.config.events.enabled else 3.5
    steps = round(seconds / task.config.control_dt)
    env = task.batched_env(2)
    obs, _ = env.reset(seed=list(task.test_seeds[:2]))
    rng = np.random.default_rng(0)
    h = hashlib.sha256()
    for _ in range(steps):
        h.update(np.round(obs.astype(np.float64), 4).tobytes())
        obs, rew, term, trunc, _ = env.step(rng.uniform(-1, 1, (2, env.n_robots, 2)).astype(np.float32))
        h.update(np.round(rew.astype(np.float64), 4).tobytes())
        h.update(term.tobytes() + trunc.tobytes())
    return h.hexdigest()[:16]


def test_every_registered_task_has_a_golden_hash():
    assert set(task_ids(latest_only=False)) == set(GOLDEN)


@pytest.mark.parametrize("task_id", sorted(GOLDEN))
def test_golden_rollout(task_id):
    assert rollout_hash(task_id) == GOLDEN[task_id]


@pytest.mark.parametrize("task_id", sorted(GOLDEN))
def test_every_task_builds_its_three_faces(task_id):
    from training.sb3.vec_env import make_task_vec_env

    task = make_task(task_id)
    env = task.parallel_env()
    obs, _ = env.reset(seed=task.test_seeds[0])
    obs, rew, term, trunc, info = env.step({a: env.action_space(a).sample() * 0 for a in env.agents})
    assert set(rew) == set(env.possible_agents)
    b = task.batched_env(2)
    o, _ = b.reset(seed=0)
    assert o.shape == (2, task.config.n_robots, 29)
    venv = make_task_vec_env(task, 2)
    assert venv.num_envs == 2 * task.config.n_robots
    venv.reset()
    venv.step(np.zeros((venv.num_envs, 2), np.float32))


def test_ids_spell_interface_and_control_step():
    for tid in task_ids():
        task = make_task(tid)
        name, _, version = tid.rpartition("-v")
        assert version.isdigit()
        interface = "vel" if task.config.action_interface == "velocity" else "torque"
        assert f"-{interface}-{round(task.config.control_dt * 1000)}ms" in name


def test_seed_sets_are_disjoint_and_large_enough():
    assert len(TEST_SEEDS) >= 32 and len(VALIDATION_SEEDS) >= 16
    assert not set(TEST_SEEDS) & set(VALIDATION_SEEDS)
    # the training streams 1_000_000 + 1000·seed + j (seed, j < 1000) stay below both
    assert min(TEST_SEEDS + VALIDATION_SEEDS) >= 2_000_000


def test_make_task_versions_and_errors():
    assert make_task("paper-vel-50ms").id == "paper-vel-50ms-v0"
    with pytest.raises(ValueError, match="unknown task 'nope'"):
        make_task("nope")
    with pytest.raises(ValueError, match="already registered"):
        register_task(TASKS["paper-vel-50ms-v0"])
    spec = TASKS["paper-vel-50ms-v0"]
    with pytest.raises(ValueError, match="is invalid"):
        register_task(TaskSpec(**{**spec.__dict__, "version": 99, "control_dt": 0.0123}))
    t = make_task("paper-vel-50ms-v0", horizon=2.0)
    assert t.overridden and t.config.horizon == 2.0 and not make_task("paper-vel-50ms-v0").overridden


def test_reference_config_is_the_same_physics_at_5ms_with_torques():
    for tid in task_ids():
        task = make_task(tid)
        ref = task.reference_config()
        assert ref.action_interface == "torque" and ref.control_dt == ref.dt == task.config.dt
        for field in ("robot", "randomization", "friction_coefficient", "init_position_noise", "horizon", "reward"):
            assert getattr(ref, field) == getattr(task.config, field), (tid, field)


def test_impulses_deliver_the_same_momentum_at_every_control_rate():
    fast, slow = make_task("slippery-torque-5ms-v0").config, make_task("slippery-vel-50ms-v0").config
    for a, b in zip(fast.disturbances, slow.disturbances, strict=True):
        if a.kind == "impulse":
            np.testing.assert_allclose(np.asarray(a.force) * fast.control_dt, np.asarray(b.force) * slow.control_dt)
    ref = make_task("slippery-vel-50ms-v0").reference_config()
    assert ref.disturbances == fast.disturbances


def test_tasks_use_the_bounded_reward_with_the_termination_penalty():
    for tid in task_ids():
        r = make_task(tid).config.reward
        assert r.kind == "bounded" and r.termination_penalty


def test_procedural_task_trains_on_its_formations_and_tests_on_unseen_ones():
    task = make_task("procedural-vel-50ms-v0")
    spec = task.spec
    assert len(set(spec.train_formations) | set(spec.validation_formations) | set(spec.test_formations)) == (
        len(spec.train_formations) + len(spec.validation_formations) + len(spec.test_formations)
    )
    train = task.formation_configs("train")
    assert len({c.formation for c in train}) == len(train) == 16
    test_cfgs = {id(c) for c, _ in task.episodes("test")}
    assert len(test_cfgs) == len(task.test_seeds) == 32
    env = task.batched_env(20)  # environment j runs training formation j mod 16
    assert env.num_envs == 20 and [p.config.formation for p in env.parts] == [c.formation for c in train]
    assert [p.num_envs for p in env.parts] == [2] * 4 + [1] * 12
    obs, _ = env.reset(seed=0)
    assert obs.shape == (20, 4, 29) and np.all(np.isfinite(obs))
    with pytest.raises(ValueError, match="split"):
        make_task("paper-vel-50ms-v0").episodes("train_formations")


def test_concat_batched_env_equals_its_parts_bit_for_bit():
    from sync_formation_env.multi import ConcatBatchedEnv
    from sync_formation_env.vector import BatchedEnv

    task = make_task("procedural-vel-50ms-v0", horizon=0.5)
    a_cfg, b_cfg = task.formation_configs("train")[:2]
    cat = ConcatBatchedEnv([BatchedEnv(2, a_cfg), BatchedEnv(3, b_cfg)])
    sep = [BatchedEnv(2, a_cfg), BatchedEnv(3, b_cfg)]
    oc, _ = cat.reset(seed=7)
    o0, _ = sep[0].reset(seed=7)
    o1, _ = sep[1].reset(seed=9)
    np.testing.assert_array_equal(oc, np.concatenate([o0, o1]))
    rng = np.random.default_rng(0)
    for _ in range(15):  # past the 10-step horizon: auto-resets included
        act = rng.uniform(-1, 1, (5, 4, 2)).astype(np.float32)
        oc, rc, tc, uc, ic = cat.step(act)
        r0 = sep[0].step(act[:2])
        r1 = sep[1].step(act[2:])
        np.testing.assert_array_equal(oc, np.concatenate([r0[0], r1[0]]))
        np.testing.assert_array_equal(rc, np.concatenate([r0[1], r1[1]]))
        np.testing.assert_array_equal(uc, np.concatenate([r0[3], r1[3]]))
        np.testing.assert_array_equal(
            ic["position_error"], np.concatenate([r0[4]["position_error"], r1[4]["position_error"]])
        )
    with pytest.raises(ValueError, match="same number of robots"):
        ConcatBatchedEnv([BatchedEnv(1, "paper"), BatchedEnv(1, "asymmetric")])


def test_docs_show_the_current_task_table():
    from pathlib import Path

    from sync_formation_env.tasks import task_table

    text = (Path(__file__).resolve().parent.parent / "docs" / "tasks.md").read_text()
    shown = text.split("<!-- task-table:start -->\n", 1)[1].split("\n<!-- task-table:end -->", 1)[0]
    assert shown == task_table(), "docs/tasks.md is stale: paste the output of python -m sync_formation_env.tasks"
