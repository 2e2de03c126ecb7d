"""The exact-gradient oracle of evaluation.oracle_exact: its model is the engine, its result is replayed on the engine."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("scipy", reason="the exact oracle needs scipy (the 'ray' extra)")
torch = pytest.importorskip("torch", reason="the exact oracle needs torch (the 'train' extra)")

from baselines import make_policy  # noqa: E402
from evaluation.oracle_exact import (  # noqa: E402
    OpenLoopThenLaw,
    episode_problem,
    main,
    model_positions,
    optimise,
    replay,
)
from evaluation.rollout import run_episodes  # noqa: E402
from sync_formation_env.tasks import make_task  # noqa: E402

LAW = "uncoupled-cascade-scheduled"


def _episode(task_id: str = "mismatch-torque-5ms-v0"):
    return make_task(task_id).episodes("validation", reference=True)[0]


def test_the_closed_form_model_is_the_engines_rk4_step_on_drawn_parameters():
    """Random torques, per-robot drawn mass/inertia/geometry (mismatch): the torch model's positions are the engine's."""
    cfg, seed = _episode()
    pr = episode_problem(cfg, seed, (), random_starts=1)
    u = pr.starts["random-0"][:400]
    q = model_positions(torch.tensor(u), torch.tensor(pr.state0), torch.tensor(pr.accel), cfg.dt).numpy()
    trace = run_episodes(cfg, OpenLoopThenLaw(make_policy("zero", cfg), u), [seed], max_steps=400)
    assert np.abs(trace.position[1:, 0] - q).max() < 1e-9
    assert np.abs(pr.desired[:401] - trace.desired[:, 0]).max() < 1e-12  # the targets it optimises against


def test_the_oracle_lowers_every_robots_cost_from_the_laws_torques_and_replays_on_the_engine():
    cfg, seed = _episode()
    steps = 60  # 0.3 s
    pr = episode_problem(cfg, seed, (LAW,))
    kept, cost, names = optimise([pr], cfg.dt, max_iter=15, pieces=(5, 1), horizon_steps=steps, progress=False)
    assert kept.shape == (1, steps, cfg.n_robots, 2) and cost.shape == (1, cfg.n_robots, len(names))
    assert np.all(np.abs(kept) <= 1.0)
    e_law = np.sum((pr.desired[1 : steps + 1] - _model(pr, pr.starts[LAW][:steps], cfg.dt)) ** 2, axis=(0, 2))
    assert np.all(cost[0].min(axis=1) < e_law)  # each robot's kept start improves on the law's own torques
    e2, _ = replay(cfg, seed, kept[0], LAW)
    e_model = np.sum((pr.desired[1 : steps + 1] - _model(pr, kept[0], cfg.dt)) ** 2, axis=-1)
    assert np.allclose(e2[1 : steps + 1], e_model, rtol=1e-9, atol=1e-12)  # the engine reaches the model's errors


def _model(pr, u, dt):
    return model_positions(torch.tensor(u), torch.tensor(pr.state0), torch.tensor(pr.accel), dt).numpy()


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


def test_the_command_line_writes_its_result(tmp_path):
    out = tmp_path / "o.json"
    main(["--task", "paper-torque-5ms-v0", "--episodes", "1", "--max-iter", "5", "--horizon", "0.2",
          "--switch", "0.2", "--starts", LAW, "--random-starts", "0", "--json", str(out)])  # fmt: skip
    d = json.loads(out.read_text())
    assert d["starts"] == [LAW, "zero"] and len(d["episodes"]) == 1
    r = d["episodes"][0]
    assert 0 < r["oracle_rms"] and r["ratio"] == pytest.approx(r["oracle_rms"] / r["law_rms"])
