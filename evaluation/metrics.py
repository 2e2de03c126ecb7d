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
)  # fmt: skip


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


def episode_metrics(trace: Trace, settle_tol: float = 0.05, startup_time: float = 1.0) -> list[dict[str, float]]:
    """One dict of :data:`METRIC_NAMES` per episode (seed), in the order of ``trace.seeds``.

    :param settle_tol: the error bound [m] of ``settling_time``.
    :param startup_time: ``t_s`` [s] (finite, >= 0) from which the ``*_after_startup`` metrics count.
    """
    check_positive("settle_tol [m]", settle_tol)
    check_nonneg("startup_time [s]", startup_time)
    return [_episode(trace, j, settle_tol, float(startup_time)) for j in range(trace.seeds.size)]


def summarise(episodes: list[dict[str, float]]) -> dict[str, dict[str, float]]:
    """Mean, 95% half-width (Student t, ``t_{0.975, n−1}·std/√n``, 0 for one seed) and count per metric.

    NaN values (e.g. a settling time that never came) are left out of the mean; ``n`` counts the rest.
    """
    out: dict[str, dict[str, float]] = {}
    for name in METRIC_NAMES:
        x = np.array([ep[name] for ep in episodes], dtype=float)
        x = x[np.isfinite(x)]
        if x.size == 0:
            out[name] = {"mean": math.nan, "ci95": math.nan, "n": 0}
            continue
        out[name] = {"mean": float(x.mean()), "ci95": t_half_width(x), "n": int(x.size)}
    return out
