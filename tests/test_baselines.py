"""The synchronous controller: decentralised, convergent under saturation, and its sampled-data
stability boundary; the named policies."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

import baselines.policy
import evaluation
from baselines import POLICY_NAMES, make_policy
from baselines.gains import GAIN_PRESETS, SyncGains, ring_laplacian_max_eigenvalue, sampled_step_bound
from baselines.synchronous import REALISATIONS, SynchronousController
from evaluation import load_policy, register_policy_loader
from evaluation.metrics import episode_metrics
from evaluation.rollout import run_episodes
from sync_formation_env import Engine, make_config
from sync_formation_env.env import SyncFormationEnv
from sync_formation_env.errors import compute_errors
from sync_formation_env.formation import evaluate_formation
from sync_formation_env.observation import OBS_DIM, build_observation


def _observe(cfg, state: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Observations of robot states ``(B, N, 5)`` at times ``t`` (the engine's own pure functions)."""
    targets = evaluate_formation(cfg.formation, cfg.formation.resolve_phi(cfg.n_robots), t)
    return build_observation(state, targets, compute_errors(state, targets), t / cfg.horizon)


def test_controller_is_decentralised_over_the_ring():
    cfg = make_config("asymmetric", init_position_noise=0.3, init_heading_noise=0.5, torque_limit=1e4)
    eng = Engine(cfg, 2)
    res = eng.reset([np.random.default_rng(1), np.random.default_rng(2)])
    pa = make_policy("synchronous", cfg)
    pa.reset(2)
    for _ in range(40):  # a generic state with a non-zero integral
        res = eng.step(pa(res.obs))
    assert np.all(np.abs(pa.integral) > 0)
    pb = copy.deepcopy(pa)
    far = 3  # robot 0's ring neighbours are 4 and 1, robot 1's are 0 and 2: robot 3 is neither's
    moved = eng.robot_state.copy()
    moved[:, far, :3] += np.array([0.7, -0.4, 1.1])
    act_a = pa(_observe(cfg, eng.robot_state, eng.time))
    act_b = pb(_observe(cfg, moved, eng.time))
    np.testing.assert_array_equal(act_a[:, [0, 1]], act_b[:, [0, 1]])
    np.testing.assert_array_equal(pa.integral[:, [0, 1]], pb.integral[:, [0, 1]])
    for i in (2, 3, 4):  # the moved robot and its neighbours do react: the check can fail
        assert np.all(np.any(act_a[:, i] != act_b[:, i], axis=-1))


def test_paper_scenario_converges_with_the_default_torque_limit():
    cfg = make_config("paper")
    assert cfg.torque_limit == 50.0
    trace = run_episodes(cfg, make_policy("synchronous", cfg), seeds=[0])
    m = episode_metrics(trace)[0]
    assert m["terminated"] == 0.0
    assert m["peak_position_error"] > 0.1  # errors grow while the shape morphs ...
    assert m["final_position_error"] < 0.01  # ... and decay as the final shape is reached
    assert m["final_sync_error"] < 0.01
    assert m["saturated_fraction"] > 0.0  # the limit binds during the transient


def _peak_sync(dt: float, horizon: float = 2.0) -> float:
    cfg = make_config(
        "paper", dt=dt, horizon=horizon, torque_limit=math.inf, action_mode="physical",
        max_position_error=math.inf, init_position_noise=0.01,
    )  # fmt: skip
    pol = SynchronousController(cfg, GAIN_PRESETS["paper"], realisation="heading")  # the paper's law
    eng = Engine(cfg, 1)
    res = eng.reset([np.random.default_rng(0)])
    pol.reset(1)
    peak = 0.0
    for _ in range(cfg.max_steps):
        res = eng.step(pol(res.obs))
        peak = max(peak, float(np.abs(res.errors.sync).max()))
        if res.terminated[0]:
            return math.inf
    return peak


