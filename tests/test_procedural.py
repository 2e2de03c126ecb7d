"""The procedural formation generator: deterministic per seed, within its ranges, disjoint splits."""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sync_formation_env import (
    TEST_FORMATION_SEEDS,
    TRAIN_FORMATION_SEEDS,
    CircleCentre,
    Constant,
    Engine,
    FixedCentre,
    FormationRanges,
    LineCentre,
    Sinusoid,
    formation_seeds,
    generate_formation,
    make_config,
)
from sync_formation_env.procedural import is_symmetric

SETTINGS = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
seeds = st.integers(0, 2**40)


def _within(value, pair, tol=1e-12):
    return pair[0] - tol <= value <= pair[1] + tol


def _brute_symmetric(phi, tol):
    """Independent check: any of the 7 non-identity maps of the square's group, or even spacing."""
    phi = np.asarray(phi)
    w = np.sort(np.mod(phi, 2 * math.pi))
    gaps = np.diff(np.append(w, w[0] + 2 * math.pi))
    if gaps.max() - gaps.min() <= tol:
        return True
    maps = [
        lambda p: -p,
        lambda p: math.pi - p,
        lambda p: p + math.pi,
        lambda p: p + math.pi / 2,
        lambda p: p - math.pi / 2,
        lambda p: math.pi / 2 - p,
        lambda p: -math.pi / 2 - p,
    ]
    for g in maps:
        img = np.sort(np.mod(g(phi), 2 * math.pi))
        # sets of distinct angles at least 2·tol apart match within tol iff some cyclic shift of the sorted
        # lists matches element-wise
        for k in range(phi.size):
            d = np.abs((np.roll(img, k) - w + math.pi) % (2 * math.pi) - math.pi)
            if d.max() <= tol:
                return True
    return False


@SETTINGS
@given(seed=seeds)
def test_deterministic_per_seed_and_independent_of_global_state(seed):
    np.random.seed(1)
    a = generate_formation(seed)
    np.random.seed(2)
    np.random.random(17)
    b = generate_formation(seed)
    assert a == b


def test_different_seeds_give_different_formations():
    forms = {repr(generate_formation(s).formation) for s in range(50)}
    assert len(forms) == 50


@SETTINGS
@given(seed=seeds, asym=st.booleans())
def test_every_draw_within_its_ranges(seed, asym):
    r = FormationRanges(asymmetric=asym)
    cfg = generate_formation(seed, r)
    f = cfg.formation
    assert r.n_robots[0] <= cfg.n_robots <= r.n_robots[1]
    phi = np.asarray(f.phi)
    assert phi.shape == (cfg.n_robots,)
    assert np.all(np.diff(phi) > 0) and 0 <= phi[0] and phi[-1] < 2 * math.pi  # sorted: the ring follows the curve
    wrapped = np.mod(phi, math.pi / 2)
    assert np.all(np.minimum(wrapped, math.pi / 2 - wrapped) >= r.axis_clearance - 1e-12)
    gaps = np.diff(np.append(phi, phi[0] + 2 * math.pi))
    assert gaps.min() >= r.min_angle_gap - 1e-12
    for name, sched in (("a", f.a), ("b", f.b)):
        pair = getattr(r, name)
        if isinstance(sched, Constant):
            assert _within(sched.value, pair)
        else:
            assert isinstance(sched, Sinusoid)
            assert _within(sched.mean, pair)
            assert _within(sched.amplitude / sched.mean, r.axis_variation)
            assert _within(sched.period, r.axis_period)
    assert _within(f.power.start, r.power_start)
    assert _within(f.power.final, r.power_final)
    assert _within(f.power.time_constant, r.power_time_constant)
    c = f.centre
    t = np.array([0.0, 1.3])
    p, v, _ = c.evaluate(t)
    np.testing.assert_allclose(p[0], 0.0, atol=1e-9)  # every path starts at the origin
    if isinstance(c, FixedCentre):
        assert "fixed" in r.centre_paths
    else:
        assert isinstance(c, (LineCentre, CircleCentre))
        assert ("line" if isinstance(c, LineCentre) else "circle") in r.centre_paths
        speed = np.linalg.norm(v, axis=-1)
        assert np.all([_within(s, r.centre_speed, 1e-9) for s in speed])
        if isinstance(c, CircleCentre):
            assert _within(c.radius, r.circle_radius)
    if asym:
        assert not _brute_symmetric(phi, r.symmetry_tolerance)


def test_all_centre_kinds_and_oscillations_occur():
    kinds, osc = set(), 0
    for s in range(60):
        f = generate_formation(s).formation
        kinds.add(type(f.centre).__name__)
        osc += isinstance(f.a, Sinusoid)
    assert kinds == {"FixedCentre", "LineCentre", "CircleCentre"}
    assert 0 < osc


@pytest.mark.parametrize("seed", [0, 1, 2, 1_000_000, 1_000_001])
def test_every_draw_constructs_the_engine_and_steps(seed):
    cfg = generate_formation(seed, FormationRanges(asymmetric=True), base=make_config("paper", horizon=0.1))
    eng = Engine(cfg, batch_size=2)
    out = eng.reset([np.random.default_rng(0), np.random.default_rng(1)])
    assert np.all(np.isfinite(out.obs))
    np.testing.assert_allclose(out.errors.e, 0.0, atol=1e-12)  # robots start on the initial curve
    for _ in range(cfg.max_steps):
        out = eng.step(np.full((2, cfg.n_robots, 2), 0.3))
        assert np.all(np.isfinite(out.obs)) and np.all(np.isfinite(out.reward))
    assert np.all(np.abs(out.errors.e) > 0)


