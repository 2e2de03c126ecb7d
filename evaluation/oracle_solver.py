"""The oracle's model and solver: one robot's positions under its torques in closed form, the exact gradient of
its squared tracking error, and L-BFGS-B on one (episode, robot, start) problem to a stated tolerance, with the
record of how it stopped (:mod:`evaluation.oracle_exact` gathers the problems, runs them and replays the result).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["Stage", "Tolerance", "cost_and_gradient", "model_positions", "projected_gradient", "solve"]


def model_positions(u: np.ndarray, state0: np.ndarray, accel: np.ndarray, dt: float) -> np.ndarray:
    """Positions after every step, ``(T, P, 2)``, of ``P`` robots under normalised torques ``u`` ``(T, P, 2)``.

    The engine's RK4 step with the torques held over the step, written in closed form: ``v`` and ``ω``
    change linearly within a step, θ quadratically, and the position update is the RK4 quadrature of
    ``v (cos θ, sin θ)`` at the stage values the engine uses.

    :param state0: ``(P, 5)`` states ``(x, y, θ, v, ω)`` at the start.
    :param accel: ``(P, 2)`` forward and yaw acceleration per unit of normalised torque.
    """
    return _forward(np.asarray(u, dtype=np.float64), state0, accel, dt)[0]


def _exclusive_cumsum(a: np.ndarray) -> np.ndarray:
    out = np.empty_like(a)
    out[0] = 0.0
    np.cumsum(a[:-1], axis=0, out=out[1:])
    return out


def _reverse_cumsum(a: np.ndarray, exclusive: bool = False) -> np.ndarray:
    out = np.cumsum(a[::-1], axis=0)[::-1]
    if exclusive:
        out = np.concatenate([out[1:], np.zeros_like(out[:1])])
    return out


def _forward(
    u: np.ndarray, state0: np.ndarray, accel: np.ndarray, dt: float
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    acc = (u[..., 0] + u[..., 1]) * accel[:, 0]  # (T, P) v̇
    alpha = (u[..., 0] - u[..., 1]) * accel[:, 1]  # ω̇
    v = state0[:, 3] + dt * _exclusive_cumsum(acc)  # speed at each step's start
    w = state0[:, 4] + dt * _exclusive_cumsum(alpha)
    theta = state0[:, 2] + _exclusive_cumsum(dt * w + 0.5 * dt * dt * alpha)
    h = 0.5 * dt
    v2, w2, v4 = v + h * acc, w + h * alpha, v + dt * acc
    th2, th3, th4 = theta + h * w, theta + h * w2, theta + dt * w2
    c1, s1, c2, s2, c3, s3, c4, s4 = (f(t) for t in (theta, th2, th3, th4) for f in (np.cos, np.sin))
    dx = (v * c1 + 2 * v2 * (c2 + c3) + v4 * c4) * (dt / 6)
    dy = (v * s1 + 2 * v2 * (s2 + s3) + v4 * s4) * (dt / 6)
    pos = state0[:, :2] + np.cumsum(np.stack([dx, dy], -1), axis=0)
    saved = {"v": v, "v2": v2, "v4": v4, "c1": c1, "s1": s1, "c2": c2, "s2": s2, "c3": c3, "s3": s3, "c4": c4, "s4": s4}
    return pos, saved


def cost_and_gradient(
    u: np.ndarray, state0: np.ndarray, accel: np.ndarray, desired: np.ndarray, dt: float
) -> tuple[np.ndarray, np.ndarray]:
    """Each robot's ``Σ_t ‖q_t^d − q_t‖²`` ``(P,)`` and its exact gradient with respect to ``u`` ``(T, P, 2)``.

    The gradient is the adjoint of :func:`model_positions`, written out by hand (reverse cumulative sums
    through the RK4 stages) so that one evaluation is a few dozen numpy operations; ``tests/test_oracle_exact.py``
    checks it against finite differences.
    """
    pos, k = _forward(u, state0, accel, dt)
    r = desired - pos
    cost = np.sum(r * r, axis=(0, 2))
    gd = _reverse_cumsum(-2.0 * r)  # ∂cost/∂(dx, dy) of each step: every later position moves with it
    f = dt / 6
    gx, gy = gd[..., 0] * f, gd[..., 1] * f
    v, v2, v4 = k["v"], k["v2"], k["v4"]
    g_v = k["c1"] * gx + k["s1"] * gy
    g_th = v * (k["c1"] * gy - k["s1"] * gx)
    g_v2 = 2 * ((k["c2"] + k["c3"]) * gx + (k["s2"] + k["s3"]) * gy)
    g_th2 = 2 * v2 * (k["c2"] * gy - k["s2"] * gx)
    g_th3 = 2 * v2 * (k["c3"] * gy - k["s3"] * gx)
    g_v4 = k["c4"] * gx + k["s4"] * gy
    g_th4 = v4 * (k["c4"] * gy - k["s4"] * gx)
    h = 0.5 * dt
    g_th = g_th + g_th2 + g_th3 + g_th4  # th2 = θ + h w, th3 = θ + h w2, th4 = θ + dt w2
    g_w2 = h * g_th3 + dt * g_th4
    g_w = h * g_th2 + g_w2  # w2 = w + h α
    g_alpha = h * g_w2
    g_v = g_v + g_v2 + g_v4  # v2 = v + h a, v4 = v + dt a
    g_acc = h * g_v2 + dt * g_v4
    g_dtheta = _reverse_cumsum(g_th, exclusive=True)  # θ_t = θ_0 + Σ_{s<t} dθ_s
    g_w = g_w + dt * g_dtheta  # dθ = dt w + ½ dt² α
    g_alpha = g_alpha + 0.5 * dt * dt * g_dtheta + dt * _reverse_cumsum(g_w, exclusive=True)
    g_acc = g_acc + dt * _reverse_cumsum(g_v, exclusive=True)
    ga, gal = g_acc * accel[:, 0], g_alpha * accel[:, 1]
    return cost, np.stack([ga + gal, ga - gal], axis=-1)


@dataclass
class Stage:
    """One stage of one problem: its grid, how it stopped and the cost along the way."""

    piece_steps: int
    status: int
    message: str
    iterations: int
    evaluations: int
    cost: float
    projected_gradient: float
    trace: list[tuple[int, float]]

    def as_dict(self) -> dict[str, Any]:
        return {"piece_steps": self.piece_steps, "status": self.status, "message": self.message,
                "iterations": self.iterations, "evaluations": self.evaluations, "cost": self.cost,
                "projected_gradient": self.projected_gradient, "trace": [list(p) for p in self.trace]}  # fmt: skip


@dataclass(frozen=True)
class Tolerance:
    """When an L-BFGS-B stage stops: the projected gradient below ``gtol`` (the largest component of the
    projection of ``−∇`` on the torque box: zero at a stationary point), an iteration's relative cost reduction
    below ``ftol``, or ``max_iter`` iterations."""

    gtol: float = 1e-8
    ftol: float = 1e-12
    max_iter: int = 50_000

    def __post_init__(self) -> None:
        if not (self.ftol > 0 and self.gtol > 0 and self.max_iter >= 1):
            raise ValueError(f"need ftol > 0, gtol > 0 and max_iter >= 1, got {self}")


def projected_gradient(x: np.ndarray, g: np.ndarray) -> float:
    """``max |P(x − g) − x|`` on the box ``[−1, 1]``: zero exactly at a stationary point of the box problem."""
    return float(np.max(np.abs(np.clip(x - g, -1.0, 1.0) - x))) if x.size else 0.0


def _trace_points(n: int) -> set[int]:
    """40 log-spaced iterations up to ``n`` at which a stage's cost is recorded (every thousandth one is, too)."""
    return {int(round(v)) for v in np.geomspace(1, max(n, 1), 40)}


