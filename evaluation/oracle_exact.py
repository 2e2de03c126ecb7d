"""The open-loop oracle with exact gradients: every 5 ms torque of the whole episode, from several starts.

    python -m evaluation.oracle_exact --task mismatch-torque-5ms-v0 --law uncoupled-cascade-scheduled --episodes 16

(13 minutes on a 2-core Intel Xeon; the defaults are the settings of docs/leaderboard.md's numbers.)

:mod:`evaluation.oracle` optimises the first seconds of torques on a coarse grid with finite
differences, from the law's own torques, and keeps the law's errors after its horizon. This module
searches the same problem — the lowest ``Σ_t ‖e_i(t)‖²`` reachable with full knowledge of the episode (drawn
parameters, initial state, targets) — without those shortcuts; what it reports is the best torque sequence
*found*, an upper bound on that optimum (a local optimiser with an iteration cap), not a lower bound on what a
policy can reach, on tasks whose physics is
the plain rigid model (``paper``, ``mismatch``, ``noisy``: sensing changes what a policy sees, not the
physics):

* **Exact gradients.** With the torques held over each physics step, the speed and yaw rate are
  cumulative sums of the torques and the engine's RK4 step is a closed-form function of them, so a
  whole episode is a few vectorised array operations in torch (float64) with autograd gradients —
  no time loop, no finite differences.
* **The whole episode at the physics step.** Every torque of every 5 ms step is a variable (4000 per
  robot on a 10 s episode), inside the torque box, optimised by L-BFGS-B (scipy).
* **Several starts.** Each robot's problem is non-convex (turn left or right, drive forwards or
  backwards), so it is solved from the torques of several analytic laws (``--starts``), from zero
  torques and from ``--random-starts`` random ones; each robot keeps its best start (the robots'
  errors do not depend on one another's torques).
* **Checked on the engine.** The kept torques are replayed, open-loop, on the environment's own
  engine; the reported errors are the engine's, so the oracle's number is one that a torque
  sequence really reaches (an upper bound on the optimum) — never the torch model's.

It is still a local optimum over a finite set of starts: it can only overstate the lowest reachable
error. Needs torch (the ``train`` extra) and scipy (the ``ray`` extra).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from baselines import make_policy
from sync_formation_env._cli import DefaultsHelpFormatter
from sync_formation_env.config import EnvConfig, is_normalised
from sync_formation_env.engine import Engine
from sync_formation_env.tasks import make_task

from .rollout import run_episodes
from .task_eval import task_episodes

__all__ = ["EpisodeProblem", "OpenLoopThenLaw", "episode_problem", "model_positions", "optimise", "replay", "main"]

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


def model_positions(u: Any, state0: Any, accel: Any, dt: float) -> Any:
    """Positions after every step, ``(T, P, 2)``, of ``P`` robots under normalised torques ``u`` ``(T, P, 2)``.

    The engine's RK4 step with the torques held over the step, written in closed form: ``v`` and ``ω``
    change linearly within a step, θ quadratically, and the position update is the RK4 quadrature of
    ``v (cos θ, sin θ)`` at the stage values the engine uses. Torch tensors in, torch tensors out.
    """
    import torch

    acc = (u[..., 0] + u[..., 1]) * accel[:, 0]  # (T, P) v̇
    alpha = (u[..., 0] - u[..., 1]) * accel[:, 1]  # ω̇
    zero = torch.zeros_like(acc[:1])
    v = state0[:, 3] + dt * torch.cumsum(torch.cat([zero, acc[:-1]]), 0)  # speed at each step's start
    w = state0[:, 4] + dt * torch.cumsum(torch.cat([zero, alpha[:-1]]), 0)
    dtheta = dt * w + 0.5 * dt * dt * alpha
    theta = state0[:, 2] + torch.cumsum(torch.cat([zero, dtheta[:-1]]), 0)
    h = 0.5 * dt
    v2, w2, v4 = v + h * acc, w + h * alpha, v + dt * acc
    th2, th3, th4 = theta + h * w, theta + h * w2, theta + dt * w2
    dx = (v * torch.cos(theta) + 2 * v2 * (torch.cos(th2) + torch.cos(th3)) + v4 * torch.cos(th4)) * (dt / 6)
    dy = (v * torch.sin(theta) + 2 * v2 * (torch.sin(th2) + torch.sin(th3)) + v4 * torch.sin(th4)) * (dt / 6)
    return state0[:, :2] + torch.cumsum(torch.stack([dx, dy], -1), 0)


def optimise(
    problems: list[EpisodeProblem],
    dt: float,
    max_iter: int = 2000,
    pieces: tuple[int, ...] = (5, 1),
    horizon_steps: int | None = None,
    progress: bool = True,
) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Minimise every robot's ``Σ_t ‖e‖²`` from every start; keep each robot's best start.

    All robots of all episodes and starts are one L-BFGS-B problem whose objective is the sum of the
    logarithms of their costs: the minimiser of each robot's cost is the same, and no robot's gradient
    (a far-off random start's, say) swamps the others'. The torques are optimised coarse to fine:
    first held over ``pieces[0]`` physics steps, then, from that solution, over ``pieces[1]``, ... —
    on the finest grid alone, L-BFGS-B creeps (an early torque moves every later position, so the
    problem is badly conditioned).

    :param pieces: physics steps per constant-torque piece, coarse to fine (the last is the grid of the
        result; 1 = every physics step).
    :param max_iter: L-BFGS-B iterations per stage.
    :param horizon_steps: optimise the torques and the cost of the first ``H`` steps only (default: all).
    :returns: the kept torques ``(E, H, N, 2)``, the model's cost ``(E, N, S)`` of every start after
        optimisation, and the start names (the order of the last axis).
    """
    import torch
    from scipy.optimize import minimize

    names = list(problems[0].starts)
    if any(list(pr.starts) != names for pr in problems):  # a law that failed on one episode: drop it everywhere
        names = [s for s in names if all(s in pr.starts for pr in problems)]
    e_count, steps, n = len(problems), problems[0].desired.shape[0] - 1, problems[0].state0.shape[0]
    steps = steps if horizon_steps is None else min(steps, int(horizon_steps))
    s_count = len(names)
    # problems flattened as (episode, start, robot) -> P = E * S * N robots
    state0 = torch.tensor(np.stack([np.tile(pr.state0, (s_count, 1)) for pr in problems]).reshape(-1, 5))
    accel = torch.tensor(np.stack([np.tile(pr.accel, (s_count, 1)) for pr in problems]).reshape(-1, 2))
    desired = torch.tensor(
        np.stack([np.tile(pr.desired[1 : steps + 1], (1, s_count, 1)) for pr in problems], axis=1).reshape(steps, -1, 2)
    )
    x = np.stack([np.concatenate([pr.starts[s][:steps] for s in names], axis=1) for pr in problems], axis=1)
    x = x.reshape(steps, -1, 2)
    for per in pieces:
        k = -(-steps // per)
        coarse = np.stack([x[i * per : (i + 1) * per].mean(axis=0) for i in range(k)])  # (K, P, 2)

        def fun(z: np.ndarray, per: int = per, k: int = k) -> tuple[float, np.ndarray]:
            u = torch.tensor(z.reshape(k, -1, 2), requires_grad=True)
            full = torch.repeat_interleave(u, per, dim=0)[:steps]
            cost = ((desired - model_positions(full, state0, accel, dt)) ** 2).sum(dim=(0, 2))
            obj = torch.log(cost + 1e-12).sum()
            obj.backward()
            return float(obj.detach()), u.grad.numpy().reshape(-1)  # type: ignore[union-attr]

        bar = None
        if progress:
            from tqdm.auto import tqdm

            bar = tqdm(total=max_iter, desc=f"L-BFGS-B, {per * dt * 1000:g} ms pieces", unit="it")
        res = minimize(fun, coarse.reshape(-1), jac=True, method="L-BFGS-B", bounds=[(-1.0, 1.0)] * coarse.size,
                       callback=(lambda _, b=bar: b.update(1)) if bar is not None else None,
                       options={"maxiter": max_iter, "maxfun": 3 * max_iter})  # fmt: skip
        if bar is not None:
            bar.close()
        x = np.repeat(res.x.reshape(k, -1, 2), per, axis=0)[:steps]
    u = torch.tensor(x)
    with torch.no_grad():
        cost = ((desired - model_positions(u, state0, accel, dt)) ** 2).sum(dim=(0, 2)).numpy()
    cost = cost.reshape(e_count, s_count, n)
    best = cost.argmin(axis=1)  # (E, N)
    u_all = x.reshape(steps, e_count, s_count, n, 2)
    kept = np.stack([u_all[:, e, best[e], np.arange(n)] for e in range(e_count)])  # (E, T, N, 2)
    return kept, cost.transpose(0, 2, 1), names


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
    p.add_argument("--max-iter", type=int, default=2000, help="L-BFGS-B iterations per stage")
    p.add_argument("--pieces", type=int, nargs="+", default=[5, 1],
                   help="physics steps per constant-torque piece, coarse to fine, one L-BFGS-B stage each")  # fmt: skip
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
    if args.episodes < 1 or args.max_iter < 1 or args.random_starts < 0 or min(args.pieces) < 1:
        p.error("--episodes, --max-iter and --pieces must be >= 1, --random-starts >= 0")
    if not (args.horizon >= 0 and args.switch >= 0 and (args.horizon == 0 or args.switch <= args.horizon)):
        p.error(f"need 0 <= --switch <= --horizon (or --horizon 0), got {args.switch} and {args.horizon}")
    try:
        import scipy  # noqa: F401
        import torch  # noqa: F401
    except ImportError:
        p.error("the exact oracle needs torch and scipy: pip install -e '.[ray]'")
    t0 = time.time()
    pairs = task.episodes(args.split, reference=True)[: args.episodes]
    problems = [episode_problem(cfg, seed, tuple(args.starts), args.random_starts) for cfg, seed in pairs]
    dt = pairs[0][0].dt
    horizon = None if args.horizon == 0 else round(args.horizon / dt)
    switch = horizon if horizon is None else round(args.switch / dt)
    kept, cost, names = optimise(problems, dt, args.max_iter, tuple(args.pieces), horizon)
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
    summary = {"task": task.id, "law": args.law, "split": args.split, "starts": names, "max_iter": args.max_iter,
               "pieces": list(args.pieces), "horizon_s": args.horizon, "switch_s": args.switch,
               "episodes": rows, "law_rms": law, "oracle_rms": orc, "ratio": orc / law,
               "seconds": round(time.time() - t0, 1)}  # fmt: skip
    print(f"{task.id}, {len(rows)} episodes: {args.law} {law:.4f} m, oracle {orc:.4f} m, ratio {orc / law:.3f} "
          f"({summary['seconds']} s)")  # fmt: skip
    if args.json:
        with open(args.json, "w") as f:
            json.dump(summary, f, indent=2)


if __name__ == "__main__":
    main()
