"""Each robustness option against a closed form or its definition."""

import math

import numpy as np
import pytest

from sync_formation_env import Engine, FixedCentre, FormationSpec, make_config, parallel_env
from sync_formation_env.actuators import ActuatorSpec
from sync_formation_env.disturbances import Disturbance, DisturbanceSpec
from sync_formation_env.formation import default_phi
from sync_formation_env.info import PARAM_FACTOR_NAMES, ROBOT_PARAM_NAMES
from sync_formation_env.observation import OBS_INDEX
from sync_formation_env.randomisation import DomainRandomisation
from sync_formation_env.sensing import SensingSpec
from sync_formation_env.slip import GRAVITY, SlipSpec

# a formation that does not move (m constant), so a robot left alone stays put
STILL = FormationSpec(power=1.0, a=3.0, b=3.0, centre=FixedCentre())


def _engine(**kw):
    cfg = make_config("paper", formation=STILL, action_mode="physical", max_position_error=math.inf, **kw)
    eng = Engine(cfg, 1)
    eng.reset([np.random.default_rng(0)])
    return eng


def test_control_delay_shifts_the_commands_by_k_steps():
    eng = _engine(actuators=ActuatorSpec(control_delay=3))
    cmds = np.random.default_rng(1).uniform(-40, 40, (10, 1, 4, 2))
    applied = [eng.step(c).torque.copy() for c in cmds]
    for k in range(3):
        np.testing.assert_array_equal(applied[k], 0.0)
    for k in range(3, 10):
        np.testing.assert_array_equal(applied[k], cmds[k - 3])


def test_motor_lag_is_the_exact_first_order_step_response():
    tm, n = 0.05, 40
    eng = _engine(actuators=ActuatorSpec(motor_time_constant=tm))
    for _ in range(n):
        res = eng.step(np.full((1, 4, 2), 20.0))
    np.testing.assert_allclose(res.torque, 20.0 * (1 - math.exp(-n * eng.config.dt / tm)), rtol=1e-12)


def test_longitudinal_push_and_yaw_torque_follow_the_reduced_dynamics():
    f, tz, n = 90.0, 12.0, 50
    eng = _engine(
        disturbances=DisturbanceSpec((Disturbance("step", force=(f, 0.0), torque=tz, robots=(2,)),)),
        initial_heading=0.0,
    )
    start = eng.robot_state.copy()
    for _ in range(n):
        eng.step(np.zeros((1, 4, 2)))
    p, t = eng.params, n * eng.config.dt
    np.testing.assert_allclose(eng.robot_state[0, 2, 4], tz / p.inertia_eff[0, 2] * t, rtol=1e-10)
    # heading turns, so the push along x projects on h = (cos θ, sin θ): v = ∫ F cos θ / m_eff
    theta = 0.5 * tz / p.inertia_eff[0, 2] * np.linspace(0, t, 2001) ** 2
    v_expected = np.trapezoid(f * np.cos(theta), dx=t / 2000) / p.mass_eff[0, 2]
    np.testing.assert_allclose(eng.robot_state[0, 2, 3], v_expected, rtol=1e-3)
    np.testing.assert_array_equal(eng.robot_state[0, [0, 1, 3]], start[0, [0, 1, 3]])  # the others are not pushed


def test_impulse_delivers_force_times_one_step():
    f = 4000.0
    eng = _engine(disturbances=DisturbanceSpec((Disturbance("impulse", start=0.012, force=(f, 0.0)),)))
    for _ in range(10):
        eng.step(np.zeros((1, 4, 2)))
    dt = eng.config.control_dt
    np.testing.assert_allclose(eng.robot_state[0, :, 3], f * dt / eng.params.mass_eff[0], rtol=1e-12)


def test_lateral_push_without_slip_is_held_by_the_constraint():
    eng = _engine(disturbances=DisturbanceSpec((Disturbance("step", force=(0.0, 500.0)),)))
    start = eng.robot_state.copy()
    for _ in range(20):
        res = eng.step(np.zeros((1, 4, 2)))
    np.testing.assert_array_equal(eng.robot_state, start)
    np.testing.assert_allclose(res.lagrange[0, :, 0], -500.0)  # λ1 = m v ω − F·n


