"""Episode metrics, defined once (the tables of docs/baseline.md use exactly these).

For each episode (one seed), over its valid instants ``t`` (until it ended) and robots ``i``:

| metric | definition | unit |
|---|---|---|
| ``rms_position_error`` | ``sqrt(mean_{t,i} ‖e_i(t)‖²)`` | m |
| ``peak_position_error`` | ``max_{t,i} ‖e_i(t)‖`` | m |
| ``final_position_error`` | mean over the last second (instants in ``(t_end − 1 s, t_end]``) of ``max_i ‖e_i(t)‖`` | m |
| ``rms_sync_error`` | ``sqrt(mean_{t,i} ‖ε_i(t)‖²)`` | m |
| ``peak_sync_error`` | ``max_{t,i} ‖ε_i(t)‖`` | m |
| ``final_sync_error`` | mean over the last second of ``max_i ‖ε_i(t)‖`` | m |
| ``rms_sync_error_after_startup`` | ``sqrt(mean_{t >= t_s, i} ‖ε_i(t)‖²)``, ``t_s`` = ``startup_time`` (default 1 s); NaN if the episode ended before ``t_s`` | m |
| ``peak_sync_error_after_startup`` | ``max_{t >= t_s, i} ‖ε_i(t)‖``; NaN if the episode ended before ``t_s`` | m |
| ``settling_time`` | first time from which ``max_i ‖e_i‖`` stays below ``settle_tol`` (5 cm) to the end; NaN if never | s |
| ``control_effort`` | RMS applied wheel torque, ``sqrt(mean_{t,i,wheel} τ²)`` over the steps | N·m |
| ``saturated_fraction`` | fraction of (step, robot, wheel) with ``|τ| >= τ_max`` | – |
| ``terminated`` | 1 if the episode ended early (error bound or non-finite state), else 0 | – |
| ``return`` | ``Σ_t mean_i r_i(t)``: the mean per-robot return | – |
| ``formation_cost`` | ``J = sqrt(mean ‖e_i‖² + w_ε·mean ‖ε_i‖²)`` over robots and the instants from the first event's start (whole episode without events); ``w_ε`` = ``sync_weight`` (default 1) | m |
| ``rms_position_error_after_event`` | ``sqrt(mean ‖e_i‖²)`` over the same window | m |
| ``rms_sync_error_after_event`` | ``sqrt(mean ‖ε_i‖²)`` over the same window | m |
| ``peak_sync_error_after_event`` | mean over the episode's events of ``max_i ‖ε_i‖`` from the event's start until the next one starts (or the episode ends); NaN without events | m |
| ``recovery_time`` | mean over the events that recover of the time from an event's end until ``max_i ‖ε_i‖ <= recovery_threshold`` (default 0.05 m); NaN if none recovers | s |
| ``unrecovered_events`` | events after whose end ``max_i ‖ε_i‖`` never came back under the threshold before the episode ended | – |
| ``closest_approach`` | ``min_{t, i<j} ‖q_i − q_j‖`` over the episode (the physics has no collisions) | m |
| ``close_approaches`` | times a pair of robots came closer than ``contact_distance`` (default ``2b`` = 1.5 m: two bodies of half-width ``b`` touch) | – |
| ``events`` | number of drawn events | – |

ε_i is the synchronisation error in the shape's scaled coordinates (``c_i e_i − c_{i+1} e_{i+1}``),
so it is in metres of the *reference* shape and can be much larger than the position errors where
``|c_i| >> 1`` (robots near an axis of a pinched shape).

The two *after start-up* metrics leave out the first ``t_s`` seconds: robots that start at rest, all
with heading 0, cannot follow targets that move sideways at once, and that start-up error is bounded
below for every controller (:func:`baselines.coupling_analysis.startup_sync_lower_bound`); what is left
measures how well the team keeps synchronised once it moves.
"""

from __future__ import annotations

import math

import numpy as np

from sync_formation_env._validate import check_nonneg, check_positive

from .rollout import Trace

__all__ = ["METRIC_NAMES", "episode_metrics", "summarise", "t_half_width"]

