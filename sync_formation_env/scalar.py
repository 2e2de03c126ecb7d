"""The single-environment scalar path: one engine step of ``B = 1`` in Python floats.

At ``B = 1`` every array of a step holds a handful of numbers, and even the fused numpy calls of
:mod:`~sync_formation_env.fastpath` cost more in their fixed overhead than the arithmetic. For one
environment with no option but the disturbance events, the RK4 integrator and a tabulated formation, the
:class:`~sync_formation_env.engine.Engine` therefore computes a step's physics, errors, observation,
reward and Lagrange multipliers robot by robot in Python floats (:class:`ScalarStep`) and hands the
results out as views of one new array.

Python floats are IEEE doubles, and every operation here is the same operation on the same operands,
in the same order, as :mod:`~sync_formation_env.fastpath` (which equals the reference kernels), so the
numbers are equal bit for bit, with one condition: ``math.sin``, ``math.cos`` and ``math.expm1`` must give
what numpy's ufuncs give. That holds where numpy's float64 loops call the C library (as on CPUs without
AVX-512), not necessarily where it uses SIMD kernels of its own; :func:`scalar_math_agrees` compares the two on
a fixed probe of values once per process, and the engine takes this path only where they agree.

A step that this path does not compute is handed back: :meth:`ScalarStep.step` returns ``None`` having changed
nothing, and the engine computes the step on the numpy path (the same numbers, and the reference's handling).
That is a step in which anything is not finite or would overflow float32, one in which an error leaves its
bound (the episode ends), one with an action that is not finite (the engine raises), and one within two physics
steps of a drawn disturbance event (:mod:`~sync_formation_env.events`: its hooks act there and nowhere else).
"""

from __future__ import annotations

import math
import struct
from functools import cache
from typing import TYPE_CHECKING

import numpy as np

from .errors import FormationErrors
from .events import EventOption
from .fastpath import RowParams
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
    """The per-robot parameters of the scalar step as Python floats, from the engine's rows: for robot ``i``,
    ``robot[i] = (r·m_eff, r·I_eff, b, m, I_w, r, nominal)``, ``nominal`` the velocity loop's nominal ``m_eff``,
    ``I_eff``, ``b`` and ``r/2`` (``None`` without the velocity interface)."""

    def __init__(self, engine: Engine, rows: RowParams) -> None:
        p, n = engine.params, engine.n_robots
        self.rows = rows  # the RowParams these were read from (the engine rebuilds it when the parameters change)
        nominal: list = [None] * n
        if engine.nominal_params is not None:
            nominal = list(zip(rows.nom_mass.tolist(), rows.nom_inertia.tolist(), rows.nom_b.tolist(),
                               rows.nom_half_r.tolist(), strict=True))  # fmt: skip
        per_robot = (rows.den_v, rows.den_w, rows.b, p.m, p.wheel_inertia, p.r)
        self.robot = list(zip(*(np.reshape(x, n).tolist() for x in per_robot), nominal, strict=True))


def _per_component(x: float | np.ndarray) -> tuple[float, float]:
    """An action bound or scale (a number, or one per action component) as two floats."""
    arr = np.broadcast_to(np.asarray(x, dtype=float), (2,))
    return float(arr[0]), float(arr[1])


