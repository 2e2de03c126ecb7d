"""The heading-reversal symmetry (sync_formation_env.symmetry) holds on the tasks' physics, step by step."""

from __future__ import annotations

import numpy as np
import pytest

from sync_formation_env.engine import Engine
from sync_formation_env.observation import OBS_DIM, OBS_NAMES
from sync_formation_env.symmetry import (
    MIRROR_FLIPPED_OBSERVATIONS,
    mirror_action,
    mirror_action_matrix,
    mirror_observation,
    mirror_observation_signs,
    mirror_state,
)
from sync_formation_env.tasks import make_task

# noisy-* draws sensor noise (symmetric in distribution only, not draw by draw): not compared step by step
TASKS = ("paper-vel-50ms-v0", "paper-torque-5ms-v0", "mismatch-torque-5ms-v0", "slippery-torque-5ms-v0")


def _pair(task_id: str, seed: int) -> tuple[Engine, Engine, str]:
    cfg = make_task(task_id).config
    a, b = Engine(cfg, 2), Engine(cfg, 2)
    for e in (a, b):
        e.reset([np.random.default_rng(seed), np.random.default_rng(seed + 1)])
    return a, b, cfg.action_interface


@pytest.mark.parametrize("task_id", TASKS)
def test_mirrored_robots_move_alike_and_observe_the_mirrored_observation(task_id: str) -> None:
    a, b, interface = _pair(task_id, 3)
    rng = np.random.default_rng(0)
    for _ in range(5):  # a generic state: moving, turned, (slippery) skidding
        a.step(rng.uniform(-1, 1, size=(2, a.n_robots, 2)))
    b.robot_state[...] = mirror_state(a.robot_state)
    b.lateral_velocity[...] = -a.lateral_velocity  # the lateral velocity is along the left normal, which turns round
    b.params = a.params  # the same (possibly randomised) robots
    b.step_count[...] = a.step_count  # the same instant of the formation schedule
    for _ in range(20):
        act = rng.uniform(-1, 1, size=(2, a.n_robots, 2))
        ra, rb = a.step(act), b.step(mirror_action(act, interface))
        np.testing.assert_allclose(rb.obs, mirror_observation(ra.obs), atol=2e-5)
        np.testing.assert_allclose(rb.reward, ra.reward, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(b.robot_state[..., :2], a.robot_state[..., :2], atol=1e-9)
        np.testing.assert_allclose(b.robot_state[..., 3], -a.robot_state[..., 3], atol=1e-9)
        np.testing.assert_allclose(np.cos(b.robot_state[..., 2]), -np.cos(a.robot_state[..., 2]), atol=1e-9)


def test_a_robot_that_is_not_turned_round_does_not_move_alike() -> None:
    """The check above can fail: the unmirrored action on the mirrored state drives the robots apart."""
    a, b, _ = _pair("paper-vel-50ms-v0", 3)
    b.robot_state[...] = mirror_state(a.robot_state)
    act = np.tile([0.5, 0.2], (2, a.n_robots, 1))
    for _ in range(5):
        ra, rb = a.step(act), b.step(act)
    assert np.max(np.abs(b.robot_state[..., :2] - a.robot_state[..., :2])) > 0.1
    assert not np.allclose(rb.obs, mirror_observation(ra.obs), atol=1e-3)


def test_the_maps_are_their_own_inverses_and_name_the_flipped_columns() -> None:
    signs = mirror_observation_signs()
    assert signs.shape == (OBS_DIM,)
    assert {OBS_NAMES[i] for i in np.flatnonzero(signs < 0)} == set(MIRROR_FLIPPED_OBSERVATIONS)
    for interface in ("velocity", "torque"):
        m = mirror_action_matrix(interface)
        np.testing.assert_array_equal(m @ m, np.eye(2))
    np.testing.assert_array_equal(mirror_action([[1.0, 2.0]], "torque"), [[-2.0, -1.0]])
    np.testing.assert_array_equal(mirror_action([[1.0, 2.0]], "velocity"), [[-1.0, 2.0]])
    s = np.array([[0.1, 0.2, 3.0, 0.5, -0.3]])
    twice = mirror_state(mirror_state(s))
    np.testing.assert_allclose(twice[..., [0, 1, 3, 4]], s[..., [0, 1, 3, 4]])
    assert np.cos(twice[0, 2] - s[0, 2]) == pytest.approx(1.0)
    assert -np.pi < mirror_state(s)[0, 2] <= np.pi


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda: mirror_action_matrix("wheels"), "interface must be one of"),
        (lambda: mirror_state(np.zeros((2, 4))), "5 entries"),
        (lambda: mirror_observation(np.zeros((2, 3))), f"{OBS_DIM} entries"),
        (lambda: mirror_action(np.zeros((2, 3)), "torque"), "2 entries"),
    ],
)
def test_bad_input_is_refused_by_name(call, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        call()