@pytest.mark.parametrize("force", [50.0, 400.0])
def test_lateral_push_skids_only_beyond_the_friction_limit(force):
    mu, n = 0.3, 30
    eng = _engine(disturbances=DisturbanceSpec((Disturbance("step", force=(0.0, force)),)), slip=SlipSpec(mu))
    y0 = eng.robot_state[0, :, 1].copy()
    for _ in range(n):
        res = eng.step(np.zeros((1, 4, 2)))
    m, dt = eng.params.m[0], eng.config.dt
    limit = mu * m * GRAVITY
    if force < limit[0]:
        np.testing.assert_array_equal(eng.lateral_velocity, 0.0)
        np.testing.assert_array_equal(eng.robot_state[0, :, 1], y0)
        assert not eng.slipping.any()
        np.testing.assert_allclose(res.lagrange[0, :, 0], -force)
    else:
        a = (force - limit) / m  # Coulomb: m u̇ = F − μ m g
        np.testing.assert_allclose(eng.lateral_velocity[0], a * n * dt, rtol=1e-12)
        np.testing.assert_allclose(eng.robot_state[0, :, 1] - y0, 0.5 * a * (n * dt) ** 2, rtol=1e-12)
        assert eng.slipping.all()
        np.testing.assert_allclose(res.lagrange[0, :, 0], -limit)
        # heading 0: the skid is along +y and enters the robots' velocity and error rate
        np.testing.assert_allclose(res.errors.q_dot[0, :, 1], eng.lateral_velocity[0], rtol=1e-12)
        np.testing.assert_allclose(res.errors.e_dot[0], res.targets.q_dot[0] - res.errors.q_dot[0])


def test_ample_grip_reproduces_the_no_slip_trajectory_exactly():
    actions = np.random.default_rng(2).uniform(-1, 1, (300, 1, 4, 2))
    ref, grip = Engine(make_config("paper"), 1), Engine(make_config("paper", slip=SlipSpec(1e6)), 1)
    for e in (ref, grip):
        e.reset([np.random.default_rng(0)])
    for a in actions:
        r1, r2 = ref.step(a), grip.step(a)
        np.testing.assert_array_equal(r1.obs, r2.obs)
    np.testing.assert_array_equal(ref.robot_state, grip.robot_state)
    np.testing.assert_array_equal(grip.lateral_velocity, 0.0)


def test_sharp_turns_on_low_grip_skid_and_info_reports_it():
    env = parallel_env(slip=SlipSpec(0.05), max_position_error=math.inf)
    env.reset(seed=0)
    seen = []
    for _ in range(300):
        _, _, _, _, infos = env.step({a: np.array([1.0, 0.6]) for a in env.agents})
        seen.append([(i["slipping"], i["lateral_velocity"]) for i in infos.values()])
    assert any(s for row in seen for s, _ in row)
    assert max(abs(u) for row in seen for _, u in row) > 1e-3


def test_delayed_messages_carry_the_neighbours_value_from_d_steps_ago():
    d = 4
    cfg = make_config("asymmetric", sensing=SensingSpec(message_delay=d))
    eng = Engine(cfg, 1)
    history = [eng.reset([np.random.default_rng(0)]).errors.ce.copy()]
    rng = np.random.default_rng(3)
    for k in range(1, 30):
        res = eng.step(rng.uniform(-1, 1, (1, 5, 2)))
        history.append(res.errors.ce.copy())
        late = history[max(k - d, 0)]
        ce = res.errors.ce
        i = OBS_INDEX["sync_x"]
        np.testing.assert_allclose(res.obs[0, :, i : i + 2], (ce - np.roll(late, -1, axis=1))[0], rtol=1e-6, atol=1e-6)
        j = OBS_INDEX["sync_prev_x"]
        np.testing.assert_allclose(res.obs[0, :, j : j + 2], (np.roll(late, 1, axis=1) - ce)[0], rtol=1e-6, atol=1e-6)


def test_dropped_messages_keep_the_last_value_at_the_configured_rate():
    p = 0.3
    cfg = make_config("paper", sensing=SensingSpec(message_drop_prob=p))
    eng = Engine(cfg, 1)
    eng.reset([np.random.default_rng(0)])
    rng, fresh, total = np.random.default_rng(4), 0, 0
    for _ in range(500):
        res = eng.step(rng.uniform(-1, 1, (1, 4, 2)))
        obs_sync = res.obs[0, :, OBS_INDEX["sync_x"]]
        updated = np.isclose(obs_sync, res.errors.sync[0, :, 0], rtol=1e-5, atol=1e-6)
        fresh += int(updated.sum())
        total += updated.size
    assert abs(fresh / total - (1 - p)) < 0.05


def test_measurement_noise_has_the_configured_spread_and_keeps_the_heading_consistent():
    s = 0.05
    cfg = make_config("paper", sensing=SensingSpec(position_noise=s, heading_noise=0.02))
    eng = Engine(cfg, 8)
    eng.reset([np.random.default_rng(i) for i in range(8)])
    diffs = []
    for _ in range(200):
        res = eng.step(np.zeros((8, 4, 2)))
        diffs.append(eng.measured_state[..., :2] - eng.robot_state[..., :2])
        c, sn = res.obs[..., OBS_INDEX["cos_theta"]], res.obs[..., OBS_INDEX["sin_theta"]]
        np.testing.assert_allclose(c * c + sn * sn, 1.0, atol=1e-6)
    d = np.array(diffs)
    assert abs(d.std() - s) < 0.003 and abs(d.mean()) < 0.003
    # rewards use the true state: they equal the noise-free engine's
    clean = Engine(make_config("paper"), 8)
    clean.reset([np.random.default_rng(i) for i in range(8)])
    for _ in range(200):
        ref = clean.step(np.zeros((8, 4, 2)))
    np.testing.assert_array_equal(ref.reward, res.reward)