def test_paper_gains_stability_boundary_on_both_sides():
    bound = sampled_step_bound(GAIN_PRESETS["paper"], 4)
    assert bound == pytest.approx(2.0 / (4.0 * 250.0))
    assert _peak_sync(0.0020) < 0.1  # stable just below the measured boundary (0.0021-0.0022 s)
    assert _peak_sync(0.0025) > 1.0  # unstable just above it: the 1 cm initial mismatch grows


def test_default_gains_are_inside_the_sampled_bound_at_the_default_step():
    cfg = make_config("paper")
    assert cfg.control_dt <= 0.5 * sampled_step_bound(GAIN_PRESETS["default"], cfg.n_robots)
    assert cfg.control_dt > sampled_step_bound(GAIN_PRESETS["paper"], cfg.n_robots)
    assert ring_laplacian_max_eigenvalue(4) == pytest.approx(4.0)
    assert ring_laplacian_max_eigenvalue(5) == pytest.approx(2 - 2 * math.cos(4 * math.pi / 5))


@pytest.mark.parametrize("name", POLICY_NAMES)
def test_every_named_policy_acts_in_the_action_box(name):
    from baselines import VELOCITY_POLICY_NAMES

    interface = "velocity" if name in VELOCITY_POLICY_NAMES else "torque"
    cfg = make_config("asymmetric", init_position_noise=0.2, action_interface=interface)
    pol = make_policy(name, cfg)
    eng = Engine(cfg, 3)
    res = eng.reset([np.random.default_rng(i) for i in range(3)])
    pol.reset(3)
    for _ in range(5):
        act = pol(res.obs)
        assert act.shape == (3, cfg.n_robots, 2) and act.dtype == np.float32
        assert np.all(np.abs(act) <= 1.0)
        res = eng.step(act)


def test_policy_names_cover_realisations_and_gain_presets():
    for real in REALISATIONS:
        for preset in GAIN_PRESETS:
            cfg = make_config("paper")
            pol = make_policy(f"synchronous-{real}-{preset}", cfg)
            assert pol.realisation == real and pol.gains == GAIN_PRESETS[preset]
            unc = make_policy(f"uncoupled-{real}-{preset}", cfg)
            assert unc.gains.beta == (0.0, 0.0) and unc.gains.k_sync == (0.0, 0.0)
            assert unc.gains.lam == GAIN_PRESETS[preset].lam and unc.gains.k_r == GAIN_PRESETS[preset].k_r


def test_unknown_policy_and_model_files_fail_clearly(tmp_path):
    cfg = make_config("paper")
    with pytest.raises(ValueError, match="unknown policy 'nope'.*synchronous"):
        make_policy("nope", cfg)
    with pytest.raises(ValueError, match="synchronous-heading-nope"):
        load_policy("synchronous-heading-nope", cfg)
    model = tmp_path / "model.mdl"
    model.write_bytes(b"")
    with pytest.raises(ValueError, match="no loader for model files '.mdl'"):
        load_policy(str(model), cfg)
    register_policy_loader(".mdl", lambda path, config: make_policy("zero", config))
    try:
        assert isinstance(load_policy(str(model), cfg), baselines.policy.ZeroPolicy)
        with pytest.raises(ValueError, match="does not exist"):
            load_policy(str(tmp_path / "missing.mdl"), cfg)
    finally:
        evaluation.POLICY_LOADERS.pop(".mdl")
    bare = tmp_path / "bare" / "model.zip"  # a .zip without the trainer's config.json beside it
    bare.parent.mkdir()
    import zipfile

    with zipfile.ZipFile(bare, "w") as z:  # the members of a stable-baselines3 model, empty
        z.writestr("data", "{}")
        z.writestr("policy.pth", b"")
    with pytest.raises(ValueError, match="no config.json beside it"):
        load_policy(str(bare), cfg)


