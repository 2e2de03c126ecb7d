"""The evaluation script and the metrics: a subprocess smoke run, summary keys, metric definitions."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from evaluation.evaluate import parse_seeds
from evaluation.metrics import METRIC_NAMES, episode_metrics, summarise
from evaluation.rollout import Trace
from sync_formation_env import make_config, scenario_names

ROOT = Path(__file__).resolve().parents[1]
REQUIRED = ("policy", "scenario", "rms_position_error", "peak_position_error", "final_position_error",
            "rms_sync_error", "peak_sync_error", "final_sync_error")  # fmt: skip


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "evaluation.evaluate", *args], cwd=ROOT, capture_output=True, text=True, timeout=120
    )


def test_cli_smoke_run_writes_every_output(tmp_path):
    out = tmp_path / "eval"
    proc = _run("--policy", "synchronous", "zero", "--scenario", "all", "--seeds", "2", "--steps", "30",
                "--out", str(out), "--no-progress", "--video")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert len(summary) == 2 * len(scenario_names())
    assert {(r["policy"], r["scenario"]) for r in summary} == {
        (p, s) for p in ("synchronous", "zero") for s in scenario_names()
    }
    for row in summary:
        for key in REQUIRED:
            assert key in row
        assert row["seeds"] == 2
    episodes = json.loads((out / "episodes.json").read_text())
    assert len(episodes) == 2 * 2 * len(scenario_names())
    assert (out / "episodes.csv").read_text().count("\n") == len(episodes) + 1
    assert "| synchronous | paper |" in (out / "summary.md").read_text()
    for s in scenario_names():
        for p in ("synchronous", "zero"):
            assert (out / f"fig2_trajectories_{s}_{p}.png").stat().st_size > 1000
            assert (out / f"fig3_errors_{s}_{p}.png").stat().st_size > 1000
            assert (out / f"episode_{s}_{p}.gif").stat().st_size > 1000


def test_cli_rejects_unknown_policy_scenario_and_seeds(tmp_path):
    for args, msg in (
        (("--policy", "nope"), "unknown policy 'nope'"),
        (("--policy", "model.pt"), "no loader for model files"),
        (("--policy", "missing/model.zip"), "does not exist"),
        (("--scenario", "mars"), "unknown scenario"),
        (("--seeds", "0"), "--seeds"),
        (("--startup-time", "-1"), "--startup-time"),
        (("--startup-time", "nan"), "--startup-time"),
    ):
        proc = _run(*args, "--steps", "2", "--out", str(tmp_path / "x"), "--no-progress", "--no-figures")
        assert proc.returncode == 2 and msg in proc.stderr, (args, proc.stderr)


def test_parse_seeds():
    assert parse_seeds("3") == [0, 1, 2]
    assert parse_seeds("5,9") == [5, 9]
    assert parse_seeds("10-12") == [10, 11, 12]
    with pytest.raises(ValueError, match="--seeds"):
        parse_seeds("x")


def _trace(e_norm: np.ndarray, dt: float = 0.5) -> Trace:
    """A hand-made trace of one episode: N robots with errors along x of the given norms (T, N) [m]."""
    T, N = e_norm.shape
    e = np.zeros((T, 1, N, 2))
    e[..., 0] = e_norm[:, None, :]
    z = np.zeros_like(e)
    torque = np.full((T, 1, N, 2), 50.0)
    torque[0] = 0.0
    torque[1:, :, :, 1] = 10.0
    return Trace(
        time=np.arange(T) * dt, position=z, desired=e, position_error=e, sync_error=2 * e, torque=torque,
        reward=np.ones((T, 1, N)), valid=np.ones((T, 1), bool), terminated=np.zeros(1, bool),
        reason=np.zeros(1, np.int64), config=make_config("paper", horizon=2.0), seeds=np.array([0]),
    )  # fmt: skip


def test_metrics_match_their_definitions():
    e = np.array([[0.0, 0.0, 0, 0], [0.4, 0.2, 0, 0], [0.1, 0.0, 0, 0], [0.02, 0.01, 0, 0], [0.01, 0.0, 0, 0]])
    m = episode_metrics(_trace(e))[0]
    assert set(m) == set(METRIC_NAMES)
    assert m["rms_position_error"] == pytest.approx(math.sqrt(np.mean(e**2)))
    assert m["peak_position_error"] == pytest.approx(0.4)
    assert m["final_position_error"] == pytest.approx((0.02 + 0.01) / 2)  # t in (1.0, 2.0] s
    assert m["peak_sync_error"] == pytest.approx(0.8)
    assert m["settling_time"] == pytest.approx(1.5)  # below 5 cm from t = 1.5 s on
    assert m["saturated_fraction"] == pytest.approx(0.5)
    assert m["control_effort"] == pytest.approx(math.sqrt((50**2 + 10**2) / 2))
    assert m["return"] == pytest.approx(4.0)
    never = episode_metrics(_trace(np.full((5, 4), 0.3)))[0]
    assert math.isnan(never["settling_time"])
    s = summarise([m, never])
    assert s["settling_time"]["n"] == 1 and s["peak_position_error"]["n"] == 2
    assert s["peak_position_error"]["mean"] == pytest.approx(0.35)
    assert s["peak_position_error"]["ci95"] == pytest.approx(
        12.706 * np.std([0.4, 0.3], ddof=1) / math.sqrt(2)
    )  # t, 1 df


def test_after_startup_sync_metrics_leave_out_the_start_up():
    # ε = 2 e here; instants at 0, 0.5, ..., 2.0 s
    e = np.array([[0.0, 0.0, 0, 0], [0.4, 0.2, 0, 0], [0.1, 0.0, 0, 0], [0.02, 0.01, 0, 0], [0.01, 0.0, 0, 0]])
    m = episode_metrics(_trace(e))[0]  # t_s = 1 s: instants 1.0, 1.5, 2.0
    late = 2 * e[2:]
    assert m["peak_sync_error_after_startup"] == pytest.approx(0.2)
    assert m["rms_sync_error_after_startup"] == pytest.approx(math.sqrt(np.mean(late**2)))
    assert m["peak_sync_error"] == pytest.approx(0.8)  # the whole episode still counts the start-up
    m0 = episode_metrics(_trace(e), startup_time=0.0)[0]
    assert m0["peak_sync_error_after_startup"] == pytest.approx(m0["peak_sync_error"])
    assert m0["rms_sync_error_after_startup"] == pytest.approx(m0["rms_sync_error"])
    assert episode_metrics(_trace(e), startup_time=1.5)[0]["peak_sync_error_after_startup"] == pytest.approx(0.04)
    short = episode_metrics(_trace(e), startup_time=5.0)[0]  # the episode ended before t_s
    assert math.isnan(short["peak_sync_error_after_startup"]) and math.isnan(short["rms_sync_error_after_startup"])
    for bad in (-1.0, math.nan, math.inf, "1"):
        with pytest.raises(ValueError, match="startup_time"):
            episode_metrics(_trace(e), startup_time=bad)


def test_cli_writes_the_after_startup_metrics(tmp_path):
    out = tmp_path / "e"
    proc = _run("--policy", "uncoupled", "--scenario", "asymmetric", "--seeds", "1", "--steps", "300",
                "--startup-time", "0.5", "--out", str(out), "--no-progress", "--no-figures")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    row = json.loads((out / "summary.json").read_text())[0]
    assert row["startup_time"] == 0.5
    assert 0 < row["peak_sync_error_after_startup"] <= row["peak_sync_error"]
    assert 0 < row["rms_sync_error_after_startup"]
    assert "peak ε, t ≥ t_s [m]" in (out / "summary.md").read_text()


@pytest.mark.parametrize(
    ("args", "msg"),
    [
        (("--scenario", "all", "paper"), "cannot be combined"),
        (("--seeds", "5-3"), "range '5-3' is reversed"),
        (("--torque-limit", "abc"), "--torque-limit must be a number"),
        (("--policy", "synchronous", "missing/model.zip"), "does not exist"),
        (("--out", "/dev/null/x"), "cannot create the folder"),
    ],
)
def test_cli_bad_flags_give_one_clear_error_line_before_any_episode(tmp_path, args, msg):
    if "--out" not in args:
        args = (*args, "--out", str(tmp_path / "x"))
    proc = _run(*args, "--no-progress")
    assert proc.returncode == 2, proc.stderr
    assert msg in proc.stderr and "error:" in proc.stderr and "Traceback" not in proc.stderr, proc.stderr
    assert not (tmp_path / "x").exists()  # checked before anything is written


def test_cli_out_naming_an_existing_file_is_an_error(tmp_path):
    target = tmp_path / "file.txt"
    target.write_text("keep me")
    proc = _run("--out", str(target), "--steps", "2", "--no-progress")
    assert proc.returncode == 2 and "is an existing file, not a folder" in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr and target.read_text() == "keep me"


def test_parse_seeds_names_what_is_wrong():
    with pytest.raises(ValueError, match="reversed"):
        parse_seeds("5-3")
    with pytest.raises(ValueError, match="count must be >= 1"):
        parse_seeds("0")
    assert parse_seeds("3-3") == [3]


def test_figures_of_a_model_file_are_named_by_its_folder_and_stem(tmp_path):
    """A model path's slashes must not reach the figure names (they did: FileNotFoundError after the run)."""
    from baselines.policy import ZeroPolicy
    from evaluation import POLICY_LOADERS, register_policy_loader
    from evaluation.evaluate import evaluate, figure_tag

    pytest.importorskip("matplotlib")
    model = tmp_path / "runs" / "my_run" / "model.fake"
    model.parent.mkdir(parents=True)
    model.write_text("")
    register_policy_loader(".fake", lambda path, cfg: ZeroPolicy(cfg))
    try:
        out = tmp_path / "eval"
        rows = evaluate([str(model), "zero"], ["paper"], [0], out, [None], max_steps=5, progress=False)
    finally:
        POLICY_LOADERS.pop(".fake")
    assert [r["policy"] for r in rows] == [str(model), "zero"]
    assert figure_tag(str(model)) == "my_run_model" and figure_tag("zero") == "zero"
    for name in ("fig2_trajectories_paper_my_run_model.png", "fig3_errors_paper_my_run_model.png"):
        assert (out / name).stat().st_size > 1000
    assert (out / "summary.md").exists()


_WITHOUT = """
import sys
for name in {blocked!r}:
    sys.modules[name] = None  # import of it fails as if it were not installed
from evaluation.evaluate import main
sys.exit(main({argv!r}))
"""


def test_runs_without_tqdm_and_matplotlib_and_says_which_extra_gives_figures(tmp_path):
    out = tmp_path / "res"
    argv = ["--seeds", "1", "--steps", "3", "--scenario", "paper", "--policy", "synchronous", "uncoupled", "--out", str(out)]
    code = _WITHOUT.format(blocked=["tqdm", "matplotlib"], argv=argv)
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "sync-formation-env[viz]" in proc.stderr and "figures skipped" in proc.stderr
    assert "evaluate: run 2/2" in proc.stderr  # the plain progress fallback
    assert (out / "summary.md").exists() and not list(out.glob("*.png"))
    code = _WITHOUT.format(blocked=["PIL"], argv=["--video", "--steps", "3", "--out", str(out / "v")])
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "--video needs pillow" in proc.stderr, proc.stderr
