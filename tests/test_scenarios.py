"""Every preset runs to the end of its episode under zero, random and saturated actions, finite throughout."""

import numpy as np
import pytest

from sync_formation_env import Engine, make_config, parallel_env, scenario_names
from sync_formation_env.sensing import SensingSpec

REQUIRED = ("paper", "asymmetric", "mismatch", "noisy", "slippery", "large")


def test_required_presets_are_registered():
    assert set(REQUIRED) <= set(scenario_names())


@pytest.mark.parametrize("name", scenario_names())
def test_preset_runs_to_the_end_and_stays_finite(name):
    cfg = make_config(name)
    eng = Engine(cfg, 3)  # env 0: zero actions, env 1: uniform random, env 2: saturated (±1)
    res = eng.reset([np.random.default_rng(s) for s in range(3)])
    rng = np.random.default_rng(0)
    ended = np.zeros(3, dtype=bool)
    for _ in range(cfg.max_steps):
        a = np.stack(
            [
                np.zeros((cfg.n_robots, 2)),
                rng.uniform(-1, 1, (cfg.n_robots, 2)),
                np.sign(rng.uniform(-1, 1, (cfg.n_robots, 2))),
            ]
        )
        res = eng.step(a)
        for x in (res.obs, res.reward, res.torque, res.lagrange, res.errors.e, eng.robot_state, eng.lateral_velocity):
            assert np.all(np.isfinite(x))
        ended |= res.terminated | res.truncated
        if ended.all():
            break
    assert ended.all()
    assert not np.any(res.reason == 2)  # never a non-finite termination


def test_presets_differ_from_paper_in_what_they_claim():
    paper = make_config("paper")
    assert make_config("mismatch").randomization.enabled and make_config("mismatch").torque_limit < paper.torque_limit
    assert make_config("noisy").sensing.noisy and make_config("noisy").sensing.messages_imperfect
    assert make_config("slippery").friction_coefficient is not None and make_config("slippery").disturbances
    large = make_config("large")
    assert large.n_robots == 32
    c = large.formation.centre.evaluate(np.array([0.0, 5.0]))[0]
    assert np.linalg.norm(c[1] - c[0]) > 1.0  # the centre moves


def test_preset_overrides_compose_with_options():
    env = parallel_env(scenario="noisy", sensing=SensingSpec())
    assert not env.config.sensing.enabled
    assert make_config("large", n_robots=48).n_robots == 48
