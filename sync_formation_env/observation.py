"""Observation and global-state layouts.

Each robot observes a flat float32 vector (:data:`OBS_NAMES`). Physical vectors (its position error,
the target's velocity and acceleration) are expressed in the robot's body frame — ``fwd`` along the
heading ``h = (cos θ, sin θ)``, ``lat`` along the left normal ``n = (−sin θ, cos θ)``. The
synchronisation errors and the coupling parameters live in the shape's frame (the world axes),
because ``c_i`` is diagonal there; ``cos θ``, ``sin θ`` are included so that a controller can rotate
between the two.

| index | name | meaning | unit |
|---|---|---|---|
| 0 | v | forward speed | m/s |
| 1 | omega | yaw rate | rad/s |
| 2, 3 | cos_theta, sin_theta | heading (world frame) | – |
| 4, 5 | e_fwd, e_lat | position error e_i = q_i^d − q_i, body frame | m |
| 6, 7 | e_dot_fwd, e_dot_lat | ė_i, body frame (rotated, not differentiated in the body frame) | m/s |
| 8, 9 | sync_x, sync_y | ε_i = c_i e_i − c_{i+1} e_{i+1} (shared with robot i+1), shape frame | m |
| 10, 11 | sync_prev_x, sync_prev_y | ε_{i−1} (shared with robot i−1), shape frame | m |
| 12, 13 | sync_dot_x, sync_dot_y | ε̇_i | m/s |
| 14, 15 | sync_prev_dot_x, sync_prev_dot_y | ε̇_{i−1} | m/s |
| 16, 17 | qd_dot_fwd, qd_dot_lat | target velocity q̇_i^d, body frame | m/s |
| 18, 19 | qd_ddot_fwd, qd_ddot_lat | target acceleration q̈_i^d, body frame | m/s² |
| 20, 21 | c_x, c_y | diagonal of c_i = A_i⁻¹ (|c| >= 1) | – |
| 22, 23 | c_dot_x, c_dot_y | diagonal of ċ_i | 1/s |
| 24, 25 | c_ddot_x, c_ddot_y | diagonal of c̈_i | 1/s² |
| 26 | shape_power | m(t) | – |
| 27 | shape_power_dot | ṁ(t) | 1/s |
| 28 | time_fraction | t / horizon, in [0, 1] | – |

The global state (:data:`state_names`) holds, per robot, ``x, y, cos θ, sin θ, v, ω, e_x, e_y,
ε_x, ε_y, q^d_x, q^d_y`` (world frame), then ``time_fraction, m, ṁ, centre_x, centre_y``.
"""

from __future__ import annotations

import numpy as np

from .dynamics import OMEGA, THETA, V, X, Y
from .errors import FormationErrors
from .formation import FormationTargets

__all__ = [
    "OBS_NAMES",
    "OBS_INDEX",
    "OBS_DIM",
    "OBS_SLICES",
    "obs_slice",
    "ROBOT_STATE_NAMES",
    "GLOBAL_STATE_NAMES",
    "state_names",
    "observation_bounds",
    "state_bounds",
    "build_observation",
    "build_state",
    "to_body",
    "from_body",
]

OBS_NAMES: tuple[str, ...] = (
    "v", "omega", "cos_theta", "sin_theta",
    "e_fwd", "e_lat", "e_dot_fwd", "e_dot_lat",
    "sync_x", "sync_y", "sync_prev_x", "sync_prev_y",
    "sync_dot_x", "sync_dot_y", "sync_prev_dot_x", "sync_prev_dot_y",
    "qd_dot_fwd", "qd_dot_lat", "qd_ddot_fwd", "qd_ddot_lat",
    "c_x", "c_y", "c_dot_x", "c_dot_y", "c_ddot_x", "c_ddot_y",
    "shape_power", "shape_power_dot", "time_fraction",
)  # fmt: skip
OBS_INDEX: dict[str, int] = {n: i for i, n in enumerate(OBS_NAMES)}
OBS_DIM = len(OBS_NAMES)


