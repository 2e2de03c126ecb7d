"""The benchmark script runs end to end and writes its JSON (a smoke test: no timing is asserted)."""

import json
from pathlib import Path

import pytest

from benchmarks import bench


def test_bench_smoke(tmp_path, capsys):
    out = tmp_path / "bench.json"
    res = bench.main(
        ["--sizes", "1", "3", "--seconds", "0.01", "--repeats", "1", "--no-references", "--json", str(out)]
    )
    data = json.loads(out.read_text())
    assert set(data["engine_robot_steps_per_s"]) == {"1", "3"}
    assert all(v > 0 for v in res.engine_robot_steps_per_s.values())
    assert res.pettingzoo_env_steps_per_s > 0 and res.engine_peak_mib[3] > 0
    assert "| 3 |" in capsys.readouterr().out


def test_bench_aec_loop_runs_through_episode_ends():
    step, n_agents = bench.aec_step(bench.BenchSettings(), max_cycles=3)
    for k in range(n_agents * 10):  # three episodes and more: finished agents step with None
        step(k)


def test_bench_settings_validation():
    with pytest.raises(ValueError, match="sizes"):
        bench.BenchSettings(sizes=(0,))
    with pytest.raises(ValueError, match="seconds"):
        bench.BenchSettings(seconds=0.0)
    with pytest.raises(ValueError, match="repeats"):
        bench.BenchSettings(repeats=0)


def test_bench_compare_alternates_two_package_roots(capsys):
    root = Path(bench.__file__).resolve().parents[1]  # this checkout against itself: ratios near 1
    from benchmarks import bench_compare

    bench_compare.main([str(root), "--sizes", "1", "--seconds", "0.01", "--repeats", "1", "--rounds", "2"])
    out = capsys.readouterr().out
    assert "| batched_autoreset | 1 |" in out and "| engine | 1 |" in out and "| pettingzoo | 1 |" in out
    assert "| formation_task | 1 |" in out


def test_bench_compare_needs_a_package_root(tmp_path):
    with pytest.raises(SystemExit):
        from benchmarks import bench_compare

        bench_compare.main([str(tmp_path), "--sizes", "1"])


def test_train_throughput_times_a_tiny_run_and_splits_its_wall_clock():
    pytest.importorskip("stable_baselines3")
    from benchmarks import train_throughput

    row = train_throughput.measure("paper-vel-50ms-v0", num_envs=2, steps=2048, n_steps=32, batch_size=256, n_epochs=1)
    assert row["robot_steps"] >= 2048 and row["n_epochs"] == 1 and row["robot_steps_per_s"] > 0
    shares = (row["env_share"], row["update_share"], row["collect_other_share"])
    assert all(0 < s < 1 for s in shares) and sum(shares) == pytest.approx(1.0, abs=2e-3)


def test_train_throughput_rejects_bad_sizes(capsys):
    from benchmarks import train_throughput

    with pytest.raises(SystemExit):
        train_throughput.main(["--n-epochs", "0"])
    assert "--n-epochs" in capsys.readouterr().err


def test_cpu_model_names_the_cpu_from_cpuinfo():
    """Benchmark reports name the CPU: on Linux its model name line, not only the architecture."""
    from pathlib import Path

    from benchmarks import cpu_model

    name = cpu_model()
    assert isinstance(name, str) and name
    info = Path("/proc/cpuinfo")
    if info.exists() and "model name" in info.read_text():
        assert name in info.read_text()


def test_the_mpe2_reference_is_found_under_its_current_module_name(monkeypatch):
    """mpe2 1.2 renamed simple_spread_v3 to simple_spread_v4: the reference must be found under either name."""
    import importlib
    import types

    real = importlib.import_module

    def only(name):
        def fake(mod, *a, **k):
            if mod.startswith("mpe2."):
                if mod == f"mpe2.{name}":
                    return types.SimpleNamespace(__name__=mod)
                raise ImportError(mod)
            return real(mod, *a, **k)

        return fake

    for name in bench.MPE2_SPREAD_MODULES:
        monkeypatch.setattr(importlib, "import_module", only(name))
        assert bench.mpe2_spread_module().__name__ == f"mpe2.{name}"
    monkeypatch.setattr(importlib, "import_module", only("simple_spread_v99"))
    assert bench.mpe2_spread_module() is None
    monkeypatch.undo()
    if importlib.util.find_spec("mpe2") is not None:  # installed (the bench extra): the real module steps
        step = bench.mpe2_step(bench.BenchSettings(sizes=(1,), seconds=0.01, repeats=1))
        assert step is not None
        step(0)


def test_profile_step_splits_a_step_into_parts(capsys):
    from benchmarks import profile_step
    from sync_formation_env.scalar import scalar_math_agrees

    parts = {path: profile_step.profile_parts(steps=40, path=path) for path in profile_step.PATHS}
    fast, ref, scalar = parts["numpy fast path"], parts["reference"], parts["scalar path"]
    assert "errors + observation (fused)" in fast and "observation" in ref and "observation" not in fast
    assert all(fast[k] >= 0 for k in fast if k != "rest") and fast["whole step"] > 0 and ref["whole step"] > 0
    if scalar_math_agrees():
        assert scalar["results handed out (checks, one array, views)"] > 0 and "errors" not in scalar
    else:
        assert scalar is None
    with pytest.raises(ValueError, match="path must be one of"):
        profile_step.profile_parts(steps=1, path="fast")
    profile_step.main(["--steps", "20"])
    out = capsys.readouterr().out
    assert "| formation |" in out and ("scalar path [s]" in out) == scalar_math_agrees()
