"""Disturbance events: reproducible draws, refused settings, disjoint splits, and the physics of each kind."""

import dataclasses
import math

import numpy as np
import pytest

from sync_formation_env import EnvConfig
from sync_formation_env.engine import Engine
from sync_formation_env.events import EVENT_CODES, MAX_EVENTS, EventFamily, EventSpec, events_of
from sync_formation_env.seeds import GENERALISATION_SEEDS, TEST_SEEDS, VALIDATION_SEEDS
from sync_formation_env.tasks import make_task
from sync_formation_env.vector import BatchedEnv

EVERY_KIND = EventSpec(
    families=(EventFamily("held_back", (100, 200), (1, 2)), EventFamily("wheel_fault", (0.0, 0.3), (1, 2)),
              EventFamily("kick", (10, 20)), EventFamily("frozen", duration=(0.5, 1.0))),
    count=(1, 3), window=(1.0, 3.0),
)  # fmt: skip


def _one(kind: str, magnitude=(0.0, 0.0), duration=(1.0, 1.0), start=0.5) -> EventSpec:
    return EventSpec(families=(EventFamily(kind, magnitude, duration),), count=(1, 1), window=(start, start))


def _table(config: EnvConfig, seeds) -> np.ndarray:
    e = Engine(config, len(seeds))
    e.reset([np.random.default_rng(s) for s in seeds])
    return events_of(e)


def test_draws_are_reproducible_per_seed_and_batched_equals_single():
    cfg = EnvConfig(events=EVERY_KIND)
    a = _table(cfg, [7, 8, 9])
    assert np.array_equal(a, _table(cfg, [7, 8, 9]))
    for k, s in enumerate([7, 8, 9]):
        assert np.array_equal(a[k], _table(cfg, [s])[0])
    assert not np.array_equal(a[0], a[1])
    n = (a[..., 0] != 0).sum(axis=1)
    assert np.all((1 <= n) & (n <= 3))
    starts = a[..., 2]
    for k in range(3):  # sorted by start, inside the window, robots in range
        s = starts[k, : n[k]]
        assert np.all(np.diff(s) >= 0) and np.all((s >= 1.0) & (s <= 3.0))
        assert np.all((0 <= a[k, : n[k], 1]) & (a[k, : n[k], 1] < 4))


def test_every_kind_is_drawn_and_the_ranges_hold():
    tab = _table(EnvConfig(events=EVERY_KIND), list(range(200)))
    rows = tab.reshape(-1, 6)
    rows = rows[rows[:, 0] != 0]
    assert set(rows[:, 0].astype(int)) == set(EVENT_CODES.values())
    fault = rows[rows[:, 0] == EVENT_CODES["wheel_fault"]]
    assert np.all((fault[:, 4] >= 0) & (fault[:, 4] <= 0.3)) and set(fault[:, 5]) == {0.0, 1.0}
    held = rows[rows[:, 0] == EVENT_CODES["held_back"]]
    assert np.all((held[:, 3] - held[:, 2] >= 1 - 1e-12) & (held[:, 3] - held[:, 2] <= 2 + 1e-12))
    kick = rows[rows[:, 0] == EVENT_CODES["kick"]]
    assert np.all(kick[:, 3] == kick[:, 2]) and np.all((kick[:, 5] >= 0) & (kick[:, 5] < 2 * math.pi))


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: EventFamily("shove"), "kind must be one of"),
        (lambda: EventFamily("wheel_fault", (0.5, 1.5)), "wheel_fault magnitude"),
        (lambda: EventFamily("held_back", (200, 100)), "low <= high"),
        (lambda: EventFamily("kick", (1, math.nan)), "finite"),
        (lambda: EventFamily("frozen", duration=(0.0, 1.0)), "frozen duration"),
        (lambda: EventFamily("kick", (1, 2), weight=0), "weight"),
        (lambda: EventSpec(families=(EventFamily("kick", (1, 2)),), count=(0, 2)), "events.count"),
        (lambda: EventSpec(families=(EventFamily("kick", (1, 2)),), count=(1, MAX_EVENTS + 1)), "events.count"),
        (lambda: EventSpec(families=EventFamily("kick", (1, 2))), "tuple of EventFamily"),
        (lambda: EventSpec(families=(EventFamily("kick", (1, 2)),), lever=-1), "lever"),
        (lambda: EventSpec(families=(EventFamily("kick", (1, 2)),), window=(-1.0, 2.0)), "events.window must satisfy"),
        (lambda: EnvConfig(events=_one("wheel_fault", (0.1, 0.2)), torque_limit=math.inf, action_mode="physical"),
         "torque_limit"),
        (lambda: EnvConfig(events="some"), "events must be a EventSpec"),
    ],
)
def test_bad_settings_are_refused_with_the_setting_named(make, match):
    with pytest.raises(ValueError, match=match):
        make()