def test_randomised_parameters_are_drawn_per_robot_reported_and_reproducible():
    rnd = DomainRandomisation(mass=(0.7, 1.3), inertia=(0.6, 1.4), wheel_radius=(0.95, 1.05), half_axle=(0.9, 1.1))
    env = parallel_env(randomisation=rnd)
    _, infos = env.reset(seed=7)
    nominal = env.config.robot
    for info in infos.values():
        f = dict(zip(PARAM_FACTOR_NAMES, info["param_factors"], strict=True))
        prm = dict(zip(ROBOT_PARAM_NAMES, info["robot_params"], strict=True))
        for name, (lo, hi) in [("mass", rnd.mass), ("inertia", rnd.inertia), ("half_axle", rnd.half_axle)]:
            assert lo <= f[name] <= hi
        assert prm["mass"] == pytest.approx(f["mass"] * (nominal.body_mass + 2 * nominal.wheel_mass))
        assert prm["wheel_radius"] == pytest.approx(f["wheel_radius"] * nominal.wheel_radius)
    assert len({float(info["param_factors"][0]) for info in infos.values()}) == 4
    _, again = env.reset(seed=7)
    assert [i["robot_params"].tolist() for i in again.values()] == [i["robot_params"].tolist() for i in infos.values()]
    _, other = env.reset(seed=8)
    assert [i["robot_params"].tolist() for i in other.values()] != [i["robot_params"].tolist() for i in infos.values()]
    _, _, _, _, step_infos = env.step({a: np.zeros(2) for a in env.agents})  # reported at every step too
    np.testing.assert_array_equal(step_infos["robot_1"]["robot_params"], other["robot_1"]["robot_params"])
    assert env.config.robot == nominal  # the nominal model a controller uses is untouched


def test_default_angles_are_valid_up_to_78_robots_and_64_robots_run():
    for n in range(3, 79):
        make_config("paper", n_robots=n)
    assert np.min(np.abs(np.cos(default_phi(64)))) > 0.04
    eng = Engine(make_config("large", n_robots=64), 2)
    eng.reset([np.random.default_rng(0), np.random.default_rng(1)])
    for _ in range(20):
        res = eng.step(np.ones((2, 64, 2)))
    assert np.all(np.isfinite(res.obs)) and res.obs.shape == (2, 64, 29)


@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"randomisation": DomainRandomisation}, "randomisation must be a DomainRandomisation"),
        ({"disturbances": Disturbance()}, "disturbances must be a tuple"),
        ({"disturbances": DisturbanceSpec((Disturbance(robots=(4,)),))}, r"disturbances\[0\].robots has index 4"),
        ({"slip": SlipSpec}, "slip must be a SlipSpec"),
        ({"friction_coefficient": 0.0}, "friction_coefficient must be None"),  # the deprecated field validates too
        ({"friction_coefficient": float("inf")}, "friction_coefficient"),
    ],
)
def test_invalid_robustness_settings_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        parallel_env(**kwargs)


@pytest.mark.parametrize(
    "make,match",
    [
        (lambda: DomainRandomisation(mass=(1.2, 0.8)), r"randomisation.mass must satisfy 0.1 <= low <= high <= 10.0"),
        (lambda: DomainRandomisation(inertia=(0.0, 1.0)), "randomisation.inertia"),
        (lambda: DomainRandomisation(half_axle=3.0), "must be a pair"),
        (lambda: ActuatorSpec(motor_time_constant=-0.1), "actuators.motor_time_constant must be a finite number >= 0"),
        (lambda: ActuatorSpec(control_delay=1.5), r"actuators.control_delay must be an integer in \[0, 1000\]"),
        (lambda: SensingSpec(position_noise=float("nan")), "sensing.position_noise"),
        (lambda: SensingSpec(message_drop_prob=1.0), r"message_drop_prob must be a probability in \[0, 1\)"),
        (lambda: SensingSpec(message_delay=-1), "sensing.message_delay"),
        (lambda: Disturbance(kind="ramp"), "Disturbance.kind must be one of"),
        (lambda: Disturbance(start=-1.0), "Disturbance.start"),
        (lambda: Disturbance(force=(1.0, float("inf"))), "Disturbance.force must be finite"),
        (lambda: Disturbance(duration=0.0), "Disturbance.duration"),
        (lambda: Disturbance(period=0.0), "Disturbance.period"),
    ],
)
def test_invalid_option_values_raise(make, match):
    with pytest.raises(ValueError, match=match):
        make()
