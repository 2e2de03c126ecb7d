"""Where in an episode a policy's position error lies: the RMS position error split by time window.

The leaderboard ranks policies by the RMS position error over whole episodes, and on the fixed-formation
tasks nearly all of it is the start-up (robots at rest while their targets move off). This splits the
mean square error ``mean ‖e_i‖²`` (over robots, episodes and instants) by time window and gives each
window's share of the episode's total, so that a gap between two policies can be placed in time: is
it the start-up, or an offset that stays? Policies run exactly as in :func:`evaluation.task_eval.evaluate_on_task`
(the same episodes, the torque laws on the task's 5 ms reference).

    python -m evaluation.error_profile --task paper-vel-50ms-v0 --policy uncoupled-cascade-scheduled \
        models/mappo_mirror_shaped_paper_vel/policy.mappo --split validation --figure error_profile.png
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from typing import Any

import numpy as np

from sync_formation_env._cli import DefaultsHelpFormatter
from sync_formation_env.tasks import Task

from .registry import load_policy
from .rollout import run_episodes
from .task_eval import SPLITS, add_episode_arguments, episode_batches, task_episodes

__all__ = ["DEFAULT_EDGES", "YAW_LIMIT_FRACTION", "error_profile", "main"]

#: a robot counts as turning at the yaw-rate limit at |ω| >= this fraction of the velocity interface's ω_max
YAW_LIMIT_FRACTION = 0.95
#: window edges [s]: the start-up second, the next one, then the rest of the episode
DEFAULT_EDGES: tuple[float, ...] = (0.0, 1.0, 2.0, 4.0)


def _check_edges(edges: Sequence[float]) -> tuple[float, ...]:
    try:
        out = tuple(float(e) for e in edges)
    except (TypeError, ValueError):
        raise ValueError(f"edges must be numbers [s], got {edges!r}") from None
    if not out or out[0] != 0.0 or any(not math.isfinite(e) for e in out):
        raise ValueError(f"edges must be finite and start at 0 s, got {list(edges)!r}")
    if any(b <= a for a, b in zip(out, out[1:], strict=False)):
        raise ValueError(f"edges must increase, got {list(edges)!r}")
    return out


def error_profile(
    task: str | Task,
    policy: str,
    split: str = "validation",
    edges: Sequence[float] = DEFAULT_EDGES,
    *,
    max_episodes: int | None = None,
) -> dict[str, Any]:
    """Run ``policy`` on the episodes of ``split`` of ``task`` and split its mean square position error by time.

    :param policy: a policy name or a model file (as :func:`evaluation.task_eval.evaluate_on_task`).
    :param edges: window starts [s], from 0, increasing; the last window runs to the end of the episode.
    :param max_episodes: the first ``K`` episodes of the split only.
    :returns: ``{"task", "policy", "split", "episodes", "pooled_rms_position_error", "time", "rms_over_time",
        "windows": [{"start", "end", "mean_square", "share", "mean_abs_yaw_rate", "yaw_rate_at_limit_share"}]}`` —
        ``pooled_rms_position_error`` is the RMS over
        robots, instants and episodes together (the leaderboard's ``rms_position_error`` is the mean over
        episodes of each episode's RMS: the two differ where episodes differ); ``rms_over_time`` is the RMS over robots and
        episodes at each recorded instant ``time`` (an episode that ended early counts until it ended; ``None`` where
        every episode had ended); a
        window's ``share`` is its part of the summed square error (the shares add to 1); ``mean_abs_yaw_rate`` is the
        mean |ω| [rad/s] of the robots in the window and ``yaw_rate_at_limit_share`` the share of robot-instants with
        |ω| at :data:`YAW_LIMIT_FRACTION` of the yaw-rate limit or more (a robot spinning on the spot, or turning
        as fast as it can).
    :raises ValueError: an unknown task, policy or split, or bad edges (not from 0, not increasing, or not inside
        the episode).
    """
    bounds = _check_edges(edges)
    if split not in SPLITS:
        raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
    t, pairs = task_episodes(task, policy, split, max_episodes)
    horizon = pairs[0][0].max_steps * pairs[0][0].control_dt  # every episode of a task has the same horizon
    if bounds[-1] >= horizon - 1e-9:
        raise ValueError(f"edges must lie inside the episode (0 to {horizon:g} s), got {list(edges)!r}")
    steps = pairs[0][0].max_steps + 1  # recorded instants: the reset and every step
    time = np.arange(steps) * pairs[0][0].control_dt
    sq_sum, count = np.zeros(steps), np.zeros(steps)  # per instant: summed ‖e‖², robots × live episodes
    w_sum, w_limit = np.zeros(steps), np.zeros(steps)  # per instant: summed |ω|, robots at the yaw-rate limit
    for cfg, seeds in episode_batches(pairs):
        tr = run_episodes(cfg, load_policy(policy, cfg), seeds, max_steps=cfg.max_steps)
        e2 = np.where(tr.valid[..., None], (tr.position_error**2).sum(-1), 0.0)  # (T, B, N)
        n = np.broadcast_to(tr.valid[..., None], e2.shape).sum(axis=(1, 2)).astype(float)
        sq_sum[: len(tr.time)] += e2.sum(axis=(1, 2))  # a batch whose episodes all ended early is shorter
        count[: len(tr.time)] += n
        w = np.where(tr.valid[..., None], np.abs(tr.velocity[..., 1]), 0.0)
        w_sum[: len(tr.time)] += w.sum(axis=(1, 2))
        w_limit[: len(tr.time)] += (w >= YAW_LIMIT_FRACTION * cfg.velocity_loop.limits(cfg.robot)[1]).sum(axis=(1, 2))
    total = float(sq_sum.sum())
    windows = []
    for a, b in zip(bounds, (*bounds[1:], math.inf), strict=True):
        m = (time >= a - 1e-9) & (time < b - 1e-9)
        windows.append({
            "start": a,
            "end": float(time[-1]) if math.isinf(b) else b,
            "mean_square": float(sq_sum[m].sum() / max(count[m].sum(), 1.0)),
            "share": float(sq_sum[m].sum() / total) if total > 0 else 0.0,
            "mean_abs_yaw_rate": float(w_sum[m].sum() / max(count[m].sum(), 1.0)),
            "yaw_rate_at_limit_share": float(w_limit[m].sum() / max(count[m].sum(), 1.0)),
        })  # fmt: skip
    rms_t = [math.sqrt(q / c) if c > 0 else None for q, c in zip(sq_sum, count, strict=True)]
    return {
        "task": t.id,
        "policy": policy,
        "split": split,
        "episodes": len(pairs),
        "pooled_rms_position_error": math.sqrt(total / max(float(count.sum()), 1.0)),
        "time": time.tolist(),
        "rms_over_time": rms_t,
        "windows": windows,
    }


def plot_profiles(results: Sequence[dict[str, Any]], path: str) -> None:
    """RMS position error over time of each result, on a log scale (needs matplotlib: the ``viz`` extra)."""
    try:
        import matplotlib
    except ImportError:
        raise ValueError("--figure needs matplotlib: pip install 'sync-formation-env[viz]'") from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.6))
    for r in results:
        rms = [math.nan if v is None else v for v in r["rms_over_time"]]  # None: every episode had ended
        ax.semilogy(r["time"], rms, label=f"{r['policy']} (pooled RMS e {r['pooled_rms_position_error']:.4f} m)")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("RMS position error [m]")
    ax.set_title(f"{results[0]['task']}, {results[0]['split']} episodes ({results[0]['episodes']})")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m evaluation.error_profile",
        description="Split policies' RMS position error on a task by time window: where in the episode it lies.",
        formatter_class=DefaultsHelpFormatter,
    )
    add_episode_arguments(p, ("uncoupled", "synchronous"))
    p.add_argument("--edges", type=float, nargs="+", default=list(DEFAULT_EDGES), help="window starts [s], from 0")
    p.add_argument("--json", default=None, help="also write the results to this JSON file")
    p.add_argument("--figure", default=None, help="also plot RMS error over time to this image (viz extra)")
    args = p.parse_args(argv)
    try:
        results = [
            error_profile(args.task, pol, args.split, args.edges, max_episodes=args.max_episodes) for pol in args.policy
        ]
        if args.figure:
            plot_profiles(results, args.figure)
    except (ValueError, FileNotFoundError) as exc:
        p.error(str(exc))
    heads = [f"[{w['start']:g}, {w['end']:g}) s" for w in results[0]["windows"]]
    print("| policy | pooled RMS e [m] | " + " | ".join(f"{h}: mean ‖e‖² (share)" for h in heads) + " |")
    print("|---" * (len(heads) + 2) + "|")
    for r in results:
        cells = [f"{w['mean_square']:.3g} m² ({w['share']:.0%})" for w in r["windows"]]
        print(f"| {r['policy']} | {r['pooled_rms_position_error']:.4f} | " + " | ".join(cells) + " |")
    print()
    print("| policy | " + " | ".join(f"{h}: mean |ω| [rad/s] (at the limit)" for h in heads) + " |")
    print("|---" * (len(heads) + 1) + "|")
    for r in results:
        cells = [f"{w['mean_abs_yaw_rate']:.2f} ({w['yaw_rate_at_limit_share']:.0%})" for w in r["windows"]]
        print(f"| {r['policy']} | " + " | ".join(cells) + " |")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