@pytest.mark.parametrize("task_id", ["formation-torque-5ms-v0", "formation-vel-50ms-v0", "formation-procedural-vel-50ms-v0"])
def test_splits_are_disjoint_and_the_generalisation_split_draws_what_training_never_does(task_id):
    task = make_task(task_id)
    val = [s for _, s in task.episodes("validation")]
    test = [s for _, s in task.episodes("test")]
    gen_pairs = task.episodes("generalisation")
    gen = [s for _, s in gen_pairs]
    assert not (set(val) & set(test)) and not (set(val) & set(gen)) and not (set(test) & set(gen))
    assert set(gen) <= set(GENERALISATION_SEEDS) and set(test) <= set(TEST_SEEDS) and set(val) <= set(VALIDATION_SEEDS)
    cfg, _ = task.episodes("test")[0]
    faults = [f.magnitude for f in cfg.events.families if f.kind == "wheel_fault"]
    stalled = [f.magnitude for f in gen_pairs[0][0].events.families if f.kind == "wheel_fault"]
    assert faults and stalled and max(stalled[0]) < min(faults[0])  # stalled wheels at generalisation only
    tab_test = _table(cfg, test[:8])
    tab_gen = _table(gen_pairs[0][0], gen[:8])
    codes = tab_gen[..., 0] == EVENT_CODES["wheel_fault"]
    assert np.all(tab_gen[codes][:, 4] <= 0.05)
    assert not any(np.array_equal(a, b) for a in tab_test for b in tab_gen)
    # the 5 ms reference where the laws run faces the same events as the task itself
    ref_cfg, ref_seed = task.episodes("test", reference=True)[0]
    assert np.array_equal(_table(ref_cfg, [ref_seed]), _table(cfg, [test[0]]))


def _run(config: EnvConfig, steps: int, action=None, seed: int = 0) -> tuple[Engine, list]:
    e = Engine(config, 1)
    e.reset([np.random.default_rng(seed)])
    a = np.zeros((1, config.n_robots, 2)) if action is None else action
    out = [e.step(a) for _ in range(steps)]
    return e, out


def test_a_kick_delivers_its_impulse_to_the_forward_and_yaw_momentum():
    cfg = EnvConfig(events=_one("kick", (20.0, 20.0)), horizon=2.0)
    e, _ = _run(cfg, 200)  # zero torques: what moves the robot is the kick alone
    ev = events_of(e)[0, 0]
    robot, alpha = int(ev[1]), ev[5]
    p = cfg.robot.broadcast(1, 4)
    m_eff = float(np.asarray(p.m)[0, robot] + 2 * np.asarray(p.wheel_inertia)[0, robot] / np.asarray(p.r)[0, robot] ** 2)
    b, r = float(np.asarray(p.b)[0, robot]), float(np.asarray(p.r)[0, robot])
    i_eff = float(np.asarray(p.inertia)[0, robot] + 2 * b * b * np.asarray(p.wheel_inertia)[0, robot] / r**2)
    v, w = e.robot_state[0, robot, 3], e.robot_state[0, robot, 4]
    assert v == pytest.approx(20.0 * math.cos(alpha) / m_eff, rel=1e-9)
    assert w == pytest.approx(0.5 * 20.0 * math.sin(alpha) / i_eff, rel=1e-9)
    others = [i for i in range(4) if i != robot]
    assert np.all(e.robot_state[0, others, 3:5] == 0.0)  # the other robots felt nothing


def test_a_frozen_robot_coasts_and_a_faulty_wheel_is_limited():
    full = np.ones((1, 4, 2))  # full forward torque on every wheel
    cfg = EnvConfig(events=_one("frozen", duration=(0.5, 0.5), start=0.5), horizon=2.0)
    e, out = _run(cfg, 150, full)
    robot = int(events_of(e)[0, 0, 1])
    during = out[110]  # t = 0.555 s: inside the freeze
    assert np.all(during.torque[0, robot] == 0.0) and np.all(during.torque[0, [i for i in range(4) if i != robot]] == 50.0)
    cfg = EnvConfig(events=_one("wheel_fault", (0.2, 0.2), (1.0, 1.0), start=0.5), horizon=2.0)
    e, out = _run(cfg, 150, full)
    ev = events_of(e)[0, 0]
    robot, wheel = int(ev[1]), int(ev[5])
    assert out[120].torque[0, robot, wheel] == pytest.approx(0.2 * 50.0)
    assert out[120].torque[0, robot, 1 - wheel] == 50.0
    assert out[50].torque[0, robot, wheel] == 50.0  # before the fault


