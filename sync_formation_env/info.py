"""The per-robot ``info`` entries, defined once for the PettingZoo environment and :class:`BatchedEnv`.

Every entry is a number or a numeric array (float64, or int / bool where said), with the **same keys
at reset and at every step, for every agent and every preset**: tensor-based multi-agent libraries
build their info specification from the reset info and stack every entry into a tensor.
:data:`INFO_KEYS` is the table (name -> per-robot shape, unit, meaning); the Info table of docs/environment.md is
checked against it. The PettingZoo environment gives each agent its row (``info[agent][key]``, a
Python ``float`` / ``int`` / ``bool`` for the scalar entries); :class:`~sync_formation_env.vector.BatchedEnv`
returns the batched arrays, ``(B, N, k)`` per robot and ``(B,)`` for the per-environment entries.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .dynamics import THETA, V
from .engine import TERMINATION_REASONS, Engine, StepResult
from .events import MAX_EVENTS, active_events, events_of
from .randomisation import RANDOMISED_FIELDS

__all__ = [
    "INFO_KEYS", "ROBOT_PARAM_NAMES", "PARAM_FACTOR_NAMES", "PER_ENV_KEYS", "TERMINATION_REASONS",
    "batched_infos", "robot_param_arrays", "agent_infos", "AgentInfoBuilder",
]  # fmt: skip

#: the columns of ``info["robot_params"]``: the robot's actual parameters (after domain randomisation)
ROBOT_PARAM_NAMES: tuple[str, ...] = ("mass", "inertia", "wheel_radius", "half_axle", "wheel_inertia")
#: the columns of ``info["param_factors"]``: the factors drawn at reset (1 without randomisation)
PARAM_FACTOR_NAMES: tuple[str, ...] = tuple(RANDOMISED_FIELDS)

#: name -> (per-robot shape, unit, meaning). ``()`` is a scalar.
INFO_KEYS: dict[str, tuple[tuple[int, ...], str, str]] = {
    "pose": ((3,), "m, m, rad", "x, y, θ"),
    "velocity": ((2,), "m/s, rad/s", "v, ω"),
    "wheel_torque": ((2,), "N·m", "τ_R, τ_L actually applied (last physics step)"),
    "position_error": ((2,), "m", "e_i = q_i^d − q_i (world frame)"),
    "sync_error": ((2,), "m", "ε_i = c_i e_i − c_{i+1} e_{i+1} (true, not as observed)"),
    "desired_position": ((2,), "m", "q_i^d"),
    "lagrange_multipliers": ((3,), "N", "λ1 lateral, λ2 / λ3 right / left traction"),
    "reward_position": ((), "–", "−w_pos ‖e_i‖²"),
    "reward_sync": ((), "–", "−w_sync · ½(‖ε_i‖² + ‖ε_{i−1}‖²)"),
    "reward_effort": ((), "–", "−w_eff · ½‖τ_i / τ_ref‖²"),
    "lateral_velocity": ((), "m/s", "skid speed (0 unless `slip` is set)"),
    "slipping": ((), "bool", "the friction limit was reached during the step"),
    "robot_params": ((5,), "kg, kg·m², m, m, kg·m²", "actual m, I, r, b, I_w (`ROBOT_PARAM_NAMES`)"),
    "param_factors": ((4,), "–", "drawn factors on mass, inertia, wheel radius, half axle (`PARAM_FACTOR_NAMES`)"),
    "event": ((), "int", "the event acting on the robot during the step: 0 none, 1 held back, 2 wheel fault, 3 kick, "
              "4 frozen (`events.EVENT_CODES`)"),
    "events": ((MAX_EVENTS, 6), "–, –, s, s, N / – / N·s, –",
               "the episode's drawn events, the same for every robot: kind code, robot, start, end, magnitude, "
               "detail (`events.EVENT_COLUMNS`; rows of zeros: none)"),
    "time": ((), "s", "time of the environment (per environment)"),
    "termination_reason": ((), "int", "0 running / horizon, 1 error bound, 2 non-finite (`TERMINATION_REASONS`)"),
}
#: the entries that belong to the environment, not to one robot: ``(B,)`` in :class:`BatchedEnv`
PER_ENV_KEYS = ("time", "termination_reason")


def robot_param_arrays(engine: Engine) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fresh read-only ``(B, N, 5)`` robot parameters, ``(B, N, 4)`` drawn factors and ``(B, N, MAX_EVENTS, 6)``
    drawn events of ``engine``.

    They change only at a reset: callers build them after each reset and reuse them while stepping.
    """
    p = engine.params
    params = np.stack([p.m, p.inertia, p.r, p.b, p.wheel_inertia], axis=-1)
    factors = np.stack([engine.param_factors[k] for k in PARAM_FACTOR_NAMES], axis=-1)
    table = events_of(engine)
    events = np.broadcast_to(table[:, None], (table.shape[0], engine.n_robots, *table.shape[1:]))
    params.flags.writeable = False
    factors.flags.writeable = False
    return params, factors, events


