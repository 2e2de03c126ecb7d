"""The leaderboard protocol: best analytic law on validation, checkpoint selection on validation,
one test evaluation, aggregation over training seeds, and the output files (marl-eval schema)."""

import dataclasses
import json
import re
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from training import leaderboard as lb  # noqa: E402
from training.config import TrainConfig  # noqa: E402
from training.train import train  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]

TASK = "paper-vel-50ms-v0"


def _fake_result(rms, n=4, policy="x", task=TASK):
    eps = [
        {"rms_position_error": rms + 0.001 * k, "rms_sync_error": 0.1, "final_position_error": 0.01,
         "peak_sync_error": 0.2, "terminated": 0.0, "return": -10.0}
        for k in range(n)
    ]  # fmt: skip
    from evaluation.metrics import METRIC_NAMES, summarise

    summary = summarise([{**{m: 0.0 for m in METRIC_NAMES}, **e} for e in eps])
    return {"task": task, "policy": policy, "split": "test", "control_dt": 0.05, "interface": "velocity",
            "seeds": list(range(n)), "episodes": eps, "summary": summary}  # fmt: skip


def test_aggregate_marks_the_best_analytic_law_and_averages_over_training_seeds():
    refs = {TASK: {"best": "uncoupled", "best_torque": "uncoupled",
                   "test": {"zero": _fake_result(1.4), "uncoupled": _fake_result(0.1), "synchronous": _fake_result(0.12)}}}  # fmt: skip
    learned = {(TASK, "ippo"): [{"test": _fake_result(0.09), "robot_steps": 100, "wall_s": 5.0},
                                {"test": _fake_result(0.11), "robot_steps": 200, "wall_s": 7.0}]}  # fmt: skip
    rows = lb.aggregate(refs, learned)
    by = {r["policy"]: r for r in rows}
    assert by["ippo"]["n_seeds"] == 2 and by["uncoupled"]["n_seeds"] == 1
    assert by["ippo"]["rms_position_error"] == pytest.approx(0.1015)  # mean of the two seeds' test means
    assert by["ippo"]["rms_position_error_ci95"] > 0
    assert by["ippo"]["robot_steps"] == 150 and by["ippo"]["wall_s"] == 6.0
    assert by["uncoupled"]["ratio_to_best_analytic"] == pytest.approx(1.0)
    assert all(r["best_analytic"] == "uncoupled" for r in rows)
    for key in ("task", "policy", "interface", "control_dt", "robot_steps", "wall_s", "n_seeds",
                "rms_position_error", "rms_sync_error", "final_position_error", "rms_position_error_ci95"):  # fmt: skip
        assert all(key in r for r in rows)
    table = lb.markdown_table(rows)
    assert "uncoupled (best analytic)" in table and table.count("\n") == len(rows) + 1
    me = lb.marl_eval_json(refs, learned)["sync_formation"][TASK]
    assert set(me) == {"zero", "uncoupled", "synchronous", "ippo"}
    assert set(me["ippo"]) == {"run_0", "run_1"}
    step = me["ippo"]["run_1"]["step_0"]
    assert step["step_count"] == 200 and len(step["neg_rms_position_error"]) == 4
    assert me["ippo"]["run_0"]["absolute_metrics"]["neg_rms_position_error"][0] == pytest.approx(-0.09)
    # the per-seed scores behind the mean, and their median and IQM against the best law
    assert by["ippo"]["seed_scores"] == pytest.approx([0.0915, 0.1115])
    assert by["ippo"]["seed_statistics"]["median"]["ratio"] == pytest.approx(0.1015 / 0.1015)


def test_seed_statistics_give_the_median_and_iqm_with_bootstrap_intervals_over_seeds():
    from training.leaderboard_report import iqm, seed_statistics

    assert iqm([1.0, 2.0, 3.0, 4.0, 100.0]) == pytest.approx(3.0)  # one value cut at each end of five
    assert iqm([1.0, 2.0, 9.0]) == pytest.approx(4.0)  # fewer than four: the mean
    scores = [0.042, 0.067, 0.043, 0.0435, 0.044]  # one failing seed of five
    st = seed_statistics(scores, 0.0457)
    assert st["n_seeds"] == 5
    assert st["median"]["ratio"] == pytest.approx(0.0435 / 0.0457)
    assert st["mean"]["ratio"] > st["iqm"]["ratio"] > st["median"]["ratio"] * 0.99  # the failed seed pulls the mean
    for k in ("mean", "median", "iqm"):
        lo, hi = st[k]["ci95"]
        assert min(scores) / 0.0457 <= lo <= st[k]["ratio"] <= hi <= max(scores) / 0.0457
    assert seed_statistics(scores, 0.0457) == st  # a fixed generator: the table is reproducible
    with pytest.raises(ValueError, match="finite"):
        seed_statistics([0.1, float("nan")], 0.1)