#: two-sided 95% Student-t quantiles by degrees of freedom (larger df: the next smaller entry, conservative)
_T95 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306, 9: 2.262, 10: 2.228,
        12: 2.179, 15: 2.131, 20: 2.086, 30: 2.042, 60: 2.000, 120: 1.980}  # fmt: skip


def t_half_width(x: np.ndarray) -> float:
    """Half-width of the 95% confidence interval of the mean of ``x`` (Student t; 0 for one value)."""
    x = np.asarray(x, dtype=float)
    if x.size < 2:
        return 0.0
    df = x.size - 1
    t = _T95[max(k for k in _T95 if k <= df)]
    return float(t * np.std(x, ddof=1) / math.sqrt(x.size))


METRIC_NAMES = (
    "rms_position_error", "peak_position_error", "final_position_error",
    "rms_sync_error", "peak_sync_error", "final_sync_error",
    "rms_sync_error_after_startup", "peak_sync_error_after_startup", "settling_time", "control_effort", "saturated_fraction", "terminated", "return",
    "formation_cost", "rms_position_error_after_event", "rms_sync_error_after_event", "peak_sync_error_after_event",
    "recovery_time", "unrecovered_events", "closest_approach", "close_approaches", "events",
)  # fmt: skip
#: the formation metrics' defaults: ``w_ε`` of ``formation_cost``, the ``recovery_time`` threshold [m]
DEFAULT_SYNC_WEIGHT, DEFAULT_RECOVERY_THRESHOLD = 1.0, 0.05


def _episode(tr: Trace, j: int, settle_tol: float, startup_time: float) -> dict[str, float]:
    ok = tr.valid[:, j]
    t = tr.time[ok]
    e = np.linalg.norm(tr.position_error[ok, j], axis=-1)  # (T, N)
    s = np.linalg.norm(tr.sync_error[ok, j], axis=-1)
    tau = tr.torque[ok, j][1:]  # steps only (row 0 is the reset)
    cfg = tr.config
    last = t >= t[-1] - 1.0 + 1e-9
    e_max, s_max = e.max(axis=1), s.max(axis=1)
    above = np.flatnonzero(e_max >= settle_tol)
    if above.size == 0:
        settling = 0.0
    elif above[-1] == e_max.size - 1:
        settling = math.nan
    else:
        settling = float(t[above[-1] + 1])
    late = t >= startup_time - 1e-9
    s_late = s[late]
    limit = cfg.torque_limit
    sat = 0.0 if (math.isinf(limit) or tau.size == 0) else float(np.mean(np.abs(tau) >= limit * (1.0 - 1e-9)))
    return {
        "rms_position_error": float(np.sqrt(np.mean(e**2))),
        "peak_position_error": float(e.max()),
        "final_position_error": float(e_max[last].mean()),
        "rms_sync_error": float(np.sqrt(np.mean(s**2))),
        "peak_sync_error": float(s.max()),
        "final_sync_error": float(s_max[last].mean()),
        "rms_sync_error_after_startup": float(np.sqrt(np.mean(s_late**2))) if s_late.size else math.nan,
        "peak_sync_error_after_startup": float(s_late.max()) if s_late.size else math.nan,
        "settling_time": settling,
        "control_effort": float(np.sqrt(np.mean(tau**2))) if tau.size else 0.0,
        "saturated_fraction": sat,
        "terminated": float(tr.terminated[j]),
        "return": float(tr.reward[ok, j][1:].mean(axis=1).sum()),
    }


