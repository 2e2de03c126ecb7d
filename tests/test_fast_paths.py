"""The optimised kernels equal their textbook formulas bit for bit (small and large batches)."""

import numpy as np
import pytest

from sync_formation_env import CircleCentre, Engine, FormationSpec, Sinusoid, make_config
from sync_formation_env.dynamics import _step_rk4, derivative
from sync_formation_env.errors import ring_next, ring_prev
from sync_formation_env.formation import evaluate_formation
from sync_formation_env.observation import OBS_DIM, build_observation, to_body

MOVING = FormationSpec(power=Sinusoid(1.5, 0.8, 3.0), a=Sinusoid(3.0, 0.5, 2.0), b=2.0, centre=CircleCentre())


def _engine(B, formation=None):
    cfg = make_config("asymmetric", init_position_noise=0.3, init_heading_noise=0.5)
    if formation is not None:
        cfg = make_config(cfg, formation=FormationSpec(**{**formation.__dict__, "phi": cfg.formation.phi}))
    eng = Engine(cfg, B)
    eng.reset([np.random.default_rng(j) for j in range(B)])
    rng = np.random.default_rng(1)
    for _ in range(40):
        eng.step(rng.uniform(-1.5, 1.5, (B, cfg.n_robots, 2)))
    return eng


@pytest.mark.parametrize("B", [1, 70])
def test_rk4_equals_the_textbook_formula(B):
    rng = np.random.default_rng(B)
    state = rng.normal(size=(B, 5, 5))
    v_dot, w_dot = rng.normal(size=(B, 5)), rng.normal(size=(B, 5))
    dt = 0.005
    k1 = derivative(state, v_dot, w_dot)
    k2 = derivative(state + (0.5 * dt) * k1, v_dot, w_dot)
    k3 = derivative(state + (0.5 * dt) * k2, v_dot, w_dot)
    k4 = derivative(state + dt * k3, v_dot, w_dot)
    np.testing.assert_array_equal(
        _step_rk4(state, v_dot, w_dot, dt), state + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    )


@pytest.mark.parametrize("formation", [None, MOVING])
def test_tiled_formation_equals_broadcast_formation(formation):
    eng = _engine(80, formation)  # B·N = 400: the tiled code path
    t = np.random.default_rng(0).uniform(0, 5, 80)
    big = evaluate_formation(eng.config.formation, eng.phi, t)
    for j in (0, 37, 79):  # B = 1: the broadcasting code path
        one = evaluate_formation(eng.config.formation, eng.phi, t[j : j + 1])
        for name, a, b in zip(big._fields, big, one, strict=True):
            np.testing.assert_array_equal(a[j], b[0], err_msg=name)


@pytest.mark.parametrize("B", [1, 70])
def test_observation_equals_its_definition(B):
    eng = _engine(B)
    res = eng.last
    s, tg, er = eng.robot_state, res.targets, res.errors
    c, sn = np.cos(s[..., 2]), np.sin(s[..., 2])
    cols = [s[..., 3], s[..., 4], c, sn]
    for vec in (er.e, er.e_dot):
        cols += list(np.moveaxis(to_body(vec, c, sn), -1, 0))
    for vec in (er.sync, ring_prev(er.sync), er.sync_dot, ring_prev(er.sync_dot)):
        cols += [vec[..., 0], vec[..., 1]]
    for vec in (tg.q_dot, tg.q_ddot):
        cols += list(np.moveaxis(to_body(vec, c, sn), -1, 0))
    for vec in (tg.c, tg.c_dot, tg.c_ddot):
        cols += [vec[..., 0], vec[..., 1]]
    frac = np.minimum(eng.step_count / eng.config.max_steps, 1.0)
    cols += [np.broadcast_to(x[:, None], c.shape) for x in (tg.power, tg.power_dot, frac)]
    expected = np.stack(cols, axis=-1).astype(np.float32)
    assert expected.shape[-1] == OBS_DIM
    np.testing.assert_array_equal(build_observation(s, tg, er, frac), expected)


def test_errors_and_reward_equal_their_definitions():
    eng = _engine(70)
    res, w = eng.last, eng.config.reward
    e = res.targets.q - eng.robot_state[..., :2]
    ce = res.targets.c * e
    np.testing.assert_array_equal(res.errors.e, e)
    np.testing.assert_array_equal(res.errors.sync, ce - np.roll(ce, -1, axis=1))
    pos = -w.position * np.sum(e * e, axis=-1)
    sq = np.sum(res.errors.sync**2, axis=-1)
    sync = -w.sync * 0.5 * (sq + np.roll(sq, 1, axis=1))
    tau = res.torque / w.effort_reference_torque
    eff = -w.effort * 0.5 * np.sum(tau * tau, axis=-1)
    np.testing.assert_array_equal(res.reward_terms.position, pos)
    np.testing.assert_array_equal(res.reward_terms.sync, sync)
    np.testing.assert_array_equal(res.reward, pos + sync + eff)


def test_ring_shifts_equal_roll():
    x = np.arange(2 * 5 * 2.0).reshape(2, 5, 2)
    np.testing.assert_array_equal(ring_next(x), np.roll(x, -1, axis=1))
    np.testing.assert_array_equal(ring_prev(x), np.roll(x, 1, axis=1))
