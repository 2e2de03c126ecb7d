"""Evaluate named policies (or model files) on named scenarios over several seeds.

``python -m evaluation.evaluate --out results/main`` (the main job: :data:`DEFAULT_POLICIES` on the ``paper`` and
``disturbed`` scenarios; console script ``sync-formation-evaluate``) writes into ``--out``:

* ``episodes.csv``, ``episodes.json`` — one row per (policy, scenario, torque limit, seed) with every
  metric of :mod:`evaluation.metrics`, and on a scenario with events the episode's ``drawn_events``
  (:func:`~sync_formation_env.events.describe_events`; in the CSV as JSON);
* ``summary.json`` — a list with one object per (policy, scenario, torque limit): ``policy``,
  ``scenario``, ``torque_limit``, ``seeds`` and the mean over seeds of every metric (plus ``<metric>_ci95``);
  for the synchronous controller and its ablations also ``controller``: its settings
  (:class:`~baselines.controller_settings.ControllerSettings`) and gains, as run;
* ``summary.md`` — the same as a Markdown table, mean ± 95% half-width over seeds;
* ``fig2_trajectories_<scenario>_<policy>.png`` and ``fig3_errors_<scenario>_<policy>.png`` (seed
  of the first episode), and with ``--video`` ``episode_<scenario>_<policy>.gif``. ``<policy>`` is the
  policy's name, or for a model file ``<folder>_<stem>`` (``runs/ppo_residual_mismatch_s0/model.zip`` ->
  ``ppo_residual_mismatch_s0_model``, see :func:`figure_tag`); with ``--torque-limit`` ``_tau<τ_max>`` follows.

The script runs on the core install. Figures need the ``viz`` extra (matplotlib, pillow): without
matplotlib they are skipped with a message naming the extra (``--video`` without pillow is an error);
the progress bar uses tqdm when it is installed and prints one line per run otherwise. Every flag is
checked before the first episode runs (``error:`` and exit code 2).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import importlib.util
import json
import math
import os
import re
import sys
from pathlib import Path
from typing import Any

import numpy as np

from baselines import POLICY_NAMES
from baselines.synchronous import SynchronousController
from sync_formation_env._cli import DefaultsHelpFormatter, prog_name
from sync_formation_env.events import describe_events
from sync_formation_env.scenarios import make_config, scenario_names

from .metrics import METRIC_NAMES, episode_metrics, summarise
from .registry import check_policy_spec, load_policy
from .rollout import run_episodes

__all__ = ["main", "parse_seeds", "evaluate", "figure_tag", "check_out_dir", "check_policy_specs"]

VIZ_HINT = "pip install 'sync-formation-env[viz]'"
#: the main job: the paper's run, and the disturbed formation where the coupling changes the outcome
DEFAULT_SCENARIOS = ("paper", "disturbed")
#: the synchronous controller and its ablation, and the cascade law that is best on the formation tasks with its
#: own-gain ablation
DEFAULT_POLICIES = ("synchronous", "uncoupled", "synchronous-cascade-swept", "uncoupled-cascade-swept")

_TABLE_METRICS = (
    ("rms_position_error", "RMS e [m]"), ("peak_position_error", "peak e [m]"), ("final_position_error", "final e [m]"),
    ("rms_sync_error", "RMS ε [m]"), ("peak_sync_error", "peak ε [m]"), ("final_sync_error", "final ε [m]"),
    ("rms_sync_error_after_startup", "RMS ε, t ≥ t_s [m]"), ("peak_sync_error_after_startup", "peak ε, t ≥ t_s [m]"),
    ("settling_time", "settle [s]"), ("control_effort", "RMS τ [N·m]"), ("saturated_fraction", "sat."),
    ("terminated", "early end"), ("return", "return"), ("formation_cost", "J [m]"),
    ("peak_sync_error_after_event", "peak ε, events [m]"),
)  # fmt: skip
#: synchronisation errors below this [m] are round-off (e.g. a symmetric team whose ε is exactly 0 in exact
#: arithmetic): the table and Fig. 3 show them as 0
SYNC_FLOOR = 1e-9
_SYNC_COLUMNS = {"rms_sync_error", "peak_sync_error", "final_sync_error", "rms_sync_error_after_startup",
                 "peak_sync_error_after_startup", "peak_sync_error_after_event"}  # fmt: skip


def parse_seeds(text: str) -> list[int]:
    """The seeds of ``--seeds``: ``"5"`` -> 0..4; ``"3,7,11"`` -> those seeds; ``"10-14"`` -> 10..14.

    :param text: a count >= 1, a comma-separated list of seeds >= 0, or a range ``lo-hi`` with ``lo <= hi``.
    :raises ValueError: anything else, with a message that names ``--seeds`` and what is wrong.
    """
    form = "a count >= 1, a list '3,7,11' or a range '10-14'"
    try:
        if "," in text:
            seeds = [int(s) for s in text.split(",") if s.strip()]
        elif "-" in text.strip().lstrip("-"):
            lo, hi = (int(x) for x in text.strip().split("-"))
            if lo > hi:
                raise ValueError(f"--seeds range {text!r} is reversed (low > high): write '{hi}-{lo}'")
            seeds = list(range(lo, hi + 1))
        else:
            n = int(text)
            if n < 1:
                raise ValueError(f"--seeds count must be >= 1, got {text!r} ({form})")
            seeds = list(range(n))
    except ValueError as exc:
        if str(exc).startswith("--seeds"):
            raise
        raise ValueError(f"--seeds must be {form}, got {text!r}") from None
    if not seeds or any(s < 0 for s in seeds):
        raise ValueError(f"--seeds must name seeds >= 0, got {text!r}")
    return seeds


def _torque(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise ValueError(f"--torque-limit must be a number > 0 [N·m] or 'inf', got {text!r}") from None
    if not (v > 0):
        raise ValueError(f"--torque-limit must be > 0 N·m or 'inf', got {text!r}")
    return v


def _scenarios(names: list[str]) -> list[str]:
    """The scenarios of ``--scenario``: names of presets, or ``all`` alone."""
    if "all" in names:
        if len(names) > 1:
            raise ValueError(f"--scenario 'all' runs every preset and cannot be combined with others, got {names}")
        return list(scenario_names())
    unknown = [s for s in names if s not in scenario_names()]
    if unknown:
        raise ValueError(f"unknown scenario(s) {unknown}; available: {', '.join(scenario_names())}, or 'all' alone")
    return list(names)


def figure_tag(spec: str) -> str:
    """The file-name part that stands for policy ``spec`` in figure and video names.

    :param spec: a policy name (returned as it is) or a model file path, which gives ``<folder>_<stem>``
        with every character other than letters, digits, ``.``, ``_`` and ``-`` replaced by ``_``
        (``runs/ppo_residual_mismatch_s0/model.zip`` -> ``ppo_residual_mismatch_s0_model``).
    """
    if spec in POLICY_NAMES:
        return spec
    path = Path(spec)
    raw = f"{path.parent.name}_{path.stem}" if path.parent.name else path.stem
    return re.sub(r"[^A-Za-z0-9._-]+", "_", raw).strip("_.") or "model"


def _unique_tags(policies: list[str]) -> list[str]:
    tags: list[str] = []
    for spec in policies:
        tag, k = figure_tag(spec), 2
        while tag in tags:
            tag, k = f"{figure_tag(spec)}_{k}", k + 1
        tags.append(tag)
    return tags


def check_policy_specs(policies: list[str]) -> None:
    """Check every ``--policy`` before any episode runs: a known name, or an existing file with a loader.

    :raises ValueError: the first spec that :func:`evaluation.load_policy` would reject, and why.
    """
    for spec in policies:
        check_policy_spec(spec)


def check_out_dir(out: Path) -> None:
    """Create the output folder ``out`` (with its parents) or say why it cannot be one.

    :raises ValueError: ``out`` is an existing file, cannot be created, or is not writable.
    """
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {str(out)!r} is an existing file, not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ValueError(f"--out {str(out)!r}: cannot create the folder ({exc.strerror or exc})") from None
    if not os.access(out, os.W_OK):
        raise ValueError(f"--out {str(out)!r}: the folder is not writable")


def _progress(items: list, enabled: bool):
    """``items`` with a tqdm bar when tqdm is installed, else one line per item on stderr (or nothing)."""
    if not enabled:
        return items
    try:
        from tqdm import tqdm
    except ImportError:
        return _plain_progress(items)
    return tqdm(items, desc="evaluate", unit="run")


def _plain_progress(items: list):
    for k, item in enumerate(items, 1):
        print(f"evaluate: run {k}/{len(items)}", file=sys.stderr, flush=True)
        yield item


def _fmt(x: float) -> str:
    if math.isinf(x):
        return "∞" if x > 0 else "-∞"
    if not math.isfinite(x):
        return "–"
    return f"{x:.3g}" if abs(x) < 1e4 else f"{x:.2e}"


def evaluate(
    policies: list[str],
    scenarios: list[str],
    seeds: list[int],
    out: Path,
    torque_limits: list[float | None],
    max_steps: int | None = None,
    figures: bool = True,
    video: bool = False,
    progress: bool = True,
    startup_time: float = 1.0,
) -> list[dict[str, Any]]:
    """Run every (policy, scenario, torque limit) over ``seeds``, write the outputs, return the summary rows.

    :param policies: policy names or model files (:func:`evaluation.load_policy`).
    :param scenarios: preset names.
    :param seeds: one episode per seed (the environments of one batch).
    :param out: output folder (created).
    :param torque_limits: ``None`` (each preset's own) or τ_max values [N·m] (``inf``: unlimited, physical units).
    :param max_steps: optional cap on the steps per episode.
    :param figures: write Fig. 2 and Fig. 3 per run (needs matplotlib).
    :param video: write an animated GIF of the first seed per run (needs pillow).
    :param progress: show progress (tqdm when installed).
    :param startup_time: ``t_s`` [s] of the ``*_after_startup`` metrics.
    """
    check_out_dir(out)
    combos = [(sc, tl, p, tag) for sc in scenarios for tl in torque_limits for p, tag in zip(policies, _unique_tags(policies), strict=True)]  # fmt: skip
    rows: list[dict[str, Any]] = []
    summary: list[dict[str, Any]] = []

    for sc, tl, pname, ptag in _progress(combos, progress):
        over: dict[str, Any] = {}
        if tl is not None:
            over = {"torque_limit": tl} if math.isfinite(tl) else {"torque_limit": tl, "action_mode": "physical"}
        cfg = make_config(sc, **over)
        # the random policy draws from a generator seeded by the evaluation's seeds (reproducible runs)
        extra = {"rng": np.random.default_rng(seeds)} if pname == "random" else {}
        policy = load_policy(pname, cfg, **extra)
        trace = run_episodes(cfg, policy, seeds, max_steps=max_steps)
        eps = episode_metrics(trace, startup_time=startup_time)
        tag = {"policy": pname, "scenario": sc, "torque_limit": cfg.torque_limit}
        for j, (seed, ep) in enumerate(zip(seeds, eps, strict=True)):
            drawn = describe_events(trace.events[j]) if trace.events is not None else []
            rows.append({**tag, "seed": seed, **ep, **({"drawn_events": drawn} if drawn else {})})
        stats = summarise(eps)
        distinct = len({np.round(trace.position[:, j], 12).tobytes() for j in range(len(seeds))})
        summary.append(
            {
                **tag,
                "seeds": len(seeds),
                "distinct_episodes": distinct,
                "startup_time": startup_time,
                **{k: stats[k]["mean"] for k in METRIC_NAMES},
                **{f"{k}_ci95": stats[k]["ci95"] for k in METRIC_NAMES},
                **_controller_record(policy),
            }  # fmt: skip
        )
        suffix = f"{sc}_{ptag}" + ("" if tl is None else f"_tau{_fmt(cfg.torque_limit)}")
        if figures:
            from .figures import plot_errors, plot_trajectories

            title = f"{pname} on {sc} (τ_max = {_fmt(cfg.torque_limit)} N·m, seed {seeds[0]})"
            plot_trajectories(trace, out / f"fig2_trajectories_{suffix}.png", title=title)
            plot_errors(trace, out / f"fig3_errors_{suffix}.png", title=title)
        if video:
            from .figures import save_video

            save_video(cfg, load_policy(pname, cfg), seeds[0], out / f"episode_{suffix}.gif", max_steps=max_steps)
    _write(out, rows, summary)
    return summary


def _controller_record(policy: Any) -> dict[str, Any]:
    """``{"controller": {"settings", "gains"}}`` for a synchronous controller (what exactly ran), else ``{}``."""
    if not isinstance(policy, SynchronousController):
        return {}
    return {"controller": {"settings": policy.settings.to_dict(), "gains": dataclasses.asdict(policy.gains)}}


def _json_safe(x: Any) -> Any:
    if isinstance(x, float) and not math.isfinite(x):
        return None if math.isnan(x) else ("inf" if x > 0 else "-inf")
    return x


def _write(out: Path, rows: list[dict[str, Any]], summary: list[dict[str, Any]]) -> None:
    with open(out / "episodes.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(dict.fromkeys(k for r in rows for k in r)), restval="")
        w.writeheader()
        w.writerows({k: json.dumps(v) if isinstance(v, list) else v for k, v in r.items()} for r in rows)
    safe_rows = [{k: _json_safe(v) for k, v in r.items()} for r in rows]
    (out / "episodes.json").write_text(json.dumps(safe_rows, indent=1))
    safe_summary = [{k: _json_safe(v) for k, v in r.items()} for r in summary]
    (out / "summary.json").write_text(json.dumps(safe_summary, indent=1))
    head = ["policy", "scenario", "τ_max [N·m]"] + [h for _, h in _TABLE_METRICS]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    same = sorted({r["scenario"] for r in summary if r["seeds"] > 1 and r.get("distinct_episodes") == 1})
    for r in summary:
        cells = [r["policy"], r["scenario"], _fmt(r["torque_limit"])]
        for k, _ in _TABLE_METRICS:
            m, ci = r[k], r[f"{k}_ci95"]
            if k in _SYNC_COLUMNS and math.isfinite(m) and abs(m) < SYNC_FLOOR:
                cells.append("0")  # round-off, not a signal
                continue
            shown = math.isfinite(ci) and ci > 1e-9 * abs(m) + 1e-15  # not round-off between identical runs
            cells.append(f"{_fmt(m)} ± {_fmt(ci)}" if shown else _fmt(m))
        lines.append("| " + " | ".join(cells) + " |")
    n = summary[0]["seeds"] if summary else 0
    identical = (f" On {', '.join(f'`{x}`' for x in same)} every seed gives the same episode (the preset draws "
                 "nothing: no reset noise, no events), so there is no ± to give." if same else "")  # fmt: skip
    note = (
        f"\nMean ± 95% half-width over {n} seeds (no ± where all seeds agree; metrics: evaluation/metrics.py; "
        "ε in the shape's scaled coordinates, below 1e-9 m shown as 0 (round-off); t_s: the start-up left out; "
        "settle '–': never within 5 cm; J: the formation cost, w_ε = 1, from the first event on (the whole "
        f"episode without events); peak ε, events: mean over the drawn events, '–' without events).{identical}\n"
    )
    (out / "summary.md").write_text("\n".join(lines) + "\n" + note)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=prog_name("python -m evaluation.evaluate"), description=__doc__.split("\n\n")[0],
                                formatter_class=DefaultsHelpFormatter)  # fmt: skip
    p.add_argument("--policy", nargs="+", default=list(DEFAULT_POLICIES),
                   help=f"policy names or model files; names: {', '.join(POLICY_NAMES)}")  # fmt: skip
    p.add_argument(
        "--scenario", nargs="+", default=list(DEFAULT_SCENARIOS),
        help=f"scenario names or 'all' ({', '.join(scenario_names())})",
    )
    p.add_argument("--seeds", default="100-104", help="count N (0..N-1), list '3,7,11' or range '10-14'")
    p.add_argument("--out", default="results/eval", help="output folder")
    p.add_argument("--torque-limit", nargs="+", default=None,
                   help="override τ_max [N·m] (one or more; 'inf' = unlimited, physical action units; "
                        "default: each scenario's own limit)")  # fmt: skip
    p.add_argument("--steps", type=int, default=None, help="cap the steps per episode (default: the whole horizon)")
    p.add_argument("--startup-time", type=float, default=1.0,
                   help="t_s [s]: the after-start-up ε metrics count from this time (default 1 s)")  # fmt: skip
    p.add_argument("--no-figures", action="store_true", help="skip Fig. 2 / Fig. 3")
    p.add_argument("--video", action="store_true", help="also write an animated GIF of the first seed's episode")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def main(argv: list[str] | None = None) -> int:
    """Command line: see ``python -m evaluation.evaluate --help``. Returns the exit code (2: bad flags)."""
    p = _parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    for k in range(len(argv) - 1):  # `--seeds -3,-2`: argparse would take the value for an option
        if argv[k] == "--seeds" and argv[k + 1].startswith("-") and argv[k + 1][1:2].isdigit():
            argv[k : k + 2] = [f"--seeds={argv[k + 1]}"]
            break
    args = p.parse_args(argv)
    figures = not args.no_figures
    try:
        scenarios = _scenarios(list(args.scenario))
        seeds = parse_seeds(args.seeds)
        limits: list[float | None] = [None] if args.torque_limit is None else [_torque(t) for t in args.torque_limit]
        if not (math.isfinite(args.startup_time) and args.startup_time >= 0):
            raise ValueError(f"--startup-time must be a finite number >= 0 s, got {args.startup_time}")
        if args.steps is not None and args.steps < 1:
            raise ValueError(f"--steps must be >= 1, got {args.steps}")
        check_policy_specs(list(args.policy))
        if args.video and importlib.util.find_spec("PIL") is None:
            raise ValueError(f"--video needs pillow, part of the 'viz' extra: {VIZ_HINT}")
        check_out_dir(Path(args.out))
    except ValueError as exc:
        p.print_usage(sys.stderr)
        print(f"{p.prog}: error: {exc}", file=sys.stderr)
        return 2
    if figures and importlib.util.find_spec("matplotlib") is None:
        print(f"note: figures skipped: they need matplotlib, part of the 'viz' extra ({VIZ_HINT}); "
              "pass --no-figures to silence this", file=sys.stderr)  # fmt: skip
        figures = False
    try:
        summary = evaluate(args.policy, scenarios, seeds, Path(args.out), limits, args.steps,
                           figures=figures, video=args.video, progress=not args.no_progress,
                           startup_time=args.startup_time)  # fmt: skip
    except ValueError as exc:
        print(f"{p.prog}: error: {exc}", file=sys.stderr)
        return 2
    print((Path(args.out) / "summary.md").read_text())
    print(f"wrote {len(summary)} summary rows to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
