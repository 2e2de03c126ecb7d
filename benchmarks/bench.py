"""Speed benchmark: ``python -m benchmarks.bench`` prints one table and writes JSON.

What it measures (the ``paper`` scenario: N = 4 robots, RK4, dt = 5 ms, no frame skip):

* the PettingZoo ``parallel_env``: environment steps per second with random actions (dicts in and out);
  its AEC face (``sync_formation_v0.env()``, one agent per call) and the parallel environments of the tasks
  ``paper-vel-50ms-v0`` (velocity interface, 50 ms control: ten physics steps per environment step) and
  ``formation-vel-50ms-v0`` (the same with disturbance events);
* the batched engine (:class:`~sync_formation_env.engine.Engine`, the whole step: physics,
  formation, errors, observations, rewards) and :class:`~sync_formation_env.vector.BatchedEnv`
  (plus auto-reset and episode statistics): robot-steps per second for each ``B``;
* the stable-baselines3 VecEnv (``training.sb3.vec_env``, one slot per robot): slot-steps per second;
* the reference controller's cost per step, if ``baselines.make_policy`` exists;
* reference points measured in the same run when installed: MPE2 ``simple_spread_v4`` (``_v3`` before mpe2 1.2; N = 4,
  continuous actions, one environment) and VMAS ``navigation`` (4 agents, its default collisions and
  LiDAR, with every agent's dynamics replaced by VMAS's ``DiffDrive``, RK4) at the same ``B``;
* peak memory of the engine at each ``B`` (``tracemalloc``: numpy's allocations, in MiB).

Two versions of the environment package are compared in one sitting by :mod:`benchmarks.bench_compare`.

Each number is the best of ``--repeats`` timed windows of ``--seconds`` each (the best, because other
processes on a shared machine only ever slow a run down). The PettingZoo and MPE2 windows alternate,
so that the ratio of the two is taken under the same load (the AEC face and the task environment
alternate with them too). The engine at ``B = 1`` is also timed on its reference path
(``Engine(..., fast_path=False)``, the kernels every large batch uses) and on the numpy fast path
(``scalar_path=False``), in alternation with the path the engine chooses by itself (the scalar path where it
applies), and compared with :data:`ENGINE_B1_BEFORE`. VMAS runs last (torch's worker threads
must not compete with the numpy measurements) and gets the better of torch's default thread count
and one thread. Random actions are drawn beforehand, so their cost is not counted for any simulator.
"""

from __future__ import annotations

import argparse
import gc
import importlib
import json
import os
import platform
import time
import tracemalloc
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sync_formation_env._cli import DefaultsHelpFormatter
from sync_formation_env.engine import Engine
from sync_formation_env.scenarios import make_config
from sync_formation_env.vector import BatchedEnv

# run as a script by path (benchmarks.bench_compare), this file's folder is first on the path, not its package
_single_env = (
    importlib.import_module(".single_env", __package__) if __package__ else importlib.import_module("single_env")
)
MPE2_SPREAD_MODULES, POOL, TASK_ID = _single_env.MPE2_SPREAD_MODULES, _single_env.POOL, _single_env.TASK_ID
FORMATION_TASK_ID = _single_env.FORMATION_TASK_ID
aec_step, mpe2_spread_module, mpe2_step = _single_env.aec_step, _single_env.mpe2_spread_module, _single_env.mpe2_step
pettingzoo_step, task_step = _single_env.pettingzoo_step, _single_env.task_step

try:  # bench.py also runs as a script by path (benchmarks.bench_compare), under another checkout's package root
    from benchmarks import cpu_model
except ImportError:  # that checkout's benchmarks package predates cpu_model

    def cpu_model() -> str:
        return platform.processor() or platform.machine()


__all__ = ["BenchSettings", "ENGINE_B1_BEFORE", "MPE2_SPREAD_MODULES", "mpe2_spread_module", "run_benchmark", "main"]

