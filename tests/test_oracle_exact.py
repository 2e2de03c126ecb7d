"""The exact-gradient oracle of evaluation.oracle_exact: its model is the engine, its result is replayed on the engine."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("scipy", reason="the exact oracle needs scipy (the 'all' extra)")

from baselines import make_policy  # noqa: E402
from evaluation.oracle_exact import OpenLoopThenLaw, convergence_summary, episode_problem, main, optimise, replay  # noqa: E402
from evaluation.oracle_solver import Tolerance, cost_and_gradient, model_positions, projected_gradient  # noqa: E402
from evaluation.rollout import run_episodes  # noqa: E402
from sync_formation_env.tasks import make_task  # noqa: E402

LAW = "uncoupled-cascade-scheduled"


def _episode(task_id: str = "mismatch-torque-5ms-v0"):
    return make_task(task_id).episodes("validation", reference=True)[0]


def test_the_closed_form_model_is_the_engines_rk4_step_on_drawn_parameters():
    """Random torques, per-robot drawn mass/inertia/geometry (mismatch): the model's positions are the engine's."""
    cfg, seed = _episode()
    pr = episode_problem(cfg, seed, (), random_starts=1)
    u = pr.starts["random-0"][:400]
    q = model_positions(u, pr.state0, pr.accel, cfg.dt)
    trace = run_episodes(cfg, OpenLoopThenLaw(make_policy("zero", cfg), u), [seed], max_steps=400)
    assert np.abs(trace.position[1:, 0] - q).max() < 1e-9
    assert np.abs(pr.desired[:401] - trace.desired[:, 0]).max() < 1e-12  # the targets it optimises against


def test_the_hand_written_gradient_is_the_derivative_of_the_cost():
    """The adjoint of cost_and_gradient against central finite differences, on random torques and states."""
    rng = np.random.default_rng(3)
    steps, dt = 40, 0.005
    u = rng.uniform(-1, 1, (steps, 2, 2))
    state0, accel = rng.normal(size=(2, 5)), rng.uniform(1.0, 10.0, (2, 2))
    desired = model_positions(u, state0, accel, dt) + 0.05 * rng.normal(size=(steps, 2, 2))  # errors of a few cm
    cost, grad = cost_and_gradient(u, state0, accel, desired, dt)
    assert cost == pytest.approx(np.sum((desired - model_positions(u, state0, accel, dt)) ** 2, axis=(0, 2)))
    eps = 1e-6
    for t, i, w in ((0, 0, 0), (7, 1, 1), (20, 0, 1), (39, 1, 0)):
        up, um = u.copy(), u.copy()
        up[t, i, w] += eps
        um[t, i, w] -= eps
        fd = (
            cost_and_gradient(up, state0, accel, desired, dt)[0][i]
            - cost_and_gradient(um, state0, accel, desired, dt)[0][i]
        ) / (2 * eps)
        assert grad[t, i, w] == pytest.approx(fd, rel=1e-6, abs=1e-9)


def test_the_projected_gradient_is_zero_only_where_the_box_stops_descent():
    x = np.array([-1.0, 1.0, 0.0, 0.5])
    assert projected_gradient(x, np.array([2.0, -3.0, 0.0, 0.0])) == 0.0  # pushed into the bounds, flat inside
    assert projected_gradient(x, np.array([-2.0, 0.0, 0.0, 0.0])) == 2.0  # at −1, descent points inwards
    assert projected_gradient(x, np.array([0.0, 0.0, 0.0, -3.0])) == 0.5  # the step is cut at the bound
    with pytest.raises(ValueError, match="gtol"):
        Tolerance(gtol=0.0)


def test_the_oracle_lowers_every_robots_cost_from_the_laws_torques_and_replays_on_the_engine():
    cfg, seed = _episode()
    steps = 60  # 0.3 s
    pr = episode_problem(cfg, seed, (LAW,))
    tol = Tolerance(max_iter=15)
    kept, cost, names, records = optimise([pr], cfg.dt, tol, pieces=(5, 1), horizon_steps=steps, progress=False)
    assert kept.shape == (1, steps, cfg.n_robots, 2) and cost.shape == (1, cfg.n_robots, len(names))
    assert np.all(np.abs(kept) <= 1.0)
    e_law = np.sum((pr.desired[1 : steps + 1] - _model(pr, pr.starts[LAW][:steps], cfg.dt)) ** 2, axis=(0, 2))
    assert np.all(cost[0].min(axis=1) < e_law)  # each robot's kept start improves on the law's own torques
    e2, _ = replay(cfg, seed, kept[0], LAW)
    e_model = np.sum((pr.desired[1 : steps + 1] - _model(pr, kept[0], cfg.dt)) ** 2, axis=-1)
    assert np.allclose(e2[1 : steps + 1], e_model, rtol=1e-9, atol=1e-12)  # the engine reaches the model's errors
    # one record per (robot, start), each stage's stop and cost recorded, the kept cost the last stage's
    assert len(records) == cfg.n_robots * len(names)
    for r in records:
        assert [st["piece_steps"] for st in r["stages"]] == [5, 1]
        last = r["stages"][-1]
        assert last["iterations"] <= 15 and last["projected_gradient"] >= 0.0 and last["trace"][-1][1] == last["cost"]
        assert cost[0, r["robot"], names.index(r["start"])] == last["cost"]
    assert convergence_summary(records)["problems"] == len(records)


def test_each_problem_is_solved_alone_in_parallel_workers_alike():
    """Two processes give the torques and records of one: the problems are independent."""
    cfg, seed = _episode("paper-torque-5ms-v0")
    pr = episode_problem(cfg, seed, (LAW,))
    tol = Tolerance(max_iter=10)
    one = optimise([pr], cfg.dt, tol, pieces=(5,), horizon_steps=30, workers=1, progress=False)
    two = optimise([pr], cfg.dt, tol, pieces=(5,), horizon_steps=30, workers=2, progress=False)
    assert np.array_equal(one[0], two[0]) and one[3] == two[3]


def _model(pr, u, dt):
    return model_positions(u, pr.state0, pr.accel, dt)


def test_open_loop_then_law_hands_over_to_the_law_with_its_state_kept():
    cfg, seed = _episode("paper-torque-5ms-v0")
    u = np.full((5, cfg.n_robots, 2), 0.25)
    trace = run_episodes(cfg, OpenLoopThenLaw(make_policy(LAW, cfg), u), [seed], max_steps=20)
    assert np.allclose(trace.torque[1:6, 0], 0.25 * cfg.torque_limit)
    assert not np.allclose(trace.torque[6:, 0], 0.25 * cfg.torque_limit)
    with pytest.raises(ValueError, match="batch_size 1"):
        OpenLoopThenLaw(make_policy(LAW, cfg), u).reset(2)


def test_the_command_line_refuses_tasks_it_does_not_model_and_bad_settings(capsys):
    with pytest.raises(SystemExit):
        main(["--task", "slippery-torque-5ms-v0"])
    assert "evaluation.oracle" in capsys.readouterr().err  # slip and pushes: pointed at the engine-based oracle
    with pytest.raises(SystemExit):
        main(["--switch", "4", "--horizon", "3"])
    assert "--switch" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["--starts", "no-such-law"])
    with pytest.raises(SystemExit):
        main(["--ftol", "0"])
    assert "ftol" in capsys.readouterr().err


def test_the_command_line_writes_its_result(tmp_path):
    out = tmp_path / "o.json"
    main(["--task", "paper-torque-5ms-v0", "--episodes", "1", "--max-iter", "5", "--horizon", "0.2",
          "--switch", "0.2", "--starts", LAW, "--random-starts", "0", "--workers", "1", "--json", str(out)])  # fmt: skip
    d = json.loads(out.read_text())
    assert d["starts"] == [LAW, "zero"] and len(d["episodes"]) == 1
    assert len(d["problems"]) == 2 * 4 and d["tolerance"]["max_iter"] == 5
    assert sum(d["convergence"]["stopped_by"].values()) == 8
    r = d["episodes"][0]
    assert 0 < r["oracle_rms"] and r["ratio"] == pytest.approx(r["oracle_rms"] / r["law_rms"])
    pytest.importorskip("matplotlib")
    from evaluation import oracle_figure

    grid, excess = oracle_figure.excess_curves(d)
    assert excess.shape == (8, grid.size) and np.all(excess >= 0) and np.all(excess[:, -1] == 0)  # 0 at the stop
    assert oracle_figure.main([str(out), "--out", str(tmp_path / "c.png")]) == 0 and (tmp_path / "c.png").stat().st_size
    (tmp_path / "old.json").write_text(json.dumps({"task": "x", "episodes": []}))
    with pytest.raises(SystemExit):
        oracle_figure.main([str(tmp_path / "old.json")])