def _formation(
    tr: Trace, j: int, sync_weight: float, threshold: float, contact: float | None
) -> dict[str, float]:
    """The event and formation metrics of episode ``j`` (module table)."""
    ok = tr.valid[:, j]
    t = tr.time[ok]
    e2 = np.sum(tr.position_error[ok, j] ** 2, axis=-1)  # (T, N)
    s2 = np.sum(tr.sync_error[ok, j] ** 2, axis=-1)
    s_max = np.sqrt(s2.max(axis=1))
    ev = np.zeros((0, 6)) if tr.events is None else tr.events[j][tr.events[j][:, 0] != 0]
    t0 = float(ev[:, 2].min()) if ev.size else 0.0
    win = t >= t0 - 1e-9
    if not win.any():  # the episode ended before its first event
        win = np.zeros_like(win)
        win[-1] = True
    me, ms = float(e2[win].mean()), float(s2[win].mean())
    peaks, recoveries, unrecovered = [], [], 0
    starts = np.sort(ev[:, 2]) if ev.size else np.zeros(0)
    for start, end in ev[:, 2:4]:
        nxt = starts[starts > start + 1e-9]
        stop = float(nxt[0]) if nxt.size else math.inf
        during = (t >= start - 1e-9) & (t < stop)
        if during.any():
            peaks.append(float(s_max[during].max()))
        after = np.flatnonzero((t >= end - 1e-9) & (s_max <= threshold))
        if after.size:
            recoveries.append(float(t[after[0]] - end))
        else:
            unrecovered += 1
    q = tr.position[ok, j]  # (T, N, 2)
    n = q.shape[1]
    iu = np.triu_indices(n, 1)
    d = np.linalg.norm(q[:, :, None] - q[:, None, :], axis=-1)[:, iu[0], iu[1]]  # (T, pairs)
    if contact is None:
        contact = 2.0 * float(np.max(tr.config.robot.half_axle))
    close = d < contact
    entries = int(close[0].sum() + np.sum(close[1:] & ~close[:-1]))
    return {
        "formation_cost": math.sqrt(me + sync_weight * ms),
        "rms_position_error_after_event": math.sqrt(me),
        "rms_sync_error_after_event": math.sqrt(ms),
        "peak_sync_error_after_event": float(np.mean(peaks)) if peaks else math.nan,
        "recovery_time": float(np.mean(recoveries)) if recoveries else math.nan,
        "unrecovered_events": float(unrecovered),
        "closest_approach": float(d.min()),
        "close_approaches": float(entries),
        "events": float(len(ev)),
    }


def episode_metrics(
    trace: Trace,
    settle_tol: float = 0.05,
    startup_time: float = 1.0,
    *,
    sync_weight: float = DEFAULT_SYNC_WEIGHT,
    recovery_threshold: float = DEFAULT_RECOVERY_THRESHOLD,
    contact_distance: float | None = None,
) -> list[dict[str, float]]:
    """One dict of :data:`METRIC_NAMES` per episode (seed), in the order of ``trace.seeds``.

    :param settle_tol: the error bound [m] of ``settling_time``.
    :param startup_time: ``t_s`` [s] (finite, >= 0) from which the ``*_after_startup`` metrics count.
    :param sync_weight: ``w_ε`` of ``formation_cost`` (>= 0; a task's :class:`~sync_formation_env.tasks.RankingMetric`).
    :param recovery_threshold: the ε level [m] (> 0) that ends a ``recovery_time``.
    :param contact_distance: the centre distance [m] (> 0) counted by ``close_approaches`` (default ``2b``).
    """
    check_positive("settle_tol [m]", settle_tol)
    check_nonneg("startup_time [s]", startup_time)
    check_nonneg("sync_weight", sync_weight)
    check_positive("recovery_threshold [m]", recovery_threshold)
    if contact_distance is not None:
        check_positive("contact_distance [m]", contact_distance)
    return [
        {**_episode(trace, j, settle_tol, float(startup_time)),
         **_formation(trace, j, float(sync_weight), float(recovery_threshold), contact_distance)}
        for j in range(trace.seeds.size)
    ]  # fmt: skip


def summarise(episodes: list[dict[str, float]]) -> dict[str, dict[str, float]]:
    """Mean, 95% half-width (Student t, ``t_{0.975, n−1}·std/√n``, 0 for one seed) and count per metric.

    NaN values (e.g. a settling time that never came) are left out of the mean; ``n`` counts the rest.
    """
    out: dict[str, dict[str, float]] = {}
    for name in METRIC_NAMES:
        x = np.array([ep.get(name, math.nan) for ep in episodes], dtype=float)
        x = x[np.isfinite(x)]
        if x.size == 0:
            out[name] = {"mean": math.nan, "ci95": math.nan, "n": 0}
            continue
        out[name] = {"mean": float(x.mean()), "ci95": t_half_width(x), "n": int(x.size)}
    return out
