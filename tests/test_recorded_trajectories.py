"""Recorded trajectories: the environment reproduces them — bit for bit where the recording was made, to rounding elsewhere.

Each configuration of :data:`CASES` (every robustness option, both integrators, a frame skip, the
velocity interface, both reward kinds, ``B = 1`` and ``B > 1``, the PettingZoo face, the synchronous
controller in the loop) is run for a fixed number of steps with fixed actions, and every array it
returns — observations, rewards, end flags, the numeric infos and the physical state — is compared
against the recording in ``tests/data/recorded_trajectories.json``: shape and dtype always; the exact
bytes (sha256) of every discrete array (end flags, termination reasons, reset masks); and for floating-point
arrays either their exact bytes or, where those differ, their sum, their summed magnitude and
:data:`PROBES` values at fixed positions to within :data:`RTOL` of their magnitude (plus :data:`ATOL`).
NumPy's vectorised math differs in the last bits between CPUs (AVX-512 and AVX2 paths, measured: relative
differences of at most 5e-16 in the sums, on quantities such as position errors whose values cancel to
1e-13), so bytes only reproduce on the kind of CPU they were recorded on; a change of behaviour moves
results by far more than rounding. A mismatch names each array that changed and its sum then and now. ``--record --arrays DIR`` also writes the arrays themselves (``.npz``) for a step-by-step diff. A refactor that
keeps behaviour must keep these; a change that alters behaviour on purpose records them again with

    python tests/test_recorded_trajectories.py --record

and says why in its commit (a task's behaviour changing also needs a new task version: ``test_tasks.py``).
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from sync_formation_env.actuators import ActuatorSpec
from sync_formation_env.config import EnvConfig, RewardWeights
from sync_formation_env.disturbances import Disturbance
from sync_formation_env.scenarios import make_config
from sync_formation_env.sensing import SensingSpec

DATA = Path(__file__).resolve().parent / "data" / "recorded_trajectories.json"
#: infos compared (numeric arrays of the batched face); ``episode`` and ``final_observation`` are covered by
#: the rewards and observations
INFO_FIELDS = ("pose", "velocity", "wheel_torque", "position_error", "sync_error", "desired_position",
               "lagrange_multipliers", "reward_position", "reward_sync", "reward_effort", "lateral_velocity",
               "slipping", "robot_params", "param_factors", "time", "termination_reason", "reset_mask")  # fmt: skip

_PUSHES = (
    Disturbance(kind="impulse", start=0.1, force=(0.0, 4000.0), robots=(0,)),
    Disturbance(kind="step", start=0.2, force=(60.0, 0.0), duration=0.2, robots=(2,)),
    Disturbance(kind="periodic", start=0.05, torque=20.0, duration=1.0, period=0.1, robots=(1,)),
)


def _cfg(base: str = "paper", **kw) -> Callable[[], EnvConfig]:
    return lambda: EnvConfig.from_kwargs(make_config(base), **kw)


#: name -> (config factory, number of environments, steps, actions: "random" | "synchronous" | "parallel")
CASES: dict[str, tuple[Callable[[], EnvConfig], int, int, str]] = {
    "paper_rk4_B1": (_cfg(), 1, 120, "random"),
    "paper_rk4_B3_synchronous": (_cfg(), 3, 120, "synchronous"),
    "paper_euler_B2": (_cfg(integrator="euler"), 2, 120, "random"),
    "paper_frame_skip10_B2": (_cfg(frame_skip=10), 2, 40, "random"),
    "paper_velocity_50ms_B2": (_cfg(action_interface="velocity", frame_skip=10), 2, 40, "random"),
    "paper_quadratic_reward_B2": (_cfg(reward=RewardWeights()), 2, 120, "random"),
    "mismatch_randomization_B3": (_cfg("mismatch"), 3, 120, "synchronous"),
    "noisy_sensing_messages_B3": (_cfg("noisy"), 3, 120, "synchronous"),
    "slippery_slip_pushes_B2": (_cfg("slippery", disturbances=_PUSHES), 2, 120, "random"),
    "actuator_lag_delay_B2": (
        _cfg(actuators=ActuatorSpec(motor_time_constant=0.02, control_delay=3)),
        2,
        120,
        "synchronous",
    ),  # fmt: skip
    "all_options_B4_autoreset": (
        _cfg(
            "slippery",
            disturbances=_PUSHES,
            actuators=ActuatorSpec(motor_time_constant=0.01, control_delay=2),
            sensing=SensingSpec(
                position_noise=0.01,
                heading_noise=0.01,
                speed_noise=0.02,
                yaw_rate_noise=0.02,
                message_delay=2,
                message_drop_prob=0.3,
            ),
            randomization=make_config("mismatch").randomization,
            max_position_error=0.3,
        ),
        4,
        160,
        "random",
    ),  # fmt: skip
    "noisy_parallel_env": (_cfg("noisy"), 1, 120, "parallel"),  # built by scenario name
}
SEED = 17


def _batched(name: str) -> dict[str, np.ndarray]:
    from baselines import make_policy
    from sync_formation_env.vector import BatchedEnv

    factory, b, steps, actions = CASES[name]
    cfg = factory()
    env = BatchedEnv(b, cfg)
    obs, info = env.reset(seed=[SEED + k for k in range(b)])
    rng = np.random.default_rng(SEED)
    policy = make_policy("synchronous", cfg) if actions == "synchronous" else None
    if policy is not None:
        policy.reset(b)
    rec: dict[str, list[np.ndarray]] = {"obs": [obs], "state": [env.state()]}
    for _ in range(steps):
        if policy is None:
            a = rng.uniform(-1, 1, (b, cfg.n_robots, 2)).astype(np.float32)
        else:
            a = policy(obs)
        obs, rew, term, trunc, info = env.step(a)
        for key, val in (("obs", obs), ("reward", rew), ("terminated", term), ("truncated", trunc),
                         ("state", env.state()), *((k, info[k]) for k in INFO_FIELDS)):  # fmt: skip
            rec.setdefault(key, []).append(np.asarray(val))
    return {k: np.stack(v) for k, v in rec.items()}


def _parallel(name: str) -> dict[str, np.ndarray]:
    from sync_formation_env import parallel_env

    factory, _, steps, _ = CASES[name]
    env = parallel_env(scenario="noisy")
    obs, _ = env.reset(seed=SEED)
    rng = np.random.default_rng(SEED)
    rec: dict[str, list[np.ndarray]] = {"obs": [np.stack([obs[a] for a in env.possible_agents])]}
    for _ in range(steps):
        act = {a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents}
        obs, rew, term, trunc, infos = env.step(act)
        agents = env.possible_agents
        rec["obs"].append(np.stack([obs[a] for a in agents]))
        rec.setdefault("reward", []).append(np.array([rew[a] for a in agents]))
        rec.setdefault("end", []).append(np.array([[term[a], trunc[a]] for a in agents]))
        for k in ("position_error", "sync_error", "wheel_torque", "pose"):
            rec.setdefault(k, []).append(np.stack([np.asarray(infos[a][k]) for a in agents]))
        if not env.agents:
            break
    return {k: np.stack(v) for k, v in rec.items()}


def record_case(name: str) -> dict[str, np.ndarray]:
    """The arrays of one case, as recorded."""
    return _parallel(name) if CASES[name][3] == "parallel" else _batched(name)


#: values recorded per floating-point array, at evenly spaced positions of the flattened array
PROBES = 64
#: tolerance of a floating-point array whose bytes differ: relative to its magnitude, and absolute (per element)
RTOL, ATOL = 1e-9, 1e-12


def _step_norms(a: np.ndarray) -> list[float | None]:
    """The L2 norm of each step's entries (the first axis) of a floating-point array (``None`` for a non-finite one)."""
    if a.dtype.kind != "f" or a.ndim == 0 or a.shape[0] == 0:
        return []
    rows = np.asarray(a, dtype=np.float64).reshape(a.shape[0], -1)
    with np.errstate(over="ignore", invalid="ignore"):
        n = np.sqrt(np.nansum(rows * rows, axis=1))
    return [float(v) if math.isfinite(v) else None for v in n]


