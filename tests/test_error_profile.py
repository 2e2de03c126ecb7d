"""The error profile: a policy's mean square position error split by time window, on a task's own episodes."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from evaluation.error_profile import error_profile, main
from evaluation.task_eval import evaluate_on_task

ROOT = Path(__file__).resolve().parents[1]
TASK = "paper-vel-50ms-v0"


def test_one_episode_profile_adds_up_to_the_leaderboard_metric():
    prof = error_profile(TASK, "uncoupled-cascade-scheduled", "validation", (0.0, 1.0, 2.0), max_episodes=1)
    ref = evaluate_on_task(TASK, "uncoupled-cascade-scheduled", "validation", max_episodes=1)
    # with one episode the pooled RMS is that episode's RMS, the leaderboard's metric
    assert prof["pooled_rms_position_error"] == pytest.approx(ref["summary"]["rms_position_error"]["mean"], rel=1e-9)
    w = prof["windows"]
    assert [x["start"] for x in w] == [0.0, 1.0, 2.0] and w[-1]["end"] == pytest.approx(10.0)
    assert sum(x["share"] for x in w) == pytest.approx(1.0)
    # the windows' mean squares, weighted by their instants, are the whole episode's mean square
    t = np.asarray(prof["time"])
    n = [np.sum((t >= a - 1e-9) & (t < b - 1e-9)) for a, b in ((0, 1), (1, 2), (2, np.inf))]
    total = sum(x["mean_square"] * k for x, k in zip(w, n, strict=True)) / sum(n)
    assert total == pytest.approx(prof["pooled_rms_position_error"] ** 2, rel=1e-9)
    rms_t = np.asarray(prof["rms_over_time"])
    assert rms_t.shape == t.shape and np.all(np.isfinite(rms_t))
    # the start-up holds nearly all of this law's error on this task: the window where the gap lies
    assert w[0]["share"] > 0.9 and w[0]["mean_square"] > 100 * w[2]["mean_square"]


def test_torque_laws_run_on_the_reference_like_the_leaderboard():
    prof = error_profile(TASK, "zero", "validation", max_episodes=1)
    ref = evaluate_on_task(TASK, "zero", "validation", max_episodes=1)
    assert prof["pooled_rms_position_error"] == pytest.approx(ref["summary"]["rms_position_error"]["mean"], rel=1e-9)
    assert prof["time"][1] == pytest.approx(0.005)  # the 5 ms reference, not the task's 50 ms


@pytest.mark.parametrize("edges", [(), (0.5, 1.0), (0.0, 2.0, 1.0), (0.0, float("nan")), ("a",)])
def test_bad_edges_are_refused(edges):
    with pytest.raises(ValueError, match="edges"):
        error_profile(TASK, "zero", "validation", edges, max_episodes=1)


def test_edges_beyond_the_episode_are_refused():
    with pytest.raises(ValueError, match=r"inside the episode \(0 to 10 s\)"):
        error_profile(TASK, "uncoupled-cascade-scheduled", "validation", (0.0, 10.0), max_episodes=1)


def test_bad_split_and_episode_count_are_refused():
    with pytest.raises(ValueError, match="split"):
        error_profile(TASK, "zero", "train")
    with pytest.raises(ValueError, match="max_episodes"):
        error_profile(TASK, "zero", "validation", max_episodes=0)


def test_cli_writes_json_and_reports_bad_input(tmp_path, capsys):
    out = tmp_path / "p.json"
    law = "uncoupled-cascade-scheduled"  # at the task's 50 ms: 200 steps
    assert main(["--task", TASK, "--policy", law, "--max-episodes", "1", "--json", str(out)]) == 0
    table = capsys.readouterr().out
    assert table.startswith("| policy | pooled RMS e [m] |") and f"| {law} |" in table
    [res] = json.loads(out.read_text())
    assert res["policy"] == law and len(res["windows"]) == 4
    proc = subprocess.run([sys.executable, "-m", "evaluation.error_profile", "--task", TASK, "--edges", "1", "2"],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)  # fmt: skip
    assert proc.returncode == 2 and "edges must be finite and start at 0 s" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_the_yaw_rate_columns_see_a_spinning_robot(monkeypatch):
    """A policy that commands the yaw-rate limit spins at about 4 rad/s from the first tenths of a second: the
    profile's yaw-rate columns say so; the law turns only during its start-up."""
    import evaluation.error_profile as ep

    class Spin:
        def reset(self, batch_size, env_ids=None):
            self.b = batch_size

        def __call__(self, obs):
            return np.tile(np.float32([0.0, 1.0]), (obs.shape[0], obs.shape[1], 1))

    law = error_profile(TASK, "uncoupled-cascade-scheduled", "validation", (0.0, 1.0, 2.0), max_episodes=1)
    monkeypatch.setattr(ep, "load_policy", lambda name, cfg: Spin())
    spin = error_profile(TASK, "spin", "validation", (0.0, 1.0, 2.0), max_episodes=1)
    late = spin["windows"][2]
    assert late["mean_abs_yaw_rate"] == pytest.approx(4.0, rel=0.01) and late["yaw_rate_at_limit_share"] == 1.0
    assert law["windows"][0]["mean_abs_yaw_rate"] > 0.3  # the law turns its robots at the start
    assert law["windows"][2]["mean_abs_yaw_rate"] < 0.1 and law["windows"][2]["yaw_rate_at_limit_share"] == 0.0
