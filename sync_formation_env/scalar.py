"""The single-environment scalar path: one engine step of ``B = 1`` in Python floats.

At ``B = 1`` every array of a step holds a handful of numbers, and even the fused numpy calls of
:mod:`~sync_formation_env.fastpath` cost more in their fixed overhead than the arithmetic. For one
plain environment (no option, the RK4 integrator, a tabulated formation) the
:class:`~sync_formation_env.engine.Engine` therefore computes a step's physics, errors, observation,
reward and Lagrange multipliers robot by robot in Python floats (:class:`ScalarStep`) and hands the
results out as views of one array.

Python floats are IEEE doubles, and every operation here is the same operation on the same operands,
in the same order, as :mod:`~sync_formation_env.fastpath` (which equals the reference kernels), so the
numbers are equal bit for bit, with one condition: ``math.sin``, ``math.cos`` and ``math.expm1`` must give
what numpy's ufuncs give. That holds where numpy's float64 loops call the C library (as on CPUs without
AVX-512), not where it uses SIMD kernels of its own; :func:`scalar_math_agrees` compares the two on a
fixed probe of values once per process, and the engine takes this path only where they agree.

A step in which anything is not finite, or an error leaves its bound (the episode ends), is not handed
out from here: :meth:`ScalarStep.step` returns ``None`` having changed nothing, and the engine computes
the step again on the numpy path (same numbers, and the reference's handling of non-finite values).
"""

from __future__ import annotations

import math
import struct
from functools import cache
from typing import TYPE_CHECKING

import numpy as np

from .errors import FormationErrors
from .formation import FormationTargets
from .observation import OBS_DIM
from .reward import _FAR_DEFAULT, RewardTerms

if TYPE_CHECKING:
    from .engine import Engine, StepResult

__all__ = ["PROBE_SIZE", "ScalarStep", "scalar_math_agrees"]

#: values per function in the probe of :func:`scalar_math_agrees`
PROBE_SIZE = 4096


