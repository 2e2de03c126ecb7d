"""Does synchronisation pay? Coupled laws against their uncoupled ablations on asymmetric formations.

``python -m evaluation.sync_study --draws 20 --out results/sync_study`` runs every candidate pair of
:data:`CANDIDATES` (a coupled law and the same law with its coupling gains at zero) on the
``asymmetric`` preset and on ``--draws`` procedural formations (:func:`~sync_formation_env.generate_formation`
with :data:`STUDY_RANGES`: N = 4 or 5, asymmetric angle sets, the first seeds of the *test* split),
with unlimited torque and with 50 N·m, one episode each (seed 0: these formations have no reset noise),
and checks the criteria of the study:

* unlimited torque, on ``asymmetric`` and on the median draw (median over draws of the per-draw ratio
  coupled / uncoupled): RMS ε after the start-up ≤ ½, peak ε after the start-up ≤ ⅓, RMS position
  error ≤ 1.1;
* 50 N·m: on every draw the coupled law does not end early where the uncoupled one does not, and its
  RMS ε after the start-up is no higher than the uncoupled one's on the median draw;
* ``paper`` preset, 50 N·m: the coupled law's final position error < 0.01 m.

It writes ``rows.json`` (one row per formation, torque limit and candidate, with both laws' metrics),
``summary.json`` and ``summary.md`` (the criteria, the medians and the worst draw per candidate).
Each formation and torque limit is one batched engine with one environment per distinct policy (a
policy shared by several candidates, as most uncoupled ablations are, runs once); the formations differ,
so they cannot share an engine.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from baselines import make_policy
from baselines.cascade import CascadeGains
from baselines.gains import gain_preset
from sync_formation_env import EnvConfig, FormationRanges, formation_seeds, generate_formation, make_config
from sync_formation_env._cli import DefaultsHelpFormatter

from .metrics import episode_metrics
from .rollout import run_episodes

__all__ = [
    "CANDIDATES", "STUDY_RANGES", "STUDY_SPLITS", "Candidate", "study_formations", "run_study", "resummarise", "summary_markdown", "main",
]  # fmt: skip

#: the family judged on: N = 4 or 5, asymmetric angle sets, the other ranges at their defaults
STUDY_RANGES = FormationRanges(n_robots=(4, 5), asymmetric=True)

_RATIO_KEYS = ("rms_sync_error_after_startup", "peak_sync_error_after_startup", "rms_position_error")
_BOUNDS = {"rms_sync_error_after_startup": 0.5, "peak_sync_error_after_startup": 1.0 / 3.0, "rms_position_error": 1.1}


@dataclasses.dataclass(frozen=True)
class Candidate:
    """A coupled law and its uncoupled ablation, each a :func:`~baselines.make_policy` name with keywords.

    :param description: one line for the tables.
    :param coupled: ``(policy name, keywords)`` of the coupled law.
    :param uncoupled: ``(policy name, keywords)`` of the same law with the coupling gains at zero.
    """

    description: str
    coupled: tuple[str, dict[str, Any]]
    uncoupled: tuple[str, dict[str, Any]]


def _ff(**kw: Any) -> dict[str, Any]:
    return {"steering_feedforward": True, **kw}


def _ref(rho: float, power: float, **kw: Any) -> dict[str, Any]:
    gains = dataclasses.replace(gain_preset("default").uncoupled(), k_ref=rho, k_ref_power=power)
    return _ff(gains=gains, **kw)


#: the candidate pairs (the default ``synchronous`` first)
CANDIDATES: dict[str, Candidate] = {
    "default": Candidate("the default synchronous / uncoupled (heading_scaled, no steering feed-forward)",
                         ("synchronous", {}), ("uncoupled", {})),
    "paper": Candidate("the paper's realisation (heading, F = f·h, with feed-forward)",
                       ("synchronous-heading-default", {}), ("uncoupled-heading-default", {})),
    "feedforward": Candidate("heading_scaled with the steering feed-forward, the SPEC coupling force",
                             ("synchronous", _ff()), ("uncoupled", _ff())),
    "bounded": Candidate("as feedforward, every coupling term bounded by 5 cm·tanh (Lawton-Beard-Young)",
                         ("synchronous", _ff(coupling_bound=0.05)), ("uncoupled", _ff())),
    "feedforward-scale": Candidate("as feedforward, saturation scales the whole wheel pair",
                                   ("synchronous", _ff(saturation="scale")), ("uncoupled", _ff(saturation="scale"))),
    "reference": Candidate("heading_scaled + feed-forward, reference-shift coupling ρ = 0.1 |c|",
                           ("synchronous", _ref(0.1, 1.0)), ("uncoupled", _ff())),
    "reference-bounded": Candidate("reference-shift coupling ρ = 0.3 |c|, shift bounded by 5 cm·tanh",
                                   ("synchronous", _ref(0.3, 1.0, coupling_bound=0.05)), ("uncoupled", _ff())),
    "cascade": Candidate("the velocity-level cascade (baselines.cascade), SPEC coupling β = 2 /s",
                         ("synchronous-cascade", {"gains": CascadeGains(beta=2.0, k_ref=0.0)}), ("uncoupled-cascade", {})),
    "cascade-reference": Candidate("the cascade, reference-shift coupling ρ = 0.5 |c| (synchronous-cascade)",
                                   ("synchronous-cascade", {}), ("uncoupled-cascade", {})),
    "cascade-reference-scheduled": Candidate(
        "as cascade-reference; the ablation keeps the shift's own-gain part (σ = 0.5 |c|)",
        ("synchronous-cascade", {}), ("uncoupled-cascade-scheduled", {})),
}  # fmt: skip


#: the formation-seed splits a study can draw from: ``test`` judges, ``train`` is for choosing gains
STUDY_SPLITS = ("test", "train")


def study_formations(
    draws: int, ranges: FormationRanges = STUDY_RANGES, split: str = "test"
) -> list[tuple[str, int | None, EnvConfig]]:
    """``asymmetric`` and the first ``draws`` formations of ``split``: ``(name, formation seed, config)``.

    :param draws: number of procedural formations (>= 0).
    :param ranges: the ranges they are drawn from.
    :param split: one of :data:`STUDY_SPLITS`: ``"test"`` (the study's judges) or ``"train"``
        (other draws, to choose a candidate's gains on without looking at the judges).
    """
    if isinstance(draws, bool) or not isinstance(draws, int) or draws < 0:
        raise ValueError(f"draws must be an integer >= 0, got {draws!r}")
    if split not in STUDY_SPLITS:
        raise ValueError(f"split must be one of {STUDY_SPLITS}, got {split!r}")
    out: list[tuple[str, int | None, EnvConfig]] = [("asymmetric", None, make_config("asymmetric"))]
    for seed in formation_seeds(split, draws) if draws else ():
        out.append((f"draw-{seed}", seed, generate_formation(seed, ranges)))
    return out


def _limited(cfg: EnvConfig, torque_limit: float) -> EnvConfig:
    over: dict[str, Any] = {"torque_limit": torque_limit}
    if math.isinf(torque_limit):
        over["action_mode"] = "physical"
    return dataclasses.replace(cfg, **over)


def _key(spec: tuple[str, dict[str, Any]]) -> str:
    return spec[0] + repr(sorted(spec[1].items()))


class _Stacked:
    """Several policies side by side in one batch: environment ``k`` is driven by ``policies[k]``."""

    def __init__(self, policies: list[Any]) -> None:
        self.policies = policies

    def reset(self, batch_size: int, env_ids: np.ndarray | None = None) -> None:
        if batch_size != len(self.policies) or env_ids is not None:
            raise ValueError("a stacked policy runs one environment per policy and resets them all at once")
        for pol in self.policies:
            pol.reset(1)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return np.concatenate([pol(obs[k : k + 1]) for k, pol in enumerate(self.policies)], axis=0)


def _metrics_many(
    cfg: EnvConfig, specs: list[tuple[str, dict[str, Any]]], steps: int | None, startup: float
) -> list[dict[str, float]]:
    """Metrics of one episode (seed 0) per policy spec, all in one batched engine (bit for bit the
    same as separate runs: the engine's environments are independent)."""
    policy = _Stacked([make_policy(name, cfg, **kwargs) for name, kwargs in specs])
    trace = run_episodes(cfg, policy, [0] * len(specs), max_steps=steps)
    out = episode_metrics(trace, startup_time=startup)
    for j, m in enumerate(out):
        s = np.linalg.norm(trace.sync_error[:, j], axis=-1).max(axis=1)
        late = np.where(trace.valid[:, j] & (trace.time >= startup - 1e-9), s, -np.inf)
        m["time_of_peak_sync_after_startup"] = (
            float(trace.time[int(np.argmax(late))]) if np.isfinite(late).any() else math.nan
        )
    return out


def _ratio(a: float, b: float) -> float:
    """``a / b``; a coupled metric that is missing (NaN: the episode ended before t_s) or infinite while
    the uncoupled one is finite counts as the worst ratio, ``inf``."""
    if math.isnan(b) or math.isinf(b):
        return math.nan
    if math.isnan(a) or math.isinf(a):
        return math.inf
    return a / b if b > 0 else (1.0 if a == 0 else math.inf)


def run_study(
    candidates: list[str],
    draws: int,
    torque_limits: list[float],
    steps: int | None = None,
    startup_time: float = 1.0,
    progress: bool = True,
    split: str = "test",
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Run the study; returns ``(rows, summary)`` (see the module docstring).

    :param candidates: names in :data:`CANDIDATES`.
    :param draws: number of procedural formations besides ``asymmetric``.
    :param torque_limits: torque limits [N·m] (``inf``: unlimited).
    :param steps: cap on the steps per episode (default: the whole horizon).
    :param startup_time: ``t_s`` [s] of the after-start-up metrics.
    :param progress: print one line per formation to stderr.
    :param split: the formation seeds drawn (:func:`study_formations`).
    """
    unknown = [c for c in candidates if c not in CANDIDATES]
    if unknown or not candidates:
        raise ValueError(f"unknown candidate(s) {unknown}; available: {', '.join(CANDIDATES)}")
    for tl in torque_limits:
        if not (tl > 0):
            raise ValueError(f"torque limits must be > 0 N·m (inf: unlimited), got {tl!r}")
    forms = study_formations(draws, split=split)
    rows: list[dict[str, Any]] = []
    for fname, fseed, base in forms:
        for tl in torque_limits:
            cfg = _limited(base, tl)
            specs: dict[str, tuple[str, dict[str, Any]]] = {}
            for cname in candidates:
                for spec in (CANDIDATES[cname].coupled, CANDIDATES[cname].uncoupled):
                    specs.setdefault(_key(spec), spec)
            cache = dict(zip(specs, _metrics_many(cfg, list(specs.values()), steps, startup_time), strict=True))
            for cname in candidates:
                cand = CANDIDATES[cname]
                res = {
                    role: cache[_key(spec)] for role, spec in (("coupled", cand.coupled), ("uncoupled", cand.uncoupled))
                }
                row = {
                    "candidate": cname, "formation": fname, "formation_seed": fseed, "n_robots": base.n_robots,
                    "centre": type(base.formation.centre).__name__, "torque_limit": tl,
                    "coupled": res["coupled"], "uncoupled": res["uncoupled"],
                    "ratio": {k: _ratio(res["coupled"][k], res["uncoupled"][k]) for k in _RATIO_KEYS + ("rms_sync_error",)},
                }  # fmt: skip
                rows.append(row)
            if progress:
                print(f"sync_study: {fname} τ_max={tl:g} done", file=sys.stderr, flush=True)
    paper = {}
    if 50.0 in torque_limits:
        cfg = make_config("paper")
        specs = [CANDIDATES[c].coupled for c in candidates]
        for cname, m in zip(candidates, _metrics_many(cfg, specs, steps, startup_time), strict=True):
            paper[cname] = m["final_position_error"]
    return rows, _summarise(rows, candidates, torque_limits, paper)


def _summarise(
    rows: list[dict[str, Any]], candidates: list[str], torque_limits: list[float], paper: dict[str, float]
) -> list[dict[str, Any]]:
    out = []
    for cname in candidates:
        for tl in torque_limits:
            mine = [r for r in rows if r["candidate"] == cname and r["torque_limit"] == tl]
            asym = next(r for r in mine if r["formation"] == "asymmetric")
            drawn = [r for r in mine if r["formation"] != "asymmetric"]
            entry: dict[str, Any] = {"candidate": cname, "torque_limit": tl, "draws": len(drawn)}
            entry["asymmetric_ratio"] = asym["ratio"]
            med: dict[str, float] = {}
            worst: dict[str, Any] = {}
            for k in _RATIO_KEYS + ("rms_sync_error",):
                vals = np.array([r["ratio"][k] for r in drawn], dtype=float)
                defined = ~np.isnan(vals)
                med[k] = float(np.median(vals[defined])) if defined.any() else math.nan
                if defined.any():
                    j = int(np.argmax(np.where(defined, vals, -np.inf)))
                    worst[k] = {"formation": drawn[j]["formation"], "ratio": float(vals[j])}
            entry["median_ratio"], entry["worst_draw"] = med, worst
            entry["ended_early_coupled_only"] = [
                r["formation"] for r in mine if r["coupled"]["terminated"] and not r["uncoupled"]["terminated"]
            ]
            if math.isinf(tl):
                checks = {}
                for k, bound in _BOUNDS.items():
                    checks[f"asymmetric {k} <= {bound:.3g}"] = bool(asym["ratio"][k] <= bound)
                    checks[f"median {k} <= {bound:.3g}"] = bool(med[k] <= bound) if drawn else None
            else:
                checks = {
                    "no early end where uncoupled has none": not entry["ended_early_coupled_only"],
                    "median rms_sync_error_after_startup <= 1": bool(med["rms_sync_error_after_startup"] <= 1.0)
                    if drawn
                    else None,
                }
                if cname in paper and tl == 50.0:
                    entry["paper_final_position_error"] = paper[cname]
                    checks["paper final e < 0.01 m"] = bool(paper[cname] < 0.01)
            entry["checks"] = checks
            entry["meets_all"] = all(v for v in checks.values() if v is not None)
            out.append(entry)
    return out


def _json_safe(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_json_safe(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None if math.isnan(x) else ("inf" if x > 0 else "-inf")
    return x


def _fmt(x: float) -> str:
    if math.isinf(x):
        return "∞"  # the coupled episode ended before t_s, or diverged
    return "–" if math.isnan(x) else f"{x:.3g}"


def summary_markdown(summary: list[dict[str, Any]]) -> str:
    """The summary as Markdown: one line per candidate and torque limit, then the per-draw ratios."""
    head = ("| candidate | τ_max | formation(s) | RMS ε, t ≥ t_s | peak ε, t ≥ t_s | RMS e | RMS ε (all t) | "
            "early end, coupled only | meets all |")  # fmt: skip
    lines = [head, "|" + "---|" * 9]
    for s in summary:
        tl = "∞" if math.isinf(s["torque_limit"]) else f"{s['torque_limit']:g}"
        a, m = s["asymmetric_ratio"], s["median_ratio"]
        cols = [("`asymmetric`", a), (f"median of {s['draws']}", m)]
        for label, r in cols:
            early = ", ".join(s["ended_early_coupled_only"]) or "none"
            vals = " | ".join(_fmt(r.get(k, math.nan)) for k in _RATIO_KEYS + ("rms_sync_error",))
            lines.append(
                f"| {s['candidate']} | {tl} | {label} | {vals} | {early} | {'yes' if s['meets_all'] else 'no'} |"
            )
        w = s["worst_draw"]
        if w:
            vals = " | ".join(f"{_fmt(w[k]['ratio'])} ({w[k]['formation']})" if k in w else "–"
                              for k in _RATIO_KEYS + ("rms_sync_error",))  # fmt: skip
            lines.append(f"| {s['candidate']} | {tl} | worst draw | {vals} | | |")
    lines.append("")
    lines.append("Ratios coupled / uncoupled (same law, coupling gains at zero); t_s = the start-up left out.")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m evaluation.sync_study", description=__doc__.split("\n\n")[0],
                                formatter_class=DefaultsHelpFormatter)  # fmt: skip
    p.add_argument("--candidates", nargs="+", default=list(CANDIDATES), help=f"of: {', '.join(CANDIDATES)}")
    p.add_argument("--draws", type=int, default=20, help="procedural formations besides `asymmetric` (default 20)")
    p.add_argument("--torque-limit", nargs="+", default=["inf", "50"], help="τ_max [N·m] ('inf' = unlimited)")
    p.add_argument("--steps", type=int, default=None, help="cap the steps per episode (default: the whole horizon)")
    p.add_argument("--startup-time", type=float, default=1.0, help="t_s [s] of the after-start-up metrics")
    p.add_argument("--split", choices=STUDY_SPLITS, default="test",
                   help="formation seeds: 'test' (the judges) or 'train' (other draws, for choosing gains)")  # fmt: skip
    p.add_argument("--out", default="results/sync_study", help="output folder")
    p.add_argument("--no-progress", action="store_true", help="no progress lines")
    p.add_argument("--from-rows", default=None,
                   help="re-summarise a rows.json of an earlier run instead of running (ratios recomputed)")  # fmt: skip
    args = p.parse_args(argv)
    if args.from_rows is not None:
        try:
            src = Path(args.from_rows)
            old = src.with_name("summary.json")
            paper = {}
            if old.is_file():  # the paper final errors of that run, if it wrote them
                for e in json.loads(old.read_text()):
                    if "paper_final_position_error" in e:
                        paper[e["candidate"]] = float(_from_json(e["paper_final_position_error"]))
            rows, summary = resummarise(json.loads(src.read_text()), paper)
        except (OSError, ValueError, KeyError) as exc:
            p.error(f"--from-rows {args.from_rows}: {exc}")
        return _write(Path(args.out), rows, summary)
    try:
        limits = []
        for t in args.torque_limit:
            try:
                limits.append(float(t))
            except ValueError:
                raise ValueError(f"--torque-limit must be numbers or 'inf', got {t!r}") from None
        if args.draws < 0:
            raise ValueError(f"--draws must be >= 0, got {args.draws}")
        if args.steps is not None and args.steps < 1:
            raise ValueError(f"--steps must be >= 1, got {args.steps}")
        if not (math.isfinite(args.startup_time) and args.startup_time >= 0):
            raise ValueError(f"--startup-time must be a finite number >= 0 s, got {args.startup_time}")
        rows, summary = run_study(args.candidates, args.draws, limits, args.steps, args.startup_time,
                                  progress=not args.no_progress, split=args.split)  # fmt: skip
    except ValueError as exc:
        p.error(str(exc))
    return _write(Path(args.out), rows, summary)


def _write(out: Path, rows: list[dict[str, Any]], summary: list[dict[str, Any]]) -> int:
    out.mkdir(parents=True, exist_ok=True)
    (out / "rows.json").write_text(json.dumps(_json_safe(rows), indent=1))
    (out / "summary.json").write_text(json.dumps(_json_safe(summary), indent=1))
    md = summary_markdown(summary)
    (out / "summary.md").write_text(md)
    print(md)
    return 0


def _from_json(x: Any) -> Any:
    if x is None:
        return math.nan
    if x in ("inf", "-inf"):
        return math.inf if x == "inf" else -math.inf
    return x


def resummarise(
    rows: list[dict[str, Any]], paper: dict[str, float] | None = None
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Recompute the ratios and the summary of saved rows (``rows.json``); returns ``(rows, summary)``.

    :param rows: the saved rows.
    :param paper: the coupled laws' final position errors on ``paper`` at 50 N·m by candidate (from
        the run's ``summary.json``); without them that check is left out.
    """
    fixed = []
    for r in rows:
        r = dict(r)
        r["torque_limit"] = float(_from_json(r["torque_limit"]))
        for role in ("coupled", "uncoupled"):
            r[role] = {k: float(_from_json(v)) for k, v in r[role].items()}
        r["ratio"] = {k: _ratio(r["coupled"][k], r["uncoupled"][k]) for k in _RATIO_KEYS + ("rms_sync_error",)}
        fixed.append(r)
    candidates = list(dict.fromkeys(r["candidate"] for r in fixed))
    limits = list(dict.fromkeys(r["torque_limit"] for r in fixed))
    return fixed, _summarise(fixed, candidates, limits, paper or {})


if __name__ == "__main__":
    sys.exit(main())
