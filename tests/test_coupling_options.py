"""Coupling options of the synchronous controller: tanh-bounded coupling, reference-shift coupling,
whole-command saturation scaling. Each is off by default; each changes the law only where it should."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from baselines import make_policy
from baselines.gains import SyncGains, gain_preset
from baselines.synchronous import SynchronousController, WorldObs
from sync_formation_env import Engine, make_config
from sync_formation_env.observation import OBS_INDEX

REF = dataclasses.replace(gain_preset("default").uncoupled(), k_ref=0.3, k_ref_power=1.0)


def _rollout_obs(cfg, steps: int, policy=None, seed: int = 0) -> list[np.ndarray]:
    eng = Engine(cfg, 1)
    res = eng.reset([np.random.default_rng(seed)])
    pol = policy if policy is not None else make_policy("uncoupled", cfg)
    pol.reset(1)
    out = [res.obs.astype(np.float64)]
    for _ in range(steps):
        res = eng.step(pol(res.obs))
        out.append(res.obs.astype(np.float64))
    return out


def test_gains_validate_and_uncoupled_zeroes_the_reference_gain():
    assert REF.uncoupled().k_ref == 0.0 and REF.uncoupled().k_ref_power == 1.0
    for kw in ({"k_ref": -0.1}, {"k_ref": math.nan}, {"k_ref_power": -1.0}, {"k_ref": True}):
        with pytest.raises(ValueError, match="k_ref"):
            SyncGains(**kw)


def test_options_validate():
    cfg = make_config("asymmetric")
    for kw, match in (
        ({"coupling_bound": 0.0}, "coupling_bound"),
        ({"coupling_bound": math.nan}, "coupling_bound"),
        ({"saturation": "clip"}, "saturation"),
    ):
        with pytest.raises(ValueError, match=match):
            SynchronousController(cfg, **kw)


def test_zero_reference_gain_is_the_uncoupled_law_bit_for_bit():
    cfg = make_config("asymmetric", init_position_noise=0.2)
    obs = _rollout_obs(cfg, 30, make_policy("synchronous", cfg))
    a = make_policy("uncoupled", cfg)
    b = SynchronousController(cfg, gains=dataclasses.replace(REF, k_ref=0.0))
    a.reset(1), b.reset(1)
    for o in obs:
        np.testing.assert_array_equal(a(o), b(o))


def test_bounded_coupling_force_stays_bounded_however_far_the_neighbours_are():
    cfg = make_config("asymmetric", init_position_noise=0.2, torque_limit=math.inf, action_mode="physical")
    obs = _rollout_obs(cfg, 20)[-1]
    forces = {}
    for bound in (math.inf, 0.05):
        ctl = SynchronousController(cfg, gains=gain_preset("default"), coupling_bound=bound)
        ctl.reset(1)
        for scale in (1e2, 1e4):
            o = obs.copy()
            for name in ("sync_x", "sync_y"):
                o[..., OBS_INDEX[name]] *= scale
            forces[bound, scale] = ctl.desired_force(o)[0]
    alone = SynchronousController(cfg, gains=gain_preset("default").uncoupled())
    alone.reset(1)
    unc = alone.desired_force(obs)[0]
    grow = np.abs(forces[math.inf, 1e4] - unc).max() / np.abs(forces[math.inf, 1e2] - unc).max()
    assert grow > 50  # unbounded: the coupling force grows with the disagreement
    np.testing.assert_allclose(forces[0.05, 1e4], forces[0.05, 1e2], rtol=1e-9, atol=1e-9)  # bounded: saturates
    assert np.abs(forces[0.05, 1e4] - unc).max() > 0  # ... but still acts


def test_huge_bound_equals_the_unbounded_law():
    cfg = make_config("asymmetric", init_position_noise=0.2)
    obs = _rollout_obs(cfg, 25, make_policy("synchronous", cfg))
    a = make_policy("synchronous", cfg)
    b = make_policy("synchronous", cfg, coupling_bound=1e9)
    a.reset(1), b.reset(1)
    for o in obs:
        np.testing.assert_allclose(a(o), b(o), rtol=1e-6, atol=1e-6)


def test_reference_shift_matches_its_definition_and_its_rate_is_the_time_derivative():
    cfg = make_config("asymmetric", init_position_noise=0.2, torque_limit=math.inf, action_mode="physical")
    obs = _rollout_obs(cfg, 80)
    ctl = SynchronousController(cfg, gains=dataclasses.replace(REF, k_ref_power=1.5))
    shift, rate = [], []
    for o in obs:
        w = WorldObs(o)
        e0, ed0 = w.e.copy(), w.e_dot.copy()
        ctl._shift_reference(w)
        rho = 0.5 * 0.3 * np.abs(w.c) ** 1.5
        np.testing.assert_allclose(w.e - e0, rho * (w.sync - w.sync_prev) / w.c, rtol=1e-12, atol=1e-15)
        shift.append(w.e - e0)
        rate.append(w.e_dot - ed0)
    dt = cfg.control_dt
    fd = (shift[61] - shift[59]) / (2 * dt)
    np.testing.assert_allclose(rate[60], fd, rtol=2e-2, atol=1e-4 * np.abs(fd).max())
    assert np.abs(fd).max() > 1e-3  # the check has something to compare


def test_reference_shift_is_zero_when_the_team_agrees():
    cfg = make_config("asymmetric", init_position_noise=0.2)
    o = _rollout_obs(cfg, 10)[-1]
    for name in ("sync", "sync_prev", "sync_dot", "sync_prev_dot"):
        o[..., OBS_INDEX[f"{name}_x"] : OBS_INDEX[f"{name}_x"] + 2] = 0.0
    a, b = make_policy("uncoupled", cfg), SynchronousController(cfg, gains=REF)
    a.reset(1), b.reset(1)
    np.testing.assert_array_equal(a(o), b(o))
    o2 = _rollout_obs(cfg, 10)[-1]
    a.reset(1), b.reset(1)
    assert np.any(a(o2) != b(o2))  # and acts where it does not


def test_scale_saturation_keeps_the_wheel_ratio():
    rng = np.random.default_rng(3)
    torque = rng.normal(0.0, 80.0, size=(6, 5, 2))
    out, cut = SynchronousController._limit_scaled(torque, 50.0)
    assert np.all(np.abs(out) <= 50.0 + 1e-12)
    peak = np.abs(torque).max(axis=-1)
    np.testing.assert_array_equal(cut, peak > 50.0)
    np.testing.assert_allclose(np.abs(out).max(axis=-1)[cut], 50.0)
    np.testing.assert_array_equal(out[~cut], torque[~cut])
    np.testing.assert_allclose(out[..., 0] * torque[..., 1], out[..., 1] * torque[..., 0], atol=1e-9)
    # the default (steering priority) does not keep it: the check can tell them apart
    prio, _ = SynchronousController._limit(torque, 50.0)
    assert not np.allclose(prio[..., 0] * torque[..., 1], prio[..., 1] * torque[..., 0], atol=1e-6)


def test_scale_saturation_through_the_controller():
    cfg = make_config("asymmetric", torque_limit=5.0)  # the limit binds from the start
    obs = _rollout_obs(cfg, 5)[-1]
    ctl = SynchronousController(cfg, saturation="scale")
    ctl.reset(1)
    raw, _ = ctl.torques(obs)
    act = ctl(obs)
    assert np.all(np.abs(act) <= 1.0) and np.any(ctl.saturated)
    np.testing.assert_allclose(act[..., 0] * raw[..., 1], act[..., 1] * raw[..., 0], rtol=1e-4, atol=1e-6)


def test_least_change_synchronisation_shrinks_eps_without_raising_the_position_error():
    from baselines.coupling_analysis import least_change_synchronisation

    rng = np.random.default_rng(0)
    c = rng.choice([-1, 1], size=(50, 5, 2)) * rng.uniform(1.0, 60.0, size=(50, 5, 2))
    e = rng.normal(0.0, 0.1, size=(50, 5, 2))

    def eps(err):
        x = c * err
        return x - np.roll(x, -1, axis=-2)

    for s in (0.0, 1 / 3, 0.5, 1.0):
        e2 = least_change_synchronisation(c, e, s)
        np.testing.assert_allclose(eps(e2), s * eps(e), atol=1e-10)
        assert np.all(np.sum(e2**2, axis=(-2, -1)) <= np.sum(e**2, axis=(-2, -1)) + 1e-15)
    np.testing.assert_allclose(least_change_synchronisation(c, e, 1.0), e)
    # the least change: no other synchronised configuration (common x̄) is closer
    e0 = least_change_synchronisation(c, e, 0.0)
    x_other = (c * e0)[..., :1, :] * 1.05
    assert np.all(np.sum((x_other / c - e) ** 2, axis=(-2, -1)) >= np.sum((e0 - e) ** 2, axis=(-2, -1)))
    for bad in ({"shrink": 1.5}, {"shrink": -0.1}):
        with pytest.raises(ValueError, match="shrink"):
            least_change_synchronisation(c, e, **bad)
    with pytest.raises(ValueError, match="non-zero"):
        least_change_synchronisation(np.zeros_like(c), e, 0.5)


def test_reference_shift_lowers_the_sync_error_after_the_start_up_on_asymmetric():
    """The measured result of docs/synchronisation.md (`reference` on `asymmetric`, unlimited torque):
    after the start-up RMS ε 0.0158 against 0.0207 m, RMS e 0.0156 against 0.0204 m."""
    from evaluation.metrics import episode_metrics
    from evaluation.rollout import run_episodes

    cfg = make_config("asymmetric", torque_limit=math.inf, action_mode="physical")
    gains = dataclasses.replace(gain_preset("default").uncoupled(), k_ref=0.1, k_ref_power=1.0)
    coupled = episode_metrics(
        run_episodes(cfg, make_policy("synchronous", cfg, gains=gains, steering_feedforward=True), [0])
    )
    alone = episode_metrics(run_episodes(cfg, make_policy("uncoupled", cfg, steering_feedforward=True), [0]))
    c, u = coupled[0], alone[0]
    assert c["terminated"] == 0.0
    assert c["rms_sync_error_after_startup"] < 0.85 * u["rms_sync_error_after_startup"]
    assert c["peak_sync_error_after_startup"] < 0.9 * u["peak_sync_error_after_startup"]
    assert c["rms_position_error"] < u["rms_position_error"]
    # ... and far from the study's criterion (½ and ⅓), as the docs report
    assert c["rms_sync_error_after_startup"] > 0.5 * u["rms_sync_error_after_startup"]
