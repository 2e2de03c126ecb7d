"""The synchronisation study: formations, the criteria it checks, and a tiny subprocess run."""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from baselines.cascade import CascadeController
from evaluation.sync_study import CANDIDATES, STUDY_RANGES, _summarise, study_formations
from sync_formation_env.procedural import is_symmetric

ROOT = Path(__file__).resolve().parents[1]


def test_study_formations_are_the_asymmetric_preset_and_asymmetric_test_draws():
    forms = study_formations(20)
    assert forms[0][0] == "asymmetric" and len(forms) == 21
    seeds = [s for _, s, _ in forms[1:]]
    assert seeds == list(range(1_000_000, 1_000_020))
    ns = {cfg.n_robots for _, _, cfg in forms[1:]}
    assert ns == {4, 5}
    for _, _, cfg in forms:
        assert not is_symmetric(cfg.formation.phi, STUDY_RANGES.symmetry_tolerance)
    with pytest.raises(ValueError, match="draws"):
        study_formations(-1)


def test_gains_are_chosen_on_other_draws_than_the_judges():
    judges = {s for _, s, _ in study_formations(20)[1:]}
    train = study_formations(10, split="train")
    assert train[0][0] == "asymmetric" and len(train) == 11
    assert not judges & {s for _, s, _ in train[1:]}
    for _, _, cfg in train:
        assert not is_symmetric(cfg.formation.phi, STUDY_RANGES.symmetry_tolerance)
    with pytest.raises(ValueError, match="split"):
        study_formations(2, split="validation")


def _row(cand, form, tl, rs, ps, re, term=(0.0, 0.0)):
    c = {"rms_sync_error_after_startup": rs, "peak_sync_error_after_startup": ps, "rms_position_error": re,
         "rms_sync_error": rs, "terminated": term[0]}  # fmt: skip
    u = {k: 1.0 for k in c} | {"terminated": term[1]}
    return {"candidate": cand, "formation": form, "torque_limit": tl, "coupled": c, "uncoupled": u,
            "ratio": {k: c[k] / u[k] for k in c if k != "terminated"}}  # fmt: skip


def test_criteria_are_checked_as_stated():
    inf = math.inf
    good = [_row("x", "asymmetric", inf, 0.4, 0.3, 1.05)] + [_row("x", f"d{i}", inf, 0.45, 0.3, 1.0) for i in range(3)]
    s = _summarise(good, ["x"], [inf], {})[0]
    assert s["meets_all"] and s["median_ratio"]["rms_sync_error_after_startup"] == pytest.approx(0.45)
    # the median passes but asymmetric's peak ratio does not
    bad = [_row("x", "asymmetric", inf, 0.4, 0.34, 1.0)] + good[1:]
    assert not _summarise(bad, ["x"], [inf], {})[0]["meets_all"]
    # the RMS position error bound on the median draw
    bad = good[:1] + [_row("x", f"d{i}", inf, 0.4, 0.3, 1.2) for i in range(3)]
    s = _summarise(bad, ["x"], [inf], {})[0]
    assert not s["meets_all"] and s["worst_draw"]["rms_position_error"]["ratio"] == pytest.approx(1.2)
    # 50 N·m: an early end of the coupled law alone fails, whatever the medians
    lim = [_row("x", "asymmetric", 50.0, 0.9, 0.9, 1.0)] + [_row("x", f"d{i}", 50.0, 0.9, 0.9, 1.0) for i in range(3)]
    assert _summarise(lim, ["x"], [50.0], {"x": 0.001})[0]["meets_all"]
    lim[2] = _row("x", "d1", 50.0, 0.9, 0.9, 1.0, term=(1.0, 0.0))
    s = _summarise(lim, ["x"], [50.0], {"x": 0.001})[0]
    assert not s["meets_all"] and s["ended_early_coupled_only"] == ["d1"]
    lim[2] = _row("x", "d1", 50.0, 0.9, 0.9, 1.0, term=(1.0, 1.0))  # both end: not the coupling's fault
    assert _summarise(lim, ["x"], [50.0], {"x": 0.001})[0]["meets_all"]
    assert not _summarise(lim, ["x"], [50.0], {"x": 0.02})[0]["meets_all"]  # paper final error bound


