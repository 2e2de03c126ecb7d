"""Closed-form checks of the reduced Lagrangian dynamics (SPEC §1)."""

import numpy as np
import pytest

from sync_formation_env import dynamics
from sync_formation_env.params import RobotParams

P = RobotParams()


def params(b=1, n=1):
    return P.broadcast(b, n)


def run(state, torque, dt, steps, integrator="rk4", p=None):
    p = p or params(*state.shape[:2])
    return dynamics.integrate(state, torque, p, dt, steps, integrator)


def test_constant_equal_torques_straight_line():
    tau = 7.0
    s0 = np.zeros((1, 1, 5))
    s0[0, 0, 2] = 0.3  # heading
    T = 2.0
    s = run(s0, np.full((1, 1, 2), tau), 0.005, int(T / 0.005))
    m_eff = P.mass + 2 * P.wheel_inertia / P.wheel_radius**2
    v_expected = 2 * tau / P.wheel_radius * T / m_eff  # v = F t / (m + 2 I_w / r²), F = (τ_R + τ_L)/r
    assert s[0, 0, 3] == pytest.approx(v_expected, rel=1e-12)
    assert s[0, 0, 4] == pytest.approx(0.0, abs=1e-15)
    assert s[0, 0, 2] == pytest.approx(0.3, abs=1e-15)
    dist = 0.5 * v_expected * T  # uniformly accelerated from rest
    assert s[0, 0, 0] == pytest.approx(dist * np.cos(0.3), rel=1e-9)
    assert s[0, 0, 1] == pytest.approx(dist * np.sin(0.3), rel=1e-9)


def test_opposite_torques_turn_on_the_spot():
    tau = 3.0
    T = 1.5
    s = run(np.zeros((1, 1, 5)), np.array([[[tau, -tau]]]), 0.005, int(T / 0.005))
    i_eff = P.inertia + 2 * P.half_axle**2 * P.wheel_inertia / P.wheel_radius**2
    w_expected = P.half_axle * 2 * tau / P.wheel_radius * T / i_eff
    assert s[0, 0, 4] == pytest.approx(w_expected, rel=1e-12)
    assert s[0, 0, 2] == pytest.approx(0.5 * w_expected * T, rel=1e-12)
    assert np.abs(s[0, 0, :2]).max() < 1e-14 and abs(s[0, 0, 3]) < 1e-14


def _generalised(state, torque, p):
    """q̇ and q̈ in (x, y, θ, θ_R, θ_L) from the reduced state."""
    th, v, w = state[..., 2], state[..., 3], state[..., 4]
    vd, wd = dynamics.accelerations(torque, p)
    c, s = np.cos(th), np.sin(th)
    qd = np.stack([v * c, v * s, w, (v + p.b * w) / p.r, (v - p.b * w) / p.r], -1)
    qdd = np.stack([vd * c - v * w * s, vd * s + v * w * c, wd, (vd + p.b * wd) / p.r, (vd - p.b * wd) / p.r], -1)
    return qd, qdd, vd, wd


def test_full_lagrangian_equations_hold_with_closed_form_multipliers():
    """M q̈ = B τ + Aᵀλ and A q̇ = 0 in the full generalised coordinates, for random states."""
    rng = np.random.default_rng(0)
    radius = rng.uniform(0.1, 0.2, 3)
    p = RobotParams(wheel_radius=radius, body_mass=rng.uniform(20, 40, 3)).broadcast(50, 3)
    state = rng.normal(size=(50, 3, 5)) * [5, 5, 3, 2, 2]
    torque = rng.normal(size=(50, 3, 2)) * 30
    qd, qdd, vd, wd = _generalised(state, torque, p)
    lam = dynamics.lagrange_multipliers(state, torque, vd, wd, p)
    th = state[..., 2]
    z = np.zeros_like(th)
    A = np.stack(
        [
            np.stack([-np.sin(th), np.cos(th), z, z, z], -1),
            np.stack([np.cos(th), np.sin(th), p.b, -p.r, z], -1),
            np.stack([np.cos(th), np.sin(th), -p.b, z, -p.r], -1),
        ],
        -2,
    )  # (B, N, 3, 5)
    assert np.abs(np.einsum("bnij,bnj->bni", A, qd)).max() < 1e-12
    M = np.stack([p.m, p.m, p.inertia, p.wheel_inertia, p.wheel_inertia], -1)
    Btau = np.stack([z, z, z, torque[..., 0], torque[..., 1]], -1)
    lhs = M * qdd
    rhs = Btau + np.einsum("bnij,bni->bnj", A, lam)
    assert np.abs(lhs - rhs).max() < 1e-9 * np.abs(lhs).max()
    # λ1 = m v ω and m v̇ = λ2 + λ3
    np.testing.assert_allclose(lam[..., 0], p.m * state[..., 3] * state[..., 4], rtol=1e-14)
    np.testing.assert_allclose(lam[..., 1] + lam[..., 2], p.m * vd, rtol=1e-10, atol=1e-10)


