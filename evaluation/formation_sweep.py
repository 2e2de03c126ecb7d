"""The trade-off the coupling buys under disturbance: coupled laws against every uncoupled law, gains swept.

    python -m evaluation.formation_sweep --task formation-vel-50ms-v0 --out results/formation_sweep

On a formation task's validation episodes (:mod:`sync_formation_env.tasks`: 1–3 drawn events per episode) it
runs two families of laws for each of two realisations and places every law at ``(RMS e, RMS ε)`` over the
formation metric's window (from the first event on):

| realisation | uncoupled family | coupled family |
|---|---|---|
| ``cascade`` (velocity level, :class:`~baselines.cascade.CascadeController`) | own gain ``s`` alone (``k_ref = 0, k_self = s``) | neighbour weight ``κ`` at the same own gain ``s`` (``k_ref = κ, k_self = s − κ``), at two rates ``Λ`` |
| ``torque`` (the synchronous controller, heading_velocity realisation, ``tuned`` gains) | ``Λ`` scaled by ``s``, coupling off | the paper's coupling ``β``, ``K_ε`` scaled by ``κ`` at the same ``Λ`` |

and answers whether the coupled front dominates the uncoupled one: for each coupled law, the lowest RMS ε that an
uncoupled law reaches at no higher RMS e (``eps_ratio_at_equal_e`` < 1: the neighbours buy formation the own gain
cannot). Outputs in ``--out``: ``points.jsonl`` (one line per law, written as each finishes; a rerun skips the
laws already there), ``summary.json``, ``summary.md`` and ``tradeoff.png``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from baselines import make_policy
from baselines.cascade import CascadeGains
from baselines.gains import gain_preset
from sync_formation_env._cli import DefaultsHelpFormatter
from sync_formation_env.tasks import make_task

from .metrics import episode_metrics, summarise
from .rollout import run_episodes
from .task_eval import episode_batches, task_episodes

__all__ = ["Law", "sweep_laws", "evaluate_law", "dominance", "plot_tradeoff", "main"]

E_KEY, EPS_KEY = "rms_position_error_after_event", "rms_sync_error_after_event"


@dataclasses.dataclass(frozen=True)
class Law:
    """One swept law: a named policy with keyword settings, its family and its coordinates in the sweep.

    :param label: unique name in the sweep.
    :param policy: a ``baselines.make_policy`` name.
    :param realisation: ``"cascade"`` or ``"torque"``.
    :param coupled: whether neighbour terms are on.
    :param own: the own gain ``s``; :param neighbour: the neighbour weight ``κ`` (0 uncoupled); :param lam: ``Λ``.
    """

    label: str
    policy: str
    realisation: str
    coupled: bool
    own: float
    neighbour: float
    lam: float
    kwargs: dict[str, Any] = dataclasses.field(default_factory=dict, compare=False)


def sweep_laws() -> list[Law]:
    """The laws of the sweep, fixed before it runs (module table)."""
    laws: list[Law] = []
    for lam in (2.0, 4.0):
        for s in (0.0, 0.25, 0.5, 1.0, 2.0):
            laws.append(Law(f"cascade-L{lam:g}-s{s:g}", "uncoupled-cascade", "cascade", False, s, 0.0, lam,
                            {"gains": CascadeGains(lam=lam, k_ref=0.0, k_self=s)}))  # fmt: skip
            for k in (0.1, 0.25, 0.5, 1.0, 2.0):
                if k <= s + 1e-12:
                    laws.append(Law(f"cascade-L{lam:g}-s{s:g}-k{k:g}", "synchronous-cascade", "cascade", True, s, k, lam,
                                    {"gains": CascadeGains(lam=lam, k_ref=k, k_self=round(s - k, 9))}))  # fmt: skip
    tuned = gain_preset("tuned")
    for s in (0.5, 1.0, 2.0):
        lam = tuple(x * s for x in tuned.lam)
        base = dataclasses.replace(tuned, lam=lam)
        laws.append(Law(f"torque-s{s:g}", "uncoupled-heading_velocity-tuned", "torque", False, s, 0.0, lam[0],
                        {"gains": base.uncoupled()}))  # fmt: skip
        for k in (0.05, 0.1, 0.25, 0.5, 1.0):
            g = dataclasses.replace(base, beta=tuple(x * k for x in tuned.beta), k_sync=tuple(x * k for x in tuned.k_sync))
            laws.append(Law(f"torque-s{s:g}-k{k:g}", "synchronous-heading_velocity-tuned", "torque", True, s, k, lam[0],
                            {"gains": g}))  # fmt: skip
    return laws


def evaluate_law(task_id: str, law: Law, split: str = "validation", max_episodes: int | None = None) -> dict[str, Any]:
    """The law's episodes and summary on ``split`` (the task's metric window and ``w_ε``)."""
    t, pairs = task_episodes(task_id, law.policy, split, max_episodes)
    w = t.metric.sync_weight
    eps: list[dict[str, float]] = []
    for cfg, seeds in episode_batches(pairs):
        eps += episode_metrics(run_episodes(cfg, make_policy(law.policy, cfg, **law.kwargs), seeds), sync_weight=w)
    return {"episodes": eps, "summary": summarise(eps)}


def _front(points: list[dict[str, Any]]) -> list[tuple[float, float]]:
    """The lower-left (Pareto) front ``(e, ε)`` of ``points``, sorted by e."""
    pts = sorted((p[E_KEY], p[EPS_KEY]) for p in points if math.isfinite(p[E_KEY]) and math.isfinite(p[EPS_KEY]))
    front, best = [], math.inf
    for e, s in pts:
        if s < best:
            front.append((e, s))
            best = s
    return front


def dominance(points: list[dict[str, Any]]) -> dict[str, Any]:
    """Per realisation: each coupled law's ε against the lowest ε of an uncoupled law with no higher e.

    :returns: ``{realisation: {"fronts": {...}, "laws": [{label, e, eps, best_uncoupled_eps, eps_ratio_at_equal_e}],
        "best_ratio", "median_front_ratio", "coupled_dominates"}}``; a coupled law whose e is below every
        uncoupled law's has no comparison (``None``).
    """
    out: dict[str, Any] = {}
    for real in sorted({p["realisation"] for p in points}):
        mine = [p for p in points if p["realisation"] == real and not p["terminated"]]
        unc = [p for p in mine if not p["coupled"]]
        cou = [p for p in mine if p["coupled"]]
        rows = []
        for p in cou:
            ok = [u[EPS_KEY] for u in unc if u[E_KEY] <= p[E_KEY]]
            ref = min(ok) if ok else None
            rows.append({"label": p["label"], "e": p[E_KEY], "eps": p[EPS_KEY], "best_uncoupled_eps": ref,
                         "eps_ratio_at_equal_e": p[EPS_KEY] / ref if ref else None})  # fmt: skip
        cf = _front(cou)
        front_rows = [r for r in rows if (r["e"], r["eps"]) in cf and r["eps_ratio_at_equal_e"] is not None]
        ratios = [r["eps_ratio_at_equal_e"] for r in front_rows]
        out[real] = {
            "fronts": {"coupled": cf, "uncoupled": _front(unc)},
            "laws": rows,
            "best_ratio": min(ratios) if ratios else None,
            "median_front_ratio": float(np.median(ratios)) if ratios else None,
            "coupled_dominates": bool(ratios) and all(r < 1 for r in ratios),
            "excluded_terminated": [p["label"] for p in points if p["realisation"] == real and p["terminated"]],
        }
    return out


def plot_tradeoff(points: list[dict[str, Any]], path: Path, title: str) -> None:
    """RMS e against RMS ε, one marker per law, fronts drawn (needs matplotlib: the viz extra)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
    for ax, real in zip(axes, ("cascade", "torque"), strict=True):
        mine = [p for p in points if p["realisation"] == real and not p["terminated"]]
        for coupled, colour, name in ((False, "tab:blue", "uncoupled (own gain s)"),
                                      (True, "tab:red", "coupled (neighbour weight κ)")):  # fmt: skip
            ps = [p for p in mine if p["coupled"] == coupled]
            if not ps:
                continue
            ax.scatter([p[E_KEY] for p in ps], [p[EPS_KEY] for p in ps], c=colour, s=22, alpha=0.8, label=name)
            f = _front(ps)
            ax.step([x for x, _ in f], [y for _, y in f], where="post", c=colour, lw=1)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("RMS position error e from the first event [m]")
        ax.set_ylabel("RMS synchronisation error ε from the first event [m]")
        ax.set_title(f"{real} realisation")
        ax.grid(True, which="both", alpha=0.3)
        if mine:
            ax.legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def summary_markdown(task_id: str, dom: dict[str, Any], n_laws: int, n_episodes: int) -> str:
    lines = [f"Task `{task_id}`, validation, {n_episodes} episodes, {n_laws} laws.", "",
             "| realisation | coupled front dominates | best ε ratio at equal e | median front ratio | "
             "coupled laws ended early |", "|---|---|---|---|---|"]  # fmt: skip
    for real, d in dom.items():
        best = "–" if d["best_ratio"] is None else f"{d['best_ratio']:.3f}"
        med = "–" if d["median_front_ratio"] is None else f"{d['median_front_ratio']:.3f}"
        lines.append(f"| {real} | {'yes' if d['coupled_dominates'] else 'no'} | {best} | {med} | "
                     f"{len(d['excluded_terminated'])} |")  # fmt: skip
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m evaluation.formation_sweep",
        description="Sweep coupled and uncoupled laws on a formation task's validation episodes; draw RMS e "
        "against RMS ε and say whether the coupled front dominates.",
        formatter_class=DefaultsHelpFormatter,
    )
    p.add_argument("--task", default="formation-vel-50ms-v0", help="a task ranked on formation_cost")
    p.add_argument("--out", required=True, help="output folder (resumable: laws already in points.jsonl are skipped)")
    p.add_argument("--max-episodes", type=int, default=None, help="only the first K validation episodes")
    p.add_argument("--only", nargs="*", default=None, help="only these law labels (default: the whole sweep)")
    args = p.parse_args(argv)
    try:
        task = make_task(args.task)
        if task.metric.name != "formation_cost":
            raise ValueError(f"task {args.task} ranks on {task.metric.name}, not on the formation cost")
        if args.max_episodes is not None and (args.max_episodes < 1):
            raise ValueError(f"--max-episodes must be >= 1, got {args.max_episodes}")
        out = Path(args.out)
        if out.exists() and not out.is_dir():
            raise ValueError(f"--out {out} exists and is not a folder")
    except ValueError as exc:
        p.error(str(exc))
    out.mkdir(parents=True, exist_ok=True)
    laws = sweep_laws()
    if args.only is not None:
        unknown = sorted(set(args.only) - {law.label for law in laws})
        if unknown:
            p.error(f"unknown law label(s) {unknown}")
        laws = [law for law in laws if law.label in args.only]
    path = out / "points.jsonl"
    done = {json.loads(x)["label"]: json.loads(x) for x in path.read_text().splitlines()} if path.is_file() else {}
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover - tqdm is in every extra that runs this
        tqdm = None  # type: ignore[assignment]
    todo = [law for law in laws if law.label not in done]
    bar = tqdm(total=len(todo), desc="laws", unit="law") if tqdm else None
    for law in todo:
        r = evaluate_law(args.task, law, "validation", args.max_episodes)
        s = r["summary"]
        row = {**{k: v for k, v in dataclasses.asdict(law).items() if k != "kwargs"},
               **{k: s[k]["mean"] for k in (E_KEY, EPS_KEY, "formation_cost", "peak_sync_error_after_event",
                                            "recovery_time", "closest_approach")},
               "terminated": s["terminated"]["mean"] > 0, "n_episodes": len(r["episodes"])}  # fmt: skip
        with path.open("a") as f:
            f.write(json.dumps(row) + "\n")
        done[law.label] = row
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    points = [done[law.label] for law in laws if law.label in done]
    n_eps = points[0]["n_episodes"] if points else 0
    dom = dominance(points)
    (out / "summary.json").write_text(json.dumps({"task": args.task, "dominance": dom}, indent=1))
    md = summary_markdown(args.task, dom, len(points), n_eps)
    (out / "summary.md").write_text(md)
    try:
        plot_tradeoff(points, out / "tradeoff.png", f"{args.task}: validation, from the first event")
    except ImportError:
        print("tradeoff.png not drawn: needs matplotlib (pip install 'sync-formation-env[viz]')", file=sys.stderr)
    print(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
