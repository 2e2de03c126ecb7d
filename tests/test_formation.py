"""The super-ellipse formation and its analytic derivatives (SPEC §2)."""

import math

import numpy as np
import pytest

from sync_formation_env.formation import (
    CircleCentre,
    ExponentialApproach,
    FixedCentre,
    FormationSpec,
    LemniscateCentre,
    LineCentre,
    Sinusoid,
    evaluate_formation,
)
from sync_formation_env.scenarios import make_config

SPECS = {
    "paper": make_config("paper").formation,
    "asymmetric": make_config("asymmetric").formation,
    "moving": FormationSpec(
        power=Sinusoid(1.8, 0.7, 4.0, 0.3), a=Sinusoid(3.0, 0.5, 6.0), b=ExponentialApproach(2.0, 3.5, 2.0),
        centre=CircleCentre(2.0, 7.0, (1.0, -1.0)), phi=(0.3, 1.9, 2.9, 4.0, 5.5),
    ),
    "lemniscate": FormationSpec(centre=LemniscateCentre(3.0, 9.0), phi=None),
    "line": FormationSpec(centre=LineCentre((1.0, 2.0), (0.4, -0.3))),
}  # fmt: skip


def _phi(spec, n=4):
    return spec.resolve_phi(len(spec.phi) if spec.phi else n)


@pytest.mark.parametrize("name", SPECS)
def test_desired_positions_lie_on_the_curve(name):
    spec = SPECS[name]
    phi = _phi(spec)
    t = np.linspace(0, 10, 101)
    ft = evaluate_formation(spec, phi, t)
    rel = ft.q - ft.centre[:, None, :]
    a, b = ft.axes[:, 0][:, None], ft.axes[:, 1][:, None]
    m = ft.power[:, None]
    lhs = np.abs(rel[..., 0] / a) ** (2 / m) + np.abs(rel[..., 1] / b) ** (2 / m)
    np.testing.assert_allclose(lhs, 1.0, rtol=1e-10)
    # c_i (q_i^d − q_c) = (a, b) for every robot
    np.testing.assert_allclose(ft.c * rel, np.broadcast_to(ft.axes[:, None, :], rel.shape), rtol=1e-12)
    # robot i sits in the quadrant of its angle
    np.testing.assert_array_equal(np.sign(rel[0]), np.sign(np.stack([np.cos(phi), np.sin(phi)], -1)))


@pytest.mark.parametrize("name", SPECS)
def test_analytic_derivatives_match_finite_differences(name):
    spec = SPECS[name]
    phi = _phi(spec)
    t = np.linspace(0.05, 9.5, 40)
    h = 1e-5
    f0, fp, fm = (evaluate_formation(spec, phi, t + d) for d in (0.0, h, -h))
    for val, d1, d2 in (("q", "q_dot", "q_ddot"), ("c", "c_dot", "c_ddot")):
        x0, xp, xm = getattr(f0, val), getattr(fp, val), getattr(fm, val)
        scale1 = max(1.0, np.abs(getattr(f0, d1)).max())
        scale2 = max(1.0, np.abs(getattr(f0, d2)).max())
        np.testing.assert_allclose(getattr(f0, d1), (xp - xm) / (2 * h), atol=1e-6 * scale1)
        np.testing.assert_allclose(getattr(f0, d2), (xp - 2 * x0 + xm) / h**2, atol=2e-3 * scale2)
        # and the second derivative is the derivative of the first
        np.testing.assert_allclose(getattr(f0, d2), (getattr(fp, d1) - getattr(fm, d1)) / (2 * h), atol=1e-6 * scale2)


def test_paper_schedule_values():
    spec = SPECS["paper"]
    m, md, _ = spec.power.evaluate(np.array([0.0, 1.0, 50.0]))
    np.testing.assert_allclose(m, [1.0, 3 - 2 / math.e, 3.0])
    assert md[0] == pytest.approx(2.0)
    ft = evaluate_formation(spec, spec.resolve_phi(4), np.array([0.0]))
    np.testing.assert_allclose(ft.q[0, 0], [3 / math.sqrt(2), 3 / math.sqrt(2)])
    np.testing.assert_allclose(np.degrees(spec.resolve_phi(4)), [45, 135, 225, 315])


@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"phi": (0.3, math.pi / 2, 2.0)}, "axis"),
        ({"phi": (0.3, 0.3, 2.0)}, "distinct"),
        ({"a": -1.0}, "a"),
        ({"power": Sinusoid(1.0, 1.5, 2.0)}, "power"),
        ({"centre": "origin"}, "centre"),
    ],
)
def test_invalid_formation_rejected(kwargs, match):
    with pytest.raises(ValueError, match=match):
        FormationSpec(**kwargs)


def test_fixed_centre_defaults_to_origin():
    p, pd, pdd = FixedCentre().evaluate(np.zeros(3))
    assert p.shape == (3, 2) and not p.any() and not pd.any() and not pdd.any()
