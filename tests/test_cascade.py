"""The velocity-level synchronous cascade: validated gains, its ablation, both interfaces, the outer law's
formulas, saturation-aware integration, and that it parks the paper's team on target."""

from __future__ import annotations

import math

import numpy as np
import pytest

from baselines import CASCADE_POLICY_NAMES, POLICY_NAMES, make_policy
from baselines.cascade import CascadeController, CascadeGains
from evaluation.metrics import episode_metrics
from evaluation.rollout import run_episodes
from sync_formation_env import Engine, make_config
from sync_formation_env.observation import OBS_INDEX


def _obs(cfg, seed: int = 0, steps: int = 30) -> np.ndarray:
    """Observations of a generic state: the `asymmetric` team driven a few steps by the cascade itself."""
    eng = Engine(cfg, 2)
    res = eng.reset([np.random.default_rng(seed), np.random.default_rng(seed + 1)])
    pol = make_policy("synchronous-cascade", cfg)
    pol.reset(2)
    for _ in range(steps):
        res = eng.step(pol(res.obs))
    return res.obs.astype(np.float64)


@pytest.mark.parametrize(
    ("field", "value"),
    [("lam", 0.0), ("lam", math.nan), ("beta", -1.0), ("k_theta", math.inf), ("velocity_hold", 0.0),
     ("reverse_hysteresis", 2.0), ("k_ref", -0.1), ("integral_leak", True)],
)  # fmt: skip
def test_bad_gains_are_refused_by_name(field, value):
    with pytest.raises(ValueError, match=f"CascadeGains.{field}"):
        CascadeGains(**{field: value})


def test_names_and_the_ablation():
    assert set(CASCADE_POLICY_NAMES) <= set(POLICY_NAMES)
    cfg = make_config("asymmetric")
    gains = CascadeGains(beta=1.5, k_ref=0.4, k_self=0.2)
    coupled = make_policy("synchronous-cascade", cfg, gains=gains)
    ablation = make_policy("uncoupled-cascade", cfg, gains=gains)
    assert coupled.gains == gains and (ablation.gains.beta, ablation.gains.k_ref) == (0.0, 0.0)
    assert ablation.gains.lam == gains.lam and ablation.gains.k_self == 0.2  # the own-gain schedule stays
    default = make_policy("synchronous-cascade", cfg).gains
    assert (default.beta, default.k_ref, default.k_self) == (0.0, 0.5, 0.0)
    scheduled = make_policy("uncoupled-cascade-scheduled", cfg).gains  # the shift's own-gain part alone
    assert scheduled == CascadeGains(k_ref=0.0, k_self=default.k_ref)
    with pytest.raises(ValueError, match="only gains="):
        make_policy("synchronous-cascade", cfg, realisation="heading")
    with pytest.raises(ValueError, match="must be a CascadeGains"):
        CascadeController(cfg, gains=(1.0, 2.0))
    with pytest.raises(ValueError, match="integral_leak"):
        CascadeController(cfg, CascadeGains(integral_leak=1.0 / cfg.control_dt))


