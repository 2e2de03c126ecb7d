"""Experiments on Ray Tune: a trial through Tune equals the direct run, a killed grid resumes, sweeps, errors."""

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
ray = pytest.importorskip("ray", reason="Ray is not installed (pip install 'sync-formation-env[ray]')")
pytest.importorskip("ray.tune", reason="Ray Tune is not installed (pip install 'sync-formation-env[ray]')")

from training.config import TrainConfig  # noqa: E402
from training.train import train  # noqa: E402
from training.tune_runner import (  # noqa: E402
    ATTEMPTS_FILE,
    RESULT_FILE,
    EvalSpec,
    Trial,
    evaluate_run,
    parse_space,
    run_sweep,
    run_trials,
)

ROOT = Path(__file__).resolve().parents[1]
TINY = dict(scenario="mismatch", total_timesteps=256, num_envs=1, n_steps=16, batch_size=32, n_epochs=1,
            log_every=64, checkpoint_every=0, progress=False)  # fmt: skip
TINY_FLAGS = ["--total-timesteps", "256", "--num-envs", "1", "--n-steps", "16", "--batch-size", "32", "--n-epochs", "1",
              "--log-every", "64", "--checkpoint-every", "0", "--progress", "false"]  # fmt: skip
EVAL = EvalSpec(seeds=(100, 101), horizon=0.5)
SPACE = '{"learning_rate": {"loguniform": [1e-5, 1e-3]}, "n_epochs": {"choice": [1, 2]}}'


@pytest.fixture(scope="module")
def ray_address():
    """One local Ray instance for the whole module (2 CPUs); the runner uses it instead of starting its own."""
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray.get_runtime_context().gcs_address
    ray.shutdown()


def _curve(run: Path) -> list[list[str]]:
    with (run / "progress.csv").open() as f:
        rows = list(csv.reader(f))
    wall = rows[0].index("wall_s")
    return [[c for k, c in enumerate(r) if k != wall] for r in rows]


def test_a_trial_through_tune_equals_the_direct_run(tmp_path, ray_address):
    longer = {**TINY, "total_timesteps": 8448}  # one 2000-step episode finishes: the learning curve has a row
    cfg = TrainConfig(name="same", out_dir=str(tmp_path / "tune"), **longer)
    (row,) = run_trials([Trial(cfg, EVAL)], name="eq", storage_path=tmp_path / "state", verbose=0)
    direct = train(TrainConfig(name="same", out_dir=str(tmp_path / "direct"), **longer))
    via_tune = tmp_path / "tune" / "same"
    assert Path(row["run_dir"]).resolve() == via_tune.resolve()
    assert len(_curve(direct)) >= 2  # a header and learning-curve rows
    assert _curve(via_tune) == _curve(direct)
    for f in ("obs_rms.npz",):
        with np.load(via_tune / f) as a, np.load(direct / f) as b:
            for k in a.files:
                np.testing.assert_array_equal(a[k], b[k])
    from stable_baselines3 import PPO

    pa = PPO.load(via_tune / "model.zip", device="cpu").policy.state_dict()
    pb = PPO.load(direct / "model.zip", device="cpu").policy.state_dict()
    assert pa.keys() == pb.keys()
    for k in pa:
        assert bool((pa[k] == pb[k]).all()), k
    metrics = evaluate_run(direct, cfg, EVAL)
    assert metrics["rms_position_error"] > 0
    for k, v in metrics.items():
        assert row[k] == v, k
    assert row["robot_steps"] == json.loads((direct / "summary.json").read_text())["timesteps"]


def _grid_cmd(out: Path, address: str) -> list[str]:
    return [sys.executable, "-m", "training.tune_runner", "grid", "--out", str(out), "--scenarios", "mismatch",
            "--modes", "residual", "--seeds", "0", "1", "--eval-seeds", "100", "--eval-horizon", "0.2",
            "--address", address, "--cpus-per-trial", "2", "--", *TINY_FLAGS]  # fmt: skip


def _attempts(run: Path) -> list[dict]:
    path = run / ATTEMPTS_FILE
    return [json.loads(line) for line in path.read_text().splitlines()] if path.is_file() else []


def _wait_gone(pid: int, timeout: float = 60.0) -> None:
    t0 = time.time()
    while time.time() - t0 < timeout:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return
        time.sleep(0.2)
    raise AssertionError(f"trial process {pid} still alive {timeout} s after its driver was killed")