#: the engine's robot-steps/s at B = 1 in 0.1.0 (its reference path alone; 2-core AMD EPYC, shared)
ENGINE_B1_BEFORE = 9.5e3


@dataclass(frozen=True)
class BenchSettings:
    """Benchmark settings.

    :param sizes: batch sizes ``B``.
    :param seconds: length of one timed window [s] (> 0).
    :param repeats: timed windows per measurement; the best is kept (>= 1).
    :param json_path: where the JSON results go (``""``: nowhere).
    :param references: also time MPE2 and VMAS when they are installed.
    :param seed: seed of the random actions.
    """

    sizes: tuple[int, ...] = (1, 64, 1024, 8192)
    seconds: float = 0.25
    repeats: int = 8
    json_path: str = "bench_results.json"
    references: bool = True
    seed: int = 0

    def __post_init__(self) -> None:
        if not self.sizes or any(isinstance(b, bool) or not isinstance(b, int) or b < 1 for b in self.sizes):
            raise ValueError(f"sizes must be integers >= 1, got {self.sizes!r}")
        if not (self.seconds > 0 and np.isfinite(self.seconds)):
            raise ValueError(f"seconds must be finite and > 0, got {self.seconds!r}")
        if isinstance(self.repeats, bool) or not isinstance(self.repeats, int) or self.repeats < 1:
            raise ValueError(f"repeats must be an integer >= 1, got {self.repeats!r}")


@dataclass
class Results:
    """Rates per measurement; ``None`` where a measurement was not possible (see ``notes``)."""

    settings: dict[str, Any]
    machine: dict[str, Any]
    pettingzoo_env_steps_per_s: float | None = None
    mpe2_env_steps_per_s: float | None = None
    aec_env_steps_per_s: float | None = None  #: the AEC face: agent steps/s divided by N
    task_env_steps_per_s: float | None = None  #: the parallel environment of :data:`TASK_ID`
    formation_task_env_steps_per_s: float | None = None  #: the parallel environment of :data:`FORMATION_TASK_ID`
    engine_b1_reference_robot_steps_per_s: float | None = None  #: B = 1 on the reference path
    engine_b1_numpy_fast_robot_steps_per_s: float | None = None  #: B = 1 on the numpy fast path (``scalar_path=False``)
    engine_b1_fast_robot_steps_per_s: float | None = (
        None  #: B = 1 on the path the engine chooses, alternating with both
    )
    engine_robot_steps_per_s: dict[int, float] = field(default_factory=dict)
    batched_env_robot_steps_per_s: dict[int, float] = field(default_factory=dict)
    sb3_vecenv_slot_steps_per_s: dict[int, float] = field(default_factory=dict)
    baseline_us_per_step: dict[int, float | None] = field(default_factory=dict)
    vmas_robot_steps_per_s: dict[int, float | None] = field(default_factory=dict)
    engine_peak_mib: dict[int, float] = field(default_factory=dict)
    notes: dict[str, str] = field(default_factory=dict)


def _best_rate(
    step: Callable[[int], None], units_per_call: float, s: BenchSettings, repeats: int | None = None
) -> float:
    """Best over ``repeats`` (default ``s.repeats``) windows of calls per second × ``units_per_call``."""
    step(0)  # warm-up
    best = 0.0
    for _ in range(s.repeats if repeats is None else repeats):
        gc.collect()
        n, t0 = 0, time.perf_counter()
        while True:
            step(n)
            n += 1
            dt = time.perf_counter() - t0
            if dt >= s.seconds and n >= 3:
                break
        best = max(best, n * units_per_call / dt)
    return best


