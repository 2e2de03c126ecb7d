"""One episode of a formation task, drawn: the robots' paths with the events marked, and the formation error
``max_i ‖ε_i‖`` over time for several policies (e.g. the coupled law, its ablation and a learner).

    python -m evaluation.formation_episode --task formation-vel-50ms-v0 \\
        --policy synchronous-cascade-swept uncoupled-cascade-swept --split test --episode 0 --out episode.png

Every policy runs the same episode (the split's ``--episode``-th seed); the paths are the first policy's.
Needs the ``viz`` extra (matplotlib).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from sync_formation_env._cli import DefaultsHelpFormatter
from sync_formation_env.tasks import make_task

from .figures import EVENT_LABELS, _colour, _plt, mark_events
from .registry import load_policy
from .rollout import Trace, run_episodes
from .task_eval import SPLITS, task_episodes

__all__ = ["episode_traces", "plot_formation_episode", "main"]


def episode_traces(task_id: str, policies: Sequence[str], split: str, episode: int) -> dict[str, Trace]:
    """The trace of the ``episode``-th episode of ``split`` under each policy (name or model file)."""
    out = {}
    for pol in policies:
        _, pairs = task_episodes(task_id, pol, split)
        if not 0 <= episode < len(pairs):
            raise ValueError(f"--episode must be in [0, {len(pairs) - 1}] for split {split!r}, got {episode}")
        cfg, seed = pairs[episode]
        out[pol] = run_episodes(cfg, load_policy(pol, cfg), [seed])
    return out


def plot_formation_episode(traces: dict[str, Trace], path: str | Path, title: str = "") -> None:
    """Left: the first policy's paths, a star where and when each event starts; right: ``max_i ‖ε_i‖`` per policy."""
    plt = _plt()
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(12, 4.6), dpi=100, gridspec_kw={"width_ratios": [1.1, 1]})
    first_name, first = next(iter(traces.items()))
    ok = first.valid[:, 0]
    q, t = first.position[ok, 0], first.time[ok]
    for i in range(q.shape[1]):
        ax0.plot(q[:, i, 0], q[:, i, 1], color=_colour(i), lw=1, label=f"robot {i}")
    ev = first.events[0] if first.events is not None else np.zeros((0, 6))
    for kind, robot, start, _, _, _ in ev:
        if kind == 0:
            continue
        k = int(np.searchsorted(t, start))
        k = min(k, len(t) - 1)
        ax0.plot(*q[k, int(robot)], marker="*", ms=12, color=_colour(int(robot)), mec="k")
        ax0.annotate(f"{EVENT_LABELS[int(kind)]} @ {start:.1f} s", q[k, int(robot)], fontsize=7,
                     xytext=(4, 4), textcoords="offset points")  # fmt: skip
    ax0.set_aspect("equal", adjustable="datalim")
    ax0.set_xlabel("x [m]")
    ax0.set_ylabel("y [m]")
    ax0.set_title(f"paths under {first_name}", fontsize=9)
    ax0.legend(fontsize=7, loc="best")
    ax0.grid(alpha=0.3)
    styles = ["-", "--", ":", "-."]
    for k, (name, tr) in enumerate(traces.items()):
        v = tr.valid[:, 0]
        eps = np.linalg.norm(tr.sync_error[v, 0], axis=-1).max(axis=1)
        ax1.plot(tr.time[v], eps, ls=styles[k % len(styles)], lw=1.2, label=name if not Path(name).suffix else "/".join(Path(name).parts[-3:-1]))
    mark_events(ax1, first, 0, label=True)
    ax1.set_yscale("log")
    ax1.set_xlabel("t [s]")
    ax1.set_ylabel(r"$\max_i \|\varepsilon_i\|$ [m]")
    ax1.set_title("formation error; shaded: events (colour of the robot)", fontsize=9)
    ax1.legend(fontsize=7)
    ax1.grid(alpha=0.3, which="both")
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m evaluation.formation_episode",
        description="Draw one episode of a formation task: paths with the events, and max ε over time per policy.",
        formatter_class=DefaultsHelpFormatter,
    )
    p.add_argument("--task", default="formation-vel-50ms-v0", help="task id")
    p.add_argument("--policy", nargs="+", default=["synchronous-cascade-swept", "uncoupled-cascade-swept"],
                   help="names or model files (the paths drawn are the first one's)")
    p.add_argument("--split", choices=SPLITS, default="validation", help="which episode seeds")
    p.add_argument("--episode", type=int, default=0, help="index of the episode in the split")
    p.add_argument("--out", required=True, help="the figure to write (.png)")
    args = p.parse_args(argv)
    out = Path(args.out)
    try:
        task = make_task(args.task)
        if out.is_dir() or (out.parent != Path("") and out.parent.exists() and not out.parent.is_dir()):
            raise ValueError(f"--out must be a file path in an existing or creatable folder, got {out}")
        traces = episode_traces(task.id, args.policy, args.split, args.episode)
    except ValueError as exc:
        p.error(str(exc))
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        plot_formation_episode(traces, out, f"{task.id}, {args.split} episode {args.episode}")
    except ImportError:
        print("error: the figure needs matplotlib (pip install 'sync-formation-env[viz]')", file=sys.stderr)
        return 2
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