def test_the_outer_law_follows_its_formulas():
    """w = c⁻¹(c q̇^d + ċ ẽ + β Δε + Λ(c ẽ + β I)), ẽ = (1 + σ|c|) e + ρ|c| Δε/(2c); v_c = w·h; ω_c = k_θ·angle·blend."""
    cfg = make_config("asymmetric", torque_limit=math.inf, action_mode="physical")
    x = _obs(cfg)
    g = CascadeGains(beta=0.7, k_ref=0.3, k_self=0.2, lam=1.5)
    pol = CascadeController(cfg, g)
    pol.reset(2)
    pol.integral = np.random.default_rng(3).normal(size=(2, cfg.n_robots, 2)) * 0.01
    cmd, d_sync = pol.commands(x)
    i = OBS_INDEX
    ct, st = x[..., i["cos_theta"]], x[..., i["sin_theta"]]

    def world(name):  # a body-frame (fwd, lat) pair rotated into the world frame
        f, s = x[..., i[name]], x[..., i[name] + 1]
        return np.stack([ct * f - st * s, st * f + ct * s], axis=-1)

    c, c_dot = x[..., i["c_x"] : i["c_x"] + 2], x[..., i["c_dot_x"] : i["c_dot_x"] + 2]
    lx = x[..., i["sync_x"] : i["sync_x"] + 2] - x[..., i["sync_prev_x"] : i["sync_prev_x"] + 2]
    np.testing.assert_allclose(d_sync, lx)
    e = (1.0 + 0.2 * np.abs(c)) * world("e_fwd") + 0.5 * 0.3 * np.abs(c) * lx / c
    w = (c * world("qd_dot_fwd") + c_dot * e + 0.7 * lx + 1.5 * (c * e + 0.7 * pol.integral)) / c
    fwd, lat = w[..., 0] * ct + w[..., 1] * st, -w[..., 0] * st + w[..., 1] * ct
    v_max, w_max = cfg.velocity_loop.limits(cfg.robot)
    np.testing.assert_allclose(cmd[..., 0], np.clip(fwd, -v_max, v_max))
    ang = np.arctan2(lat, fwd)
    ang = np.where(pol.backwards, ang - np.copysign(np.pi, ang), ang)
    assert np.all(np.abs(ang) <= 0.5 * np.pi + g.reverse_hysteresis + 1e-12)  # the front or the back faces w
    s2 = np.sum(w * w, axis=-1)
    np.testing.assert_allclose(cmd[..., 1], np.clip(g.k_theta * ang * s2 / (s2 + g.velocity_hold**2), -w_max, w_max))


def test_a_target_behind_is_reached_backwards():
    cfg = make_config("paper", torque_limit=math.inf, action_mode="physical")
    x = _obs(cfg, steps=1)[:1]
    i = OBS_INDEX
    for name in ("e_fwd", "qd_dot_fwd", "c_dot_x", "sync_x", "sync_prev_x"):  # (fwd, lat) and (x, y) pairs
        x[..., i[name] : i[name] + 2] = 0.0
    x[..., i["e_fwd"]] = -0.5  # every target half a metre straight behind its robot, at rest
    pol = make_policy("uncoupled-cascade", cfg)
    cmd, _ = pol.commands(x)
    assert np.all(pol.backwards) and np.all(cmd[..., 0] < 0) and np.allclose(cmd[..., 1], 0.0, atol=1e-9)


def test_velocity_tasks_get_the_outer_commands_in_action_units():
    cfg_t = make_config("asymmetric", torque_limit=math.inf, action_mode="physical")
    cfg_v = make_config("asymmetric", action_interface="velocity")
    x = _obs(cfg_t)
    torque_pol, vel_pol = make_policy("synchronous-cascade", cfg_t), make_policy("synchronous-cascade", cfg_v)
    cmd, _ = torque_pol.commands(x)
    act = vel_pol(x)
    np.testing.assert_allclose(act, cmd / np.array(cfg_v.velocity_loop.limits(cfg_v.robot)), rtol=1e-6, atol=1e-7)
    assert np.all(np.abs(act) <= 1.0)


def test_the_integral_is_frozen_while_the_torque_is_cut():
    cfg = make_config("asymmetric", torque_limit=0.5)  # so small that every robot saturates at the start
    x = _obs(make_config("asymmetric", torque_limit=math.inf, action_mode="physical"))
    pol = make_policy("synchronous-cascade", cfg)
    pol.reset(2)
    act = pol(x)
    assert np.all(np.abs(act) <= 1.0 + 1e-6)
    assert np.all(pol.saturated == (np.max(np.abs(act), axis=-1) >= 1.0 - 1e-6))
    np.testing.assert_array_equal(pol.integral[pol.saturated], 0.0)
    free = make_policy("synchronous-cascade", make_config("asymmetric", torque_limit=math.inf, action_mode="physical"))
    free.reset(2)
    free(x)
    assert not free.saturated.any() and np.any(free.integral != 0.0)


def test_the_cascade_parks_the_paper_team_on_target():
    cfg = make_config("paper")  # 50 N·m
    for name in CASCADE_POLICY_NAMES:
        m = episode_metrics(run_episodes(cfg, make_policy(name, cfg), [0]))[0]
        assert m["final_position_error"] < 0.01, (name, m["final_position_error"])
        assert m["rms_position_error"] < 0.1, (name, m["rms_position_error"])
