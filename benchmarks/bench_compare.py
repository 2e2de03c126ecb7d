"""Two versions of the environment package compared on this machine in one sitting.

    python -m benchmarks.bench_compare ROOT [--sizes 1 1024 8192] [--rounds 4] ...

The core rates of :mod:`benchmarks.bench` (the engine, :class:`~sync_formation_env.vector.BatchedEnv` with
staggered auto-resets, the PettingZoo env) are measured in fresh interpreters that import
``sync_formation_env`` from ``ROOT`` (the reference, e.g. a worktree of an earlier commit) and from this
checkout, alternating for ``--rounds`` rounds (the order swaps every round); the ranges over the rounds,
the ratio this / reference of each round (range and median) and the ratio of the best rates are printed.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np

from sync_formation_env._cli import DefaultsHelpFormatter

from . import bench
from .bench import CORE_METRICS, BenchSettings, _fmt, _machine

__all__ = ["compare", "format_comparison", "main"]


def _core_in_subprocess(root: Path, s: BenchSettings) -> dict[str, Any]:
    """:func:`core_rates` measured in a fresh interpreter that imports the package from ``root``."""
    args = [sys.executable, str(Path(bench.__file__).resolve()), "--core-json", "--sizes", *map(str, s.sizes),
            "--seconds", str(s.seconds), "--repeats", str(s.repeats), "--seed", str(s.seed)]  # fmt: skip
    # bench.py runs as a script: its folder, not the checkout, is on the path, so the package comes from root
    env = {**os.environ, "PYTHONPATH": str(root)}
    done = subprocess.run(args, env=env, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"the measurement with PYTHONPATH={root} failed:\n{done.stderr[-2000:]}")
    data = json.loads(done.stdout.strip().splitlines()[-1])
    if Path(data["package"]) != (root / "sync_formation_env").resolve():
        raise RuntimeError(f"PYTHONPATH={root} imported sync_formation_env from {data['package']}")
    return {k: ({int(b): r for b, r in v.items()} if isinstance(v, dict) else v) for k, v in data.items()}


def compare(reference: Path, s: BenchSettings, rounds: int) -> dict[str, Any]:
    """Alternate :func:`core_rates` of the package under ``reference`` and of this checkout, ``rounds`` times.

    :returns: ``{"reference": [...], "this": [...], "ratios": {metric: {B: [this / reference per round]}}}``.
    """
    here = Path(__file__).resolve().parents[1]
    runs: dict[str, list[dict[str, Any]]] = {"reference": [], "this": []}
    for r in range(rounds):
        order = (("reference", reference), ("this", here)) if r % 2 == 0 else (("this", here), ("reference", reference))
        for name, root in order:
            runs[name].append(_core_in_subprocess(root, s))
    ratios = {
        m: {B: [t[m][B] / o[m][B] for t, o in zip(runs["this"], runs["reference"], strict=True)] for B in runs["this"][0][m]}
        for m in CORE_METRICS
    }  # fmt: skip
    return {**runs, "ratios": ratios}


def format_comparison(result: dict[str, Any]) -> str:
    """The comparison as a Markdown table: the ranges over the rounds, the ratio this / reference of each round
    (range and median) and the ratio of the best rates (other load only ever slows a window down)."""
    lines = [
        "| metric | B | reference [per s] | this [per s] | this / reference: range (median) | best / best |",
        "|---|---|---|---|---|---|",
    ]
    for m in CORE_METRICS:
        for B, ratio in result["ratios"][m].items():
            ref = [run[m][B] for run in result["reference"]]
            new = [run[m][B] for run in result["this"]]
            lines.append(
                f"| {m} | {B} | {_fmt(min(ref))} – {_fmt(max(ref))} | {_fmt(min(new))} – {_fmt(max(new))} | "
                f"{min(ratio):.2f} – {max(ratio):.2f} ({float(np.median(ratio)):.2f}) | {max(new) / max(ref):.2f} |"
            )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Command line: ``python -m benchmarks.bench_compare ROOT [--sizes ...] [--rounds 4] [--json out.json]``."""
    p = argparse.ArgumentParser(prog="python -m benchmarks.bench_compare", description=__doc__.split("\n")[0],
                                formatter_class=DefaultsHelpFormatter)  # fmt: skip
    d = BenchSettings()
    p.add_argument("root", nargs="?", default="", help="the folder holding the reference sync_formation_env")
    p.add_argument("--sizes", type=int, nargs="+", default=[1, 1024, 8192], help="batch sizes B")
    p.add_argument("--seconds", type=float, default=d.seconds, help="length of one timed window [s]")
    p.add_argument("--repeats", type=int, default=d.repeats, help="timed windows per measurement (best kept)")
    p.add_argument("--rounds", type=int, default=4, help="alternations of the two versions")
    p.add_argument("--json", default="", help="output JSON path ('' to skip)")
    p.add_argument("--seed", type=int, default=d.seed, help="seed of the random actions")
    a = p.parse_args(argv)
    if a.rounds < 1:
        p.error(f"--rounds must be >= 1, got {a.rounds}")
    s = BenchSettings(tuple(a.sizes), a.seconds, a.repeats, a.json, False, a.seed)
    root = Path(a.root).resolve() if a.root else None
    if root is None or not (root / "sync_formation_env" / "__init__.py").is_file():
        p.error(f"ROOT {a.root!r}: no sync_formation_env package there")
    result = compare(root, s, a.rounds)
    print(f"reference: {root}; this: {Path(__file__).resolve().parents[1]}; machine: {_machine()}")
    print(format_comparison(result))
    if a.json:
        with open(a.json, "w") as f:
            json.dump(result, f, indent=2)
        print(f"wrote {a.json}")
    return result


if __name__ == "__main__":
    main()