def test_cells_are_validated():
    with pytest.raises(ValueError, match="unknown learner"):
        lb.Cell(TASK, "nope", (0,), 10)
    with pytest.raises(ValueError, match="cannot train"):
        lb.Cell(TASK, "residual", (0,), 10)  # residual needs a torque task
    with pytest.raises(ValueError, match="unknown task"):
        lb.Cell("nope-v0", "ippo", (0,), 10)
    for name, grid in lb.GRIDS.items():
        assert grid(), name


def test_the_acceptance_grid_is_part_of_the_measured_grid(tmp_path):
    """Every training configuration of the acceptance grid is one of the measured grid's, so that the acceptance
    grid run in the measured grid's folder reuses its runs (the same names and the same configurations). Each
    cell is resolved with its task's best law as the shipped leaderboard has it (on the residual tasks, torque
    tasks, the best torque law the runner resolves them with): the acceptance's residual cells follow it."""
    rows = json.loads((ROOT / "docs" / "results" / "leaderboard.json").read_text())
    best = {r["task"]: r["best_analytic"] for r in rows}

    def configs(grid):
        return [cfg for c in lb.GRIDS[grid]() for cfg in lb.trial_configs(c, tmp_path, best[c.task])]

    measured = {cfg.name: cfg for cfg in configs("measured")}
    acceptance = configs("acceptance")
    assert len(acceptance) == 40  # 8 cells x 5 seeds
    for cfg in acceptance:
        assert measured.get(cfg.name) == cfg, cfg.name
    residual = [cfg for cfg in acceptance if cfg.mode == "residual"]
    assert len(residual) == 15 and all(cfg.base_policy == best[cfg.task] for cfg in residual)  # over the best law


def test_exploration_is_scaled_per_interface():
    vel = lb.trial_configs(lb.Cell(TASK, "ippo", (0, 1), 1000), lb.Path("/tmp/x"), "uncoupled")
    tq = lb.trial_configs(lb.Cell("paper-torque-5ms-v0", "ippo", (0,), 1000), lb.Path("/tmp/x"), "uncoupled")
    assert [c.seed for c in vel] == [0, 1] and vel[0].log_std_init == -1.0 and tq[0].log_std_init == -1.0
    assert vel[0].sde_sample_freq == 0 and tq[0].sde_sample_freq == 10  # torque noise held 50 ms (gSDE)
    # the same look-ahead in seconds at every control rate: 5 s of discount, 1 s of GAE
    assert vel[0].gamma == pytest.approx(0.99) and tq[0].gamma == pytest.approx(0.999)
    assert vel[0].gae_lambda == pytest.approx(0.95) and tq[0].gae_lambda == pytest.approx(0.995)
    res = lb.trial_configs(lb.Cell("mismatch-torque-5ms-v0", "residual", (0,), 1000), lb.Path("/tmp/x"), "uncoupled")
    assert res[0].base_policy == "uncoupled" and res[0].mode == "residual"
    assert res[0].gamma == pytest.approx(0.99)  # a residual held 10 steps of 5 ms: learner steps of 50 ms


def test_a_cell_with_its_own_base_law_is_its_own_row_and_run():
    task = "mismatch-torque-5ms-v0"
    law = "uncoupled-heading_velocity-default"
    own, best = lb.Cell(task, "residual", (0,), 1000, base=law), lb.Cell(task, "residual", (0,), 1000)
    assert own.label == f"residual over {law}" and best.label == "residual"
    [c_own] = lb.trial_configs(own, lb.Path("/tmp/x"), "uncoupled-heading-default")
    [c_best] = lb.trial_configs(best, lb.Path("/tmp/x"), "uncoupled-heading-default")
    assert (
        c_own.base_policy == law and c_best.base_policy == "uncoupled-heading-default"
    )  # its own, not the task's best
    assert c_own.run_dir != c_best.run_dir and law in c_own.name
    # a run over the task's best law carries that law too: when the best law changes, so does the run
    assert c_best.name == f"residual_{task}_uncoupled-heading-default_s0"
    [c_same] = lb.trial_configs(best, lb.Path("/tmp/x"), law)
    assert c_same == c_own  # the best law named or chosen: one run
    with pytest.raises(ValueError, match="unknown base law"):
        lb.Cell(task, "residual", (0,), 1000, base="velocity_tracking")
    with pytest.raises(ValueError, match="residual learners"):
        lb.Cell(task, "ippo", (0,), 1000, base=law)


