"""The coupling on the asymmetric formation: why the paper's push F = f·h destabilises it, and what
the scaled least-squares push (``heading_scaled``) changes."""

from __future__ import annotations

import numpy as np
import pytest

from baselines import make_policy
from baselines.coupling_analysis import realised_coupling_min_eigenvalue, startup_sync_lower_bound
from evaluation.metrics import episode_metrics
from evaluation.rollout import run_episodes
from sync_formation_env import make_config
from sync_formation_env.formation import evaluate_formation


def test_scaled_push_cannot_turn_the_coupling_unstable_but_the_papers_can():
    cfg = make_config("asymmetric")
    phi = cfg.formation.resolve_phi(cfg.n_robots)
    c = evaluate_formation(cfg.formation, phi, np.array([10.0])).c[0]  # m ≈ 3, |c| up to 57
    rng = np.random.default_rng(0)
    world, scaled = [], []
    for _ in range(50):
        theta = rng.uniform(-np.pi, np.pi, cfg.n_robots)
        world.append(realised_coupling_min_eigenvalue(c, theta, scaled=False))
        scaled.append(realised_coupling_min_eigenvalue(c, theta, scaled=True))
    assert min(scaled) > -1e-9  # orthogonal projections: P L has the spectrum of P L P >= 0
    assert min(world) < -1.0  # oblique projections: eigenvalues in the left half-plane exist


def _metrics(name: str, **kwargs) -> dict[str, float]:
    cfg = make_config("asymmetric")  # default torque limit 50 N·m
    return episode_metrics(run_episodes(cfg, make_policy(name, cfg, **kwargs), seeds=[0]))[0]


def test_scaled_push_keeps_the_coupled_asymmetric_run_bounded():
    """Measured finding, not the ⅓ criterion: with 50 N·m and steering without feed-forward the paper's
    push diverges to the error bound, the scaled push stays bounded and lowers the peak ε."""
    paper_push = _metrics("synchronous-heading-default", steering_feedforward=False)
    assert paper_push["terminated"] == 1.0
    coupled = _metrics("synchronous-heading_scaled-default", steering_feedforward=False)
    alone = _metrics("uncoupled-heading_scaled-default", steering_feedforward=False)
    assert coupled["terminated"] == 0.0
    assert coupled["final_position_error"] < 0.5
    assert coupled["peak_sync_error"] < 0.75 * alone["peak_sync_error"]


def test_heading_scaled_converges_on_the_paper_scenario():
    cfg = make_config("paper")
    m = episode_metrics(run_episodes(cfg, make_policy("synchronous-heading_scaled-default", cfg), seeds=[0]))[0]
    assert m["final_position_error"] < 0.01 and m["final_sync_error"] < 0.01


def test_no_controller_can_meet_a_third_of_uncoupled_heading_at_50_nm():
    """The start-up bound (robots at rest, heading 0, targets moving sideways) exceeds ⅓ of the
    measured uncoupled peak of the paper's realisation, and the measured runs respect the bound."""
    cfg = make_config("asymmetric")
    bound, robot, t = startup_sync_lower_bound(cfg)
    assert robot == 0 and 0.0 < t < 0.3
    alone = _metrics("uncoupled-heading-default")["peak_sync_error"]
    assert bound > alone / 3.0
    assert alone >= bound
    assert _metrics("uncoupled-heading_scaled-default")["peak_sync_error"] >= bound
    loose = startup_sync_lower_bound(make_config("asymmetric", torque_limit=200.0))[0]
    assert loose < bound  # more torque, faster turns: a smaller bound


def test_lower_bound_rejects_settings_it_does_not_cover():
    with pytest.raises(ValueError, match="torque_limit"):
        startup_sync_lower_bound(make_config("asymmetric", torque_limit=float("inf"), action_mode="physical"))
    with pytest.raises(ValueError, match="noise"):
        startup_sync_lower_bound(make_config("asymmetric", init_position_noise=0.1))
    with pytest.raises(ValueError, match="initial_heading"):
        startup_sync_lower_bound(make_config("asymmetric", initial_heading=0.3))
    with pytest.raises(ValueError, match="c must be"):
        realised_coupling_min_eigenvalue(np.ones((2, 2)), np.zeros(2), scaled=True)