def digest(a: np.ndarray) -> dict[str, Any]:
    """What is recorded of one array: its exact bytes (sha256), shape, dtype, sum and summed magnitude,
    :data:`PROBES` of its values (``None`` for NaN) at evenly spaced positions, and the norm of every step (so that
    a change at one step, which sums and probes might miss, cannot pass)."""
    a = np.ascontiguousarray(a)
    x = a.astype(np.float64).ravel() if a.dtype.kind in "fbiu" else np.zeros(0)
    idx = np.unique(np.linspace(0, x.size - 1, min(PROBES, x.size)).round().astype(int)) if x.size else []
    return {"sha256": hashlib.sha256(a.tobytes()).hexdigest(), "shape": list(a.shape), "dtype": a.dtype.str,
            "sum": float(np.nansum(x)), "abs_sum": float(np.nansum(np.abs(x))),
            "probe": [None if math.isnan(v) else float(v) for v in x[idx]], "step_norm": _step_norms(a)}  # fmt: skip


def _same(now: dict[str, Any], want: dict[str, Any]) -> bool:
    """Whether an array reproduces its recording: same shape and dtype, and the same bytes — or, for a
    floating-point array, sums and probe values within rounding (module docstring)."""
    if now["shape"] != want["shape"] or now["dtype"] != want["dtype"]:
        return False
    if now["sha256"] == want["sha256"]:
        return True
    if np.dtype(want["dtype"]).kind != "f" or not math.isfinite(want["abs_sum"]):
        return False  # discrete outcomes, and arrays with infinities, must be identical
    n = math.prod(want["shape"])
    if not math.isclose(now["sum"], want["sum"], rel_tol=0.0, abs_tol=RTOL * want["abs_sum"] + ATOL * n):
        return False
    if not math.isclose(now["abs_sum"], want["abs_sum"], rel_tol=RTOL, abs_tol=ATOL * n):
        return False
    a = np.array([np.nan if v is None else v for v in now["probe"]], dtype=float)
    b = np.array([np.nan if v is None else v for v in want["probe"]], dtype=float)
    if a.shape != b.shape or not np.allclose(a, b, rtol=RTOL, atol=ATOL, equal_nan=True):
        return False
    s_now = np.array([np.nan if v is None else v for v in now.get("step_norm", [])], dtype=float)
    s_want = np.array([np.nan if v is None else v for v in want.get("step_norm", [])], dtype=float)
    width = math.prod(want["shape"][1:]) if len(want["shape"]) > 1 else 1
    return s_now.shape == s_want.shape and bool(
        np.allclose(s_now, s_want, rtol=RTOL, atol=ATOL * math.sqrt(width), equal_nan=True)
    )