def test_references_made_with_another_list_of_laws_are_made_again(tmp_path, monkeypatch):
    """A gain preset added since a grid ran changes the candidates: the stored references are remade."""
    made = []

    def fake_refs(tid, max_episodes=None, variants=None):
        made.append(tid)
        return {"best": "uncoupled", "best_torque": "uncoupled", "candidates": lb.analytic_candidates(tid),
                "validation": {}, "test": {"uncoupled": _fake_result(0.1, task=tid)}}  # fmt: skip

    monkeypatch.setattr(lb, "analytic_references", fake_refs)
    monkeypatch.setattr("training.tune_runner.run_trials", lambda *a, **k: None)
    (tmp_path / "analytic_references.json").write_text(json.dumps({TASK: {**fake_refs(TASK), "candidates": ["zero"]}}))
    made.clear()
    lb.run_leaderboard([], tmp_path)  # no cells: only the references of their tasks (none) are looked at
    assert made == []
    cells = [lb.Cell(TASK, "ippo", (0,), 10)]

    def not_trained(*a, **k):
        raise RuntimeError("nothing is trained in this test")

    monkeypatch.setattr(lb, "select_and_test", not_trained)
    with pytest.raises(RuntimeError, match="nothing is trained"):  # the trial never ran: stop at its evaluation
        lb.run_leaderboard(cells, tmp_path)
    assert made == [TASK]  # stale: made with the list ["zero"]
    stored = json.loads((tmp_path / "analytic_references.json").read_text())[TASK]
    assert stored["candidates"] == lb.analytic_candidates(TASK)
    made.clear()
    with pytest.raises(RuntimeError, match="nothing is trained"):
        lb.run_leaderboard(cells, tmp_path)
    assert made == []  # current: kept


def test_selection_reads_validation_only_then_tests_once(tmp_path, monkeypatch):
    cfg = TrainConfig(task=TASK, mode="scratch", num_envs=2, n_steps=16, batch_size=64, total_timesteps=256,
                      checkpoint_every=128, out_dir=str(tmp_path), name="r", progress=False, log_every=64)  # fmt: skip
    run = train(cfg)
    calls = []
    real = lb.evaluate_on_task

    def spy(task, policy, split="validation", **kw):
        calls.append(split)
        return real(task, policy, split, **kw)

    monkeypatch.setattr(lb, "evaluate_on_task", spy)
    out = lb.select_and_test(run, TASK, max_episodes=2)
    n_candidates = len(out["validation"])
    assert n_candidates >= 2  # the final model and at least one checkpoint
    assert calls == ["validation"] * n_candidates + ["test"]
    assert out["robot_steps"] in [s for s, _ in out["validation"]]
    assert len(out["test"]["episodes"]) == 2
    json.dumps(out, default=float)


def test_a_quick_run_may_choose_among_fewer_variants(capsys):
    every = lb.analytic_candidates(TASK)
    few = lb.analytic_candidates(TASK, ["uncoupled-heading_velocity-tuned", "uncoupled-heading-default"])
    assert few == ["zero", "synchronous", "uncoupled", "velocity_tracking", "uncoupled-heading-default",
                   "uncoupled-heading_velocity-tuned"]  # fmt: skip
    assert set(few) < set(every)
    with pytest.raises(ValueError, match="unknown law variant"):
        lb.analytic_candidates(TASK, ["nope"])
    with pytest.raises(SystemExit) as exc:
        lb.main(["--grid", "smoke", "--variants", "nope"])
    assert exc.value.code == 2 and "unknown law variant" in capsys.readouterr().err


def _fake_interface(res):
    """A fake result with the interface the policy runs on (as evaluate_on_task reports it)."""
    from evaluation.task_eval import runs_on_reference

    on_ref = runs_on_reference(lb.make_task(res["task"]), res["policy"])
    return {**res, "interface": "torque" if on_ref else "velocity", "control_dt": 0.005 if on_ref else 0.05}