def test_frozen_robot_speed_is_constant_through_the_freeze():
    cfg = EnvConfig(events=_one("frozen", duration=(0.5, 0.5), start=0.5), horizon=2.0)
    e = Engine(cfg, 1)
    e.reset([np.random.default_rng(0)])
    robot = int(events_of(e)[0, 0, 1])
    speeds = []
    for _ in range(200):
        e.step(np.ones((1, 4, 2)))
        if 0.51 < e.time[0] < 0.99:
            speeds.append(e.robot_state[0, robot, 3:5].copy())
    assert len(speeds) > 50 and np.ptp(np.array(speeds), axis=0).max() < 1e-12


def test_held_back_opposes_the_motion():
    cfg = EnvConfig(events=_one("held_back", (200.0, 200.0), (1.0, 1.0), start=0.2), horizon=2.0)
    free = EnvConfig(horizon=2.0)
    e, _ = _run(cfg, 200, np.full((1, 4, 2), 0.2))
    f, _ = _run(free, 200, np.full((1, 4, 2), 0.2))
    robot = int(events_of(e)[0, 0, 1])
    assert e.robot_state[0, robot, 3] < f.robot_state[0, robot, 3] - 1.0  # 200 N for 1 s: several m/s slower
    others = [i for i in range(4) if i != robot]
    assert np.array_equal(e.robot_state[0, others], f.robot_state[0, others])


def test_info_reports_the_events_and_the_event_acting_on_each_robot():
    cfg = EnvConfig(events=_one("frozen", duration=(0.5, 0.5), start=0.5), horizon=2.0, frame_skip=10)
    env = BatchedEnv(2, cfg)
    _, info = env.reset(seed=[3, 4])
    table = events_of(env.engine)
    assert np.array_equal(info["events"][:, 0], table) and np.all(info["event"] == 0)
    seen = np.zeros((2, 4), dtype=bool)
    for _ in range(20):
        _, _, _, _, info = env.step(np.zeros((2, 4, 2), np.float32))
        seen |= info["event"] == EVENT_CODES["frozen"]
    for k in range(2):
        robot = int(table[k, 0, 1])
        assert seen[k, robot] and seen[k].sum() == 1


def test_the_coupled_law_makes_the_neighbours_react_and_its_ablation_does_not():
    """An event on one robot: under the uncoupled law the other robots move exactly as without the event; under
    the coupled law they react (their trajectories change), which is what the formation tasks rank."""
    from baselines import make_policy
    from evaluation.rollout import run_episodes

    base = make_task("formation-vel-50ms-v0").config
    held = EventSpec(families=(EventFamily("held_back", (300.0, 300.0), (1.5, 1.5)),), count=(1, 1), window=(4.0, 4.0))
    ev_cfg = dataclasses.replace(base, events=held)
    no_cfg = dataclasses.replace(base, events=EventSpec())
    e = Engine(ev_cfg, 1)
    e.reset([np.random.default_rng(5)])
    robot = int(events_of(e)[0, 0, 1])
    others = [i for i in range(4) if i != robot]
    moved = {}
    for name in ("uncoupled-cascade-swept", "synchronous-cascade-swept"):
        with_ev = run_episodes(ev_cfg, make_policy(name, ev_cfg), [5], max_steps=140)
        without = run_episodes(no_cfg, make_policy(name, no_cfg), [5], max_steps=140)
        assert not np.allclose(with_ev.position[:, 0, robot], without.position[:, 0, robot])
        moved[name] = float(np.abs(with_ev.position[:, 0, others] - without.position[:, 0, others]).max())
    assert moved["uncoupled-cascade-swept"] == 0.0
    assert moved["synchronous-cascade-swept"] > 1e-3


def test_the_drawn_events_are_in_the_episode_records(tmp_path):
    """evaluation.task_eval's results and evaluation.evaluate's episodes carry each episode's drawn events."""
    import json

    from evaluation.evaluate import main
    from evaluation.task_eval import evaluate_on_task

    r = evaluate_on_task("formation-vel-50ms-v0", "uncoupled-cascade-swept", "validation", max_episodes=2)
    task = make_task("formation-vel-50ms-v0")
    cfg, seeds = task.episodes("validation")[0][0], [s for _, s in task.episodes("validation")[:2]]
    table = _table(cfg, seeds)
    for k in range(2):
        drawn = r["drawn_events"][k]
        assert len(drawn) == int((table[k, :, 0] != 0).sum()) and drawn[0]["start"] == table[k, 0, 2]
        assert drawn[0]["kind"] in EVENT_CODES and drawn[0]["robot"] == int(table[k, 0, 1])
    out = tmp_path / "m"
    assert main(["--scenario", "paper", "disturbed", "--policy", "zero", "--seeds", "2", "--steps", "5",
                 "--no-figures", "--no-progress", "--out", str(out)]) == 0  # fmt: skip
    rows = json.loads((out / "episodes.json").read_text())
    assert all("drawn_events" not in r for r in rows if r["scenario"] == "paper")
    assert all(r["drawn_events"][0]["kind"] in EVENT_CODES and r["events"] >= 1 for r in rows if r["scenario"] == "disturbed")