@SETTINGS
@given(seed=seeds)
def test_draws_construct_a_valid_config(seed):
    cfg = generate_formation(seed, FormationRanges(n_robots=(3, 8), asymmetric=True))
    cfg.formation.resolve_phi(cfg.n_robots)  # raises if the angles were invalid


def test_base_settings_are_kept():
    base = make_config("mismatch", horizon=3.0)
    cfg = generate_formation(5, base=base)
    assert cfg.torque_limit == 30.0 and cfg.horizon == 3.0 and cfg.randomization == base.randomization
    assert generate_formation(5).torque_limit == make_config("paper").torque_limit


def test_train_and_test_seeds_are_disjoint():
    assert set(TRAIN_FORMATION_SEEDS).isdisjoint(TEST_FORMATION_SEEDS)
    assert max(TRAIN_FORMATION_SEEDS) < min(TEST_FORMATION_SEEDS)
    tr, te = formation_seeds("train", 100), formation_seeds("test", 100)
    assert not set(tr) & set(te)
    assert tr == tuple(range(100)) and te[0] == TEST_FORMATION_SEEDS[0]


def test_symmetry_test_on_known_sets():
    assert is_symmetric(make_config("paper").formation.phi)  # 45° + 90° i
    assert not is_symmetric(make_config("asymmetric").formation.phi)
    assert is_symmetric(np.radians([10, 100, 190, 280]) + 0.3)  # evenly spaced, any rotation
    assert is_symmetric(np.radians([30, 150, 210, 330]))  # mirror images in both axes, uneven gaps
    assert is_symmetric(np.radians([20, 70, 200, 250]))  # half turn
    assert is_symmetric(np.radians([20, 160, 270]))  # reflection in the y axis, uneven gaps
    assert not is_symmetric(np.radians([20, 75, 150, 230]))
    assert is_symmetric(np.radians([30, 150.0, 211, 330]), tolerance=0.1)  # within the tolerance
    assert not is_symmetric(np.radians([30, 150.0, 221, 330]), tolerance=0.1)


def test_asymmetric_draws_are_not_symmetric_and_default_draws_can_be():
    r = FormationRanges(n_robots=(4, 4), asymmetric=True)
    # about 5 % of unrestricted N = 4 draws are symmetric, so 100 draws would catch a generator that ignores the flag
    for s in range(100):
        assert not _brute_symmetric(generate_formation(s, r).formation.phi, r.symmetry_tolerance)
    # with very loose gap rules the unrestricted generator does produce symmetric sets sometimes
    loose = FormationRanges(n_robots=(4, 4), axis_clearance=0.7, min_angle_gap=0.1, symmetry_tolerance=0.1)
    assert any(is_symmetric(generate_formation(s, loose).formation.phi, 0.1) for s in range(200))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"n_robots": (2, 5)}, "n_robots"),
        ({"n_robots": (5, 4)}, "n_robots"),
        ({"n_robots": (4.0, 5)}, "n_robots"),
        ({"a": (0.0, 3.0)}, "a must be > 0"),
        ({"b": (3.0, 2.0)}, "FormationRanges.b"),
        ({"power_start": (float("nan"), 1.0)}, "power_start"),
        ({"axis_variation": (0.0, 1.5)}, "axis_variation"),
        ({"centre_paths": ("fixed", "spiral")}, "spiral"),
        ({"centre_paths": ()}, "centre_paths"),
        ({"centre_paths": "line"}, "centre_paths"),
        ({"axis_clearance": 0.0}, "axis_clearance"),
        ({"axis_clearance": 1.0}, "axis_clearance"),
        ({"min_angle_gap": 0.0}, "min_angle_gap"),
        ({"asymmetric": 1}, "asymmetric"),
        ({"symmetry_tolerance": -0.1}, "symmetry_tolerance"),
        ({"max_tries": 0}, "max_tries"),
        ({"n_robots": (20, 20)}, "do not fit"),
        ({"n_robots": (10, 10), "min_angle_gap": 0.6, "axis_clearance": 0.3}, "do not fit"),
    ],
)
def test_invalid_ranges_name_the_field(kwargs, match):
    with pytest.raises(ValueError, match=match):
        FormationRanges(**kwargs)


def test_invalid_arguments():
    with pytest.raises(ValueError, match="seed"):
        generate_formation(-1)
    with pytest.raises(ValueError, match="seed"):
        generate_formation(1.5)
    with pytest.raises(ValueError, match="ranges"):
        generate_formation(0, {"n_robots": (4, 4)})
    with pytest.raises(ValueError, match="base"):
        generate_formation(0, base="paper")
    with pytest.raises(ValueError, match="split"):
        formation_seeds("valid", 3)
    with pytest.raises(ValueError, match="count"):
        formation_seeds("test", 10**9)
    with pytest.raises(ValueError, match="no admissible angle set"):
        generate_formation(0, FormationRanges(n_robots=(8, 8), min_angle_gap=0.48, axis_clearance=0.3, max_tries=3))
