"""Two analyses of the coupling on a differential-drive team: is the realised coupling stable, and how
small can the peak synchronisation error be at all.

* :func:`realised_coupling_min_eigenvalue`: a heading realisation produces, in the scaled coordinates
  ``x_i = c_i e_i`` where the coupling acts, the scaled acceleration ``P_i w_i`` for a demanded ``w_i``
  (``P_i`` a rank-one projection onto ``c_i h_i``). The coupling ``β (L x)`` of the ring Laplacian
  ``L`` becomes ``P L``: it is harmless when the real parts of its eigenvalues are ``>= 0`` and an
  instability for every ``β > 0`` otherwise.
* :func:`startup_sync_lower_bound`: a bound, valid for *any* controller, on the peak ``‖ε_i‖`` of an
  episode whose robots start at rest on their targets with a common heading along a shape axis
  (no reset noise): from rest, with ``|v̇| <= a_max``, ``|ω̇| <= α_max`` (the torque limit on both
  wheels), ``|v| <= a_max t``, ``|θ − θ_0| <= α_max t²/2`` and so the displacement across the initial
  heading is at most ``a_max α_max t⁴/8``, along it at most ``a_max t²/2``; targets that move faster
  leave errors that no controller can avoid.

``python -m baselines.coupling_analysis`` prints both for the ``asymmetric`` preset.
"""

from __future__ import annotations

import math

import numpy as np

from sync_formation_env.config import EnvConfig
from sync_formation_env.formation import evaluate_formation

from .synchronous import forward_acceleration

__all__ = ["realised_coupling_min_eigenvalue", "startup_sync_lower_bound"]


def _ring_laplacian(n: int) -> np.ndarray:
    eye = np.eye(n)
    return 2.0 * eye - np.roll(eye, 1, axis=0) - np.roll(eye, -1, axis=0)


def realised_coupling_min_eigenvalue(c: np.ndarray, theta: np.ndarray, scaled: bool) -> float:
    """Smallest real part of the eigenvalues of ``P (L ⊗ I₂)`` for one team configuration.

    Block ``i`` of ``P`` maps a demanded scaled acceleration ``w`` of robot i to the scaled acceleration
    ``c_i h_i v̇`` realised by the push ``v̇ = forward_acceleration(c_i⁻¹ w, ..., scaled)``.

    :param c: diagonals of ``c_i``, ``(N, 2)``.
    :param theta: headings ``(N,)`` [rad].
    :param scaled: the push of ``heading_scaled`` (``True``) or the paper's ``F = f·h`` (``False``).
    """
    c = np.asarray(c, dtype=float)
    theta = np.asarray(theta, dtype=float)
    n = c.shape[0]
    if c.shape != (n, 2) or theta.shape != (n,) or n < 3:
        raise ValueError(f"c must be (N, 2) and theta (N,) with N >= 3, got {c.shape} and {theta.shape}")
    h = np.stack([np.cos(theta), np.sin(theta)], axis=-1)
    blocks = np.zeros((2 * n, 2 * n))
    for k in range(2):
        w = np.zeros((1, n, 2))
        w[..., k] = 1.0
        v_dot = forward_acceleration(w / c[None], c[None], h[None, :, 0], h[None, :, 1], scaled=scaled)[0]
        realised = c * h * v_dot[:, None]  # (N, 2)
        for i in range(n):
            blocks[2 * i : 2 * i + 2, 2 * i + k] = realised[i]
    return float(np.linalg.eigvals(blocks @ np.kron(_ring_laplacian(n), np.eye(2))).real.min())