# --- this project ------------------------------------------------------------------------------
def _engine_paths(res: Results, s: BenchSettings) -> None:
    """The engine at B = 1 on its reference path, the numpy fast path and its own choice, windows alternating."""
    cfg = make_config("paper")
    pool = _actions(1, cfg.n_robots, s)
    steps = []
    for kwargs in ({"fast_path": False}, {"scalar_path": False}, {}):
        eng = Engine(cfg, 1, **kwargs)
        eng.reset([np.random.default_rng(0)])
        steps.append(lambda n, eng=eng: eng.step(pool[n % len(pool)]))
        if not kwargs:
            res.notes["engine_b1_path"] = "scalar path" if eng._scalar is not None else "numpy fast path"
    best = [0.0, 0.0, 0.0]
    for _ in range(s.repeats):
        for k, step in enumerate(steps):
            best[k] = max(best[k], _best_rate(step, cfg.n_robots, s, repeats=1))
    (res.engine_b1_reference_robot_steps_per_s, res.engine_b1_numpy_fast_robot_steps_per_s,
     res.engine_b1_fast_robot_steps_per_s) = best  # fmt: skip


def _actions(B: int, N: int, s: BenchSettings) -> np.ndarray:
    return np.random.default_rng(s.seed).uniform(-1, 1, (min(POOL, max(2, 4096 // B)), B, N, 2))


def _engine(B: int, s: BenchSettings) -> float:
    cfg = make_config("paper")
    eng = Engine(cfg, B)
    eng.reset([np.random.default_rng(j) for j in range(B)])
    pool = _actions(B, cfg.n_robots, s)
    return _best_rate(lambda n: eng.step(pool[n % len(pool)]), B * cfg.n_robots, s)


def _batched(B: int, s: BenchSettings) -> float:
    env = BatchedEnv(B, "paper")
    env.reset(seed=s.seed)
    pool = _actions(B, env.n_robots, s)
    return _best_rate(lambda n: env.step(pool[n % len(pool)]), B * env.n_robots, s)


def _batched_autoreset(B: int, s: BenchSettings, episode_steps: int = 200) -> float:
    """:class:`BatchedEnv` robot-steps/s with auto-resets in the timed windows: episodes end after
    ``episode_steps`` steps, their phases spread so that about ``B / episode_steps`` environments end
    (and are reset inside ``step``) at every step."""
    env = BatchedEnv(B, "paper", episode_steps=episode_steps)
    env.reset(seed=s.seed)
    pool = _actions(B, env.n_robots, s)
    phase = np.arange(B) % episode_steps
    for j in range(1, episode_steps):  # environment k restarts at step phase[k]: the episodes are staggered
        env.step(pool[j % len(pool)])
        env.restart(np.flatnonzero(phase == j))
    return _best_rate(lambda n: env.step(pool[n % len(pool)]), B * env.n_robots, s)


def _sb3(B: int, s: BenchSettings) -> float | None:
    try:
        from training.sb3.vec_env import make_vec_env
    except ImportError:
        return None
    venv = make_vec_env(B, "paper")
    venv.seed(s.seed)
    venv.reset()
    pool = _actions(B, 4, s).reshape(-1, B * 4, 2).astype(np.float32)
    return _best_rate(lambda n: venv.step(pool[n % len(pool)]), B * 4, s)


def _baseline(B: int, s: BenchSettings) -> tuple[float | None, str]:
    """Microseconds per batched call of ``baselines.make_policy("synchronous", config)`` (controller only)."""
    try:
        make_policy = importlib.import_module("baselines").make_policy
    except (ImportError, AttributeError):
        return None, "baselines is not importable"
    env = BatchedEnv(B, "paper")
    obs, _ = env.reset(seed=s.seed)
    policy = make_policy("synchronous", env.config)
    policy.reset(B)
    for _ in range(200):  # observations from a real rollout, past the start-up transient
        obs = env.step(policy(obs))[0]
    rate = _best_rate(lambda n: policy(obs), 1.0, s)
    return 1e6 / rate, ""


def _peak_mib(B: int) -> float:
    """Peak numpy/Python heap of building an engine of ``B`` environments and stepping it 3 times [MiB]."""
    gc.collect()
    tracemalloc.start()
    eng = Engine(make_config("paper"), B)
    eng.reset([np.random.default_rng(j) for j in range(B)])
    a = np.zeros((B, 4, 2))
    for _ in range(3):
        eng.step(a)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return peak / 2**20


# --- reference simulators ----------------------------------------------------------------------
def _vmas(B: int, s: BenchSettings) -> float | None:
    try:
        import torch
        import vmas
        from vmas.scenarios.navigation import Scenario
        from vmas.simulator.dynamics.diff_drive import DiffDrive
    except ImportError:
        return None

    class DiffDriveNavigation(Scenario):
        def make_world(self, batch_dim: int, device: Any, **kwargs: Any) -> Any:
            world = super().make_world(batch_dim, device, **kwargs)
            for agent in world.agents:
                agent.dynamics = DiffDrive(world, integration="rk4")
                agent.dynamics.agent = agent
            return world

    env = vmas.make_env(DiffDriveNavigation(), num_envs=B, device="cpu", continuous_actions=True, seed=s.seed)
    env.reset()
    gen = torch.Generator().manual_seed(s.seed)
    pool = [[torch.rand((B, 2), generator=gen) * 2 - 1 for _ in env.agents] for _ in range(4)]
    n_agents = len(env.agents)
    default_threads = torch.get_num_threads()
    best = 0.0
    for threads in sorted({default_threads, 1}):  # on a shared machine one thread can be much faster
        torch.set_num_threads(threads)
        best = max(best, _best_rate(lambda n: env.step(pool[n % len(pool)]), B * n_agents, s))
    torch.set_num_threads(default_threads)
    return best


# --- driver --------------------------------------------------------------------------------------
def run_benchmark(s: BenchSettings) -> Results:
    """Run every measurement (with a progress bar when ``tqdm`` is installed)."""
    res = Results(settings=asdict(s), machine=_machine())
    tasks: list[tuple[str, Callable[[], None]]] = [
        ("pettingzoo vs mpe2", lambda: _single_env_pair(res, s)),
        ("engine B=1 paths", lambda: _engine_paths(res, s)),
    ]
    for B in s.sizes:
        tasks.append((f"engine B={B}", lambda B=B: res.engine_robot_steps_per_s.__setitem__(B, _engine(B, s))))
        tasks.append((f"batched B={B}", lambda B=B: res.batched_env_robot_steps_per_s.__setitem__(B, _batched(B, s))))
        tasks.append((f"sb3 B={B}", lambda B=B: res.sb3_vecenv_slot_steps_per_s.__setitem__(B, _sb3(B, s))))
        tasks.append((f"memory B={B}", lambda B=B: res.engine_peak_mib.__setitem__(B, _peak_mib(B))))
        tasks.append((f"baseline B={B}", lambda B=B: _store_baseline(res, B, s)))
    if s.references:  # last: torch's threads must not run beside the numpy measurements
        for B in s.sizes:
            tasks.append((f"vmas B={B}", lambda B=B: res.vmas_robot_steps_per_s.__setitem__(B, _vmas(B, s))))
    for _, task in _progress(tasks):
        task()
    if s.references and res.mpe2_env_steps_per_s is None:
        res.notes["mpe2"] = "not installed (pip install mpe2)"
    if s.references and all(v is None for v in res.vmas_robot_steps_per_s.values()):
        res.notes["vmas"] = "not installed (pip install vmas)"
    return res


def _single_env_pair(res: Results, s: BenchSettings) -> None:
    """PettingZoo, MPE2, AEC and task windows alternate, so that all see the same machine load."""
    pz = pettingzoo_step(s)
    mpe = mpe2_step(s) if s.references else None
    aec, n_agents = aec_step(s)
    task, formation = task_step(s), task_step(s, FORMATION_TASK_ID)
    best_pz = best_mpe = best_aec = best_task = best_formation = 0.0
    for _ in range(s.repeats):
        best_pz = max(best_pz, _best_rate(pz, 1.0, s, repeats=1))
        if mpe is not None:
            best_mpe = max(best_mpe, _best_rate(mpe, 1.0, s, repeats=1))
        best_aec = max(best_aec, _best_rate(aec, 1.0 / n_agents, s, repeats=1))
        best_task = max(best_task, _best_rate(task, 1.0, s, repeats=1))
        best_formation = max(best_formation, _best_rate(formation, 1.0, s, repeats=1))
    res.pettingzoo_env_steps_per_s = best_pz
    res.mpe2_env_steps_per_s = best_mpe if mpe is not None else None
    res.aec_env_steps_per_s = best_aec
    res.task_env_steps_per_s = best_task
    res.formation_task_env_steps_per_s = best_formation
    if mpe is not None:
        res.notes["mpe2_module"] = mpe2_spread_module().__name__.split(".")[-1]


def _store_baseline(res: Results, B: int, s: BenchSettings) -> None:
    value, note = _baseline(B, s)
    res.baseline_us_per_step[B] = value
    if note:
        res.notes["baseline"] = note


def _progress(tasks: list) -> Any:
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover - tqdm is in the dev and train extras
        return tasks
    bar = tqdm(tasks, desc="bench", unit="measurement", leave=False)
    return ((bar.set_postfix_str(name) or name, t) for name, t in bar)


def _machine() -> dict[str, Any]:
    return {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "cpu_count": os.cpu_count(),
        "processor": cpu_model(),
        "load_average_1min": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
    }


def _fmt(x: float | None, unit: str = "") -> str:
    if x is None:
        return "n/a"
    return f"{x / 1e6:.2f} M{unit}" if x >= 1e6 else f"{x / 1e3:.1f} k{unit}" if x >= 1e3 else f"{x:.1f}{unit}"


def format_table(res: Results) -> str:
    """The results as one Markdown table (rates per second) plus the single-environment comparison."""
    vm = res.notes.get("vmas", "n/a")
    lines = [
        "| B | engine robot-steps/s | BatchedEnv robot-steps/s | SB3 VecEnv slot-steps/s | "
        "VMAS navigation (DiffDrive) robot-steps/s | engine / VMAS | engine peak MiB | baseline µs/step |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for B in res.settings["sizes"]:
        eng, vmas_rate = res.engine_robot_steps_per_s.get(B), res.vmas_robot_steps_per_s.get(B)
        ratio = f"{eng / vmas_rate:.1f}×" if eng and vmas_rate else "n/a"
        base = res.baseline_us_per_step.get(B)
        lines.append(
            f"| {B} | {_fmt(eng)} | {_fmt(res.batched_env_robot_steps_per_s.get(B))} | "
            f"{_fmt(res.sb3_vecenv_slot_steps_per_s.get(B))} | {_fmt(vmas_rate) if vmas_rate else vm} | {ratio} | "
            f"{res.engine_peak_mib.get(B, float('nan')):.2f} | {'n/a' if base is None else f'{base:.0f}'} |"
        )
    pz, mpe = res.pettingzoo_env_steps_per_s, res.mpe2_env_steps_per_s
    mpe_txt = _fmt(mpe) if mpe else res.notes.get("mpe2", "n/a")

    def vs_mpe(x: float | None) -> str:
        return f" ({x / mpe:.2f}× MPE2)" if x and mpe else ""

    ref, fast = res.engine_b1_reference_robot_steps_per_s, res.engine_b1_fast_robot_steps_per_s
    mid = res.engine_b1_numpy_fast_robot_steps_per_s
    lines += [
        "",
        f"PettingZoo parallel_env (N=4, RK4): {_fmt(pz)} env-steps/s{vs_mpe(pz)}; "
        f"MPE2 {res.notes.get('mpe2_module', 'simple_spread')} (N=4, continuous): {mpe_txt} env-steps/s",
        f"AEC env (N=4): {_fmt(res.aec_env_steps_per_s)} env-steps/s{vs_mpe(res.aec_env_steps_per_s)}; "
        f"task {TASK_ID}: {_fmt(res.task_env_steps_per_s)} env-steps/s{vs_mpe(res.task_env_steps_per_s)}; "
        f"{FORMATION_TASK_ID}: {_fmt(res.formation_task_env_steps_per_s)} env-steps/s"
        f"{vs_mpe(res.formation_task_env_steps_per_s)}",
        f"engine B=1: {res.notes.get('engine_b1_path', 'its own path')} {_fmt(fast)} robot-steps/s, numpy fast path "
        f"{_fmt(mid)}, reference path {_fmt(ref)} (same run: {fast / ref:.2f}× the reference)"
        if fast and ref and mid
        else "engine B=1: n/a",
        f"engine B=1 in 0.1.0 (2-core AMD EPYC): {_fmt(ENGINE_B1_BEFORE)} robot-steps/s; "
        f"this run's table: {_fmt(res.engine_robot_steps_per_s.get(1))}",
    ]
    lines += [f"note ({k}): {v}" for k, v in res.notes.items()]
    return "\n".join(lines)


#: the core rates of one version, in the order a comparison reports them
CORE_METRICS = ("engine", "batched_autoreset", "pettingzoo", "formation_task")


def core_rates(s: BenchSettings) -> dict[str, Any]:
    """The core rates of the importable ``sync_formation_env``: engine and auto-resetting BatchedEnv
    robot-steps/s per ``B``, env-steps/s of the PettingZoo environment and of :data:`FORMATION_TASK_ID`'s, and
    the package's location."""
    import sync_formation_env

    out: dict[str, Any] = {"package": str(Path(sync_formation_env.__file__).resolve().parent)}
    out["engine"] = {B: _engine(B, s) for B in s.sizes}
    out["batched_autoreset"] = {B: _batched_autoreset(B, s) for B in s.sizes}
    out["pettingzoo"] = {1: _best_rate(pettingzoo_step(s), 1.0, s)}
    out["formation_task"] = {1: _best_rate(task_step(s, FORMATION_TASK_ID), 1.0, s)}
    return out


def main(argv: list[str] | None = None) -> Results:
    """Command line: ``python -m benchmarks.bench [--sizes 1 64 1024 8192] [--seconds 1] ...``."""
    p = argparse.ArgumentParser(prog="python -m benchmarks.bench", description=__doc__.split("\n")[0],
                                formatter_class=DefaultsHelpFormatter)  # fmt: skip
    d = BenchSettings()
    p.add_argument("--sizes", type=int, nargs="+", default=list(d.sizes), help="batch sizes B")
    p.add_argument("--seconds", type=float, default=d.seconds, help="length of one timed window [s]")
    p.add_argument("--repeats", type=int, default=d.repeats, help="timed windows per measurement (best kept)")
    p.add_argument("--json", default=d.json_path, help="output JSON path ('' to skip)")
    p.add_argument("--no-references", action="store_true", help="skip MPE2 and VMAS")
    p.add_argument("--seed", type=int, default=d.seed, help="seed of the random actions")
    p.add_argument("--core-json", action="store_true", help=argparse.SUPPRESS)  # one side of bench_compare
    a = p.parse_args(argv)
    s = BenchSettings(tuple(a.sizes), a.seconds, a.repeats, a.json, not a.no_references, a.seed)
    if a.core_json:
        print(json.dumps(core_rates(s)))
        return Results(settings=asdict(s), machine=_machine())
    res = run_benchmark(s)
    print(format_table(res))
    if s.json_path:
        with open(s.json_path, "w") as f:
            json.dump(asdict(res), f, indent=2)
        print(f"wrote {s.json_path}")
    return res


if __name__ == "__main__":
    main()