def test_the_best_torque_law_is_the_best_law_that_ran_on_torques(monkeypatch):
    """On a velocity task the cascade laws command (v, ω) at the task's rate, so a cascade law can be the best
    law there but never the best *torque* law (a residual learner's base)."""
    val_err = {"zero": 1.4, "uncoupled-cascade-scheduled": 0.05, "uncoupled-heading_velocity-tuned": 0.07}

    def fake(task, policy, split="validation", **kw):
        return _fake_interface(_fake_result(val_err.get(policy, 0.3), policy=policy))

    monkeypatch.setattr(lb, "evaluate_on_task", fake)
    ref = lb.analytic_references(TASK)
    assert ref["best"] == "uncoupled-cascade-scheduled" and ref["best_torque"] == "uncoupled-heading_velocity-tuned"
    assert ref["validation"]["uncoupled-cascade-scheduled"]["interface"] == "velocity"


def test_cascade_laws_run_at_the_task_rate_on_velocity_tasks():
    from evaluation.task_eval import evaluate_on_task, runs_on_reference

    vel, tq = lb.make_task(TASK), lb.make_task("paper-torque-5ms-v0")
    assert runs_on_reference(vel, "uncoupled") and runs_on_reference(tq, "uncoupled")
    assert not runs_on_reference(vel, "uncoupled-cascade-scheduled") and runs_on_reference(tq, "synchronous-cascade")
    assert not runs_on_reference(vel, "velocity_tracking") and not runs_on_reference(vel, "runs/x/model.zip")
    res = evaluate_on_task(TASK, "uncoupled-cascade-scheduled", "validation", max_episodes=1)
    assert res["interface"] == "velocity" and res["control_dt"] == pytest.approx(0.05)
    assert res["summary"]["rms_position_error"]["mean"] < 0.1  # the law tracks through the velocity interface


def test_analytic_references_choose_on_validation(monkeypatch):
    calls = []
    variant = "uncoupled-heading_velocity-default"
    val_err = {"zero": 1.4, "synchronous": 0.2, "uncoupled": 0.1, "velocity_tracking": 0.15, variant: 0.08}
    test_err = {"zero": 1.4, "synchronous": 0.05, "uncoupled": 0.1, "velocity_tracking": 0.01, variant: 0.09}

    def fake(task, policy, split="validation", **kw):
        calls.append((policy, split))
        err = (val_err if split == "validation" else test_err).get(policy, 0.3 if split == "validation" else 0.001)
        return _fake_interface(_fake_result(err, policy=policy))

    monkeypatch.setattr(lb, "evaluate_on_task", fake)
    ref = lb.analytic_references(TASK)
    assert ref["best"] == variant and ref["best_torque"] == variant  # test numbers never decide
    candidates = lb.analytic_candidates(TASK)
    assert variant in candidates and "random" not in candidates and len(candidates) > 10
    val_calls = [p for p, split in calls if split == "validation"]
    test_calls = [p for p, split in calls if split == "test"]
    assert val_calls == candidates and calls[: len(val_calls)] == [(p, "validation") for p in candidates]
    # on test: only the shown laws and the chosen one (a variant that would look best on test is never run there)
    assert test_calls == ["zero", "synchronous", "uncoupled", "velocity_tracking", variant]
    assert np.isclose(ref["test"]["velocity_tracking"]["summary"]["rms_position_error"]["mean"], 0.0115)


