"""Grids on a Ray cluster: `tune_runner grid --address` joins a head and a second node started on this machine
(Ray's own ``ray.cluster_utils.Cluster``, both nodes bound to the loopback address, 1 CPU each), and its two
1-CPU trials run side by side, one on each node."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("ray", reason="Ray is not installed (pip install 'sync-formation-env[ray]')")
pytest.importorskip("ray.tune", reason="Ray Tune is not installed (pip install 'sync-formation-env[ray]')")

from ray.cluster_utils import Cluster  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
TINY_FLAGS = ["--total-timesteps", "256", "--num-envs", "1", "--n-steps", "16", "--batch-size", "32", "--n-epochs", "1",
              "--log-every", "64", "--checkpoint-every", "0", "--progress", "false"]  # fmt: skip
LOOPBACK = "127.0.0.1"


@pytest.fixture
def cluster(request):
    """A head node and a second node of 1 CPU each on 127.0.0.1; shut down after the test, even on failure."""
    cluster = Cluster()
    request.addfinalizer(cluster.shutdown)
    node = dict(num_cpus=1, node_ip_address=LOOPBACK, include_dashboard=False)
    nodes = [cluster.add_node(**node), cluster.add_node(wait=False, **node)]  # the second starts while we wait
    cluster.wait_for_nodes()
    assert cluster.address.startswith(LOOPBACK + ":")
    return cluster, {n.node_id for n in nodes}


def test_a_grid_on_a_two_node_cluster_runs_one_trial_on_each_node(tmp_path, cluster):
    cluster, node_ids = cluster
    out = tmp_path / "grid"
    cmd = [sys.executable, "-m", "training.tune_runner", "grid", "--out", str(out), "--scenarios", "mismatch",
           "--modes", "residual", "--seeds", "0", "1", "--eval-seeds", "100", "--eval-horizon", "0.2",
           "--address", cluster.address, "--cpus-per-trial", "1", "--", *TINY_FLAGS]  # fmt: skip
    # without this, Ray replaces a loopback address by the machine's own (and finds no cluster there)
    env = {**os.environ, "PYTHONPATH": str(ROOT), "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0"}
    res = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=180)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    rows = json.loads((out / "grid_results.json").read_text())
    assert sorted(r["name"] for r in rows) == ["ppo_residual_mismatch_s0", "ppo_residual_mismatch_s1"]
    assert all(r["finished"] and r["robot_steps"] >= 256 and r["rms_position_error"] > 0 for r in rows)
    # each node has one CPU and each trial needs one: side by side, they ran on the cluster's two nodes
    assert len(node_ids) == 2
    assert sorted(r["node_id"] for r in rows) == sorted(node_ids)
