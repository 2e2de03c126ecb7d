"""The open-loop oracle with exact gradients: the best torque sequence found for every robot of an episode.

    python -m evaluation.oracle_exact --task mismatch-torque-5ms-v0 --law uncoupled-cascade-scheduled --episodes 16

:mod:`evaluation.oracle` optimises the first seconds of torques on a coarse grid with finite
differences, from the law's own torques, and keeps the law's errors after its horizon. This module
searches the same problem — the lowest ``Σ_t ‖e_i(t)‖²`` reachable with full knowledge of the episode (drawn
parameters, initial state, targets) — without those shortcuts, on tasks whose physics is the plain rigid model
(``paper``, ``mismatch``, ``noisy``: sensing changes what a policy sees, not the physics):

* **Exact gradients.** With the torques held over each physics step, the speed and yaw rate are
  cumulative sums of the torques and the engine's RK4 step is a closed-form function of them
  (:func:`evaluation.oracle_solver.model_positions`); its adjoint (:func:`~evaluation.oracle_solver.cost_and_gradient`) is written out in numpy, so one
  evaluation of a robot's 3 s cost and gradient is a few dozen array operations — no time loop, no
  finite differences.
* **Every problem on its own.** A robot's error depends only on its own torques, so every (episode, robot,
  start) is an independent problem, solved inside the torque box by L-BFGS-B (scipy) until a stated
  tolerance stops it (:class:`~evaluation.oracle_solver.Tolerance`:
  projected gradient ``gtol``, relative cost reduction ``ftol``, an iteration cap), coarse to fine (25 ms pieces, then every 5 ms torque), in parallel processes. Each
  problem's stopping status, iterations, projected-gradient norm and cost along the iterations are recorded.
* **Several starts.** Each robot's problem is non-convex (turn left or right, drive forwards or
  backwards), so it is solved from the torques of several analytic laws (``--starts``), from zero
  torques and from ``--random-starts`` random ones; each robot keeps its best start.
* **Checked on the engine.** The kept torques are replayed, open-loop, on the environment's own
  engine; the reported errors are the engine's, so the oracle's number is one that a torque
  sequence really reaches — never the model's.

What it reports is the best sequence **found**: a local optimum over a finite set of starts, so an upper bound
on the lowest reachable error, not a lower bound on what a policy can reach (no relaxation or dual is
computed). Needs scipy (the ``ray`` or ``all`` extra).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from baselines import make_policy
from sync_formation_env._cli import DefaultsHelpFormatter
from sync_formation_env.config import EnvConfig, is_normalised
from sync_formation_env.engine import Engine
from sync_formation_env.tasks import make_task

from .oracle_solver import Stage, Tolerance, solve
from .rollout import run_episodes
from .task_eval import check_output_file, task_episodes

__all__ = ["EpisodeProblem", "OpenLoopThenLaw", "convergence_summary", "episode_problem", "optimise", "replay", "main"]

DEFAULT_STARTS = ("uncoupled-cascade-scheduled", "uncoupled-heading_velocity-tuned", "uncoupled", "synchronous")


@dataclass
class EpisodeProblem:
    """One episode's data, per robot: what the oracle knows (everything).

    :param seed: the episode seed.
    :param state0: ``(N, 5)`` the state at reset ``(x, y, θ, v, ω)``.
    :param accel: ``(N, 2)`` forward and yaw acceleration per unit of normalised torque,
        ``τ_max / (r m_eff)`` and ``b τ_max / (r I_eff)`` (the sum and the difference of the wheels').
    :param desired: ``(T + 1, N, 2)`` the targets q_i^d at reset and after every step.
    :param starts: name → ``(T, N, 2)`` normalised torques to start from.
    """

    seed: int
    state0: np.ndarray
    accel: np.ndarray
    desired: np.ndarray
    starts: dict[str, np.ndarray]


def _check_config(cfg: EnvConfig) -> None:
    if cfg.action_interface != "torque" or not is_normalised(cfg.action_mode) or cfg.frame_skip != 1:
        raise ValueError("the oracle needs normalised torque actions at the physics step (a task's reference_config)")
    if cfg.integrator != "rk4":
        raise ValueError(f"the exact oracle models the rk4 integrator, got {cfg.integrator!r}")
    if not Engine(cfg, 1).plain_physics:
        raise ValueError(
            "the exact oracle models the plain rigid robot; this task's physics has options (slip, pushes, actuators): "
            "use evaluation.oracle, whose finite differences run on the engine itself"
        )


def episode_problem(cfg: EnvConfig, seed: int, laws: tuple[str, ...], random_starts: int = 0) -> EpisodeProblem:
    """Gather one episode's initial state, parameters, targets and starting torques.

    :param cfg: a torque-interface configuration at the physics step (a task's ``reference_config()``).
    :param seed: the episode seed.
    :param laws: analytic laws (``baselines.make_policy`` names) whose torques are starts.
    :param random_starts: further starts of random torques, constant over 0.1 s pieces.
    """
    _check_config(cfg)
    engine = Engine(cfg, 1)
    engine.reset([np.random.default_rng(seed)])
    p = engine.params
    tmax = float(cfg.torque_limit)
    accel = np.stack([tmax / (p.r[0] * p.mass_eff[0]), p.b[0] * tmax / (p.r[0] * p.inertia_eff[0])], axis=-1)
    starts: dict[str, np.ndarray] = {}
    desired = None
    for law in laws:
        trace = run_episodes(cfg, make_policy(law, cfg), [seed])
        if trace.terminated[0]:
            continue  # a law that left the arena gives no useful start
        desired = trace.desired[:, 0]
        starts[law] = np.clip(trace.torque[1:, 0] / tmax, -1.0, 1.0)
    if desired is None:
        desired = run_episodes(cfg, make_policy("zero", cfg), [seed]).desired[:, 0]
    steps, n = desired.shape[0] - 1, cfg.n_robots
    starts["zero"] = np.zeros((steps, n, 2))
    rng = np.random.default_rng(10_000 + seed)
    per = max(1, round(0.1 / cfg.dt))
    for k in range(random_starts):
        pieces = rng.uniform(-1.0, 1.0, size=(-(-steps // per), n, 2))
        starts[f"random-{k}"] = np.repeat(pieces, per, axis=0)[:steps]
    return EpisodeProblem(int(seed), engine.robot_state[0].copy(), accel, desired, starts)


def _solve_job(job: tuple) -> tuple[int, int, str, np.ndarray, list[Stage]]:
    e, i, name, state0, accel, desired, start, dt, pieces, tol = job
    u, stages = solve(state0, accel, desired, start, dt, pieces, tol)
    return e, i, name, u, stages


def optimise(
    problems: list[EpisodeProblem],
    dt: float,
    tol: Tolerance | None = None,
    pieces: tuple[int, ...] = (5, 1),
    horizon_steps: int | None = None,
    workers: int = 1,
    progress: bool = True,
) -> tuple[np.ndarray, np.ndarray, list[str], list[dict[str, Any]]]:
    """Solve every (episode, robot, start) problem on its own; keep each robot's best start.

    The robots' errors do not depend on one another's torques, so each (episode, robot) is an independent
    problem, solved from every start by :func:`evaluation.oracle_solver.solve` — in ``workers`` processes.

    :param tol: when each problem's stages stop (default: :class:`~evaluation.oracle_solver.Tolerance`'s).
    :param horizon_steps: optimise the torques and the cost of the first ``H`` steps only (default: all).
    :returns: the kept torques ``(E, H, N, 2)``, the model's cost ``(E, N, S)`` of every start after
        optimisation, the start names (the order of the last axis) and one convergence record per problem.
    """
    tol = Tolerance() if tol is None else tol
    names = list(problems[0].starts)
    if any(list(pr.starts) != names for pr in problems):  # a law that failed on one episode: drop it everywhere
        names = [s for s in names if all(s in pr.starts for pr in problems)]
    e_count, steps, n = len(problems), problems[0].desired.shape[0] - 1, problems[0].state0.shape[0]
    steps = steps if horizon_steps is None else min(steps, int(horizon_steps))
    jobs = [(e, i, s, pr.state0[i], pr.accel[i], pr.desired[1 : steps + 1, i], pr.starts[s][:steps, i], dt,
             tuple(pieces), tol) for e, pr in enumerate(problems) for i in range(n) for s in names]  # fmt: skip
    u_all = np.zeros((e_count, len(names), steps, n, 2))
    cost = np.zeros((e_count, n, len(names)))
    records: list[dict[str, Any]] = []
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(jobs), desc="problems (episode, robot, start)", unit="problem")
    if workers > 1:
        import multiprocessing as mp

        pool = mp.get_context("spawn").Pool(workers)
        results = pool.imap_unordered(_solve_job, jobs)
    else:
        pool, results = None, map(_solve_job, jobs)
    try:
        for e, i, name, u, stages in results:
            s = names.index(name)
            u_all[e, s, :, i] = u
            cost[e, i, s] = stages[-1].cost
            records.append({"seed": problems[e].seed, "robot": i, "start": name,
                            "stages": [st.as_dict() for st in stages]})  # fmt: skip
            if bar is not None:
                bar.update(1)
    finally:
        if pool is not None:
            pool.close()
            pool.join()
        if bar is not None:
            bar.close()
    records.sort(key=lambda r: (r["seed"], r["robot"], names.index(r["start"])))
    best = cost.argmin(axis=2)  # (E, N)
    kept = np.stack([u_all[e, best[e], :, np.arange(n)].transpose(1, 0, 2) for e in range(e_count)])
    return kept, cost, names, records


def convergence_summary(records: list[dict[str, Any]]) -> dict[str, Any]:
    """How the problems' last stages stopped: counts per status, and the iterations and projected gradients."""
    last = [r["stages"][-1] for r in records]
    its = np.array([s["iterations"] for s in last])
    pg = np.array([s["projected_gradient"] for s in last])
    messages: dict[str, int] = {}
    for s in last:
        messages[s["message"]] = messages.get(s["message"], 0) + 1
    return {"problems": len(last), "stopped_by": messages,
            "iterations": {"median": float(np.median(its)), "max": int(its.max())},
            "projected_gradient": {"median": float(np.median(pg)), "max": float(pg.max())}}  # fmt: skip


class OpenLoopThenLaw:
    """A policy: the torques ``u`` ``(S, N, 2)`` for the first ``S`` steps, then the law's own actions.

    The law is called at every step, so its internal state (integrators, filters) follows the robots
    from the start, as it would on a robot whose first seconds were scripted.
    """

    def __init__(self, law: Any, u: np.ndarray) -> None:
        self.law, self.u, self.t = law, np.asarray(u, dtype=np.float64), 0  # float64: the optimised torques as they are

    def reset(self, batch_size: int, env_ids: np.ndarray | None = None) -> None:
        if batch_size != 1:
            raise ValueError("OpenLoopThenLaw replays one episode (batch_size 1)")
        self.law.reset(batch_size, env_ids)
        self.t = 0

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        a = self.law(obs)
        if self.t < self.u.shape[0]:
            a = self.u[None, self.t]
        self.t += 1
        return a


def replay(cfg: EnvConfig, seed: int, u: np.ndarray, law: str) -> tuple[np.ndarray, np.ndarray]:
    """``‖e‖²`` and ``‖ε‖²`` ``(T + 1, N)`` of the engine under the torques ``u`` ``(S, N, 2)``, then ``law``."""
    trace = run_episodes(cfg, OpenLoopThenLaw(make_policy(law, cfg), u), [seed])
    return np.sum(trace.position_error[:, 0] ** 2, -1), np.sum(trace.sync_error[:, 0] ** 2, -1)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m evaluation.oracle_exact", description=__doc__.split("\n\n")[0],
                                formatter_class=DefaultsHelpFormatter)  # fmt: skip
    p.add_argument("--task", default="mismatch-torque-5ms-v0", help="a task id (its reference configuration is used)")
    p.add_argument("--law", default="uncoupled-cascade-scheduled", help="the analytic law the oracle is compared with")
    p.add_argument("--starts", nargs="+", default=list(DEFAULT_STARTS), help="laws whose torques are starts")
    p.add_argument("--random-starts", type=int, default=1, help="starts of random torques (0.1 s pieces)")
    p.add_argument("--split", default="validation", choices=("validation", "test"), help="episodes of this split")
    p.add_argument("--episodes", type=int, default=4, help="the first K episodes of the split")
    p.add_argument("--max-iter", type=int, default=Tolerance.max_iter, help="iteration cap per stage of each problem")
    p.add_argument("--ftol", type=float, default=Tolerance.ftol,
                   help="stop a stage when an iteration lowers the cost by less than this fraction")  # fmt: skip
    p.add_argument(
        "--gtol", type=float, default=Tolerance.gtol, help="stop a stage when the projected gradient is below this"
    )
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="processes solving problems in parallel")
    p.add_argument("--pieces", type=int, nargs="+", default=[5, 1],
                   help="physics steps per constant-torque piece, coarse to fine, one stage each")  # fmt: skip
    p.add_argument("--horizon", type=float, default=3.0,
                   help="seconds whose torques and errors are optimised (0: the whole episode)")  # fmt: skip
    p.add_argument("--switch", type=float, default=2.5,
                   help="seconds of optimised torques replayed before --law takes over (<= --horizon)")  # fmt: skip
    p.add_argument("--json", default="", help="also write the results to this file")
    args = p.parse_args(argv)
    try:
        task = make_task(args.task)
        for law in (args.law, *args.starts):
            make_policy(law, task.reference_config())
        _check_config(task.reference_config())
    except ValueError as exc:
        p.error(str(exc))
    if args.episodes < 1 or args.workers < 1 or args.random_starts < 0 or min(args.pieces) < 1:
        p.error("--episodes, --workers and --pieces must be >= 1, --random-starts >= 0")
    try:
        tol = Tolerance(gtol=args.gtol, ftol=args.ftol, max_iter=args.max_iter)
    except ValueError as exc:
        p.error(str(exc))
    if not (args.horizon >= 0 and args.switch >= 0 and (args.horizon == 0 or args.switch <= args.horizon)):
        p.error(f"need 0 <= --switch <= --horizon (or --horizon 0), got {args.switch} and {args.horizon}")
    try:
        import scipy  # noqa: F401
    except ImportError:
        p.error("the exact oracle needs scipy: pip install -e '.[all]'")
    if args.json:
        try:
            check_output_file("--json", args.json)
        except ValueError as exc:
            p.error(str(exc))
    t0 = time.time()
    pairs = task.episodes(args.split, reference=True)[: args.episodes]
    problems = [episode_problem(cfg, seed, tuple(args.starts), args.random_starts) for cfg, seed in pairs]
    dt = pairs[0][0].dt
    horizon = None if args.horizon == 0 else round(args.horizon / dt)
    switch = horizon if horizon is None else round(args.switch / dt)
    kept, cost, names, records = optimise(problems, dt, tol, tuple(args.pieces), horizon, args.workers)
    rows = []
    _, law_pairs = task_episodes(task, args.law, args.split, args.episodes)  # the law as the leaderboard runs it
    for (cfg, seed), (law_cfg, _), u, c in zip(pairs, law_pairs, kept, cost, strict=True):
        e_law, s_law = replay(law_cfg, seed, u[:0], args.law)  # no scripted steps: the law alone
        e_orc, s_orc = replay(cfg, seed, u[:switch], args.law)
        rows.append({
            "seed": int(seed),
            "law_rms": math.sqrt(float(e_law.mean())), "oracle_rms": math.sqrt(float(e_orc.mean())),
            "ratio": math.sqrt(float(e_orc.mean() / e_law.mean())),
            "law_rms_sync": math.sqrt(float(s_law.mean())), "oracle_rms_sync": math.sqrt(float(s_orc.mean())),
            "best_start": [names[int(i)] for i in c.argmin(axis=1)],
            "model_cost_by_start": {s: float(c[:, k].sum()) for k, s in enumerate(names)},
        })  # fmt: skip
        r = rows[-1]
        print(f"seed {seed}: {args.law} RMS e {r['law_rms']:.4f} m, oracle {r['oracle_rms']:.4f} m (x{r['ratio']:.3f}); "
              f"RMS eps {r['law_rms_sync']:.4f} / {r['oracle_rms_sync']:.4f} m; best starts {r['best_start']}")  # fmt: skip
    law = math.sqrt(float(np.mean([r["law_rms"] ** 2 for r in rows])))
    orc = math.sqrt(float(np.mean([r["oracle_rms"] ** 2 for r in rows])))
    summary = {"task": task.id, "law": args.law, "split": args.split, "starts": names,
               "tolerance": {"ftol": tol.ftol, "gtol": tol.gtol, "max_iter": tol.max_iter}, "pieces": list(args.pieces), "horizon_s": args.horizon, "switch_s": args.switch,
               "episodes": rows, "law_rms": law, "oracle_rms": orc, "ratio": orc / law,
               "convergence": convergence_summary(records), "seconds": round(time.time() - t0, 1),
               "problems": records}  # fmt: skip
    print(f"{task.id}, {len(rows)} episodes: {args.law} {law:.4f} m, oracle {orc:.4f} m, ratio {orc / law:.3f} "
          f"({summary['seconds']} s)")  # fmt: skip
    conv = summary["convergence"]
    print(f"{conv['problems']} problems stopped by {conv['stopped_by']}; iterations median {conv['iterations']['median']:g}, "
          f"max {conv['iterations']['max']}; projected gradient max {conv['projected_gradient']['max']:.2e}")  # fmt: skip
    if args.json:
        with open(args.json, "w") as f:
            json.dump(summary, f, separators=(",", ":"))  # compact: one record per problem


if __name__ == "__main__":
    main()