class _Objective:
    """One robot's cost and gradient on torques held over pieces of ``per`` steps; keeps the last cost and counts
    the optimiser's iterations."""

    def __init__(self, state0: np.ndarray, accel: np.ndarray, desired: np.ndarray, dt: float, per: int) -> None:
        self.s0, self.acc, self.des, self.dt, self.per = state0[None], accel[None], desired[:, None], dt, per
        self.steps, self.cost, self.iterations = desired.shape[0], float("nan"), 0

    def __call__(self, z: np.ndarray) -> tuple[float, np.ndarray]:
        u = np.repeat(z.reshape(-1, 2), self.per, axis=0)[: self.steps, None]
        c, g = cost_and_gradient(u, self.s0, self.acc, self.des, self.dt)
        g = g[:, 0] if self.per == 1 else np.add.reduceat(g[:, 0], np.arange(0, self.steps, self.per), axis=0)
        self.cost = float(c[0])
        return self.cost, g.reshape(-1)


def solve(
    state0: np.ndarray, accel: np.ndarray, desired: np.ndarray, start: np.ndarray, dt: float,
    pieces: tuple[int, ...] = (5, 1), tol: Tolerance = Tolerance(),
) -> tuple[np.ndarray, list[Stage]]:  # fmt: skip
    """Minimise one robot's ``Σ_t ‖q_t^d − q_t‖²`` over its normalised torques in the box, from one start.

    L-BFGS-B (scipy) with the exact gradient of :func:`cost_and_gradient`, coarse to fine: the torques held over
    ``pieces[0]`` physics steps, then, from that solution, over ``pieces[1]``, ... (on the finest grid alone
    L-BFGS-B creeps: an early torque moves every later position through a double integration, so the problem is
    badly conditioned). Each stage runs until ``tol`` stops it.

    :param state0: ``(5,)`` the robot's state at reset; ``accel`` ``(2,)``; ``desired`` ``(T, 2)`` its targets after
        every step; ``start`` ``(T, 2)`` the torques to start from.
    :returns: the torques ``(T, 2)`` of the last stage and a :class:`Stage` record per stage.
    """
    from scipy.optimize import minimize

    steps = desired.shape[0]
    x = np.asarray(start, dtype=np.float64)[:steps]
    stages = []
    marks = _trace_points(tol.max_iter)
    for per in pieces:
        k = -(-steps // per)
        z0 = np.clip(np.stack([x[i * per : (i + 1) * per].mean(axis=0) for i in range(k)]).reshape(-1), -1.0, 1.0)
        fun = _Objective(state0, accel, desired, dt, per)
        trace: list[tuple[int, float]] = [(0, fun(z0)[0])]

        def record(_: np.ndarray, fun: _Objective = fun, trace: list[tuple[int, float]] = trace) -> None:
            fun.iterations += 1
            if fun.iterations in marks or fun.iterations % 1000 == 0:
                trace.append((fun.iterations, fun.cost))

        res = minimize(fun, z0, jac=True, method="L-BFGS-B", bounds=[(-1.0, 1.0)] * z0.size, callback=record,
                       options={"maxiter": tol.max_iter, "maxfun": 2 * tol.max_iter, "ftol": tol.ftol,
                                "gtol": tol.gtol})  # fmt: skip
        cost, grad = fun(res.x)
        if trace[-1][0] != int(res.nit):
            trace.append((int(res.nit), cost))
        stages.append(Stage(per, int(res.status), str(res.message), int(res.nit), int(res.nfev), cost,
                            projected_gradient(res.x, grad), trace))  # fmt: skip
        x = np.repeat(res.x.reshape(k, 2), per, axis=0)[:steps]
    return x, stages