def test_a_killed_grid_resumes_and_runs_each_trial_once(tmp_path, ray_address):
    out = tmp_path / "grid"
    first, second = out / "ppo_residual_mismatch_s0", out / "ppo_residual_mismatch_s1"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    log = (tmp_path / "first.log").open("w")
    proc = subprocess.Popen(_grid_cmd(out, ray_address), cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT,
                            start_new_session=True)  # fmt: skip
    t0 = time.time()
    try:  # one trial at a time (2 CPUs each): kill the driver once the first trial has finished
        while not any((d / RESULT_FILE).is_file() for d in (first, second)):
            assert proc.poll() is None, (tmp_path / "first.log").read_text()[-3000:]
            assert time.time() - t0 < 240, "the first trial did not finish in 240 s"
            time.sleep(0.1)
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    done, other = (first, second) if (first / RESULT_FILE).is_file() else (second, first)
    assert not (other / RESULT_FILE).is_file(), "the grid had finished before it was killed: nothing to resume"
    for a in _attempts(other):  # a trial cut off with its driver must be gone before the grid resumes
        _wait_gone(a["pid"])
    finished_before = (done / RESULT_FILE).read_text()
    res = subprocess.run(_grid_cmd(out, ray_address), cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    assert "resuming the experiment" in res.stdout
    assert len(_attempts(done)) == 1  # the finished trial was not run again
    assert (done / RESULT_FILE).read_text() == finished_before
    assert len(_attempts(other)) in (1, 2)  # started at most once before the kill, and once more to finish
    rows = json.loads((out / "grid_results.json").read_text())
    assert sorted(r["name"] for r in rows) == ["ppo_residual_mismatch_s0", "ppo_residual_mismatch_s1"]
    assert all(r["finished"] and r["robot_steps"] >= 256 and r["rms_position_error"] > 0 for r in rows)
    assert (out / "grid_results.md").read_text().count("ppo_residual_mismatch_s") == 2
    # a third run resumes a finished grid: nothing is trained again
    res = subprocess.run(_grid_cmd(out, ray_address), cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    assert [len(_attempts(d)) for d in (done, other)] == [1, len(_attempts(other))]
    # the same experiment name with other trials is refused
    res = subprocess.run([*_grid_cmd(out, ray_address)[:-len(TINY_FLAGS)], "--total-timesteps", "128"], cwd=ROOT,
                         env=env, capture_output=True, text=True, timeout=120)  # fmt: skip
    assert res.returncode == 2 and "other trials" in res.stderr


def test_sweep_with_asha_reports_validation_error_and_samples_the_space(tmp_path, ray_address):
    space = parse_space(SPACE)
    base = Trial(TrainConfig(name="sw", out_dir=str(tmp_path), **TINY), EvalSpec(seeds=(100,), horizon=0.2, every=64))
    rows = run_sweep(base, space, num_samples=2, scheduler="asha", reduction_factor=2, name="sweep",
                     storage_path=tmp_path / "state", verbose=0)  # fmt: skip
    assert len(rows) == 2
    assert any(r["finished"] for r in rows)  # the trial that ASHA keeps trains to the end and saves its model
    for r in rows:
        assert (tmp_path / r["name"] / "model.zip").is_file() == r["finished"]
        assert r["finished"] or r["robot_steps"] < 256  # stopped early by ASHA
        assert 1e-5 <= r["learning_rate"] <= 1e-3 and r["n_epochs"] in (1, 2)
        assert r["robot_steps"] >= 64 and np.isfinite(r["rms_position_error"])
        run = tmp_path / r["name"]
        assert r["name"].startswith("sw_") and (run / "config.json").is_file()
        cfg = TrainConfig.from_json((run / "config.json").read_text())
        assert cfg.learning_rate == r["learning_rate"] and cfg.n_epochs == r["n_epochs"]
    attempts = {r["name"]: _attempts(tmp_path / r["name"]) for r in rows}
    again = run_sweep(base, parse_space(SPACE), num_samples=2, scheduler="asha", reduction_factor=2, name="sweep",
                      storage_path=tmp_path / "state", verbose=0)  # fmt: skip
    assert again == rows  # restored: the same sampled trials and results, nothing trained again
    assert {r["name"]: _attempts(tmp_path / r["name"]) for r in rows} == attempts
    with pytest.raises(ValueError, match="other trials"):
        run_sweep(base, parse_space(SPACE.replace("1e-3", "1e-2")), num_samples=2, name="sweep",
                  storage_path=tmp_path / "state", verbose=0)  # fmt: skip


@pytest.mark.parametrize(
    "space, match",
    [
        ('{"learning_rat": {"uniform": [0, 1]}}', "not a tunable TrainConfig field"),
        ('{"seed": {"choice": [0, 1]}}', "not a tunable"),
        ('{"learning_rate": {"normal": [0, 1]}}', "must be one of"),
        ('{"learning_rate": {"loguniform": [0, 1]}}', "lo > 0"),
        ('{"learning_rate": {"uniform": [1, 0]}}', "lo < hi"),
        ('{"n_epochs": {"choice": []}}', "non-empty"),
        ("{not json", "neither a JSON object"),
        ("{}", "non-empty JSON object"),
    ],
)
def test_bad_search_spaces_are_refused(space, match):
    with pytest.raises(ValueError, match=match):
        parse_space(space)


def test_search_space_from_a_file(tmp_path):
    path = tmp_path / "space.json"
    path.write_text('{"gamma": {"uniform": [0.9, 0.99]}, "n_steps": 32}')
    space = parse_space(str(path))
    assert space["n_steps"] == 32 and 0.9 <= space["gamma"].sample() <= 0.99


def test_runner_refuses_bad_grids(tmp_path):
    cfg = TrainConfig(name="x", out_dir=str(tmp_path), **TINY)
    with pytest.raises(ValueError, match="non-empty"):
        run_trials([])
    with pytest.raises(ValueError, match="distinct run names"):
        run_trials([Trial(cfg), Trial(cfg)])
    with pytest.raises(ValueError, match="needs base.evaluation"):
        run_sweep(Trial(cfg), {"gamma": 0.9})
    with pytest.raises(ValueError, match="every"):
        run_sweep(Trial(cfg, EvalSpec(seeds=(100,))), {"gamma": 0.9}, scheduler="asha")
    with pytest.raises(ValueError, match="scheduler"):
        run_sweep(Trial(cfg, EVAL), {"gamma": 0.9}, scheduler="hyperband")
    with pytest.raises(ValueError, match="num_cpus"):
        run_trials([Trial(cfg)], num_cpus=0, storage_path=tmp_path / "s")
    with pytest.raises(ValueError, match="seeds"):
        EvalSpec(seeds=())
    with pytest.raises(ValueError, match="horizon"):
        EvalSpec(seeds=(1,), horizon=float("nan"))


def test_trial_json_round_trip():
    t = Trial(TrainConfig(**TINY), EvalSpec(seeds=(100, 101), every=64), {"task": "mismatch"})
    assert Trial.from_json(t.to_json()) == t


def test_cli_errors_are_argparse_errors(tmp_path):
    for args, match in ((["sweep", "--out", str(tmp_path)], "needs --space"),
                        (["grid", "--out", str(tmp_path), "--space", "{}"], "belongs to the sweep"),
                        (["sweep", "--out", str(tmp_path), "--seeds", "0", "1", "--space", '{"gamma": 0.9}'],
                         "one base trial"),
                        (["grid", "--out", str(tmp_path), "--scenarios", "papr"], "unknown scenario"),
                        (["sweep", "--out", str(tmp_path), "--space", '{"gama": 0.9}'], "not a tunable")):  # fmt: skip
        res = subprocess.run([sys.executable, "-m", "training.tune_runner", *args], cwd=ROOT, capture_output=True,
                             text=True, timeout=120)  # fmt: skip
        assert res.returncode == 2 and match in res.stderr, res.stderr[-2000:]


def test_experiment_trains_through_tune_and_a_grown_grid_trains_only_the_new_runs(tmp_path, ray_address):
    from training.experiment import main as experiment

    out = tmp_path / "exp"
    base = ["--out", str(out), "--scenarios", "mismatch", "--modes", "residual", "--total-timesteps", "256",
            "--train-only", "--", *TINY_FLAGS[2:]]  # fmt: skip
    experiment(["--seeds", "0", *base])
    s0, s1 = out / "ppo_residual_mismatch_s0", out / "ppo_residual_mismatch_s1"
    assert (s0 / "model.zip").is_file() and len(_attempts(s0)) == 1 and not s1.exists()
    experiment(["--seeds", "0", "1", *base])
    assert len(_attempts(s0)) == 1 and len(_attempts(s1)) == 1 and (s1 / "model.zip").is_file()
    assert len(list((out / "tune").iterdir())) == 2  # one Tune experiment per grid


def test_a_failing_trial_is_reported_with_its_cause(tmp_path, ray_address):
    run = tmp_path / "runs" / "clash"
    run.mkdir(parents=True)  # a finished run of another configuration under the same name: train() refuses it
    (run / "model.zip").write_bytes(b"")
    (run / "config.json").write_text(
        TrainConfig(name="clash", out_dir=str(tmp_path / "runs"), **TINY, seed=5).to_json()
    )
    cfg = TrainConfig(name="clash", out_dir=str(tmp_path / "runs"), **TINY)
    with pytest.raises(RuntimeError, match="different configuration"):
        run_trials([Trial(cfg)], name="fail", storage_path=tmp_path / "state", verbose=0)