def obs_slice(first: str, last: str) -> slice:
    """The observation columns from ``first`` to ``last`` (both included), by name.

    :param first: name of the first column (:data:`OBS_NAMES`).
    :param last: name of the last column.
    :raises ValueError: an unknown name, or ``last`` before ``first``.
    """
    unknown = [n for n in (first, last) if n not in OBS_INDEX]
    if unknown:
        raise ValueError(f"unknown observation column(s) {unknown}; the columns are {OBS_NAMES}")
    if OBS_INDEX[last] < OBS_INDEX[first]:
        raise ValueError(f"observation column {last!r} comes before {first!r}")
    return slice(OBS_INDEX[first], OBS_INDEX[last] + 1)


#: named groups of observation columns, derived from :data:`OBS_INDEX` (the one place of the column numbers)
OBS_SLICES: dict[str, slice] = {
    "e": obs_slice("e_fwd", "e_lat"),
    "e_dot": obs_slice("e_dot_fwd", "e_dot_lat"),
    "sync": obs_slice("sync_x", "sync_prev_dot_y"),  # ε_i, ε_{i−1}, ε̇_i, ε̇_{i−1}: what neighbours share
    "qd_dot": obs_slice("qd_dot_fwd", "qd_dot_lat"),
    "qd_ddot": obs_slice("qd_ddot_fwd", "qd_ddot_lat"),
    "c": obs_slice("c_x", "c_y"),
    "c_dot": obs_slice("c_dot_x", "c_dot_y"),
    "c_ddot": obs_slice("c_ddot_x", "c_ddot_y"),
}
_I = OBS_INDEX
# (first column, world-frame vector rotated into the body frame) and (first column, shape-frame vector)
_BODY_PAIRS = tuple((_I[f"{n}_fwd"], _I[f"{n}_lat"]) for n in ("e", "e_dot", "qd_dot", "qd_ddot"))
_WORLD_PAIRS = tuple((_I[f"{n}_x"], _I[f"{n}_y"]) for n in ("sync", "sync_dot", "c", "c_dot", "c_ddot"))
# ε_{i−1} columns, each filled from the ε_i column of the previous robot
_RING_PREV = tuple((_I[f"sync{d}_{a}"], _I[f"sync_prev{d}_{a}"]) for d in ("", "_dot") for a in ("x", "y"))

ROBOT_STATE_NAMES = ("x", "y", "cos_theta", "sin_theta", "v", "omega", "e_x", "e_y", "sync_x", "sync_y", "qd_x", "qd_y")
GLOBAL_STATE_NAMES = ("time_fraction", "shape_power", "shape_power_dot", "centre_x", "centre_y")


def state_names(n_robots: int) -> tuple[str, ...]:
    """Names of the global state's entries: ``robot_{i}/{name}`` then the global ones."""
    return tuple(f"robot_{i}/{n}" for i in range(n_robots) for n in ROBOT_STATE_NAMES) + GLOBAL_STATE_NAMES


def to_body(vec: np.ndarray, cos_t: np.ndarray, sin_t: np.ndarray) -> np.ndarray:
    """World-frame vectors ``(..., 2)`` into the body frame ``(fwd, lat)``."""
    out = np.empty_like(vec)
    out[..., 0] = cos_t * vec[..., 0] + sin_t * vec[..., 1]
    out[..., 1] = -sin_t * vec[..., 0] + cos_t * vec[..., 1]
    return out


def from_body(vec: np.ndarray, cos_t: np.ndarray, sin_t: np.ndarray) -> np.ndarray:
    """Body-frame vectors ``(fwd, lat)`` back into the world frame."""
    out = np.empty_like(vec)
    out[..., 0] = cos_t * vec[..., 0] - sin_t * vec[..., 1]
    out[..., 1] = sin_t * vec[..., 0] + cos_t * vec[..., 1]
    return out