def test_smoke_grid_end_to_end_through_ray(tmp_path):
    """The CI run of the leaderboard: train (Ray Tune), select on validation, test, write every output."""
    pytest.importorskip("ray", reason="the leaderboard runs its trials on Ray Tune: pip install '.[ray]'")
    out = tmp_path / "lb"
    quick = ["uncoupled-heading_velocity-tuned"]  # one variant beside the shown laws: the CI run stays short
    rows = lb.run_leaderboard(lb.GRIDS["smoke"](), out, num_cpus=2, max_episodes=2, variants=quick)
    for f in ("leaderboard.json", "leaderboard.md", "marl_eval.json", "analytic_references.json"):
        assert (out / f).is_file(), f
    data = json.loads((out / "leaderboard.json").read_text())
    assert data == json.loads(json.dumps(rows))
    policies = {r["policy"] for r in data}
    assert {"zero", "synchronous", "uncoupled", "velocity_tracking", "ippo"} <= policies
    ippo = next(r for r in data if r["policy"] == "ippo")
    assert ippo["n_seeds"] == 2 and ippo["robot_steps"] > 0 and ippo["n_episodes"] == 2
    me = json.loads((out / "marl_eval.json").read_text())
    assert set(me["sync_formation"]["paper-vel-50ms-v0"]["ippo"]) == {"run_0", "run_1"}
    # resumed: nothing is trained or evaluated again, the same table comes out — also when the folder's
    # references hold a task of another grid (a folder shared by grids): the tables hold this grid's tasks only
    stored = json.loads((out / "analytic_references.json").read_text())
    (out / "analytic_references.json").write_text(json.dumps({**stored, "other-task-v0": stored[TASK]}))
    again = lb.run_leaderboard(lb.GRIDS["smoke"](), out, num_cpus=2, max_episodes=2, variants=quick)
    assert again == rows and {r["task"] for r in again} == {TASK}
    refs = json.loads((out / "analytic_references.json").read_text())[TASK]
    assert refs["candidates"] == ["zero", "synchronous", "uncoupled", "velocity_tracking", *quick]


def test_learner_settings_scale_with_the_control_step():
    ippo = lb.LEARNERS["ippo"]
    at5 = ippo.settings_for("torque", 0.005)
    at50 = ippo.settings_for("torque", 0.05)
    assert np.isclose(at5["gamma"], 0.999) and np.isclose(at50["gamma"], 0.99)
    assert at5["sde_sample_freq"] == 10 and "sde_sample_freq" not in at50  # noise held 50 ms on 5 ms torques
    assert "sde_sample_freq" not in ippo.settings_for("velocity", 0.05)
    res = lb.LEARNERS["residual"].settings_for("torque", 0.005)  # a learner step spans the 10-step hold
    assert np.isclose(res["gamma"], 0.99) and "sde_sample_freq" not in res


@pytest.mark.parametrize(
    "mirror, plain, interface", [("ippo_mirror", "ippo", "velocity"), ("mappo_mirror", "mappo", "velocity")]
)
def test_a_mirror_learner_differs_from_its_plain_learner_in_the_mirror_alone(mirror, plain, interface):
    """So that the rows of the two are a one-setting comparison (docs/leaderboard.md)."""
    a = lb.LEARNERS[mirror].settings_for(interface, 0.05)
    b = lb.LEARNERS[plain].settings_for(interface, 0.05)
    assert a.pop("mirror_symmetry") is True and "mirror_symmetry" not in b
    assert a == b
    cell = lb.Cell("paper-vel-50ms-v0", mirror, (0,), 1000)
    assert lb.trial_configs(cell, Path("unused"), "uncoupled")[0].mirror_symmetry


def test_the_budget_grid_spends_the_goals_whole_budget(tmp_path):
    """The `budget` grid trains the from-scratch velocity learners at 20 M robot-steps within 10 minutes, 5 seeds
    each (10 for `ippo_mirror`); its `mappo_mirror` runs are the acceptance grid's (same names, same configurations), its `ippo_mirror`
    runs differ from the acceptance grid's in the budget alone (over which their learning rate decays)."""
    best = "uncoupled-cascade-scheduled"
    budget = [cfg for c in lb.GRIDS["budget"]() for cfg in lb.trial_configs(c, tmp_path, best)]
    acceptance = {cfg.name: cfg for c in lb.GRIDS["acceptance"]() for cfg in lb.trial_configs(c, tmp_path, best)}
    assert len(budget) == 15 and {c.seed for c in budget} == set(range(10))
    assert all(c.total_timesteps == 20_000_000 and c.time_budget_s == 600.0 for c in budget)
    for cfg in budget:
        other = acceptance[cfg.name.replace(f"_s{cfg.seed}", "_s0")]  # the acceptance grid has seeds 0-4
        other = dataclasses.replace(other, seed=cfg.seed, name=cfg.name)
        if cfg.name.startswith("mappo_mirror"):
            assert cfg == other
        else:
            assert cfg.learning_rate_schedule == "linear" and other.total_timesteps == 9_000_000
            assert dataclasses.replace(other, total_timesteps=cfg.total_timesteps,
                                       checkpoint_every=cfg.checkpoint_every, log_every=cfg.log_every) == cfg  # fmt: skip


