"""With every robustness option off, the engine reproduces the original rollout bit for bit.

The numbers below were recorded from the engine before the robustness options existed; they pin the
default path (no randomisation, no actuator model, no sensing model, no disturbance, no slip).
"""

import numpy as np
import pytest

from sync_formation_env import Engine, make_config

PINNED = {
    "paper": (
        [1.1335001139137995, 2.2113479576283512, 0.0460897525020068, -0.21035693554114443, -0.2119466802156589],
        16.214621286839247,
        -43.61418465338315,
        -109.19882391412425,
    ),
    "asymmetric": (
        [4.491292074302256, 0.9885293317816284, 0.3413352049918522, 0.3177188429065691, -0.20120951674232046],
        72.8670203241054,
        -2841.8892021247634,
        27.396291489849485,
    ),
}


@pytest.mark.parametrize("name", sorted(PINNED))
def test_default_rollout_is_unchanged(name):
    cfg = make_config(name, init_position_noise=0.1, init_heading_noise=0.2)
    eng = Engine(cfg, 2)
    eng.reset([np.random.default_rng(1), np.random.default_rng(2)])
    rng = np.random.default_rng(3)
    for _ in range(400):
        res = eng.step(rng.uniform(-1.2, 1.2, (2, cfg.n_robots, 2)))
    state, obs_sum, reward_sum, lam = PINNED[name]
    assert eng.robot_state[1, 0].tolist() == state
    assert float(res.obs[0].astype(np.float64).sum()) == obs_sum
    assert float(res.reward.sum()) == reward_sum
    assert float(res.lagrange[1, 2, 0]) == lam