def test_reset_clears_only_the_chosen_environments_and_resizes():
    cfg = make_config("asymmetric", init_position_noise=0.2, torque_limit=1e4)
    pol = make_policy("synchronous", cfg)
    eng = Engine(cfg, 3)
    res = eng.reset([np.random.default_rng(i) for i in range(3)])
    pol.reset(3)
    for _ in range(10):
        res = eng.step(pol(res.obs))
    before = pol.integral.copy()
    assert np.all(np.abs(before).sum(axis=(1, 2)) > 0)
    pol.reset(3, env_ids=np.array([1]))
    np.testing.assert_array_equal(pol.integral[[0, 2]], before[[0, 2]])
    np.testing.assert_array_equal(pol.integral[1], 0.0)
    pol.reset(5)
    assert pol.integral.shape == (5, cfg.n_robots, 2) and not pol.integral.any()
    with pytest.raises(ValueError, match="env_ids"):
        pol.reset(5, env_ids=np.array([7]))


def test_bad_inputs_raise_value_errors():
    cfg = make_config("paper")
    pol = make_policy("synchronous", cfg)
    with pytest.raises(ValueError, match="shape"):
        pol(np.zeros((2, 3, OBS_DIM), np.float32))
    obs = np.zeros((1, 4, OBS_DIM), np.float32)
    obs[0, 0, 0] = np.nan
    with pytest.raises(ValueError, match="finite"):
        pol(obs)
    with pytest.raises(ValueError, match="SyncGains.beta"):
        SyncGains(beta=(-1.0, 0.0))
    with pytest.raises(ValueError, match="SyncGains.lam"):
        SyncGains(lam=(0.0, 1.0))
    with pytest.raises(ValueError, match="realisation"):
        SynchronousController(cfg, realisation="magic")
    with pytest.raises(ValueError, match="hold_radius"):
        SynchronousController(cfg, hold_radius=0.0)


def test_saturation_keeps_the_steering_part():
    torque = np.array([[[80.0, 20.0], [-10.0, 70.0], [30.0, 10.0]]])
    out, cut = SynchronousController._limit(torque, 50.0)
    assert np.all(np.abs(out) <= 50.0 + 1e-12)
    np.testing.assert_allclose(out[0, 0, 0] - out[0, 0, 1], 60.0)  # τ_R − τ_L kept
    np.testing.assert_allclose(out[0, 1, 0] - out[0, 1, 1], -80.0)
    np.testing.assert_array_equal(out[0, 2], torque[0, 2])
    assert cut.tolist() == [[True, True, False]]


def test_engine_seeding_equals_the_pettingzoo_reset_stream():
    cfg = make_config("asymmetric", init_position_noise=0.3, init_heading_noise=0.4)
    seeds = [4, 11]
    trace = run_episodes(cfg, make_policy("synchronous", cfg), seeds, max_steps=25)
    for j, seed in enumerate(seeds):
        env = SyncFormationEnv(scenario=cfg)
        obs, infos = env.reset(seed=seed)
        pol = make_policy("synchronous", cfg)
        pol.reset(1)
        pos = [np.stack([infos[a]["pose"][:2] for a in env.possible_agents])]
        for _ in range(25):
            act = pol(np.stack([obs[a] for a in env.possible_agents])[None])[0]
            obs, _, _, _, infos = env.step({a: act[i] for i, a in enumerate(env.possible_agents)})
            pos.append(np.stack([infos[a]["pose"][:2] for a in env.possible_agents]))
        np.testing.assert_allclose(np.stack(pos), trace.position[:, j], atol=1e-12)


def _point_mass_peak_sync(gains: SyncGains) -> float:
    """The law on holonomic point masses (``m q̈ = f``, exact ZOH), observed through the env's own
    observation builder, on the asymmetric preset; returns the peak ‖ε‖ over 6 s."""
    cfg = make_config("asymmetric")
    pol = SynchronousController(cfg, gains)
    pol.reset(1)
    phi = cfg.formation.resolve_phi(cfg.n_robots)
    q = evaluate_formation(cfg.formation, phi, np.zeros(1)).q.copy()
    qd = np.zeros_like(q)
    peak = 0.0
    for k in range(1200):
        t = np.array([k * cfg.dt])
        state = np.zeros((1, cfg.n_robots, 5))
        state[..., :2] = q
        state[..., 2] = np.arctan2(qd[..., 1], qd[..., 0])  # heading along the velocity: q̇ = v h
        state[..., 3] = np.hypot(qd[..., 0], qd[..., 1])
        obs = _observe(cfg, state, t).astype(np.float64)
        f, d_sync = pol.desired_force(obs)
        pol.integral += cfg.dt * d_sync
        a = f / pol._m
        q, qd = q + cfg.dt * qd + 0.5 * cfg.dt**2 * a, qd + cfg.dt * a
        targets = evaluate_formation(cfg.formation, phi, t)
        peak = max(peak, float(np.linalg.norm(compute_errors(state, targets).sync, axis=-1).max()))
    return peak