def test_the_robust_grid_is_the_full_grids_shaped_mappo_on_the_robustness_velocity_tasks(tmp_path):
    """Every run of the `robust` grid is the `full` grid's run of the same name, configured identically."""
    best = "uncoupled-cascade-scheduled"
    robust = [cfg for c in lb.GRIDS["robust"]() for cfg in lb.trial_configs(c, tmp_path, best)]
    full = {cfg.name: cfg for c in lb.GRIDS["full"]() for cfg in lb.trial_configs(c, tmp_path, best)}
    assert len(robust) == 9 and {c.task for c in robust} == {
        f"{s}-vel-50ms-v0" for s in ("mismatch", "noisy", "slippery")
    }
    for cfg in robust:
        assert cfg.potential_shaping == 10.0 and cfg.algo == "mappo"
        assert full[cfg.name] == cfg


def test_the_shaping_grid_is_the_budget_grid_with_the_potential_shaping(tmp_path):
    """The `shaping` grid's runs are the `budget` grid's seeds 0-4 of the mirror-symmetric learners, changed in the
    potential-based shaping alone (c = 10 per metre) and their names."""
    best = "uncoupled-cascade-scheduled"
    shaped = [cfg for c in lb.GRIDS["shaping"]() for cfg in lb.trial_configs(c, tmp_path, best)]
    budget = {cfg.name: cfg for c in lb.GRIDS["budget"]() for cfg in lb.trial_configs(c, tmp_path, best)}
    assert len(shaped) == 10 and {c.seed for c in shaped} == set(range(5))
    for cfg in shaped:
        assert cfg.potential_shaping == 10.0 and "_shaped_" in cfg.name
        other = budget[cfg.name.replace("_shaped_", "_")]
        assert other.potential_shaping == 0.0
        assert dataclasses.replace(other, potential_shaping=10.0, name=cfg.name) == cfg


def test_a_formation_task_ranks_its_laws_on_its_own_metric_and_scores_the_generalisation_split(monkeypatch):
    """On a formation task the best law is the lowest formation cost, even where another law has the lower RMS e;
    the rows carry the ε ratio beside the e ratio and the generalisation column."""
    task = "formation-vel-50ms-v0"
    rms = {"zero": 1.4, "uncoupled-cascade-swept": 0.004, "synchronous-cascade-swept": 0.005}
    cost = {"zero": 2.0, "uncoupled-cascade-swept": 0.016, "synchronous-cascade-swept": 0.014}
    splits = []

    def fake(t, policy, split="validation", **kw):
        splits.append(split)
        r = _fake_interface(_fake_result(rms.get(policy, 0.3), policy=policy, task=task))
        r["summary"]["formation_cost"] = {"mean": cost.get(policy, 0.5), "ci95": 0.0, "n": 4}
        return r

    monkeypatch.setattr(lb, "evaluate_on_task", fake)
    ref = lb.analytic_references(task)
    assert ref["metric"] == "formation_cost" and ref["best"] == "synchronous-cascade-swept"
    assert "generalisation" in splits and set(ref["generalisation"]) == set(ref["test"])
    rows = lb.aggregate({task: ref}, {})
    best = next(r for r in rows if r["policy"] == "synchronous-cascade-swept")
    other = next(r for r in rows if r["policy"] == "uncoupled")
    assert best["ranking_metric"] == "formation_cost" and best["ratio_to_best_analytic"] == 1.0
    assert other["ratio_to_best_analytic"] == pytest.approx(0.5 / 0.014)
    assert "sync_ratio_to_best_analytic" in other and "generalisation_ratio_to_best_analytic" in other
    assert "formation_cost" in lb.markdown_table(rows)


