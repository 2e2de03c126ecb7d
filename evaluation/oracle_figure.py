"""Figures of the oracle's convergence records (:mod:`evaluation.oracle_exact`'s JSON files).

    python -m evaluation.oracle_figure docs/results/oracle/mismatch_validation16.json --out convergence.png

Left: every problem's cost along its iterations, as the excess over the cost it stopped at (fine stage; per file
at the horizon most files share, the median over problems and the band of 90 % of them). Flat on the right means that more iterations of the same
method would not have lowered the cost by more than the band shows. Right (with several files of one task and
episodes at different ``--horizon``): the best sequence found against the horizon it was optimised over, on the
episodes the files share.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from sync_formation_env._cli import DefaultsHelpFormatter

__all__ = ["excess_curves", "plot", "main"]


def excess_curves(summary: dict[str, Any], stage: int = -1) -> tuple[np.ndarray, np.ndarray]:
    """``(iterations, excess)``: each problem's relative excess ``cost(k) / cost(end) − 1`` of stage ``stage``
    on a common log-spaced grid of iterations (``(P, K)``; after a problem stopped, 0)."""
    traces = [np.array(p["stages"][stage]["trace"], dtype=float) for p in summary["problems"]]
    top = max(t[-1, 0] for t in traces)
    grid = np.unique(np.round(np.geomspace(1, max(top, 1), 60)))
    rows = []
    for t in traces:
        final = t[-1, 1]
        y = np.interp(grid, t[:, 0], t[:, 1]) / final - 1.0  # the cost is recorded at log-spaced iterations
        y[grid > t[-1, 0]] = 0.0
        rows.append(np.maximum(y, 0.0))
    return grid, np.array(rows)


def _common_seeds(summaries: list[dict[str, Any]]) -> set[int]:
    return set.intersection(*({e["seed"] for e in s["episodes"]} for s in summaries))


def _ratio_on(summary: dict[str, Any], seeds: set[int]) -> float:
    """The file's RMS e ratio (found / law) over the episodes ``seeds`` only."""
    eps = [e for e in summary["episodes"] if e["seed"] in seeds]
    return float(np.sqrt(np.mean([e["oracle_rms"] ** 2 for e in eps]) / np.mean([e["law_rms"] ** 2 for e in eps])))


def plot(summaries: list[dict[str, Any]], out: Path) -> None:
    """Draw the figure (module docstring) of one or more oracle JSON summaries into ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    horizons = sorted({s["horizon_s"] for s in summaries})
    fig, axes = plt.subplots(
        1, 2 if len(horizons) > 1 else 1, figsize=(11 if len(horizons) > 1 else 6, 4), squeeze=False
    )
    ax = axes[0, 0]
    common = max(horizons, key=lambda h: sum(s["horizon_s"] == h for s in summaries))
    for k, s in enumerate(x for x in summaries if x["horizon_s"] == common):  # the horizon most files share
        grid, y = excess_curves(s)
        lo, med, hi = np.percentile(y, [5, 50, 95], axis=0)
        c = plt.get_cmap("tab10")(k % 10)
        ax.plot(grid, med, color=c, label=f"{s['task']}, {s['horizon_s']:g} s: median of {y.shape[0]} problems")
        ax.fill_between(grid, np.maximum(lo, 1e-12), np.maximum(hi, 1e-12), color=c, alpha=0.2)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_ylim(1e-8, None)
    ax.set_xlabel("L-BFGS-B iteration (5 ms stage)")
    ax.set_ylabel("cost / cost at stop − 1")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    if len(horizons) > 1:
        ax = axes[0, 1]
        for task in dict.fromkeys(s["task"] for s in summaries):
            mine = [s for s in summaries if s["task"] == task]
            if len({s["horizon_s"] for s in mine}) < 2:
                continue
            seeds = _common_seeds(mine)
            pts = sorted((s["horizon_s"], _ratio_on(s, seeds)) for s in mine)
            ax.plot([p[0] for p in pts], [p[1] for p in pts], "o-", label=f"{task} ({len(seeds)} episodes)")
        ax.set_xlabel("optimised horizon [s] (replayed for 0.5 s less, then the law)")
        ax.set_ylabel("RMS e, best sequence found / law")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m evaluation.oracle_figure", description=__doc__.split("\n\n")[0],
                                formatter_class=DefaultsHelpFormatter)  # fmt: skip
    p.add_argument("files", nargs="+", help="oracle JSON files (python -m evaluation.oracle_exact --json)")
    p.add_argument("--out", default="oracle_convergence.png", help="the figure's file")
    args = p.parse_args(argv)
    summaries = []
    for f in args.files:
        try:
            s = json.loads(Path(f).read_text())
        except (OSError, ValueError) as exc:
            p.error(f"{f}: cannot read an oracle JSON file ({exc})")
        if "problems" not in s:
            p.error(f"{f}: no per-problem convergence records (written by an older oracle); run it again")
        summaries.append(s)
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        p.error("the figure needs matplotlib: pip install -e '.[viz]'")
    plot(summaries, Path(args.out))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