def test_no_lateral_slip_over_long_random_rollout():
    rng = np.random.default_rng(1)
    p = params(4, 5)
    s = np.zeros((4, 5, 5))
    dt = 0.005
    worst_deriv, worst_step = 0.0, 0.0
    for _ in range(4000):
        tau = dynamics.saturate(rng.uniform(-80, 80, (4, 5, 2)), 50.0)
        vd, wd = dynamics.accelerations(tau, p)
        d = dynamics.derivative(s, vd, wd)
        n = np.stack([-np.sin(s[..., 2]), np.cos(s[..., 2])], -1)
        worst_deriv = max(worst_deriv, float(np.abs(np.sum(d[..., :2] * n, -1)).max()))
        s1 = dynamics.integrate(s, tau, p, dt)
        # displacement over one step measured against the chord direction: the heading at mid-step
        th_mid = 0.5 * (s[..., 2] + s1[..., 2])
        n_mid = np.stack([-np.sin(th_mid), np.cos(th_mid)], -1)
        lateral = np.sum((s1[..., :2] - s[..., :2]) * n_mid, -1)
        # rolling without slip: lateral = v̇ ω dt³/12 + v ω̇ dt³/24 + O(dt⁴) relative to the mid heading
        v_m, w_m = 0.5 * (s[..., 3] + s1[..., 3]), 0.5 * (s[..., 4] + s1[..., 4])
        bound = (np.abs(vd * w_m) / 12 + np.abs(v_m * wd) / 24) * dt**3 + 1e-14 * (1 + np.abs(s1[..., :2]).max())
        worst_step = max(worst_step, float((np.abs(lateral) / bound).max()))
        s = s1
    assert worst_deriv < 1e-12 * max(1.0, np.abs(s[..., 3]).max())
    # a robot sliding sideways at speed u would move u·dt, far beyond this O(dt³) bound
    assert worst_step <= 3.0  # leading-order bound; RK4 and higher-order arc terms add a little
    assert np.isfinite(s).all()


@pytest.mark.parametrize("integrator,order", [("rk4", 4), ("euler", 1)])
def test_convergence_order(integrator, order):
    rng = np.random.default_rng(2)
    s0 = np.zeros((1, 1, 5))
    s0[0, 0, 3], s0[0, 0, 4] = 1.0, 0.8
    tau = np.array([[[9.0, -4.0]]])
    T = 1.0
    ref = run(s0, tau, T / 4096, 4096, "rk4")
    errs = []
    dts = [T / 16, T / 32, T / 64]
    for dt in dts:
        out = run(s0, tau, dt, int(round(T / dt)), integrator)
        errs.append(np.abs(out - ref)[..., :2].max())
    rates = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert rates == pytest.approx([order, order], abs=0.25), (errs, rates)
    del rng


def test_saturation_clips_each_wheel():
    out = dynamics.saturate(np.array([[[120.0, -300.0]]]), 50.0)
    np.testing.assert_array_equal(out, [[[50.0, -50.0]]])
    np.testing.assert_array_equal(dynamics.saturate(np.array([1e9, -1e9]), np.inf), [1e9, -1e9])