def observation_bounds(power_bounds: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    """``(low, high)`` float32 arrays of shape ``(OBS_DIM,)``; ``±inf`` where nothing bounds a value."""
    low = np.full(OBS_DIM, -np.inf, dtype=np.float32)
    high = np.full(OBS_DIM, np.inf, dtype=np.float32)
    for n in ("cos_theta", "sin_theta"):
        low[OBS_INDEX[n]], high[OBS_INDEX[n]] = -1.0, 1.0
    low[OBS_INDEX["shape_power"]], high[OBS_INDEX["shape_power"]] = power_bounds
    low[OBS_INDEX["time_fraction"]], high[OBS_INDEX["time_fraction"]] = 0.0, 1.0
    return low, high


def state_bounds(n_robots: int, power_bounds: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    """``(low, high)`` float32 arrays for the global state."""
    names = state_names(n_robots)
    low = np.full(len(names), -np.inf, dtype=np.float32)
    high = np.full(len(names), np.inf, dtype=np.float32)
    for i, n in enumerate(names):
        if n.endswith("cos_theta") or n.endswith("sin_theta"):
            low[i], high[i] = -1.0, 1.0
        elif n == "time_fraction":
            low[i], high[i] = 0.0, 1.0
        elif n == "shape_power":
            low[i], high[i] = power_bounds
    return low, high


def _ring_prev_into(dst: np.ndarray, src: np.ndarray) -> None:
    """``dst[:, i] = src[:, i − 1 mod N]`` for contiguous ``(B, N)`` arrays (shift the flat array, fix the wrap)."""
    dst.reshape(-1)[1:] = src.reshape(-1)[:-1]
    dst[:, 0] = src[:, -1]


def build_observation(
    state: np.ndarray, targets: FormationTargets, err: FormationErrors, time_fraction: np.ndarray
) -> np.ndarray:
    """Per-robot observations, float32 of shape ``(B, N, OBS_DIM)``.

    The values are computed in float64 and rounded to float32 as they are stored, one contiguous
    ``(B, N)`` row per entry; a single transposing copy puts them into the ``(B, N, OBS_DIM)`` layout.
    """
    B, N = state.shape[:2]
    rows = np.empty((OBS_DIM, B, N), dtype=np.float32)
    cos_t = np.cos(state[..., THETA])
    sin_t = np.sin(state[..., THETA])
    neg_sin = -sin_t
    rows[_I["v"]] = state[..., V]
    rows[_I["omega"]] = state[..., OMEGA]
    rows[_I["cos_theta"]] = cos_t
    rows[_I["sin_theta"]] = sin_t
    t1, t2 = np.empty((B, N)), np.empty((B, N))
    body = (err.e, err.e_dot, targets.q_dot, targets.q_ddot)
    for (col, col_lat), vec in zip(_BODY_PAIRS, body, strict=True):
        vx, vy = vec[..., 0], vec[..., 1]  # to_body, row by row
        np.multiply(cos_t, vx, out=t1)
        t1 += np.multiply(sin_t, vy, out=t2)
        rows[col] = t1
        np.multiply(neg_sin, vx, out=t1)
        t1 += np.multiply(cos_t, vy, out=t2)
        rows[col_lat] = t1
    world = (err.sync, err.sync_dot, targets.c, targets.c_dot, targets.c_ddot)
    for (col_x, col_y), vec in zip(_WORLD_PAIRS, world, strict=True):
        rows[col_x] = vec[..., 0]
        rows[col_y] = vec[..., 1]
    for src, dst in _RING_PREV:
        _ring_prev_into(rows[dst], rows[src])
    rows[_I["shape_power"]] = targets.power[:, None]
    rows[_I["shape_power_dot"]] = targets.power_dot[:, None]
    rows[_I["time_fraction"]] = np.asarray(time_fraction)[:, None]
    obs = np.empty((B, N, OBS_DIM), dtype=np.float32)
    obs[...] = rows.transpose(1, 2, 0)
    return obs


def build_state(
    state: np.ndarray, targets: FormationTargets, err: FormationErrors, time_fraction: np.ndarray
) -> np.ndarray:
    """Global state for centralised critics, float32 of shape ``(B, 12·N + 5)``."""
    B, N = state.shape[:2]
    per = np.empty((B, N, len(ROBOT_STATE_NAMES)), dtype=np.float64)
    per[..., 0] = state[..., X]
    per[..., 1] = state[..., Y]
    per[..., 2] = np.cos(state[..., THETA])
    per[..., 3] = np.sin(state[..., THETA])
    per[..., 4] = state[..., V]
    per[..., 5] = state[..., OMEGA]
    per[..., 6:8] = err.e
    per[..., 8:10] = err.sync
    per[..., 10:12] = targets.q
    glob = np.stack(
        [time_fraction, targets.power, targets.power_dot, targets.centre[:, 0], targets.centre[:, 1]], axis=-1
    )
    return np.concatenate([per.reshape(B, -1), glob], axis=-1).astype(np.float32)
