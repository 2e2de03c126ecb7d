"""Figures of an evaluation: the paper's Fig. 2 (trajectories over the initial and final shapes),
Fig. 3 (position and synchronisation errors per robot along x and y over time), and an animated GIF
made from the environment's own ``rgb_array`` frames. Needs the ``viz`` extra (matplotlib, pillow).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from baselines.policy import Policy
from sync_formation_env.config import EnvConfig
from sync_formation_env.formation import shape_curve
from sync_formation_env.rendering import ROBOT_COLOURS

from .rollout import Trace

__all__ = ["plot_trajectories", "plot_errors", "save_video", "mark_events", "EVENT_LABELS"]

#: event code -> the label the figures give it (:mod:`sync_formation_env.events`)
EVENT_LABELS = {1: "held back", 2: "wheel fault", 3: "kick", 4: "frozen"}


def mark_events(ax, trace: Trace, episode: int = 0, label: bool = False) -> None:
    """Shade each drawn event's interval on a time axis (a kick: a line), in the colour of its robot."""
    if trace.events is None:
        return
    for kind, robot, start, end, _, _ in trace.events[episode]:
        if kind == 0:
            continue
        c = _colour(int(robot))
        text = f"{EVENT_LABELS[int(kind)]} (robot {int(robot)})"
        if end > start:
            ax.axvspan(start, end, color=c, alpha=0.15, lw=0)
        else:
            ax.axvline(start, color=c, alpha=0.6, lw=1, ls="--")
        if label:
            ax.annotate(text, (start, 1.0), xycoords=("data", "axes fraction"), fontsize=6, rotation=90,
                        va="top", ha="right", color=c)  # fmt: skip


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _colour(i: int) -> tuple[float, float, float]:
    return tuple(ROBOT_COLOURS[i % len(ROBOT_COLOURS)] / 255.0)  # type: ignore[return-value]


def plot_trajectories(trace: Trace, path: str | Path, episode: int = 0, title: str = "") -> None:
    """Fig. 2: robot paths of one episode over the initial (dashed) and final (solid) shapes."""
    plt = _plt()
    ok = trace.valid[:, episode]
    spec = trace.config.formation
    t_end = np.array([trace.time[ok][-1]])
    shapes = []
    for t in (np.zeros(1), t_end):
        m = float(spec.power.evaluate(t)[0][0])
        a, b = float(spec.a.evaluate(t)[0][0]), float(spec.b.evaluate(t)[0][0])
        c = spec.centre.evaluate(t)[0][0]
        shapes.append(shape_curve(m, a, b, (float(c[0]), float(c[1]))))
    fig, ax = plt.subplots(figsize=(5, 5), dpi=90)
    ax.plot(*shapes[0].T, "--", color="0.6", lw=1, label="initial shape")
    ax.plot(*shapes[1].T, "-", color="0.3", lw=1, label="final shape")
    pos = trace.position[ok, episode]
    des = trace.desired[ok, episode]
    for i in range(pos.shape[1]):
        col = _colour(i)
        ax.plot(pos[:, i, 0], pos[:, i, 1], color=col, lw=1.5, label=f"robot {i}")
        ax.plot(des[:, i, 0], des[:, i, 1], ":", color=col, lw=1)
        ax.plot(*pos[0, i], "o", color=col, ms=4)
        ax.plot(*pos[-1, i], "s", color=col, ms=5)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title or "trajectories (dotted: desired)", fontsize=9)
    ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def plot_errors(trace: Trace, path: str | Path, episode: int = 0, title: str = "") -> None:
    """Fig. 3: e_x, e_y, ε_x, ε_y of every robot over time for one episode."""
    plt = _plt()
    ok = trace.valid[:, episode]
    t = trace.time[ok]
    e = trace.position_error[ok, episode]
    s = trace.sync_error[ok, episode]
    s = np.where(np.linalg.norm(s, axis=-1, keepdims=True) < 1e-9, 0.0, s)  # round-off shown as 0, not as a signal
    fig, axes = plt.subplots(2, 2, figsize=(8, 5), dpi=90, sharex=True)
    panels = ((e[..., 0], "position error $e_x$ [m]"), (e[..., 1], "position error $e_y$ [m]"),
              (s[..., 0], r"sync error $\varepsilon_x$ [m]"), (s[..., 1], r"sync error $\varepsilon_y$ [m]"))  # fmt: skip
    for ax, (y, label) in zip(axes.ravel(), panels, strict=True):
        for i in range(y.shape[1]):
            ax.plot(t, y[:, i], color=_colour(i), lw=1, label=f"robot {i}")
        ax.set_ylabel(label, fontsize=8)
        ax.grid(alpha=0.3)
        mark_events(ax, trace, episode)
    for ax in axes[1]:
        ax.set_xlabel("t [s]")
    axes[0, 0].legend(fontsize=7)
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def save_video(
    config: EnvConfig,
    policy: Policy,
    seed: int,
    path: str | Path,
    fps: int = 20,
    size: int = 320,
    max_steps: int | None = None,
) -> int:
    """Run one episode in the PettingZoo environment with ``render_mode="rgb_array"`` and save a GIF.

    :param config: environment settings; :param policy: the policy (reset to one environment);
    :param seed: the episode's seed; :param fps: frames per second of the GIF (frames are taken every
    ``1/(fps·control_dt)`` steps); :param size: frame side [px]; :param max_steps: optional step cap.
    :returns: the number of frames written.
    """
    from PIL import Image

    from sync_formation_env.env import SyncFormationEnv

    env = SyncFormationEnv(scenario=config, render_mode="rgb_array", render_size=size)
    obs, _ = env.reset(seed=seed)
    policy.reset(1)
    every = max(1, round(1.0 / (fps * config.control_dt)))
    frames = [env.render()]
    k = 0
    while env.agents and (max_steps is None or k < max_steps):
        batch = np.stack([obs[a] for a in env.possible_agents])[None]
        act = policy(batch)[0]
        obs, _, _, _, _ = env.step({a: act[i] for i, a in enumerate(env.possible_agents)})
        k += 1
        if k % every == 0 or not env.agents or k == max_steps:
            frames.append(env.render())
    env.close()
    images = [Image.fromarray(f) for f in frames]
    images[0].save(path, save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)
    return len(images)
