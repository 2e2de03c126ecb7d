"""The small-batch fast path: the engine's step for a few robots in fewer, fused numpy calls.

At ``B = 1`` (one PettingZoo environment, the way every client library steps it) a step's arrays
hold a handful of numbers, and the time goes to the fixed cost of each numpy call (about a
microsecond), not to arithmetic. For ``B·N <=`` :data:`FAST_PATH_MAX_ROBOTS` the
:class:`~sync_formation_env.engine.Engine` therefore takes the kernels of this module instead of
the reference ones (:mod:`dynamics`, :mod:`formation`, :mod:`errors`, :mod:`observation`,
:mod:`reward`), which stay the reference and the path of every larger batch:

* :class:`FormationTable`: the formation is a fixed function of the step index, so its targets are
  evaluated for blocks of :data:`FormationTable.BLOCK` future steps at once (one batched call of
  :func:`~sync_formation_env.formation.evaluate_formation`) and a step reads its row;
* :func:`accelerations`, :func:`velocity_loop_torque` and :func:`rk4_rows`: the physics on contiguous
  component rows, kept in rows over the frame skip's physics steps; the accelerations are shared by the
  integrator and the Lagrange multipliers, and an RK4 step takes its four stages' sines and cosines in two
  calls;
* :func:`evaluate`: errors, observation, Lagrange multipliers and reward of the plain engine (no
  option that changes what is observed, no lateral motion) on stacked arrays.

Every kernel performs the same floating-point operations, in the same order, on the same operands
as the reference (only additions and multiplications of two operands are reordered, which IEEE
arithmetic makes exact), so the results are equal bit for bit; ``tests/test_small_batch_path.py``
checks them against the reference over random configurations.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .config import EnvConfig
from .dynamics import OMEGA, THETA, V
from .errors import FormationErrors
from .formation import (
    CircleCentre,
    Constant,
    ExponentialApproach,
    FixedCentre,
    FormationSpec,
    FormationTargets,
    LemniscateCentre,
    LineCentre,
    Sinusoid,
    evaluate_formation,
)
from .observation import OBS_DIM, OBS_INDEX
from .params import PhysicalParams
from .reward import _FAR_DEFAULT, RewardTerms

__all__ = [
    "FAST_PATH_MAX_ROBOTS", "FormationTable", "RK4Scratch", "RowParams", "accelerations", "evaluate", "from_rows",
    "lagrange_multipliers", "rk4_rows", "tabulable", "to_rows", "velocity_loop_torque",
]  # fmt: skip

#: the largest ``B·N`` (robots stepped together) for which the engine takes the fast path
FAST_PATH_MAX_ROBOTS = 256

_SCHEDULES = (Constant, ExponentialApproach, Sinusoid)
_CENTRES = (FixedCentre, LineCentre, CircleCentre, LemniscateCentre)


def tabulable(spec: FormationSpec) -> bool:
    """Whether the formation's targets can be tabulated: its schedules and centre path are the built-in
    ones, whose values at a time do not depend on the other times evaluated with it (a user-defined
    :class:`~sync_formation_env.formation.Schedule` is evaluated step by step instead)."""
    return all(type(s) in _SCHEDULES for s in (spec.power, spec.a, spec.b)) and type(spec.centre) in _CENTRES


class FormationTable:
    """The formation's targets at every control step, evaluated lazily in blocks of :attr:`BLOCK` steps.

    Step ``k`` is at time ``k · control_dt`` (``Engine.time``). A block is one call of
    :func:`~sync_formation_env.formation.evaluate_formation` on ``BLOCK`` times; the row of each time is
    the result of evaluating it alone, bit for bit (the formation is evaluated element by element). At
    most :attr:`MAX_BYTES` of blocks are kept (then the table starts again).

    :param spec: the formation (:func:`tabulable`).
    :param phi: the robots' parameter angles ``(N,)``.
    :param control_dt: the control step [s].
    """

    BLOCK = 64
    MAX_BYTES = 4 << 20

    def __init__(self, spec: FormationSpec, phi: np.ndarray, control_dt: float) -> None:
        if not tabulable(spec):
            raise ValueError("FormationTable needs built-in schedules and centre paths (see tabulable())")
        self.spec, self.phi, self.control_dt = spec, np.asarray(phi, dtype=float), float(control_dt)
        self.n_robots = self.phi.shape[0]
        row_bytes = 8 * (12 * self.n_robots + 6)
        self._max_blocks = max(1, self.MAX_BYTES // (row_bytes * self.BLOCK))
        #: block index -> (per-robot rows ``(BLOCK, N, 12)``: q, q̇, q̈, c, ċ, c̈; per-environment rows
        #: ``(BLOCK, 6)``: centre, m, ṁ, axes)
        self._blocks: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        #: the latest targets handed out and the rows ``(B, N, 12)``, ``(B, 6)`` their fields are views of
        self.rows: tuple[FormationTargets, np.ndarray, np.ndarray] | None = None

    def _block(self, index: int) -> tuple[np.ndarray, np.ndarray]:
        hit = self._blocks.get(index)
        if hit is None:
            steps = np.arange(index * self.BLOCK, (index + 1) * self.BLOCK, dtype=np.int64)
            tg = evaluate_formation(self.spec, self.phi, steps * self.control_dt)
            robot = np.concatenate([tg.q, tg.q_dot, tg.q_ddot, tg.c, tg.c_dot, tg.c_ddot], axis=-1)
            env = np.concatenate([tg.centre, tg.power[:, None], tg.power_dot[:, None], tg.axes], axis=-1)
            robot.flags.writeable = env.flags.writeable = False
            if len(self._blocks) >= self._max_blocks:
                self._blocks.clear()
            hit = self._blocks[index] = (robot, env)
        return hit

    def targets(self, steps: np.ndarray) -> FormationTargets | None:
        """The targets at control steps ``steps`` ``(B,)``: fresh arrays (views of one copy of the rows);
        ``None`` when the steps lie in different blocks (the caller evaluates the formation instead)."""
        B = steps.shape[0]
        first = int(steps[0])
        index, row = divmod(first, self.BLOCK)
        robot, env = self._block(index)
        if B == 1:
            r, g = robot[row : row + 1].copy(), env[row : row + 1].copy()
        else:
            local = steps - index * self.BLOCK
            if local.min() < 0 or local.max() >= self.BLOCK:
                return None
            r, g = robot[local], env[local]
        out = FormationTargets(
            r[..., 0:2], r[..., 2:4], r[..., 4:6], r[..., 6:8], r[..., 8:10], r[..., 10:12],
            g[:, 0:2], g[:, 2], g[:, 3], g[:, 4:6],
        )  # fmt: skip
        self.rows = (out, r, g)
        return out


# --- physics ---------------------------------------------------------------------------------------
# The physics works on "rows": the state as ``(5, B·N)`` (one contiguous row per component), wheel torques
# and accelerations as ``(2, B·N)``. numpy calls on short contiguous rows cost least, and the frame skip's
# physics steps stay in rows: the layout ``(B, N, 5)`` is converted once on the way in and once out.
def to_rows(x: np.ndarray) -> np.ndarray:
    """``(B, N, k)`` -> a contiguous ``(k, B·N)`` copy."""
    return np.ascontiguousarray(x.reshape(-1, x.shape[-1]).T)


def from_rows(rows: np.ndarray, batch_size: int, n_robots: int) -> np.ndarray:
    """``(k, B·N)`` -> a C-contiguous ``(B, N, k)`` copy."""
    return np.ascontiguousarray(rows.T).reshape(batch_size, n_robots, rows.shape[0])


class RowParams:
    """The robot parameters the physics needs, as rows ``(B·N,)``, formed once per engine step with the
    reference's operations: ``r·m_eff`` and ``r·I_eff`` (the accelerations' denominators), ``b``; and, for the
    velocity loop, the nominal ``m_eff``, ``I_eff``, ``b`` and ``r/2``."""

    def __init__(self, p: PhysicalParams, nominal: PhysicalParams | None) -> None:
        n = np.size(p.r * p.mass_eff)
        self.den_v = (p.r * p.mass_eff).reshape(n)
        self.den_w = (p.r * p.inertia_eff).reshape(n)
        self.b = np.reshape(p.b, n)
        if nominal is not None:
            self.nom_mass = np.reshape(nominal.mass_eff, n)
            self.nom_inertia = np.reshape(nominal.inertia_eff, n)
            self.nom_b = np.reshape(nominal.b, n)
            self.nom_half_r = (0.5 * nominal.r).reshape(n)


def accelerations(torque: np.ndarray, rp: RowParams) -> np.ndarray:
    """``(v̇, ω̇)`` rows ``(2, B·N)`` from torque rows ``(2, B·N)``:
    :func:`~sync_formation_env.dynamics.accelerations`, bit for bit."""
    tau_r, tau_l = torque[0], torque[1]
    out = np.empty(torque.shape)
    np.add(tau_r, tau_l, out=out[0])
    out[0] /= rp.den_v
    np.subtract(tau_r, tau_l, out=out[1])
    out[1] *= rp.b
    out[1] /= rp.den_w
    return out


def velocity_loop_torque(cols: np.ndarray, command: np.ndarray, rp: RowParams, bandwidth: float,
                         torque_limit: float) -> np.ndarray:  # fmt: skip
    """Torque rows ``(2, B·N)`` of the velocity loop for state rows ``cols`` and command rows ``(2, B·N)``:
    :func:`~sync_formation_env.velocity.velocity_loop_torque`, bit for bit."""
    acc = np.subtract(command, cols[V : OMEGA + 1])
    acc *= bandwidth  # (a_v, a_w)
    force = acc[0]
    force *= rp.nom_mass
    turn = acc[1]
    turn *= rp.nom_inertia
    turn /= rp.nom_b
    torque = np.empty(acc.shape)
    np.add(force, turn, out=torque[0])
    np.subtract(force, turn, out=torque[1])
    torque *= rp.nom_half_r
    if math.isfinite(torque_limit):
        size = np.abs(torque)
        peak = np.maximum(size[0], size[1])  # = np.max(|τ|, axis=-1): NaN propagates the same
        np.maximum(peak, 1e-300, out=peak)
        np.divide(torque_limit, peak, out=peak)
        np.minimum(1.0, peak, out=peak)
        torque *= peak
    return torque


class RK4Scratch:
    """Scratch rows of :func:`rk4_rows` for ``n`` robots (reused from step to step; none is handed out)."""

    #: the stage weights of RK4's sum (1, 2, 2, 1), one per row of the stacked stage derivatives
    WEIGHTS = np.array([1.0, 2.0, 2.0, 1.0])[:, None]

    def __init__(self, n: int) -> None:
        self.n = n
        self.speed = np.empty((4, n))  # v of the four stages
        self.angle = np.empty((4, n))  # θ of the four stages
        self.k = np.empty((2, 4, n))  # v cos θ, v sin θ of the four stages
        self.yaw = np.empty((2, n))  # ω of stages 2/3 and 4
        self.xy = np.empty((2, n))
        self.two = np.empty((2, n))


def rk4_rows(cols: np.ndarray, acc: np.ndarray, dt: float, scratch: RK4Scratch | None = None) -> np.ndarray:
    """One RK4 step of the state rows ``cols`` ``(5, B·N)`` under the acceleration rows ``acc`` ``(2, B·N)``:
    :func:`~sync_formation_env.dynamics.integrate` (``"rk4"``), bit for bit — the same stage values and sums
    as ``dynamics._step_rk4``, with the four stages' angles stacked (two trigonometric calls) and the x and y
    sums done together.

    :param scratch: reusable scratch rows for ``B·N`` robots (default: fresh ones).
    :returns: the new state rows, a new array.
    """
    sc = scratch if scratch is not None else RK4Scratch(cols.shape[1])
    h, sixth = 0.5 * dt, dt / 6.0
    theta, v, w = cols[THETA], cols[V], cols[OMEGA]
    v_dot, w_dot = acc[0], acc[1]
    speed, angle, yaw = sc.speed, sc.angle, sc.yaw
    speed[0] = v
    np.multiply(h, v_dot, out=speed[1])  # v2 = v + h v̇ (stages 2 and 3)
    speed[1] += v
    speed[2] = speed[1]
    np.multiply(dt, v_dot, out=speed[3])  # v4 = v + dt v̇
    speed[3] += v
    w2, w4 = yaw[0], yaw[1]
    np.multiply(h, w_dot, out=w2)
    w2 += w
    np.multiply(dt, w_dot, out=w4)
    w4 += w
    angle[0] = theta
    np.multiply(h, w, out=angle[1])  # θ + h ω, θ + h w2, θ + dt w2
    np.multiply(h, w2, out=angle[2])
    np.multiply(dt, w2, out=angle[3])
    angle[1:] += theta
    k = sc.k
    np.cos(angle, out=k[0])
    np.sin(angle, out=k[1])
    k *= speed
    k *= sc.WEIGHTS  # × 1 is exact: only stages 2 and 3 change
    xy = np.add(k[:, 0], k[:, 1], out=sc.xy)
    xy += k[:, 2]
    xy += k[:, 3]
    xy *= sixth
    new = np.empty(cols.shape)
    np.add(cols[0:2], xy, out=new[0:2])
    two = sc.two
    turn = new[THETA]
    np.multiply(2.0, w2, out=two[0])
    np.add(w, two[0], out=turn)  # ω + 2 w2 + 2 w2 + w4
    turn += two[0]
    turn += w4
    turn *= sixth
    turn += theta
    rates = new[V : OMEGA + 1]
    np.multiply(2.0, acc, out=two)
    np.add(acc, two, out=rates)  # a + 2a + 2a + a
    rates += two
    rates += acc
    rates *= sixth
    rates += cols[V : OMEGA + 1]
    return new


def lagrange_multipliers(state: np.ndarray, torque: np.ndarray, acc: np.ndarray, p: PhysicalParams) -> np.ndarray:
    """:func:`~sync_formation_env.dynamics.lagrange_multipliers` from the acceleration rows ``(2, B·N)``, bit for bit."""
    B, N = state.shape[:2]
    out = np.empty((B, N, 3))
    np.multiply(p.m, state[..., V], out=out[..., 0])
    out[..., 0] *= state[..., OMEGA]
    v_dot = acc[0].reshape(B, N)
    bw = p.b * acc[1].reshape(B, N)
    wheel = np.empty(torque.shape)
    np.add(v_dot, bw, out=wheel[..., 0])
    np.subtract(v_dot, bw, out=wheel[..., 1])
    r = p.r[..., None]
    wheel *= p.wheel_inertia[..., None]
    wheel /= r
    np.subtract(torque, wheel, out=wheel)
    np.divide(wheel, r, out=out[..., 1:3])
    return out


# --- errors, observation, reward ---------------------------------------------------------------------
class Evaluation(NamedTuple):
    """What :func:`evaluate` computes for ``B`` environments."""

    obs: np.ndarray  #: (B, N, OBS_DIM) float32, not yet clamped
    terms: RewardTerms  #: the weighted reward terms, (B, N) each
    errors: FormationErrors
    error_norm: np.ndarray  #: ‖e_i‖, (B, N)
    term_block: (
        np.ndarray
    )  #: (4, B, N): the memory of ``terms`` (total, position, sync, effort), for one finiteness check


_C = OBS_INDEX


def evaluate(
    state: np.ndarray,
    targets: FormationTargets,
    torque: np.ndarray,
    time_fraction: np.ndarray,
    config: EnvConfig,
    rows: tuple[np.ndarray, np.ndarray] | None = None,
) -> Evaluation:
    """Errors (:func:`~sync_formation_env.errors.compute_errors`, no lateral motion), observation
    (:func:`~sync_formation_env.observation.build_observation`) and reward terms
    (:func:`~sync_formation_env.reward.compute_reward`) of ``state`` ``(B, N, 5)``, bit for bit.

    :param state: the robot states.
    :param targets: the formation at the same times.
    :param torque: the wheel torques applied ``(B, N, 2)`` [N·m].
    :param time_fraction: ``(B,)``.
    :param config: the environment settings (reward weights, error bound).
    :param rows: the :class:`FormationTable` rows ``targets`` are views of (``FormationTable.rows``), if it is:
        q̇^d, q̈^d and the observation's c, ċ, c̈, m, ṁ are copied from them in three calls instead of seven (the
        same values).
    """
    B, N = state.shape[:2]
    trig = np.empty((B, N, 2))  # (cos θ, sin θ)
    theta = state[..., THETA]
    np.cos(theta, out=trig[..., 0])
    np.sin(theta, out=trig[..., 1])
    q_dot = trig * state[..., V : V + 1]
    # vec[:, :, k]: e, ė, q̇^d, q̈^d — the vectors the observation shows in the body frame
    vec = np.empty((B, N, 4, 2))
    np.subtract(targets.q, state[..., 0:2], out=vec[:, :, 0])
    np.subtract(targets.q_dot, q_dot, out=vec[:, :, 1])
    if rows is None:
        vec[:, :, 2] = targets.q_dot
        vec[:, :, 3] = targets.q_ddot
    else:  # the table's columns 2:6 are q̇^d, q̈^d
        vec[:, :, 2:4] = rows[0][..., 2:6].reshape(B, N, 2, 2)
    e, e_dot = vec[:, :, 0], vec[:, :, 1]
    ce = targets.c[:, :, None, :] * vec[:, :, 0:2]  # (c e, c ė) ...
    ce_dot = ce[:, :, 1]
    ce_dot += targets.c_dot * e  # ... then d/dt (c e) = c ė + ċ e
    flat = ce.reshape(B, N * 4)  # ε = c e − (c e)_{i+1}, for both at once (errors._minus_next)
    sync = np.empty((B, N, 2, 2))
    sflat = sync.reshape(B, N * 4)
    np.subtract(flat[:, :-4], flat[:, 4:], out=sflat[:, :-4])
    np.subtract(flat[:, -4:], flat[:, :4], out=sflat[:, -4:])

    obs = np.empty((B, N, OBS_DIM), dtype=np.float32)
    obs[..., _C["v"] : _C["omega"] + 1] = state[..., V : OMEGA + 1]
    obs[..., _C["cos_theta"] : _C["sin_theta"] + 1] = trig
    rot0 = trig * _FLIP  # (cos θ, −sin θ): fwd, lat from x
    body = vec[..., 0:1] * rot0[:, :, None, :]
    body += vec[..., 1:2] * trig[:, :, None, ::-1]  # (sin θ, cos θ): fwd, lat from y
    obs[..., _C["e_fwd"] : _C["e_dot_lat"] + 1] = body[:, :, 0:2].reshape(B, N, 4)
    obs[..., _C["qd_dot_fwd"] : _C["qd_ddot_lat"] + 1] = body[:, :, 2:4].reshape(B, N, 4)
    seen = obs[..., _C["sync_x"] : _C["sync_prev_dot_y"] + 1].reshape(B, N, 2, 2, 2)  # (ε, ε̇) × (own, prev) × xy
    seen[:, :, :, 0] = sync
    seen[:, 1:, :, 1] = seen[:, :-1, :, 0]
    seen[:, 0, :, 1] = seen[:, -1, :, 0]
    if rows is None:
        obs[..., _C["c_x"] : _C["c_x"] + 2] = targets.c
        obs[..., _C["c_dot_x"] : _C["c_dot_x"] + 2] = targets.c_dot
        obs[..., _C["c_ddot_x"] : _C["c_ddot_x"] + 2] = targets.c_ddot
        obs[..., _C["shape_power"]] = targets.power[:, None]
        obs[..., _C["shape_power_dot"]] = targets.power_dot[:, None]
    else:  # the table's columns 6:12 are c, ċ, c̈ and its environment columns 2:4 m, ṁ: the observation's order
        robot_rows, env_rows = rows
        obs[..., _C["c_x"] : _C["c_ddot_y"] + 1] = robot_rows[..., 6:12]
        obs[..., _C["shape_power"] : _C["shape_power_dot"] + 1] = env_rows[:, None, 2:4]
    obs[..., _C["time_fraction"]] = time_fraction[:, None]

    terms, pos_sq = _reward(e, sync[:, :, 0], torque, config)
    errors = FormationErrors(e, e_dot, ce[:, :, 0], ce_dot, sync[:, :, 0], sync[:, :, 1], q_dot)
    return Evaluation(obs, terms, errors, np.sqrt(pos_sq), terms.total.base)


_FLIP = np.array([1.0, -1.0])


def _reward(e: np.ndarray, sync: np.ndarray, torque: np.ndarray, config: EnvConfig) -> tuple[RewardTerms, np.ndarray]:
    """:func:`~sync_formation_env.reward.compute_reward` (far distance: the error bound), bit for bit, and ``‖e_i‖²``."""
    w = config.reward
    B, N = e.shape[:2]
    sq = np.empty((B, N, 3, 2))  # e, ε, τ / τ_ref
    sq[:, :, 0] = e
    sq[:, :, 1] = sync
    np.divide(torque, w.effort_reference_torque, out=sq[:, :, 2])
    sq *= sq
    s = sq[..., 0] + sq[..., 1]  # (B, N, 3): ‖e‖², ‖ε‖², ‖τ/τ_ref‖²
    pos_sq = s[..., 0]
    pair = np.empty((B, N))  # ‖ε_i‖² + ‖ε_{i−1}‖²
    np.add(s[:, 1:, 1], s[:, :-1, 1], out=pair[:, 1:])
    np.add(s[:, 0, 1], s[:, -1, 1], out=pair[:, 0])
    effort_sq = 0.5 * s[..., 2]
    terms = np.empty((4, B, N))  # total, position, sync, effort
    if w.kind == "quadratic":
        np.multiply(-w.position, pos_sq, out=terms[1])
        np.multiply(-w.sync * 0.5, pair, out=terms[2])
        np.multiply(-w.effort, effort_sq, out=terms[3])
    else:
        far = config.max_position_error
        d = far if math.isfinite(far) else _FAR_DEFAULT
        x = np.empty((2, B, N))  # position, synchronisation
        x[0] = pos_sq
        np.multiply(0.5, pair, out=x[1])
        scale = np.array([w.position_scale * w.position_scale, w.sync_scale * w.sync_scale])[:, None, None]
        rho = np.negative(x) / scale
        np.expm1(rho, out=rho)
        np.negative(rho, out=rho)  # reward._rho
        lin = np.sqrt(x)
        lin /= d
        np.minimum(lin, 1.0, out=lin)
        lin *= w.far_field
        rho += lin
        np.multiply(rho, np.array([-w.position, -w.sync])[:, None, None], out=terms[1:3])
        np.minimum(effort_sq, 1.0, out=effort_sq)
        np.multiply(-w.effort, effort_sq, out=terms[3])
    np.add(terms[1], terms[2], out=terms[0])
    terms[0] += terms[3]
    return RewardTerms(terms[0], terms[1], terms[2], terms[3], np.zeros((B, N))), pos_sq