def test_every_grid_and_learner_file_loads_and_bad_files_are_refused(tmp_path):
    """The grids and learners are data (training/conf): each loads and validates; a file with an unknown key, an
    invalid cell or an include cycle is refused with its path and the problem."""
    from training.leaderboard_grids import CONF, GRIDS, LEARNERS, load_grid, load_learner

    assert {p.stem for p in (CONF / "grids").glob("*.toml")} == set(GRIDS) >= {"smoke", "measured", "formation"}
    for name, build in GRIDS.items():
        cells = build()
        assert cells and all(c.learner in LEARNERS for c in cells), name
    full = GRIDS["full"]()
    assert GRIDS["acceptance"]() == full[: len(GRIDS["acceptance"]())]  # included first
    assert len({(c.task, c.learner) for c in full}) == len(full)
    bad = {
        "typo.toml": ('description = "x"\n[[cell]]\ntask = "paper-vel-50ms-v0"\nlearner = "ippo"\nseeds = [0]\n'
                      'robot_steps = 10\ntime_budget = 5\n', "unknown key(s) ['time_budget'] in cell 0"),
        "badcell.toml": ('description = "x"\n[[cell]]\ntask = "paper-vel-50ms-v0"\nlearner = "nosuch"\nseeds = [0]\n'
                         'robot_steps = 10\n', "cell 0 is invalid: unknown learner 'nosuch'"),
        "a.toml": ('description = "x"\ninclude = ["b"]\n', "include cycle a -> b -> a"),
        "b.toml": ('description = "x"\ninclude = ["a"]\n', "include cycle"),
        "broken.toml": ("description = \n", "cannot read it as TOML"),
    }  # fmt: skip
    for name, (text, _) in bad.items():
        (tmp_path / name).write_text(text)
    for name, (_, match) in bad.items():
        with pytest.raises(ValueError, match=re.escape(match)):
            load_grid(tmp_path / name)
    (tmp_path / "l.toml").write_text('description = "x"\n[settings]\nalgo = "ppo"\nlearning_rat = 0.1\n')
    with pytest.raises(ValueError, match=r"unknown key\(s\) \['learning_rat'\] in \[settings\]"):
        load_learner(tmp_path / "l.toml")


def test_the_learners_page_shows_the_current_learner_and_grid_tables():
    from pathlib import Path

    from training.leaderboard_grids import grid_table, learner_table

    text = (Path(__file__).resolve().parents[1] / "docs" / "learners.md").read_text()
    for name, table in (("learner", learner_table()), ("grid", grid_table())):
        shown = text.split(f"<!-- {name}-table:start -->\n", 1)[1].split(f"\n<!-- {name}-table:end -->", 1)[0]
        assert shown == table, f"docs/learners.md's {name} table is stale"


def test_the_readme_headline_table_is_the_one_the_shipped_results_give():
    from pathlib import Path

    from training.headline import headline_table

    text = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    shown = text.split("<!-- headline:start -->\n", 1)[1].split("\n<!-- headline:end -->", 1)[0]
    assert shown == headline_table(), "the README's headline table is stale: python -m training.headline"


def test_the_leaderboard_page_opens_with_the_current_table():
    from pathlib import Path

    from training.headline import current_table

    text = (Path(__file__).resolve().parents[1] / "docs" / "leaderboard.md").read_text()
    head, rest = text.split("<!-- current-table:start -->\n", 1)
    assert head.count("\n") < 12  # the table comes first, after a short paragraph
    shown = rest.split("\n<!-- current-table:end -->", 1)[0]
    assert shown == current_table(), "docs/leaderboard.md's table is stale: python -m training.headline --all"


@pytest.mark.parametrize(("page", "marker", "flag"), [("docs/formation.md", "formation-table", "--formation"),
                                                       ("models/README.md", "models-table", "--models")])  # fmt: skip
def test_generated_tables_in_the_pages_are_current(page, marker, flag):
    from pathlib import Path

    from training import headline

    fn = {"--formation": headline.formation_table, "--models": headline.models_table}[flag]
    text = (Path(__file__).resolve().parents[1] / page).read_text()
    shown = text.split(f"<!-- {marker}:start -->\n", 1)[1].split(f"\n<!-- {marker}:end -->", 1)[0]
    assert shown == fn(), f"{page}'s table is stale: python -m training.headline {flag}"


def test_the_final_split_is_scored_once(tmp_path, capsys):
    """training.final scores a headline row's best law and shipped models on the final split and refuses to score a
    folder twice (a second scoring would make it a test split)."""
    pytest.importorskip("torchrl")
    import json

    from training import final

    out = tmp_path / "final"
    assert final.main(["--out", str(out), "--tasks", "paper-vel-50ms-v0", "--max-episodes", "1"]) == 0
    (rec,) = json.loads((out / "final.json").read_text())
    assert rec["best_law"] == "uncoupled-cascade-scheduled" and rec["n_episodes"] == 1 and rec["ratio_final"] > 0
    assert (out / "final.md").read_text().startswith("| task |")
    for argv, match in ((["--out", str(out)], "is scored once"), (["--out", str(tmp_path / "x"), "--tasks", "nosuch"],
                                                                   "no headline models")):  # fmt: skip
        with pytest.raises(SystemExit):
            final.main(argv)
        assert match in capsys.readouterr().err
