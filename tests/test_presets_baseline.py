"""The default baseline (``synchronous``) on every preset: it runs to the horizon and stays finite.

Where the baseline keeps every robot within the termination bound (``max_position_error``, 10 m),
the preset is run as it is. On ``large`` it does not: the default controller loses that preset (a
robot next to an axis of the 32-robot ring, |c_i| up to 20, leaves the 10 m bound at t ≈ 11 s; see
``docs/baseline-large.md``). That is asserted as a fact, and the preset is then run with the bound
disabled to check that the closed loop still reaches the horizon with every value finite.
"""

import math

import numpy as np
import pytest

from baselines import make_policy
from sync_formation_env import Engine, make_config, scenario_names

#: presets on which the default baseline leaves the 10 m bound (documented in docs/baseline-large.md)
BASELINE_LOSES = ("large",)


def _run(name: str, **overrides) -> tuple[bool, float]:
    """One seed of the default baseline on preset ``name``; returns (terminated early, max ‖e‖ [m])."""
    cfg = make_config(name, **overrides)
    eng = Engine(cfg, 1)
    res = eng.reset([np.random.default_rng(0)])
    pol = make_policy("synchronous", cfg)
    pol.reset(1)
    peak = 0.0
    for k in range(cfg.max_steps):
        act = pol(res.obs)
        assert np.all(np.isfinite(act)) and np.all(np.abs(act) <= 1.0)  # normalised, within the box
        res = eng.step(act)
        for x in (res.obs, res.reward, res.torque, res.errors.e, res.errors.sync, eng.robot_state, pol.integral):
            assert np.all(np.isfinite(x))
        peak = max(peak, float(np.linalg.norm(res.errors.e, axis=-1).max()))
        if res.terminated[0]:
            return True, peak
        if res.truncated[0]:
            assert k == cfg.max_steps - 1  # truncated exactly at the horizon
            return False, peak
    raise AssertionError("the episode neither terminated nor was truncated at the horizon")


@pytest.mark.parametrize("name", [n for n in scenario_names() if n not in BASELINE_LOSES])
def test_default_baseline_runs_every_preset_to_the_horizon(name):
    terminated, peak = _run(name)
    assert not terminated
    assert peak < make_config(name).max_position_error


@pytest.mark.parametrize("name", BASELINE_LOSES)
def test_default_baseline_loses_large_but_stays_finite_to_the_horizon(name):
    """The baseline loses this preset: with the default bound the team terminates early; without the
    bound the episode still reaches the horizon and stays finite (errors larger than the bound)."""
    terminated, _ = _run(name)
    assert terminated
    terminated, peak = _run(name, max_position_error=math.inf)
    assert not terminated
    assert peak > make_config(name).max_position_error