def test_every_candidate_pairs_a_law_with_its_zero_coupling_ablation():
    from baselines import make_policy
    from sync_formation_env import make_config

    cfg = make_config("asymmetric")
    for cand in CANDIDATES.values():
        unc = make_policy(cand.uncoupled[0], cfg, **cand.uncoupled[1])
        coup = make_policy(cand.coupled[0], cfg, **cand.coupled[1])
        assert type(coup) is type(unc)
        if isinstance(coup, CascadeController):
            g, u = coup.gains, unc.gains
            assert u.beta == 0.0 and u.k_ref == 0.0 and (g.beta > 0 or g.k_ref > 0)
            # the ablation is the same law, or keeps the reference shift's own-gain part (σ = ρ)
            assert u.k_self in (g.k_self, g.k_self + g.k_ref)
            assert dataclasses.replace(g, beta=0.0, k_ref=0.0, k_self=u.k_self) == u
            continue
        assert unc.gains.beta == (0.0, 0.0) and unc.gains.k_sync == (0.0, 0.0) and unc.gains.k_ref == 0.0
        assert max(coup.gains.beta) > 0 or coup.gains.k_ref > 0
        assert coup.realisation == unc.realisation and coup.steering_feedforward == unc.steering_feedforward


def test_cli_smoke_run(tmp_path):
    out = tmp_path / "s"
    cmd = [sys.executable, "-m", "evaluation.sync_study", "--draws", "1", "--steps", "120", "--startup-time", "0.3",
           "--candidates", "default", "reference", "--out", str(out), "--no-progress"]  # fmt: skip
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert {(s["candidate"], s["torque_limit"]) for s in summary} == {
        (c, t) for c in ("default", "reference") for t in ("inf", 50.0)
    }
    rows = json.loads((out / "rows.json").read_text())
    assert len(rows) == 2 * 2 * 2  # formations × torque limits × candidates
    assert "| default | ∞ | `asymmetric` |" in (out / "summary.md").read_text()
    bad = subprocess.run(cmd[:3] + ["--candidates", "nope"], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "unknown candidate" in bad.stderr


def test_stacked_batch_equals_separate_runs():
    from baselines import make_policy
    from evaluation.metrics import episode_metrics
    from evaluation.rollout import run_episodes
    from evaluation.sync_study import _limited, _metrics_many
    from sync_formation_env import make_config

    cfg = _limited(make_config("asymmetric"), 50.0)
    specs = [CANDIDATES["default"].coupled, CANDIDATES["reference"].coupled, CANDIDATES["default"].uncoupled]
    many = _metrics_many(cfg, specs, 150, 0.2)
    for spec, m in zip(specs, many, strict=True):
        one = episode_metrics(run_episodes(cfg, make_policy(spec[0], cfg, **spec[1]), [0], max_steps=150), 0.05, 0.2)
        for k, v in one[0].items():
            assert v == m[k] or (math.isnan(v) and math.isnan(m[k])), (spec, k)


def test_ratio_counts_a_missing_coupled_metric_as_the_worst_and_rows_resummarise(tmp_path):
    from evaluation.sync_study import _ratio, resummarise

    assert _ratio(0.5, 1.0) == 0.5 and _ratio(math.nan, 1.0) == math.inf and math.isnan(_ratio(1.0, math.nan))
    inf = math.inf
    rows = [_row("x", "asymmetric", inf, 0.4, 0.3, 1.0)] + [_row("x", f"d{i}", inf, 0.4, 0.3, 1.0) for i in range(2)]
    rows.append(_row("x", "d9", inf, math.nan, math.nan, 1.0))  # ended before t_s: the worst, not left out
    fixed, summary = resummarise(json.loads(json.dumps(rows).replace("NaN", "null")))
    s = summary[0]
    assert s["worst_draw"]["peak_sync_error_after_startup"] == {"formation": "d9", "ratio": math.inf}
    assert s["median_ratio"]["rms_sync_error_after_startup"] == pytest.approx(0.4)  # median of 0.4, 0.4, inf
    assert s["meets_all"]  # one draw at the worst ratio moves the median of three only so far