def batched_infos(
    engine: Engine,
    res: StepResult,
    state: np.ndarray,
    params: np.ndarray,
    factors: np.ndarray,
    lateral_velocity: np.ndarray | None = None,
    slipping: np.ndarray | None = None,
    *,
    events: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """Every :data:`INFO_KEYS` entry for all ``B`` environments (arrays of the engine, not copied): the one
    builder of the info of both faces, the PettingZoo environment and :class:`BatchedEnv`.

    :param engine: the engine that produced ``res`` (for its lateral channel).
    :param res: the step's (or reset's) result.
    :param state: the robot state ``(B, N, 5)`` the entries describe (before an auto-reset overwrote it).
    :param params: ``(B, N, 5)`` from :func:`robot_param_arrays`.
    :param factors: ``(B, N, 4)`` from :func:`robot_param_arrays`.
    :param lateral_velocity: ``(B, N)`` lateral velocities the entries describe (default: the engine's).
    :param slipping: ``(B, N)`` skid flags the entries describe (default: the engine's).
    :param events: ``(B, N, MAX_EVENTS, 6)`` from :func:`robot_param_arrays` (default: the engine's current ones).
    """
    if events is None:
        events = robot_param_arrays(engine)[2]
    if engine.config.events.enabled:
        code = active_events(events[:, 0], res.time, engine.config.control_dt, engine.n_robots)
    else:  # no events: nothing to look up at every step
        code = np.zeros(res.reward.shape, dtype=np.int64)
    return {
        "pose": state[..., : THETA + 1],
        "velocity": state[..., V : V + 2],
        "wheel_torque": res.torque,
        "position_error": res.errors.e,
        "sync_error": res.errors.sync,
        "desired_position": res.targets.q,
        "lagrange_multipliers": res.lagrange,
        "reward_position": res.reward_terms.position,
        "reward_sync": res.reward_terms.sync,
        "reward_effort": res.reward_terms.effort,
        "lateral_velocity": engine.lateral_velocity if lateral_velocity is None else lateral_velocity,
        "slipping": engine.slipping if slipping is None else slipping,
        "robot_params": params,
        "param_factors": factors,
        "event": code,
        "events": events,
        "time": res.time,
        "termination_reason": res.reason,
    }




def agent_infos(batched: dict[str, np.ndarray], agents: list[str], index: dict[str, int]) -> dict[str, dict[str, Any]]:
    """Split environment 0 of :func:`batched_infos` into one dict per agent (arrays copied once per key).

    Array entries become the agent's row of a fresh, writable copy (the batched ``robot_params``,
    ``param_factors`` and ``events`` are read-only and shared: tensor libraries warn on non-writable arrays);
    scalar entries Python numbers.
    """
    rows: list[tuple[str, list]] = []
    for k, v in batched.items():
        if k in PER_ENV_KEYS:
            continue
        x = v[0]
        rows.append((k, x.tolist() if x.ndim == 1 else list(x.copy())))  # rows of one C-ordered copy per key
    per_env = {k: batched[k][0].item() for k in PER_ENV_KEYS}
    out = {}
    for a in agents:
        i = index[a]
        info = {k: r[i] for k, r in rows}
        info.update(per_env)
        out[a] = info
    return out


class AgentInfoBuilder:
    """The PettingZoo environment's per-agent info dicts of one episode, cheaply: the same keys in the same order,
    values, types and flags as :func:`agent_infos` of :func:`batched_infos` (``tests/test_info_contract.py``,
    ``tests/test_env_api.py``).

    Built after each reset: the robot parameters, drawn factors and events are fixed within an episode and
    flattened once into the columns of one array. Each call makes **one** fresh float64 buffer ``(N, 43)``
    (the step's pose, velocity, torques, errors, targets and multipliers beside those constant columns, one
    ``np.concatenate``), and every array entry of every agent is a writable view of its own part of that
    buffer: a new buffer each step, so a user's change to one entry touches nothing else. The scalar entries
    come from one ``tolist()`` per key, each agent's dict from one dict display. At ``B = 1`` the cost is
    the number of Python objects made (a numpy view costs about as much as a small copy): 40 arrays, 4 dicts.

    Falls back to :func:`agent_infos` where the buffer would not hold the same values: the live agents not
    all of ``possible_agents`` in order, or arrays that are not float64.

    :param engine: a ``B = 1`` engine, just reset.
    :param agents: the agents, in robot order (``possible_agents``).
    :param params: ``(1, N, 5)`` from :func:`robot_param_arrays` (of this reset).
    :param factors: ``(1, N, 4)`` likewise.
    :param events: ``(1, N, MAX_EVENTS, 6)`` likewise.
    """

    #: the buffer's columns: key -> (first, last + 1); ``events`` is the rest, viewed as ``(MAX_EVENTS, 6)``
    COLUMNS: dict[str, tuple[int, int]] = {
        "pose": (0, 3), "velocity": (3, 5), "wheel_torque": (5, 7), "position_error": (7, 9), "sync_error": (9, 11),
        "desired_position": (11, 13), "lagrange_multipliers": (13, 16), "robot_params": (16, 21),
        "param_factors": (21, 25), "events": (25, 25 + 6 * MAX_EVENTS),
    }  # fmt: skip

    def __init__(
        self, engine: Engine, agents: list[str], params: np.ndarray, factors: np.ndarray, events: np.ndarray
    ) -> None:
        self.engine = engine
        self.agents = list(agents)
        self._params, self._factors, self._events = params, factors, events
        n = engine.n_robots
        self._const = np.concatenate([params[0], factors[0], events[0].reshape(n, -1)], axis=1)
        self._no_event = [0] * n
        last = engine.last
        arrays = (params, factors, events, engine.robot_state, last.torque, last.errors.e, last.errors.sync,
                  last.targets.q, last.lagrange)  # fmt: skip
        #: whether the one float64 buffer holds every array entry as it is (else the general agent_infos)
        self._one_buffer = all(x.dtype == np.float64 for x in arrays) and engine.robot_state.shape[-1] == 5

    def __call__(self, res: StepResult, live: list[str]) -> dict[str, dict[str, Any]]:
        """The info dicts of ``live`` (the environment's live agents) for the step (or reset) ``res``."""
        engine = self.engine
        if live != self.agents or not self._one_buffer:
            batched = batched_infos(engine, res, engine.robot_state, self._params, self._factors, events=self._events)
            return agent_infos(batched, live, {a: i for i, a in enumerate(self.agents)})
        # x, y, θ, v, ω of the state are pose and velocity; the column layout is COLUMNS
        buf = np.concatenate((engine.robot_state[0], res.torque[0], res.errors.e[0], res.errors.sync[0],
                              res.targets.q[0], res.lagrange[0], self._const), axis=1)  # fmt: skip
        n = buf.shape[0]
        events = buf[:, 25:].reshape(n, MAX_EVENTS, 6)
        terms = res.reward_terms
        position, sync, effort = terms.position[0].tolist(), terms.sync[0].tolist(), terms.effort[0].tolist()
        lateral, slipping = engine.lateral_velocity[0].tolist(), engine.slipping[0].tolist()
        if engine.config.events.enabled:
            code = active_events(self._events[:, 0], res.time, engine.config.control_dt, n)[0].tolist()
        else:
            code = self._no_event
        time, reason = res.time.item(), res.reason.item()
        out = {}
        for i, agent in enumerate(self.agents):
            r = buf[i]
            out[agent] = {
                "pose": r[0:3], "velocity": r[3:5], "wheel_torque": r[5:7], "position_error": r[7:9],
                "sync_error": r[9:11], "desired_position": r[11:13], "lagrange_multipliers": r[13:16],
                "reward_position": position[i], "reward_sync": sync[i], "reward_effort": effort[i],
                "lateral_velocity": lateral[i], "slipping": slipping[i], "robot_params": r[16:21],
                "param_factors": r[21:25], "event": code[i], "events": events[i], "time": time,
                "termination_reason": reason,
            }  # fmt: skip
        return out
