"""How much better than an analytic law can any policy be? An open-loop oracle with full knowledge.

    python -m evaluation.oracle --task mismatch-torque-5ms-v0 --law uncoupled-heading_velocity-default --episodes 4

For one episode the robots' position errors depend only on each robot's own wheel torques (the
formation targets are given functions of time; no robot's dynamics depend on another's), so the lowest
``Σ_t ‖e_i(t)‖²`` any policy can reach — with full knowledge of the episode: drawn parameters, pushes,
slip — is an open-loop optimal-control problem per robot. This module solves it approximately: the
torques of the first ``--horizon`` seconds, piecewise constant over ``--piece`` seconds and inside the
torque box, are optimised by L-BFGS-B (scipy) from the law's own torques, with finite-difference
gradients from one batched engine (one environment per perturbed piece; each robot's cost depends on
its own torques only, so one perturbation serves every robot); after the horizon the law's own errors
are kept.

The result is an *estimate* of what is achievable, not a proof: a local optimum, on a coarser control
grid than the 5 ms the policies use, can only overstate the best reachable error, never understate
it. If the oracle lowers the law's RMS position error by less than a target, no policy is likely to
reach that target; if it lowers it by more, there is room to learn. Needs the ``ray`` extra's scipy.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from typing import Any

import numpy as np

from baselines import make_policy
from sync_formation_env._cli import DefaultsHelpFormatter
from sync_formation_env.config import EnvConfig, is_normalised
from sync_formation_env.engine import Engine
from sync_formation_env.tasks import make_task

from .rollout import run_episodes

__all__ = ["oracle_episode", "main"]


def _rollout(cfg: EnvConfig, seed: int, actions: np.ndarray) -> np.ndarray:
    """``‖e‖²`` ``(B, T, N)`` of ``B`` copies of one episode under normalised torques ``actions`` ``(B, T, N, 2)``."""
    b, steps = actions.shape[:2]
    engine = Engine(cfg, b)
    engine.reset([np.random.default_rng(seed) for _ in range(b)])
    out = np.empty((b, steps, cfg.n_robots))
    with np.errstate(over="ignore", invalid="ignore"):
        for t in range(steps):
            e = engine.step(actions[:, t]).errors.e
            out[:, t] = e[..., 0] ** 2 + e[..., 1] ** 2
    return np.where(np.isfinite(out), out, 1e6)


def oracle_episode(
    cfg: EnvConfig,
    seed: int,
    law: str,
    horizon_s: float = 2.0,
    piece_s: float = 0.025,
    max_iter: int = 60,
    fd_step: float = 1e-4,
) -> dict[str, Any]:
    """The law's and the oracle's squared position errors on one episode (see the module docstring).

    :param cfg: a torque-interface configuration (a task's ``reference_config()``), normalised actions.
    :param seed: the episode seed.
    :param law: the analytic law (a ``baselines.make_policy`` name) that the oracle starts from.
    :param horizon_s: seconds of torques optimised from the start.
    :param piece_s: length of a constant-torque piece [s], a multiple of the physics step.
    :param max_iter: L-BFGS-B iterations.
    :param fd_step: finite-difference step in normalised torque.
    :returns: ``{"law_rms", "oracle_rms", "law_rms_horizon", "oracle_rms_horizon", "ratio", ...}``.
    """
    from scipy.optimize import minimize

    if cfg.action_interface != "torque" or not is_normalised(cfg.action_mode) or cfg.frame_skip != 1:
        raise ValueError("the oracle needs normalised torque actions at the physics step (a task's reference_config)")
    per = round(piece_s / cfg.dt)
    if per < 1 or not math.isclose(per * cfg.dt, piece_s, rel_tol=1e-9):
        raise ValueError(f"piece must be a multiple of dt = {cfg.dt} s, got {piece_s}")
    n_pieces = max(1, round(horizon_s / piece_s))
    steps = n_pieces * per
    trace = run_episodes(cfg, make_policy(law, cfg), [seed])
    e_law = np.sum(trace.position_error[:, 0] ** 2, axis=-1)  # (T+1, N), t = 0 first
    tau = trace.torque[1 : steps + 1, 0] / cfg.torque_limit  # (steps, N, 2) normalised
    u0 = np.clip(tau.reshape(n_pieces, per, cfg.n_robots, 2).mean(axis=1), -1.0, 1.0)  # (K, N, 2)
    n = cfg.n_robots
    n_var = n_pieces * 2

    def expand(u: np.ndarray) -> np.ndarray:  # (B, K, N, 2) -> (B, steps, N, 2)
        return np.repeat(u, per, axis=1)

    def cost_and_grad(x: np.ndarray) -> tuple[float, np.ndarray]:
        u = x.reshape(n_pieces, 2, n).transpose(0, 2, 1)  # variables ordered (piece, wheel, robot)
        batch = np.repeat(u[None], 1 + n_var, axis=0)
        for j in range(n_var):  # environment 1 + j moves piece j // 2, wheel j % 2, of every robot
            k, w = divmod(j, 2)
            step = fd_step if np.all(u[k, :, w] + fd_step <= 1.0) else -fd_step
            batch[1 + j, k, :, w] += step
        sq = _rollout(cfg, seed, expand(batch)).sum(axis=1)  # (B, N): each robot's cost
        base = sq[0]
        grad = np.empty((n_pieces, 2, n))
        for j in range(n_var):
            k, w = divmod(j, 2)
            step = batch[1 + j, k, 0, w] - u[k, 0, w]
            grad[k, w] = (sq[1 + j] - base) / step
        return float(base.sum()), grad.reshape(-1)

    x0 = u0.transpose(0, 2, 1).reshape(-1)
    t0 = time.time()
    res = minimize(cost_and_grad, x0, jac=True, method="L-BFGS-B", bounds=[(-1.0, 1.0)] * x0.size,
                   options={"maxiter": max_iter})  # fmt: skip
    u_best = res.x.reshape(n_pieces, 2, n).transpose(0, 2, 1)
    e_opt = _rollout(cfg, seed, expand(u_best[None]))[0]  # (steps, N), t = 1..steps
    law_head = e_law[1 : steps + 1]
    total = e_law.size  # the metric's mean runs over t = 0..T and every robot
    law_sq, tail = float(e_law.sum()), float(e_law[steps + 1 :].sum())
    oracle_sq = float(e_law[0].sum()) + float(e_opt.sum()) + tail
    return {
        "seed": int(seed),
        "law": law,
        "law_rms": math.sqrt(law_sq / total),
        "oracle_rms": math.sqrt(oracle_sq / total),
        "ratio": math.sqrt(oracle_sq / law_sq),
        "law_rms_horizon": math.sqrt(float(law_head.mean())),
        "oracle_rms_horizon": math.sqrt(float(e_opt.mean())),
        "law_sq_share_in_horizon": float(law_head.sum()) / law_sq,
        "iterations": int(res.nit),
        "seconds": round(time.time() - t0, 1),
    }


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m evaluation.oracle", description=__doc__.split("\n\n")[0],
                                formatter_class=DefaultsHelpFormatter)  # fmt: skip
    p.add_argument("--task", default="mismatch-torque-5ms-v0", help="a task id (its reference configuration is used)")
    p.add_argument("--law", default="uncoupled", help="the analytic law the oracle starts from and is compared with")
    p.add_argument("--split", default="validation", choices=("validation", "test"), help="episodes of this split")
    p.add_argument("--episodes", type=int, default=4, help="the first K episodes of the split")
    p.add_argument("--horizon", type=float, default=2.0, help="seconds of torques optimised from the start")
    p.add_argument("--piece", type=float, default=0.025, help="length of a constant-torque piece [s]")
    p.add_argument("--max-iter", type=int, default=60, help="L-BFGS-B iterations per episode")
    p.add_argument("--json", default="", help="also write the results to this file")
    args = p.parse_args(argv)
    try:
        task = make_task(args.task)
        make_policy(args.law, task.reference_config())
    except ValueError as exc:
        p.error(str(exc))
    for name, v in (("episodes", args.episodes), ("max-iter", args.max_iter)):
        if v < 1:
            p.error(f"--{name} must be >= 1, got {v}")
    if not (args.horizon > 0 and args.piece > 0):
        p.error("--horizon and --piece must be > 0")
    try:
        import scipy  # noqa: F401
    except ImportError:
        p.error("the oracle needs scipy: pip install scipy (or the 'ray' extra)")
    pairs = task.episodes(args.split, reference=True)[: args.episodes]
    rows = []
    for cfg, seed in pairs:
        try:
            r = oracle_episode(cfg, seed, args.law, args.horizon, args.piece, args.max_iter)
        except ValueError as exc:
            p.error(str(exc))
        rows.append(r)
        print(f"seed {seed}: {args.law} RMS e {r['law_rms']:.4f} m, oracle {r['oracle_rms']:.4f} m "
              f"(x{r['ratio']:.3f}; first {args.horizon:g} s: {r['law_rms_horizon']:.4f} -> {r['oracle_rms_horizon']:.4f}, "
              f"{r['law_sq_share_in_horizon']:.0%} of the law's squared error), {r['seconds']} s", flush=True)  # fmt: skip
    law = float(np.sqrt(np.mean([r["law_rms"] ** 2 for r in rows])))
    orc = float(np.sqrt(np.mean([r["oracle_rms"] ** 2 for r in rows])))
    summary = {"task": task.id, "law": args.law, "split": args.split, "episodes": rows, "law_rms": law, "oracle_rms": orc,
               "ratio": orc / law, "horizon_s": args.horizon, "piece_s": args.piece}  # fmt: skip
    print(f"{task.id}, {len(rows)} episodes: {args.law} {law:.4f} m, oracle {orc:.4f} m, ratio {orc / law:.3f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(summary, f, indent=2)


if __name__ == "__main__":
    main()