def test_the_law_synchronises_a_holonomic_team():
    """The coupling itself pays on the asymmetric formation when the force can be applied in full."""
    coupled = _point_mass_peak_sync(GAIN_PRESETS["default"])
    alone = _point_mass_peak_sync(GAIN_PRESETS["default"].uncoupled())
    assert coupled < alone / 3.0


def test_controller_settings_are_one_validated_serialisable_object():
    import math as _m

    from baselines.controller_settings import ControllerSettings

    cfg = make_config("paper")
    s = ControllerSettings(realisation="heading", coupling_bound=0.5)
    assert ControllerSettings.from_dict(s.to_dict()) == s
    assert ControllerSettings().to_dict()["coupling_bound"] is None  # inf as JSON null
    assert ControllerSettings.from_dict(ControllerSettings().to_dict()).coupling_bound == _m.inf
    a = SynchronousController(cfg, settings=s)
    b = SynchronousController(cfg, realisation="heading", coupling_bound=0.5)  # the loose keywords still work
    assert a.settings == b.settings and a.settings.steering_feedforward is True  # resolved for 'heading'
    for bad, msg in (({"hold_radius": 0.0}, "hold_radius"), ({"reverse": 2}, "reverse"),
                     ({"saturation": "clip"}, "saturation"), ({"integral_leak": True}, "integral_leak")):  # fmt: skip
        with pytest.raises(ValueError, match=msg):
            ControllerSettings(**bad)
    with pytest.raises(ValueError, match="unknown controller setting"):
        ControllerSettings.from_dict({"gain": 1})
    with pytest.raises(ValueError, match="not beside it"):
        SynchronousController(cfg, settings=s, reverse=False)
    with pytest.raises(ValueError, match="1/control_dt"):
        SynchronousController(cfg, integral_leak=500.0)


def test_evaluation_summary_records_the_controller_that_ran(tmp_path):
    import json as _json

    from evaluation.evaluate import main as evaluate_main

    evaluate_main(["--policy", "uncoupled", "zero", "--seeds", "1", "--steps", "3", "--no-figures", "--no-progress",
                   "--out", str(tmp_path / "r")])  # fmt: skip
    rows = _json.loads((tmp_path / "r" / "summary.json").read_text())
    ctl = rows[0]["controller"]
    assert ctl["settings"]["realisation"] == "heading_scaled" and ctl["gains"]["k_sync"] == [0.0, 0.0]
    assert "controller" not in rows[1]  # zero torques: no controller


@pytest.mark.parametrize(
    "build, match",
    [
        (lambda: SyncGains(k_p=True), "SyncGains.k_p must be finite and > 0"),
        (lambda: SyncGains(k_v=float("inf")), "SyncGains.k_v must be finite and > 0"),
    ],
)
def test_gains_refuse_a_bool_or_an_infinite_number(build, match):
    with pytest.raises(ValueError, match=match):
        build()


@pytest.mark.parametrize(
    "kwargs, match", [({"settle_tol": True}, "settle_tol"), ({"startup_time": -1.0}, "startup_time")]
)
def test_metrics_refuse_a_bool_or_a_negative_time(kwargs, match):
    cfg = make_config("paper", horizon=0.05)
    trace = run_episodes(cfg, make_policy("zero", cfg), [0])
    with pytest.raises(ValueError, match=match):
        episode_metrics(trace, **kwargs)