def startup_sync_lower_bound(config: EnvConfig, horizon: float = 1.0, samples: int = 2001) -> tuple[float, int, float]:
    """A lower bound on ``max_{t,i} ‖ε_i(t)‖`` that holds for every controller (see the module docstring).

    :param config: the settings; needs a finite ``torque_limit``, no reset noise and ``initial_heading``
        a multiple of π/2 (so that the initial heading lies along a shape axis).
    :param horizon: the start-up window searched [s] (> 0).
    :param samples: instants in the window (>= 2).
    :returns: ``(bound [m], robot i, time [s])`` of the largest bound.
    """
    if not math.isfinite(config.torque_limit):
        raise ValueError("startup_sync_lower_bound needs a finite torque_limit (unlimited torque has no bound)")
    if config.init_position_noise > 0 or config.init_heading_noise > 0:
        raise ValueError("startup_sync_lower_bound needs init_position_noise = init_heading_noise = 0")
    quarter = config.initial_heading / (0.5 * math.pi)
    if abs(quarter - round(quarter)) > 1e-12:
        raise ValueError(f"initial_heading must be a multiple of pi/2 rad, got {config.initial_heading!r}")
    if not (math.isfinite(horizon) and horizon > 0) or int(samples) < 2:
        raise ValueError(f"horizon must be > 0 s and samples >= 2, got {horizon!r}, {samples!r}")
    n = config.n_robots
    p = config.robot.broadcast(1, n)
    tau = config.torque_limit
    a_max = 2.0 * tau / (p.r[0] * p.mass_eff[0])  # (N,) [m/s²]
    alpha_max = 2.0 * p.b[0] * tau / (p.r[0] * p.inertia_eff[0])  # (N,) [rad/s²]
    t = np.linspace(0.0, horizon, int(samples))
    tg = evaluate_formation(config.formation, config.formation.resolve_phi(n), t)
    along = int(round(quarter)) % 2  # world axis of the initial heading: 0 = x, 1 = y
    reach = np.empty((t.size, n, 2))
    reach[..., along] = 0.5 * a_max[None] * t[:, None] ** 2
    reach[..., 1 - along] = a_max[None] * alpha_max[None] * t[:, None] ** 4 / 8.0
    moved = np.abs(tg.q - tg.q[:1])  # (T, N, 2) target displacement
    c = np.abs(tg.c)
    low = c * np.maximum(moved - reach, 0.0)  # |c_i e_i| per axis at least this
    high = c * (moved + reach)  # and at most this
    nxt = (np.arange(n) + 1) % n
    per_axis = np.maximum(low - high[:, nxt], low[:, nxt] - high)  # |ε_i| per axis at least this
    bound = np.linalg.norm(np.maximum(per_axis, 0.0), axis=-1)  # (T, N)
    k, i = np.unravel_index(int(bound.argmax()), bound.shape)
    return float(bound[k, i]), int(i), float(t[k])


def main(argv: list[str] | None = None) -> None:
    """Print both analyses for the ``asymmetric`` preset (no options; ``--help`` says what it prints)."""
    import argparse

    from sync_formation_env._cli import DefaultsHelpFormatter

    argparse.ArgumentParser(
        prog="python -m baselines.coupling_analysis",
        description="Print, for the asymmetric preset, the smallest eigenvalue of the realised ring coupling "
        "(heading and heading_scaled pushes, 200 random headings) and the start-up lower bound of the peak "
        "synchronisation error that any controller has at 50, 100 and 200 N·m.",
        formatter_class=DefaultsHelpFormatter,
    ).parse_args(argv)
    from sync_formation_env import make_config

    cfg = make_config("asymmetric")
    c = evaluate_formation(cfg.formation, cfg.formation.resolve_phi(cfg.n_robots), np.array([cfg.horizon])).c[0]
    rng = np.random.default_rng(0)
    thetas = [rng.uniform(-np.pi, np.pi, cfg.n_robots) for _ in range(200)]
    for scaled in (False, True):
        worst = min(realised_coupling_min_eigenvalue(c, th, scaled) for th in thetas)
        name = "heading_scaled" if scaled else "heading (F = f.h)"
        print(f"{name}: min Re eig(P L) over 200 random headings at t = {cfg.horizon:g} s: {worst:.3g}")
    for tau in (50.0, 100.0, 200.0):
        bound, i, t = startup_sync_lower_bound(make_config("asymmetric", torque_limit=tau))
        print(
            f"torque_limit {tau:g} N·m: every controller has peak ||eps|| >= {bound:.3f} m (robot {i}, t = {t:.3f} s)"
        )


if __name__ == "__main__":
    main()
