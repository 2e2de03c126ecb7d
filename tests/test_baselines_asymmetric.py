"""The coupling on the asymmetric formation: why the paper's push F = f·h destabilises it, and what
the scaled least-squares push (``heading_scaled``) changes."""

from __future__ import annotations

import numpy as np

from baselines import make_policy
from baselines.metrics import episode_metrics
from baselines.rollout import run_episodes
from baselines.synchronous import forward_acceleration
from sync_formation_env import make_config
from sync_formation_env.formation import evaluate_formation


def _realised_coupling_min_eig(c: np.ndarray, theta: np.ndarray, scaled: bool) -> float:
    """Smallest real part of the eigenvalues of ``P (L ⊗ I₂)``.

    ``P`` is block-diagonal: block i maps a demanded scaled acceleration ``w`` of robot i to the scaled
    acceleration ``c_i h_i v̇`` that the push ``v̇ = forward_acceleration(c_i⁻¹ w)`` realises.
    ``c``: ``(N, 2)``; ``theta``: ``(N,)`` headings.
    """
    n = c.shape[0]
    cos_t, sin_t = np.cos(theta)[None], np.sin(theta)[None]
    blocks = np.zeros((2 * n, 2 * n))
    for k in range(2):
        w = np.zeros((1, n, 2))
        w[..., k] = 1.0
        v_dot = forward_acceleration(w / c[None], c[None], cos_t, sin_t, scaled=scaled)[0]  # (N,)
        realised = c * np.stack([np.cos(theta), np.sin(theta)], axis=-1) * v_dot[:, None]  # (N, 2)
        for i in range(n):
            blocks[2 * i : 2 * i + 2, 2 * i + k] = realised[i]
    eye = np.eye(n)
    laplacian = 2.0 * eye - np.roll(eye, 1, axis=0) - np.roll(eye, -1, axis=0)
    return float(np.linalg.eigvals(blocks @ np.kron(laplacian, np.eye(2))).real.min())


def test_scaled_push_cannot_turn_the_coupling_unstable_but_the_papers_can():
    cfg = make_config("asymmetric")
    phi = cfg.formation.resolve_phi(cfg.n_robots)
    c = evaluate_formation(cfg.formation, phi, np.array([10.0])).c[0]  # m ≈ 3, |c| up to 57
    rng = np.random.default_rng(0)
    world, scaled = [], []
    for _ in range(50):
        theta = rng.uniform(-np.pi, np.pi, cfg.n_robots)
        world.append(_realised_coupling_min_eig(c, theta, scaled=False))
        scaled.append(_realised_coupling_min_eig(c, theta, scaled=True))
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