def _recorded() -> dict[str, dict[str, dict[str, object]]]:
    if not DATA.is_file():
        pytest.fail(f"{DATA.name} is missing: run `python tests/test_recorded_trajectories.py --record`")
    return json.loads(DATA.read_text())


def test_there_are_enough_cases_and_each_is_recorded():
    assert len(CASES) >= 10
    assert set(_recorded()) == set(CASES)


@pytest.mark.parametrize("name", sorted(CASES))
def test_recorded_trajectory_is_reproduced(name):
    want = _recorded()[name]
    now = {k: digest(v) for k, v in record_case(name).items()}
    assert set(now) == set(want), f"{name}: arrays {sorted(now)} vs recorded {sorted(want)}"
    changed = [f"{k} (sum {want[k]['sum']!r} -> {now[k]['sum']!r}, shape {want[k]['shape']} -> {now[k]['shape']})"
               for k in sorted(want) if not _same(now[k], want[k])]  # fmt: skip
    assert not changed, f"{name}: not reproduced: " + "; ".join(changed)


def test_the_rounding_tolerance_still_catches_a_change_of_behaviour():
    """A negative control: a small physical change — the robots' bodies 0.1 % heavier — is far outside the
    tolerance that lets last-bit differences between CPUs through, and one flipped bit of a float is inside it."""
    arrays = record_case("paper_rk4_B1")
    want = {k: digest(v) for k, v in arrays.items()}
    nudged = arrays["position_error"].copy()
    nudged.view(np.uint64).flat[7] ^= 1  # the last bit of one value
    assert _same(digest(nudged), want["position_error"])
    base = make_config("paper")
    heavier = dataclasses.replace(base.robot, body_mass=base.robot.body_mass * 1.001)
    CASES["_heavier"] = (_cfg(robot=heavier), 1, 120, "random")
    try:
        moved = record_case("_heavier")
    finally:
        del CASES["_heavier"]
    assert not _same(digest(moved["pose"]), want["pose"])
    assert not _same(digest(moved["position_error"]), want["position_error"])


def test_a_change_at_one_step_that_sums_and_probes_miss_is_caught():
    """A localised change — one value of one step moved by half the sums' tolerance, away from every probe — passes
    the sums and the probes; the per-step norms catch it."""
    arrays = record_case("paper_rk4_B1")
    a = arrays["position_error"]
    want = digest(a)
    x = a.astype(np.float64).ravel()
    probes = set(np.unique(np.linspace(0, x.size - 1, min(PROBES, x.size)).round().astype(int)).tolist())
    k = next(i for i in range(x.size // 2, x.size) if i not in probes and abs(x[i]) > 1e-3)
    changed = a.copy()
    changed.flat[k] += 0.5 * RTOL * want["abs_sum"]
    now = digest(changed)
    without_steps = {**now, "step_norm": []}
    assert _same(without_steps, {**want, "step_norm": []})  # the sums and probes alone let it through
    assert not _same(now, want)


def test_the_cases_exercise_what_they_name():
    slip = record_case("slippery_slip_pushes_B2")
    assert np.any(slip["slipping"]), "the slip case never slips"
    every = record_case("all_options_B4_autoreset")
    assert np.any(every["reset_mask"][:-1]), "the auto-reset case never resets"
    assert record_case("paper_rk4_B1")["obs"].shape[1] == 1
    assert not math.isclose(float(np.ptp(record_case("mismatch_randomization_B3")["param_factors"])), 0.0)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description="Record the trajectories that the test reproduces.")
    p.add_argument("--record", action="store_true", help=f"write tests/data/{DATA.name}")
    p.add_argument("--arrays", default="", help="also write each case's arrays to <ARRAYS>/<case>.npz")
    args = p.parse_args(argv)
    if not args.record:
        p.error("pass --record to write the recording")
    DATA.parent.mkdir(exist_ok=True)
    out: dict[str, dict[str, dict[str, object]]] = {}
    for name in CASES:
        arrays = record_case(name)
        out[name] = {k: digest(v) for k, v in arrays.items()}
        if args.arrays:
            Path(args.arrays).mkdir(parents=True, exist_ok=True)
            np.savez_compressed(Path(args.arrays) / f"{name}.npz", **arrays)
    DATA.write_text(json.dumps(out, indent=1, sort_keys=True) + "\n")
    print(f"tests/data/{DATA.name}: {len(CASES)} cases")


if __name__ == "__main__":
    main()