class ScalarStep:
    """:meth:`Engine.step <sync_formation_env.engine.Engine.step>` of one environment in Python floats.

    :param engine: an engine with ``batch_size == 1``, no option but the disturbance events, the RK4 integrator
        and a :class:`~sync_formation_env.fastpath.FormationTable` (:meth:`applies`).
    :param result: the engine's :class:`~sync_formation_env.engine.StepResult` (passed in: the engine imports
        this module).
    """

    def __init__(self, engine: Engine, result: type[StepResult]) -> None:
        if not self.applies(engine):
            raise ValueError(
                "ScalarStep needs one RK4 environment with no option but events and a tabulated "
                "formation (see applies())"
            )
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
        self.control_dt = float(cfg.control_dt)  # Engine.time: step_count · control_dt (int64 · float64: the same)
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
        #: the disturbance events, if any: a control step near one of them is handed to the numpy path
        self.events: EventOption | None = next(iter(engine.options), None)  # type: ignore[assignment]
        self._margin = 2.0 * self.dt
        self.table = engine._table
        #: the observation's entries in the step's float64 buffer
        self.gather = _gather(self.n)
        self.order = _field_order(self.n)
        self.size = _layout_size(self.n)
        self.packer = struct.Struct(f"={self.size}d")

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        del state["packer"]  # a struct.Struct does not pickle: rebuilt from the size
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self.packer = struct.Struct(f"={self.size}d")

    @staticmethod
    def applies(engine: Engine) -> bool:
        """Whether ``engine`` can take the scalar path (one environment, plain or with disturbance events only,
        tabulated) on this CPU."""
        return (
            engine.batch_size == 1
            and engine.fast_path
            and all(type(o) is EventOption for o in engine.options)  # events: only the steps none acts in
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
        """One step under the action ``(1, N, 2)`` (float64); ``None`` (the engine unchanged) when the step is one
        this path hands back (see the module's docstring: a non-finite action or step, an episode's end, an event)."""
        try:
            return self._step(action)
        except (ArithmeticError, ValueError):  # e.g. math.sin(inf): the numpy path computes and reports it
            return None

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

    def _near_event(self, t0: float) -> bool:
        """Whether a drawn event may act during the control step that starts at ``t0`` (its physics steps at
        ``t0 + s·dt``): its window ``[start, max(end, start + dt)]`` comes within two physics steps of the control
        step's. Such a step goes through the events' hooks on the numpy path; in every other step they do nothing
        (no force, no torque limit, no change of λ1), so the plain step here is the same step."""
        lo, hi = t0 - self._margin, t0 + self.control_dt + self._margin
        for kind, _, start, end, _, _ in self.events._table[0].tolist():  # type: ignore[union-attr]
            if kind != 0 and start <= hi and max(end, start + self.dt) >= lo:
                return True
        return False

    def _rows(self, steps: int) -> tuple[list[list[float]], list[float]]:
        """The formation table's rows at control step ``steps`` as Python floats."""
        index, row = divmod(steps, self.table.BLOCK)
        robot, env = self.table._block(index)
        return robot[row].tolist(), env[row].tolist()

    def _step(self, action: np.ndarray) -> StepResult | None:
        """The step's physics (clipping, torque saturation or the velocity loop, RK4 over the frame skip) and
        evaluation, robot by robot; the buffer's layout is :func:`_record_layout`'s."""
        eng, n = self.engine, self.n
        steps = int(eng.step_count[0]) + 1
        if self.events is not None and self._near_event((steps - 1) * self.control_dt):
            return None
        params = self._robot_params().robot
        actions, states = action.tolist()[0], eng.robot_state.tolist()[0]
        rows, env_row = self._rows(steps)
        (lo0, lo1), (hi0, hi1), (sc0, sc1) = self.low, self.high, self.scale
        dt, lim, skip, velocity = self.dt, self.limit, self.frame_skip, self.velocity
        h, sixth = 0.5 * dt, dt / 6.0
        cos, sin = math.cos, math.sin
        ref = self.tau_ref
        values: list[float] = []
        ce, pos_sq, effort_sq = [], [], []
        for i in range(n):
            den_v, den_w, b, m, iw, r, nominal = params[i]
            a0, a1 = actions[i]
            if not math.isfinite(a0 + a1):  # the engine's check_action raises (an infinity would be clipped here)
                return None
            # np.minimum(np.maximum(a, low), high) * scale: the same value for a finite a
            c0 = (lo0 if a0 < lo0 else hi0 if a0 > hi0 else a0) * sc0
            c1 = (lo1 if a1 < lo1 else hi1 if a1 > hi1 else a1) * sc1
            x, y, th, v, w = states[i]
            if not velocity:  # dynamics.saturate
                tr = -lim if c0 < -lim else lim if c0 > lim else c0
                tl = -lim if c1 < -lim else lim if c1 > lim else c1
                vd, wd = (tr + tl) / den_v, ((tr - tl) * b) / den_w
            for _ in range(skip):  # fastpath.rk4_rows
                if velocity:
                    tr, tl = self._velocity_loop(c0, c1, v, w, nominal)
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
            # fastpath.evaluate and fastpath.lagrange_multipliers
            R = rows[i]
            c, s = cos(th), sin(th)
            qdx, qdy = c * v, s * v
            ex, ey = R[0] - x, R[1] - y
            edx, edy = R[2] - qdx, R[3] - qdy
            cex, cey = R[6] * ex, R[7] * ey
            cedx, cedy = R[6] * edx + R[8] * ex, R[7] * edy + R[9] * ey
            ms, bw = -s, b * wd
            ur, ul = tr / ref, tl / ref
            values += (
                x, y, th, v, w, tr, tl, (m * v) * w, (tr - ((vd + bw) * iw) / r) / r, (tl - ((vd - bw) * iw) / r) / r,
                ex, ey, edx, edy, cex, cey, cedx, cedy, qdx, qdy, *R,
                c, s, ex * c + ey * s, ex * ms + ey * c, edx * c + edy * s, edx * ms + edy * c,
                R[2] * c + R[3] * s, R[2] * ms + R[3] * c, R[4] * c + R[5] * s, R[4] * ms + R[5] * c,
            )  # fmt: skip
            ce.append((cex, cey, cedx, cedy))
            pos_sq.append(ex * ex + ey * ey)
            effort_sq.append(0.5 * (ur * ur + ul * ul))
        if math.sqrt(max(pos_sq)) > self.bound:  # = max ‖e_i‖ (a correctly rounded sqrt is monotone)
            return None  # an error beyond its bound ends the episode: the numpy path's handling
        sync, sync_dot = [], []  # ε_i = c_i e_i − c_{i+1} e_{i+1} and its rate (errors._minus_next)
        for i in range(n):
            own, nxt = ce[i], ce[i + 1 - n]
            sync += (own[0] - nxt[0], own[1] - nxt[1])
            sync_dot += (own[2] - nxt[2], own[3] - nxt[3])
        sync_sq = [sync[2 * i] * sync[2 * i] + sync[2 * i + 1] * sync[2 * i + 1] for i in range(n)]
        values += sync
        values += sync_dot
        values += self._reward(pos_sq, sync_sq, effort_sq)
        values += env_row
        values.append(min(steps / self.max_steps, 1.0))  # the time fraction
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
        """Hand the step's numbers out as views of one new array and advance the engine; ``None`` (the engine
        unchanged) unless every entry is finite and within float32's range."""
        eng, n = self.engine, self.n
        raw = np.empty(self.size)
        self.packer.pack_into(raw, 0, *values)  # the doubles' bytes, exactly
        # every entry finite and below 1e38 (float32 holds them): the largest |entry| is NaN if one is NaN (a state
        # that large is handed on too: the numpy path gives it the same numbers)
        if not np.maximum.reduce(np.abs(raw)) < _BOUND:
            return None
        obs = raw[self.gather].astype(np.float32)
        out = raw[self.order]  # the fields one after another (_field_order)
        torque, e, e_dot, ce, ce_dot, sync, sync_dot, q_dot, q, q1, q2, c, c1, c2 = out[: 28 * n].reshape(14, 1, n, 2)
        total, position, sync_term, effort = out[36 * n : 40 * n].reshape(4, 1, n)
        g = out[40 * n :].reshape(1, 6)
        eng.robot_state = out[28 * n : 33 * n].reshape(1, n, 5)
        eng.step_count[0] = steps
        result = self._result_type(
            obs, total, np.zeros(1, dtype=bool), np.array([steps >= self.max_steps]), np.zeros(1, dtype=np.int64),
            RewardTerms(total, position, sync_term, effort, np.zeros((1, n))), torque,
            out[33 * n : 36 * n].reshape(1, n, 3),
            FormationTargets(q, q1, q2, c, c1, c2, g[:, 0:2], g[:, 2], g[:, 3], g[:, 4:6]),
            FormationErrors(e, e_dot, ce, ce_dot, sync, sync_dot, q_dot), np.array([steps * self.control_dt]),
        )  # fmt: skip
        eng._last = result
        return result


#: the bound on the buffer's entries (float32's largest is 3.4e38)
_BOUND = 1e38
#: one robot's record in the buffer of :meth:`ScalarStep._step`: name -> (offset, length)
_RECORD = {
    "state": (0, 5), "torque": (5, 2), "lagrange": (7, 3), "e": (10, 2), "e_dot": (12, 2), "ce": (14, 2),
    "ce_dot": (16, 2), "q_dot": (18, 2), "row": (20, 12), "trig": (32, 2), "body": (34, 8),
}  # fmt: skip
_REC = sum(size for _, size in _RECORD.values())  # 42


def _tail(n: int) -> dict[str, tuple[int, int]]:
    """What follows the ``n`` records: name -> (offset, length)."""
    t = _REC * n
    return {"sync": (t, 2 * n), "sync_dot": (t + 2 * n, 2 * n), "terms": (t + 4 * n, 4 * n),
            "env": (t + 8 * n, 6), "frac": (t + 8 * n + 6, 1)}  # fmt: skip


def _layout_size(n: int) -> int:
    """Doubles in the buffer of :meth:`ScalarStep._step`: ``n`` records of :data:`_REC`, then :func:`_tail`."""
    return _tail(n)["frac"][0] + 1


def _field_order(n: int) -> np.ndarray:
    """The buffer's entries field by field ``(40n + 6,)``: torque, the errors' seven vectors and the formation's six
    (``(14, 1, n, 2)``), the states ``5n``, λ ``3n``, the reward terms ``4n``, the formation's environment row 6."""

    def field(name: str, lo: int = 0, hi: int | None = None) -> list[int]:
        off, size = _RECORD[name]
        hi = size if hi is None else hi
        return [_REC * i + off + k for i in range(n) for k in range(lo, hi)]

    tail = _tail(n)

    def span(name: str) -> list[int]:
        off, size = tail[name]
        return list(range(off, off + size))

    order = field("torque") + field("e") + field("e_dot") + field("ce") + field("ce_dot") + span("sync")
    order += span("sync_dot") + field("q_dot")
    order += [x for k in range(0, 12, 2) for x in field("row", k, k + 2)]  # q, q̇, q̈, c, ċ, c̈ of the targets
    order += field("state") + field("lagrange") + span("terms") + span("env")
    return np.array(order, dtype=np.intp)


def _gather(n: int) -> np.ndarray:
    """Where each observation entry ``(1, N, OBS_DIM)`` lies in the buffer of :meth:`ScalarStep._step`."""
    tail = _tail(n)
    sync, sync_dot, env, frac = tail["sync"][0], tail["sync_dot"][0], tail["env"][0], tail["frac"][0]
    index = np.empty((1, n, OBS_DIM), dtype=np.intp)
    for i in range(n):
        j = (i - 1) % n
        base = _REC * i
        S, R, C, B = base, base + _RECORD["row"][0], base + _RECORD["trig"][0], base + _RECORD["body"][0]
        index[0, i] = [
            S + 3, S + 4, C, C + 1, B, B + 1, B + 2, B + 3,
            sync + 2 * i, sync + 2 * i + 1, sync + 2 * j, sync + 2 * j + 1,
            sync_dot + 2 * i, sync_dot + 2 * i + 1, sync_dot + 2 * j, sync_dot + 2 * j + 1,
            B + 4, B + 5, B + 6, B + 7, R + 6, R + 7, R + 8, R + 9, R + 10, R + 11,
            env + 2, env + 3, frac,
        ]  # fmt: skip
    return index
