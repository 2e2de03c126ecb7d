"""The formation sweep's dominance answer, its resumable CLI, and the episode figure."""

import json

import pytest

from evaluation import formation_episode, formation_sweep
from evaluation.formation_sweep import E_KEY, EPS_KEY, dominance, sweep_laws


def _p(label, real, coupled, e, eps, terminated=False):
    return {"label": label, "realisation": real, "coupled": coupled, E_KEY: e, EPS_KEY: eps, "terminated": terminated}


def test_dominance_compares_each_coupled_law_with_the_best_uncoupled_one_at_no_higher_e():
    pts = [_p("u1", "cascade", False, 0.01, 0.10), _p("u2", "cascade", False, 0.02, 0.05),
           _p("c1", "cascade", True, 0.015, 0.08), _p("c2", "cascade", True, 0.03, 0.04),
           _p("c0", "cascade", True, 0.005, 0.2),  # below every uncoupled e: no comparison
           _p("t1", "torque", False, 0.01, 0.03), _p("t2", "torque", True, 0.05, 0.3),
           _p("t3", "torque", True, 0.05, 0.01, terminated=True)]  # fmt: skip
    d = dominance(pts)
    laws = {r["label"]: r for r in d["cascade"]["laws"]}
    assert laws["c1"]["eps_ratio_at_equal_e"] == pytest.approx(0.8)
    assert laws["c2"]["eps_ratio_at_equal_e"] == pytest.approx(0.8)
    assert laws["c0"]["eps_ratio_at_equal_e"] is None
    assert d["cascade"]["coupled_dominates"] and d["cascade"]["best_ratio"] == pytest.approx(0.8)
    assert not d["torque"]["coupled_dominates"] and d["torque"]["best_ratio"] == pytest.approx(10.0)
    assert d["torque"]["excluded_terminated"] == ["t3"]


def test_the_sweep_is_fixed_and_pairs_every_coupled_law_with_its_own_gain():
    laws = sweep_laws()
    assert len({law.label for law in laws}) == len(laws)
    for law in laws:
        if law.coupled:
            assert any(u.realisation == law.realisation and not u.coupled and u.own == law.own and u.lam == law.lam
                       for u in laws)  # fmt: skip
            if law.realisation == "cascade":
                g = law.kwargs["gains"]
                assert g.k_ref == law.neighbour and g.k_ref + g.k_self == pytest.approx(law.own)


def test_the_sweep_cli_writes_its_outputs_and_resumes(tmp_path):
    pytest.importorskip("matplotlib")
    out = tmp_path / "s"
    labels = ["cascade-L2-s0.5", "cascade-L2-s0.5-k0.5"]
    argv = ["--task", "formation-vel-50ms-v0", "--out", str(out), "--max-episodes", "1", "--only", *labels]
    assert formation_sweep.main(argv) == 0
    lines = (out / "points.jsonl").read_text().splitlines()
    assert [json.loads(x)["label"] for x in lines] == labels
    assert (out / "tradeoff.png").stat().st_size > 0 and "cascade" in (out / "summary.md").read_text()
    assert formation_sweep.main(argv) == 0  # resumed: nothing recomputed
    assert (out / "points.jsonl").read_text().splitlines() == lines


@pytest.mark.parametrize(("argv", "match"), [
    (["--task", "paper-vel-50ms-v0"], "ranks on rms_position_error"),
    (["--only", "nosuch"], "unknown law label"),
])  # fmt: skip
def test_the_sweep_cli_refuses_bad_input(tmp_path, capsys, argv, match):
    with pytest.raises(SystemExit) as exc:
        formation_sweep.main(["--out", str(tmp_path / "s"), "--max-episodes", "1", *argv])
    assert exc.value.code == 2 and match in capsys.readouterr().err


def test_the_episode_figure_is_drawn_and_bad_episodes_are_refused(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    out = tmp_path / "ep.png"
    assert formation_episode.main(["--out", str(out), "--episode", "0"]) == 0 and out.stat().st_size > 0
    with pytest.raises(SystemExit):
        formation_episode.main(["--out", str(out), "--episode", "99"])
    assert "--episode must be in [0, 15]" in capsys.readouterr().err


def test_the_law_choice_bootstrap_counts_how_often_each_law_wins():
    import numpy as np

    from evaluation.candidates import analytic_candidates
    from evaluation.law_choice import bootstrap_choice, candidate_laws

    scores = {"a": np.array([1.0, 1.0, 1.0, 1.0]), "b": np.array([0.5, 0.5, 0.5, 10.0]), "c": np.full(4, 5.0)}
    counts = bootstrap_choice(scores, 4000, seed=1)
    assert set(counts) <= {"a", "b"} and abs(sum(counts.values()) - 1.0) < 1e-12
    # b's mean is below a's only when its 10.0 episode is not drawn at all in 4: P = (3/4)^4
    assert counts["b"] == pytest.approx(0.75**4, abs=0.03)
    task = "paper-vel-50ms-v0"
    assert candidate_laws(task) == [n for n in analytic_candidates(task) if n != "zero"]