@cache
def scalar_math_agrees() -> bool:
    """Whether ``math.sin``, ``math.cos`` and ``math.expm1`` equal numpy's ufuncs bit for bit on a fixed probe
    (:data:`PROBE_SIZE` values each: headings over ±10⁴ rad and ±4 rad, and the reward's arguments in
    [−50, 0]); computed once per process."""
    rng = np.random.default_rng(20_121)
    wide, narrow = rng.uniform(-1e4, 1e4, PROBE_SIZE // 2), rng.uniform(-4.0, 4.0, PROBE_SIZE // 2)
    angles = np.concatenate([wide, narrow, [0.0, -0.0, math.pi, -math.pi / 2]])
    negatives = np.concatenate([-rng.exponential(1.0, PROBE_SIZE // 2), rng.uniform(-50.0, 0.0, PROBE_SIZE // 2)])
    for values, ufunc, scalar in ((angles, np.sin, math.sin), (angles, np.cos, math.cos),
                                  (negatives, np.expm1, math.expm1)):  # fmt: skip
        mine = np.array([scalar(x) for x in values.tolist()])
        if mine.tobytes() != ufunc(values).tobytes():
            return False
    return True


class _Params:
    """The per-robot parameters of the scalar step as Python floats, from the engine's rows."""

    def __init__(self, engine: Engine, rows: object) -> None:
        p, n = engine.params, engine.n_robots
        self.rows = rows  # the RowParams these were read from (the engine rebuilds it when the parameters change)
        self.den_v = rows.den_v.tolist()  # type: ignore[attr-defined]
        self.den_w = rows.den_w.tolist()  # type: ignore[attr-defined]
        self.b = rows.b.tolist()  # type: ignore[attr-defined]
        self.m = np.reshape(p.m, n).tolist()
        self.wheel_inertia = np.reshape(p.wheel_inertia, n).tolist()
        self.r = np.reshape(p.r, n).tolist()
        if engine.nominal_params is not None:
            self.nom = list(zip(rows.nom_mass.tolist(), rows.nom_inertia.tolist(), rows.nom_b.tolist(),  # type: ignore[attr-defined]
                                rows.nom_half_r.tolist(), strict=True))  # type: ignore[attr-defined]  # fmt: skip


def _per_component(x: float | np.ndarray) -> tuple[float, float]:
    arr = np.broadcast_to(np.asarray(x, dtype=float), (2,))
    return float(arr[0]), float(arr[1])


class ScalarStep:
    """:meth:`Engine.step <sync_formation_env.engine.Engine.step>` of one plain environment in Python floats.

    :param engine: an engine with ``batch_size == 1``, plain physics, no observing option, no lateral motion,
        the RK4 integrator and a :class:`~sync_formation_env.fastpath.FormationTable`
        (:meth:`applies`).
    :param result: the engine's :class:`~sync_formation_env.engine.StepResult` (passed in: the engine imports
        this module).
    """

    def __init__(self, engine: Engine, result: type[StepResult]) -> None:
        if not self.applies(engine):
            raise ValueError("ScalarStep needs one plain RK4 environment with a tabulated formation (see applies())")
        cfg = engine.config
        self.engine = engine
        self._result_type = result
        self.n = engine.n_robots
        self.low, self.high, self.scale = (_per_component(x) for x in (engine.action_low, engine.action_high,
                                                                         engine.action_scale))  # fmt: skip
        self.velocity = cfg.action_interface == "velocity"
        self.limit = float(cfg.torque_limit)
        self.bandwidth = float(cfg.velocity_loop.bandwidth) if self.velocity else 0.0
        self.dt, self.frame_skip = float(cfg.dt), int(cfg.frame_skip)
        self.max_steps, self.bound = cfg.max_steps, float(cfg.max_position_error)
        w = cfg.reward
        self.quadratic = w.kind == "quadratic"
        self.w_position, self.w_sync, self.w_effort = float(w.position), float(w.sync), float(w.effort)
        self.tau_ref = float(w.effort_reference_torque)
        if not self.quadratic:
            self.scale_p = w.position_scale * w.position_scale
            self.scale_s = w.sync_scale * w.sync_scale
            self.far = self.bound if math.isfinite(self.bound) else _FAR_DEFAULT
            self.far_field = float(w.far_field)
        self._params: _Params | None = None
        self.table = engine._table
        #: the observation's entries in the step's float64 buffer
        self.gather = _gather(self.n)
        self.packer = struct.Struct(f"={_layout_size(self.n)}d")

    @staticmethod
    def applies(engine: Engine) -> bool:
        """Whether ``engine`` can take the scalar path (one environment, plain, tabulated) on this CPU."""
        return (
            engine.batch_size == 1
            and engine.fast_path
            and engine.plain_physics
            and engine._fast_eval  # nothing that changes what is observed, no lateral motion
            and engine.config.integrator == "rk4"
            and engine._table is not None
            and scalar_math_agrees()
        )

    def _robot_params(self) -> _Params:
        rows = self.engine._row_params()
        if self._params is None or self._params.rows is not rows:
            self._params = _Params(self.engine, rows)
        return self._params

    def step(self, action: np.ndarray) -> StepResult | None:
        """One step under the validated action ``(1, N, 2)`` (float64); ``None`` (the engine unchanged) when the step
        is not finite throughout or an error leaves its bound."""
        try:
            return self._step(action)
        except (ArithmeticError, ValueError):  # e.g. math.sin(inf): the numpy path computes and reports it
            return None

    def _physics(self, action: list[list[float]], p: _Params, state: list[list[float]]) -> tuple[list, list, list]:
        """The control step's physics: the new states, the last physics step's torques and accelerations."""
        (lo0, lo1), (hi0, hi1), (sc0, sc1) = self.low, self.high, self.scale
        dt, lim = self.dt, self.limit
        h, sixth = 0.5 * dt, dt / 6.0
        cos, sin = math.cos, math.sin
        new_states, torques, accs = [], [], []
        for i in range(self.n):
            a0, a1 = action[i]
            # np.minimum(np.maximum(a, low), high) * scale: the same value for a finite a
            c0 = (lo0 if a0 < lo0 else hi0 if a0 > hi0 else a0) * sc0
            c1 = (lo1 if a1 < lo1 else hi1 if a1 > hi1 else a1) * sc1
            x, y, th, v, w = state[i]
            den_v, den_w, b = p.den_v[i], p.den_w[i], p.b[i]
            if not self.velocity:  # dynamics.saturate
                tr = -lim if c0 < -lim else lim if c0 > lim else c0
                tl = -lim if c1 < -lim else lim if c1 > lim else c1
                vd, wd = (tr + tl) / den_v, ((tr - tl) * b) / den_w
            for _ in range(self.frame_skip):
                if self.velocity:
                    tr, tl = self._velocity_loop(c0, c1, v, w, p.nom[i])
                    vd, wd = (tr + tl) / den_v, ((tr - tl) * b) / den_w
                v2, v4 = h * vd + v, dt * vd + v
                w2, w4 = h * wd + w, dt * wd + w
                a2, a3, a4 = h * w + th, h * w2 + th, dt * w2 + th
                kx = ((cos(th) * v + (cos(a2) * v2) * 2.0) + (cos(a3) * v2) * 2.0) + cos(a4) * v4
                ky = ((sin(th) * v + (sin(a2) * v2) * 2.0) + (sin(a3) * v2) * 2.0) + sin(a4) * v4
                two = 2.0 * w2
                turn = ((w + two) + two) + w4
                two_v, two_w = 2.0 * vd, 2.0 * wd
                x, y, th = x + kx * sixth, y + ky * sixth, turn * sixth + th
                v = (((vd + two_v) + two_v) + vd) * sixth + v
                w = (((wd + two_w) + two_w) + wd) * sixth + w
            new_states.append([x, y, th, v, w])
            torques.append((tr, tl))
            accs.append((vd, wd))
        return new_states, torques, accs

    def _velocity_loop(self, c0: float, c1: float, v: float, w: float,
                       nom: tuple[float, float, float, float]) -> tuple[float, float]:  # fmt: skip
        """:func:`~sync_formation_env.fastpath.velocity_loop_torque` of one robot."""
        mass, inertia, nb, half_r = nom
        bw = self.bandwidth
        force = ((c0 - v) * bw) * mass
        turn = (((c1 - w) * bw) * inertia) / nb
        tr, tl = (force + turn) * half_r, (force - turn) * half_r
        lim = self.limit
        if math.isfinite(lim):
            peak = min(1.0, lim / max(max(abs(tr), abs(tl)), 1e-300))
            tr, tl = tr * peak, tl * peak
        return tr, tl

    def _rows(self, steps: int) -> tuple[list[list[float]], list[float]]:
        """The formation table's rows at control step ``steps`` as Python floats."""
        index, row = divmod(steps, self.table.BLOCK)
        robot, env = self.table._block(index)
        return robot[row].tolist(), env[row].tolist()

    def _step(self, action: np.ndarray) -> StepResult | None:
        eng, n = self.engine, self.n
        p = self._robot_params()
        states, torques, accs = self._physics(action.tolist()[0], p, eng.robot_state.tolist()[0])
        steps = int(eng.step_count[0]) + 1
        rows, env_row = self._rows(steps)
        cos, sin = math.cos, math.sin
        ref = self.tau_ref
        # the float64 buffer (layout: _gather): the states, then one record per robot, then ε, ε̇, rewards, the rest
        state: list[float] = []
        records: list[float] = []
        ce, ce_dot, pos_sq, effort_sq = [], [], [], []
        for i in range(n):
            st = states[i]
            x, y, th, v, w = st
            R = rows[i]
            c, s = cos(th), sin(th)
            qdx, qdy = c * v, s * v
            ex, ey = R[0] - x, R[1] - y
            edx, edy = R[2] - qdx, R[3] - qdy
            cex, cey = R[6] * ex, R[7] * ey
            cedx, cedy = R[6] * edx + R[8] * ex, R[7] * edy + R[9] * ey
            ms = -s
            (tr, tl), (vd, wd) = torques[i], accs[i]
            r, bw, iw = p.r[i], p.b[i] * wd, p.wheel_inertia[i]
            ur, ul = tr / ref, tl / ref
            state += st
            records += (
                tr, tl, (p.m[i] * v) * w, (tr - ((vd + bw) * iw) / r) / r, (tl - ((vd - bw) * iw) / r) / r,
                ex, ey, edx, edy, cex, cey, cedx, cedy, qdx, qdy,
            )  # fmt: skip
            records += R
            records += (
                c, s, ex * c + ey * s, ex * ms + ey * c, edx * c + edy * s, edx * ms + edy * c,
                R[2] * c + R[3] * s, R[2] * ms + R[3] * c, R[4] * c + R[5] * s, R[4] * ms + R[5] * c,
            )  # fmt: skip
            ce += (cex, cey)
            ce_dot += (cedx, cedy)
            pos_sq.append(ex * ex + ey * ey)
            effort_sq.append(0.5 * (ur * ur + ul * ul))
        # ε_i = c_i e_i − c_{i+1} e_{i+1} and its rate (errors._minus_next)
        last = 2 * n - 2
        sync = [ce[k] - ce[k + 2] for k in range(last)] + [ce[last] - ce[0], ce[last + 1] - ce[1]]
        sync_dot = [ce_dot[k] - ce_dot[k + 2] for k in range(last)] + [
            ce_dot[last] - ce_dot[0],
            ce_dot[last + 1] - ce_dot[1],
        ]
        sync_sq = [sync[2 * i] * sync[2 * i] + sync[2 * i + 1] * sync[2 * i + 1] for i in range(n)]
        values = state + records + sync + sync_dot + self._reward(pos_sq, sync_sq, effort_sq) + env_row
        values.append(min(steps / self.max_steps, 1.0))  # the time fraction
        if not math.isfinite(sum(values)):
            return None  # a non-finite entry: the numpy path reports it
        if math.sqrt(max(pos_sq)) > self.bound:  # = max ‖e_i‖ (a correctly rounded sqrt is monotone)
            return None  # an error beyond its bound ends the episode: the numpy path's handling
        return self._commit(values, steps)

    def _reward(self, pos_sq: list[float], sync_sq: list[float], effort_sq: list[float]) -> list[float]:
        """:func:`~sync_formation_env.fastpath._reward` of one environment: total, position, sync, effort (each N)."""
        n = self.n
        pair = [sync_sq[i] + sync_sq[i - 1] for i in range(n)]  # ‖ε_i‖² + ‖ε_{i−1}‖²
        if self.quadratic:
            wp, ws, we = -self.w_position, -self.w_sync * 0.5, -self.w_effort
            position = [wp * x for x in pos_sq]
            sync = [ws * x for x in pair]
            effort = [we * x for x in effort_sq]
        else:
            far, ff = self.far, self.far_field
            expm1, sqrt = math.expm1, math.sqrt

            def rho(x: float, scale: float) -> float:
                return -expm1(-x / scale) + min(sqrt(x) / far, 1.0) * ff

            wp, ws, we = -self.w_position, -self.w_sync, -self.w_effort
            position = [rho(x, self.scale_p) * wp for x in pos_sq]
            sync = [rho(0.5 * x, self.scale_s) * ws for x in pair]
            effort = [we * min(x, 1.0) for x in effort_sq]
        total = [(position[i] + sync[i]) + effort[i] for i in range(n)]
        return total + position + sync + effort

    def _commit(self, values: list[float], steps: int) -> StepResult | None:
        """Hand the step's numbers out as views of one new array and advance the engine (``None``, the engine
        unchanged, when an observation overflows float32)."""
        eng, n = self.engine, self.n
        buf = np.empty(self.packer.size // 8)
        self.packer.pack_into(buf, 0, *values)  # the doubles' bytes, exactly
        with np.errstate(over="ignore", invalid="ignore"):  # an overflow is detected here and handed on
            obs = buf[self.gather].astype(np.float32)
            if not math.isfinite(np.add.reduce(obs)):  # an entry beyond float32 (or a sum that overflows)
                return None
        rec = buf[5 * n : _REC * n + 5 * n].reshape(1, n, _REC)
        tail = 5 * n + _REC * n
        vec = buf[tail : tail + 4 * n].reshape(2, 1, n, 2)  # ε, ε̇
        tm = buf[tail + 4 * n : tail + 8 * n].reshape(4, 1, n)
        g = buf[tail + 8 * n : tail + 8 * n + 6].reshape(1, 6)
        targets = FormationTargets(
            rec[..., 15:17], rec[..., 17:19], rec[..., 19:21], rec[..., 21:23], rec[..., 23:25], rec[..., 25:27],
            g[:, 0:2], g[:, 2], g[:, 3], g[:, 4:6],
        )  # fmt: skip
        errors = FormationErrors(
            rec[..., 5:7], rec[..., 7:9], rec[..., 9:11], rec[..., 11:13], vec[0], vec[1], rec[..., 13:15]
        )
        count = np.array([steps], dtype=np.int64)
        eng.robot_state = buf[: 5 * n].reshape(1, n, 5)
        eng.step_count[0] = steps
        out = self._result_type(
            obs.reshape(1, n, OBS_DIM), tm[0], np.zeros(1, dtype=bool), count >= self.max_steps,
            np.zeros(1, dtype=np.int64), RewardTerms(tm[0], tm[1], tm[2], tm[3], np.zeros((1, n))),
            rec[..., 0:2], rec[..., 2:5], targets, errors, count * eng.config.control_dt,
        )  # fmt: skip
        eng._last = out
        return out


#: entries of one robot's record in the buffer of :meth:`ScalarStep._step`: torque 2, λ 3, e, ė, c e, d/dt (c e),
#: q̇ 2 each, the formation row 12 (q, q̇, q̈, c, ċ, c̈ of its target), the body frame 10 (cos θ, sin θ, e, ė,
#: q̇^d, q̈^d forward and lateral)
_REC = 37


def _layout_size(n: int) -> int:
    """Doubles in the buffer: states 5n, records, ε and ε̇ 2n each, reward terms 4n, the formation's row 6, the time
    fraction."""
    return 5 * n + _REC * n + 8 * n + 7


def _gather(n: int) -> np.ndarray:
    """Where each observation entry ``(N·OBS_DIM,)`` lies in the float64 buffer of :meth:`ScalarStep._step`."""
    tail = 5 * n + _REC * n
    sync, sync_dot, env, frac = tail, tail + 2 * n, tail + 8 * n, tail + 8 * n + 6
    index = np.empty((n, OBS_DIM), dtype=np.intp)
    for i in range(n):
        j = (i - 1) % n
        R, B = 5 * n + _REC * i + 15, 5 * n + _REC * i + 27
        index[i] = [
            5 * i + 3, 5 * i + 4, B, B + 1, B + 2, B + 3, B + 4, B + 5,
            sync + 2 * i, sync + 2 * i + 1, sync + 2 * j, sync + 2 * j + 1,
            sync_dot + 2 * i, sync_dot + 2 * i + 1, sync_dot + 2 * j, sync_dot + 2 * j + 1,
            B + 6, B + 7, B + 8, B + 9, R + 6, R + 7, R + 8, R + 9, R + 10, R + 11,
            env + 2, env + 3, frac,
        ]  # fmt: skip
    return index.reshape(-1)
