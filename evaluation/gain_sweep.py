"""Tune the gains of an analytic law on the validation episodes of tasks: a grid search.

    python -m evaluation.gain_sweep --out runs/gain_sweep.jsonl      # a few minutes per task on one core

Every combination of the tracking gains ``λ`` (``--lam``), ``K_r`` (``--k-r``), ``k_p`` (``--k-p``) and
``k_v`` (``--k-v``) replaces those of the ``--preset`` gains (the coupling gains stay as they are, so
``--kind uncoupled`` keeps them at zero), and the law (``--realisation``, its other settings as in the named
law ``<kind>-<realisation>-<preset>``) runs on each task's 16 validation episodes with torque actions every
5 ms (the task's ``reference_config()``). One JSON line per (task, gains) is appended to ``--out``, so an
interrupted sweep resumes where it stopped.

The summary ranks the gains by the mean over tasks of their RMS position error relative to the named law's,
among those that end no episode early and whose RMS synchronisation error is no higher than the named law's
on every task — a law better on both metrics, not one that trades ε for e. Only validation episodes are
read: the test episodes stay for the leaderboard. ``GAIN_PRESETS["tuned"]`` was chosen this way
(docs/baseline.md, with the command).
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from baselines import make_policy
from baselines.controller_settings import REALISATIONS
from baselines.gains import GAIN_PRESETS, SyncGains
from baselines.synchronous import SynchronousController
from sync_formation_env._cli import DefaultsHelpFormatter
from sync_formation_env.tasks import make_task

from .metrics import episode_metrics, summarise
from .rollout import run_episodes

__all__ = ["sweep_gains", "rank_gains", "main"]

KEYS = ("rms_position_error", "rms_sync_error", "final_position_error", "terminated")


def _gains(base: SyncGains, lam: float, k_r: float, k_p: float, k_v: float) -> SyncGains:
    return dataclasses.replace(base, lam=(lam, lam), k_r=(k_r, k_r), k_p=k_p, k_v=k_v)


def sweep_gains(
    tasks: Sequence[str],
    grid: dict[str, Sequence[float]],
    out: str | Path,
    *,
    kind: str = "uncoupled",
    realisation: str = "heading_velocity",
    preset: str = "default",
    progress: bool = True,
) -> list[dict[str, Any]]:
    """Evaluate every gain combination of ``grid`` (keys ``lam``, ``k_r``, ``k_p``, ``k_v``) on each task's
    validation episodes; append one JSON line per result to ``out`` and return every line (old and new).

    The named law ``<kind>-<realisation>-<preset>`` is evaluated too, with ``"gains": null``: the reference
    of :func:`rank_gains`.
    """
    if kind not in ("synchronous", "uncoupled"):
        raise ValueError(f"kind must be 'synchronous' or 'uncoupled', got {kind!r}")
    if realisation not in REALISATIONS:
        raise ValueError(f"unknown realisation {realisation!r}; realisations: {', '.join(REALISATIONS)}")
    if preset not in GAIN_PRESETS:
        raise ValueError(f"unknown gain preset {preset!r}; presets: {', '.join(GAIN_PRESETS)}")
    for t in tasks:
        if make_task(t).spec.procedural:  # an unknown id raises here, before any work
            raise ValueError(f"{t!r} is procedural (one engine per formation); sweep a fixed-formation task")
    names = ("lam", "k_r", "k_p", "k_v")
    if set(grid) != set(names):
        raise ValueError(f"grid needs exactly the keys {names}, got {sorted(grid)}")
    for n in names:
        vals = list(grid[n])
        if not vals or any(isinstance(v, bool) or not isinstance(v, (int, float)) or not v > 0 for v in vals):
            raise ValueError(f"grid[{n!r}] must be a non-empty list of numbers > 0, got {grid[n]!r}")
    law = f"{kind}-{realisation}-{preset}"
    base = GAIN_PRESETS[preset] if kind == "synchronous" else GAIN_PRESETS[preset].uncoupled()
    out = Path(out)
    lines = [json.loads(x) for x in out.read_text().splitlines() if x.strip()] if out.is_file() else []
    done = {(d["task"], d["law"], None if d["gains"] is None else tuple(d["gains"])) for d in lines}
    combos = [None] + [tuple(float(x) for x in c) for c in itertools.product(*(grid[n] for n in names))]
    todo = [(t, c) for t in tasks for c in combos if (t, law, c) not in done]
    bar = None
    if progress and todo:
        from tqdm import tqdm

        bar = tqdm(total=len(todo), desc="gains", unit="law")
    out.parent.mkdir(parents=True, exist_ok=True)
    with out.open("a") as f:
        for task in tasks:
            pairs = make_task(task).episodes("validation", reference=True)
            cfg, seeds = pairs[0][0], [s for _, s in pairs]
            named = make_policy(law, cfg)
            for c in combos:
                if (task, law, c) in done:
                    continue
                pol = named if c is None else SynchronousController(cfg, _gains(base, *c), settings=named.settings)
                s = summarise(episode_metrics(run_episodes(cfg, pol, seeds)))
                line = {"task": task, "law": law, "gains": None if c is None else list(c),
                        **{k: s[k]["mean"] for k in KEYS}}  # fmt: skip
                f.write(json.dumps(line) + "\n")
                f.flush()
                lines.append(line)
                if bar is not None:
                    bar.update(1)
    if bar is not None:
        bar.close()
    return lines


def rank_gains(lines: Sequence[dict[str, Any]], tasks: Sequence[str], law: str) -> list[dict[str, Any]]:
    """Gains that end no episode early and have an RMS ε no higher than the named law's on every task of
    ``tasks``, best first by the mean over tasks of their RMS position error over the named law's.

    :returns: ``[{"gains": [λ, K_r, k_p, k_v], "ratio": mean ratio, "per_task": {task: {metric: value}}}]``.
    """
    ref = {d["task"]: d for d in lines if d["law"] == law and d["gains"] is None}
    missing = [t for t in tasks if t not in ref]
    if missing:
        raise ValueError(f"the named law {law!r} has no result on {missing}: run the sweep on those tasks first")
    by: dict[tuple[float, ...], dict[str, dict[str, Any]]] = {}
    for d in lines:
        if d["law"] == law and d["gains"] is not None and d["task"] in ref:
            by.setdefault(tuple(d["gains"]), {})[d["task"]] = d
    ranked = []
    for g, per in by.items():
        if set(tasks) - set(per):
            continue
        ok = all(per[t]["terminated"] == 0 and per[t]["rms_sync_error"] <= ref[t]["rms_sync_error"] for t in tasks)
        if ok:
            ratio = sum(per[t]["rms_position_error"] / ref[t]["rms_position_error"] for t in tasks) / len(tasks)
            ranked.append({"gains": list(g), "ratio": ratio, "per_task": {t: per[t] for t in tasks}})
    return sorted(ranked, key=lambda r: r["ratio"])


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m evaluation.gain_sweep",
        description="Grid-search the tracking gains of an analytic law on the validation episodes of tasks.",
        formatter_class=DefaultsHelpFormatter,
    )
    default_tasks = ["paper-torque-5ms-v0", "mismatch-torque-5ms-v0", "noisy-torque-5ms-v0", "slippery-torque-5ms-v0"]
    p.add_argument("--tasks", nargs="+", default=default_tasks, help="task ids (validation episodes)")
    p.add_argument("--kind", choices=("synchronous", "uncoupled"), default="uncoupled", help="coupled or not")
    p.add_argument("--realisation", choices=REALISATIONS, default="heading_velocity", help="the law's realisation")
    p.add_argument("--preset", choices=sorted(GAIN_PRESETS), default="default", help="gains the grid starts from")
    p.add_argument("--lam", type=float, nargs="+", default=[2.0, 3.5, 5.0], help="λ values [1/s]")
    p.add_argument("--k-r", type=float, nargs="+", default=[320.0, 640.0, 1280.0], help="K_r values [N·s/m]")
    p.add_argument("--k-p", type=float, nargs="+", default=[35.0, 50.0, 70.0], help="k_p values [1/s²]")
    p.add_argument("--k-v", type=float, nargs="+", default=[10.0, 15.0], help="k_v values [1/s]")
    p.add_argument("--out", default="runs/gain_sweep.jsonl", help="JSON lines, appended (the sweep resumes)")
    p.add_argument("--top", type=int, default=5, help="how many of the best gains to print")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = p.parse_args(argv)
    grid = {"lam": args.lam, "k_r": args.k_r, "k_p": args.k_p, "k_v": args.k_v}
    try:
        lines = sweep_gains(args.tasks, grid, args.out, kind=args.kind, realisation=args.realisation,
                            preset=args.preset, progress=not args.no_progress)  # fmt: skip
    except ValueError as exc:
        p.error(str(exc))
    law = f"{args.kind}-{args.realisation}-{args.preset}"
    ranked = rank_gains(lines, args.tasks, law)
    print(f"{len(ranked)} gain sets no worse in RMS ε than {law} on every task; best first (λ, K_r, k_p, k_v):")
    for r in ranked[: max(args.top, 0)]:
        per = ", ".join(f"{t.split('-')[0]} {d['rms_position_error']:.4f}" for t, d in r["per_task"].items())
        print(f"  {r['gains']}: RMS e {r['ratio']:.3f}x {law} on average ({per} m)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
