"""The batched stepping engine: one implementation of the physics, formation, errors, observations
and rewards, for ``B`` environments of ``N`` robots at once (batch axis first).

The PettingZoo environment is ``B = 1``; vectorised training and evaluation use larger ``B``.
Every random draw comes from the ``numpy.random.Generator`` of the environment concerned: the one
passed to ``reset`` is kept and also feeds the draws made while stepping (measurement noise, message
drops), so ``B`` batched environments equal ``B`` separate runs bit for bit under every option.

Domain randomisation (:mod:`randomisation`) redraws the robots' parameters at reset. The other
robustness options (:mod:`actuators`, :mod:`disturbances`, :mod:`slip`, :mod:`sensing`) are plug-ins
(:mod:`sync_formation_env.options`): the engine loops over the hooks of the enabled ones and names none
of them; with all of them off it takes the plain path, as fast as without the interface.

Small batches (``B·N <=`` :data:`~sync_formation_env.fastpath.FAST_PATH_MAX_ROBOTS`, e.g. one PettingZoo
environment) take the small-batch fast path (:mod:`~sync_formation_env.fastpath`): the same numbers bit
for bit in fewer, fused numpy calls. The engine chooses it; larger batches use the reference kernels.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from . import dynamics, fastpath
from .config import EnvConfig, is_normalised
from .errors import FormationErrors, compute_errors
from .formation import FormationTargets, evaluate_formation
from .observation import build_observation, build_state, observation_bounds, state_bounds
from .options import (
    HOOKS,
    OBSERVATION_HOOKS,
    PHYSICS_HOOKS,
    EngineOption,
    ObservationView,
    PhysicsStep,
    build_options,
    overridden_hooks,
)
from .randomisation import RANDOMISED_FIELDS, field_scales, sample_scales
from .reward import RewardTerms, compute_reward, termination_penalty, worst_reward_where_non_finite
from .scalar import ScalarStep
from .velocity import velocity_loop_torque

__all__ = ["Engine", "StepResult", "TERMINATION_REASONS", "action_box"]

#: ``StepResult.reason`` codes: index -> text reported in ``info["termination_reason"]``.
#: ``"non_finite_state"``: the physical state became NaN/inf; ``"observation_overflow"``: the state is
#: finite but an observation entry overflowed float32 (so the policy could not be shown it).
TERMINATION_REASONS = ("", "position_error_bound", "non_finite_state", "observation_overflow")
_REASON_ERROR, _REASON_NONFINITE, _REASON_OBS_OVERFLOW = 1, 2, 3
_OBS_CLAMP = 1e6  # non-finite observation entries (only after such a termination) are clamped to ±this


#: arrays of at most this many entries are summed as a Python list (:func:`_finite_sum`): cheaper than a numpy reduction
_SMALL_SUM = 32


def _finite_sum(x: np.ndarray) -> bool:
    """Whether the sum of all entries of ``x`` is finite, which proves every entry finite (a NaN or an infinity
    makes any sum non-finite; a sum that overflows is a false alarm the callers check entry by entry). A small
    array is summed as a Python list (half the cost of the fixed overhead of a numpy reduction here)."""
    flat = x.reshape(-1)
    if flat.size <= _SMALL_SUM:
        return math.isfinite(sum(flat.tolist()))
    return math.isfinite(np.add.reduce(flat))


def _finite_per_env(x: np.ndarray) -> np.ndarray:
    """``(B,)``: whether each environment's entries of ``x`` ``(B, ...)`` are all finite.

    Fast path: a finite sum of all entries proves that every entry is finite (a NaN or an infinity
    makes the sum non-finite); only when it is not (a non-finite entry, or a finite overflow) are
    the environments checked one by one.
    """
    if np.isfinite(np.add.reduce(x.reshape(-1))):
        return np.ones(x.shape[0], dtype=bool)
    return np.all(np.isfinite(x.reshape(x.shape[0], -1)), axis=1)


def action_box(config: EnvConfig) -> tuple[float | np.ndarray, float | np.ndarray, float | np.ndarray]:
    """``(low, high, scale)`` of the per-robot action: the action is clipped to ``[low, high]`` and
    multiplied by ``scale`` to give wheel torques [N·m] or ``(v [m/s], ω [rad/s])`` commands."""
    if config.action_interface == "velocity":
        limits = np.array(config.velocity_loop.limits(config.robot))
        if is_normalised(config.action_mode):
            return -np.ones(2), np.ones(2), limits
        return -limits, limits, np.ones(2)
    if is_normalised(config.action_mode):
        return -1.0, 1.0, config.torque_limit
    return -config.torque_limit, config.torque_limit, 1.0


def _splice(full: tuple, ids: np.ndarray, rows: tuple) -> tuple:
    """A copy of the (nested) result ``full`` with rows ``ids`` replaced by ``rows``; ``full`` is left as it was
    (its arrays may have been handed out in infos)."""
    out = []
    for a, r in zip(full, rows, strict=True):
        if isinstance(a, tuple):
            out.append(_splice(a, ids, r))
        else:
            b = np.array(a, copy=True)
            b[ids] = r
            out.append(b)
    return type(full)(*out)


class StepResult(NamedTuple):
    """Everything one engine step produces. Shapes: ``(B, N, ...)`` per robot, ``(B,)`` per environment."""

    obs: np.ndarray  #: (B, N, OBS_DIM) float32
    reward: np.ndarray  #: (B, N)
    terminated: np.ndarray  #: (B,) bool
    truncated: np.ndarray  #: (B,) bool
    reason: np.ndarray  #: (B,) int, index into TERMINATION_REASONS
    reward_terms: RewardTerms  #: weighted terms, (B, N) each
    torque: np.ndarray  #: (B, N, 2) torques actually applied [N·m]
    lagrange: np.ndarray  #: (B, N, 3) λ1, λ2, λ3 [N]
    targets: FormationTargets
    errors: FormationErrors
    time: np.ndarray  #: (B,) [s]


class Engine:
    """``B`` environments of ``N`` robots stepped together.

    :param config: the environment settings (shared by all ``B`` environments).
    :param batch_size: ``B`` (>= 1).
    :param fast_path: ``None`` (default): the engine takes the small-batch fast path
        (:mod:`~sync_formation_env.fastpath`) when ``B·N <=`` :data:`~sync_formation_env.fastpath.FAST_PATH_MAX_ROBOTS`;
        ``False``: always the reference kernels; ``True``: the fast path at any ``B`` (both give the same
        numbers bit for bit; the choice is only speed, and is for tests and measurements).
    :param scalar_path: ``None`` (default): one environment (``B = 1``, no option but the disturbance events, RK4,
        a built-in formation) is stepped in Python floats (:mod:`~sync_formation_env.scalar`) where this CPU's math
        functions equal numpy's; ``False``: never; ``True``: required (a ``ValueError`` where it does not apply).
        The same numbers.

    Arrays kept per environment (batch axis first): ``robot_state`` ``(B, N, 5)``, ``params`` (the
    actual, possibly randomised, robot parameters, each ``(B, N)``), ``param_factors`` (the drawn
    factors, each ``(B, N)``), ``lateral_velocity`` and ``slipping`` ``(B, N)`` (the lateral channel:
    zero unless an option moves the robots sideways), ``measured_state`` ``(B, N, 5)`` (what the robots
    measured: ``robot_state`` unless an option measures), ``step_count`` ``(B,)``; ``options``: the enabled
    :class:`~sync_formation_env.options.EngineOption` of each robustness option, in config field order.
    """

    def __init__(
        self, config: EnvConfig, batch_size: int = 1, *, fast_path: bool | None = None, scalar_path: bool | None = None
    ) -> None:
        if isinstance(batch_size, bool) or not isinstance(batch_size, int) or batch_size < 1:
            raise ValueError(f"batch_size must be an integer >= 1, got {batch_size!r}")
        for name, flag in (("fast_path", fast_path), ("scalar_path", scalar_path)):
            if flag is not None and not isinstance(flag, bool):
                raise ValueError(f"{name} must be None (automatic), True or False, got {flag!r}")
        self.config = config
        self.batch_size = batch_size
        self.n_robots = config.n_robots
        self.phi = config.formation.resolve_phi(config.n_robots)
        self.params = config.robot.broadcast(batch_size, config.n_robots)
        self.obs_low, self.obs_high = observation_bounds(config.formation.power.bounds())
        self.state_low, self.state_high = state_bounds(config.n_robots, config.formation.power.bounds())
        self.action_low, self.action_high, self.action_scale = action_box(config)
        self._velocity = config.action_interface == "velocity"
        #: the nominal robot parameters ``(B, N)`` the velocity loop's firmware works with
        self.nominal_params = config.robot.broadcast(batch_size, config.n_robots) if self._velocity else None
        self.robot_state = np.zeros((batch_size, config.n_robots, dynamics.STATE_DIM))
        self.step_count = np.zeros(batch_size, dtype=np.int64)
        self._last: StepResult | None = None
        shape = (batch_size, config.n_robots)
        #: per-robot factors drawn at reset, name -> (B, N) (all 1 without randomisation)
        self.param_factors: dict[str, np.ndarray] = {name: np.ones(shape) for name in RANDOMISED_FIELDS}
        #: lateral (skid) velocity [m/s], (B, N); stays 0 unless an option moves the robots sideways (slip)
        self.lateral_velocity = np.zeros(shape)
        #: whether each robot skidded during the latest step, (B, N)
        self.slipping = np.zeros(shape, dtype=bool)
        self._measured: np.ndarray | None = None
        self._rngs: list[np.random.Generator | None] = [None] * batch_size
        #: the enabled robustness options, in config field order
        self.options: tuple[EngineOption, ...] = build_options(config, batch_size)
        self._hooks = {h: overridden_hooks(self.options, h) for h in HOOKS}
        self._physics = any(self._hooks[h] for h in PHYSICS_HOOKS)
        self._observing = any(self._hooks[h] for h in OBSERVATION_HOOKS)
        self._lateral = any(o.lateral_motion for o in self.options)
        small = batch_size * config.n_robots <= fastpath.FAST_PATH_MAX_ROBOTS if fast_path is None else fast_path
        #: whether this engine takes the small-batch fast path (:mod:`~sync_formation_env.fastpath`)
        self.fast_path = small
        self._fast_rk4 = small and config.integrator == "rk4"
        self._rk4_scratch = fastpath.RK4Scratch(batch_size * config.n_robots) if self._fast_rk4 else None
        self._rows_cache: tuple[object, fastpath.RowParams] | None = None
        #: the fused evaluation needs the true state to be what is observed and no lateral motion
        self._fast_eval = small and not self._observing and not self._lateral
        self._table = (
            fastpath.FormationTable(config.formation, self.phi, config.control_dt)
            if small and fastpath.tabulable(config.formation)
            else None
        )
        scalar = scalar_path is not False and ScalarStep.applies(self)
        if scalar_path and not scalar:
            raise ValueError(
                "scalar_path=True needs B = 1, the fast path, RK4, no option but the disturbance events, "
                "a tabulated formation and math functions equal to numpy's on this CPU"
            )
        #: the single-environment scalar path (:mod:`~sync_formation_env.scalar`), or ``None`` where it does not apply
        self._scalar = ScalarStep(self, StepResult) if scalar else None

    @property
    def measured_state(self) -> np.ndarray:
        """The state each robot measured, ``(B, N, 5)`` (``robot_state`` when no option measures)."""
        return self.robot_state if self._measured is None else self._measured

    # ------------------------------------------------------------------------------------------
    @property
    def time(self) -> np.ndarray:
        """Current time of each environment [s], ``step_count · control_dt`` (no drift)."""
        return self.step_count * self.config.control_dt

    @property
    def last(self) -> StepResult:
        """The result of the latest ``reset`` or ``step``."""
        if self._last is None:
            raise RuntimeError("the engine has not been reset yet")
        return self._last

    def reset(
        self,
        rngs: np.random.Generator | Sequence[np.random.Generator],
        env_ids: Sequence[int] | np.ndarray | None = None,
    ) -> StepResult:
        """Put the chosen environments (default: all) at their initial state.

        Robots start on the initial curve (``q_i(0) = q_i^d(0)``) with the configured heading and
        zero speed, plus the optional Gaussian pose noise drawn from that environment's generator.

        :param rngs: one generator per reset environment (a single generator when one is reset).
        :param env_ids: indices of the environments to reset.
        """
        ids = np.arange(self.batch_size) if env_ids is None else np.asarray(env_ids, dtype=np.int64).reshape(-1)
        if isinstance(rngs, np.random.Generator):
            rngs = [rngs]
        if len(rngs) != ids.size:
            raise ValueError(f"reset needs one generator per environment: got {len(rngs)} for {ids.size}")
        cfg = self.config
        t0 = np.zeros(ids.size)
        q0 = evaluate_formation(cfg.formation, self.phi, t0).q
        new = np.zeros((ids.size, self.n_robots, dynamics.STATE_DIM))
        new[..., :2] = q0
        new[..., dynamics.THETA] = cfg.initial_heading
        for k, rng in enumerate(rngs):
            if cfg.init_position_noise > 0:
                new[k, :, :2] += rng.normal(0.0, cfg.init_position_noise, size=(self.n_robots, 2))
            if cfg.init_heading_noise > 0:
                new[k, :, dynamics.THETA] += rng.normal(0.0, cfg.init_heading_noise, size=self.n_robots)
        self.robot_state[ids] = new
        self.step_count[ids] = 0
        for k, i in enumerate(ids):
            self._rngs[i] = rngs[k]
        if cfg.randomisation.enabled:
            self._randomize(ids, rngs)
        for hook in self._hooks["reset"]:
            hook(ids)
        for hook in self._hooks["draw"]:
            hook(ids, rngs)
        self.lateral_velocity[ids] = 0.0
        self.slipping[ids] = False
        if self._last is None or ids.size == self.batch_size:
            torque = np.zeros((self.batch_size, self.n_robots, 2))
            self._last = self._evaluate(torque, reset_ids=ids)
        else:  # only the reset rows are evaluated; the others keep their latest result (copied, not changed)
            with np.errstate(over="ignore", invalid="ignore"):
                rows = self._evaluate_rows(ids, np.zeros((ids.size, self.n_robots, 2)))
            self._last = _splice(self._last, ids, rows)
        return self._last

    def _randomize(self, ids: np.ndarray, rngs: Sequence[np.random.Generator]) -> None:
        """Draw new parameter factors for environments ``ids`` and rebuild their physical parameters."""
        cfg = self.config
        for k, i in enumerate(ids):
            for name, f in sample_scales(cfg.randomisation, rngs[k], self.n_robots).items():
                self.param_factors[name][i] = f
        scale = field_scales({name: f[ids] for name, f in self.param_factors.items()})
        new = cfg.robot.broadcast(ids.size, self.n_robots, scale)
        for mine, fresh in zip(self.params, new, strict=True):
            mine[ids] = fresh
        self._rows_cache = None  # changed in place

    @property
    def plain_physics(self) -> bool:
        """Whether a step is the plain rigid robot of :mod:`~sync_formation_env.dynamics`: no enabled option acts on
        the physics (slip, pushes, actuators); options that change only what the robots observe may be on."""
        return not self._physics

    def check_action(self, action: np.ndarray) -> np.ndarray:
        """Validate an action array of shape ``(B, N, 2)``; return it as float64 (not yet clipped)."""
        a = np.asarray(action, dtype=np.float64)
        expected = (self.batch_size, self.n_robots, 2)
        if a.shape != expected:
            raise ValueError(f"actions must have shape {expected}, got {a.shape}")
        if not _finite_sum(a) and not np.all(np.isfinite(a)):  # a finite sum: all finite
            bad = np.argwhere(~np.isfinite(a))[0]
            raise ValueError(f"actions must be finite; env {bad[0]}, robot {bad[1]} has {a[tuple(bad)]}")
        return a

    def step(self, action: np.ndarray) -> StepResult:
        """Apply one action per robot, clipped to the action box, for ``frame_skip`` physics steps.

        :param action: shape ``(B, N, 2)``, in the units of ``config.action_mode``.
        :raises ValueError: wrong shape or non-finite entries (the state is left untouched).
        """
        if self._scalar is not None and self._last is not None:  # it checks the action's finiteness itself
            a = np.asarray(action, dtype=np.float64)
            if a.shape == (1, self.n_robots, 2):
                out = self._scalar.step(a)
                if out is not None:
                    return out
        a = self.check_action(action)
        if self._last is None:
            raise RuntimeError("call reset() before step()")
        cfg = self.config
        if self.fast_path:  # the same numbers as np.clip for finite actions, in two ufunc calls
            command = np.minimum(np.maximum(a, self.action_low), self.action_high)
            command *= self.action_scale
        else:
            command = np.clip(a, self.action_low, self.action_high) * self.action_scale
        lagrange = acc = None
        with np.errstate(over="ignore", invalid="ignore"):  # non-finite states are detected and reported
            if self._physics:
                torque, lagrange = self._integrate_with_options(command)
            elif self._fast_rk4:
                torque, acc = self._integrate_rows(command)
            elif self._velocity:
                state = self.robot_state
                for _ in range(cfg.frame_skip):
                    torque = self._wheel_torque(state, command)
                    state = self._integrate(state, torque, 1)
                self.robot_state = state
            else:
                torque = dynamics.saturate(command, cfg.torque_limit)
                self.robot_state = self._integrate(self.robot_state, torque, cfg.frame_skip)
            self.step_count += 1
            self._last = self._evaluate_unchecked(torque, lagrange, None, acc)
        return self._last

    def _row_params(self) -> fastpath.RowParams:
        """The parameters as rows for the fast path's physics, rebuilt when ``params`` changed (a reset's
        randomisation changes them in place and drops the cache; a new ``params`` object is noticed here)."""
        cached = self._rows_cache
        if cached is None or cached[0] is not self.params:
            cached = self._rows_cache = (self.params, fastpath.RowParams(self.params, self.nominal_params))
        return cached[1]

    def _integrate_rows(self, command: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The plain physics of one control step on the fast path (:mod:`~sync_formation_env.fastpath`): the
        state in component rows over all ``frame_skip`` RK4 steps, the same numbers as the reference loop.

        :param command: the clipped action in physical units (wheel torques, or ``(v, ω)`` commands).
        :returns: the wheel torques of the last physics step ``(B, N, 2)`` and their acceleration rows.
        """
        cfg, rp, sc = self.config, self._row_params(), self._rk4_scratch
        B, N = self.batch_size, self.n_robots
        cols = fastpath.to_rows(self.robot_state)
        if self._velocity:
            cmd = fastpath.to_rows(command)
            for _ in range(cfg.frame_skip):
                tau = fastpath.velocity_loop_torque(cols, cmd, rp, cfg.velocity_loop.bandwidth, cfg.torque_limit)
                acc = fastpath.accelerations(tau, rp)
                cols = fastpath.rk4_rows(cols, acc, cfg.dt, sc)
            torque = fastpath.from_rows(tau, B, N)
        else:
            torque = np.minimum(np.maximum(command, -cfg.torque_limit), cfg.torque_limit)  # dynamics.saturate
            acc = fastpath.accelerations(fastpath.to_rows(torque), rp)
            for _ in range(cfg.frame_skip):
                cols = fastpath.rk4_rows(cols, acc, cfg.dt, sc)
        self.robot_state = fastpath.from_rows(cols, B, N)
        return torque, acc

    def _integrate(self, state: np.ndarray, torque: np.ndarray, n_steps: int) -> np.ndarray:
        """``n_steps`` physics steps under ``torque`` (:func:`~sync_formation_env.dynamics.integrate`), on the
        fast path's kernels when the engine takes it."""
        cfg = self.config
        if not self._fast_rk4:
            return dynamics.integrate(state, torque, self.params, cfg.dt, n_steps, cfg.integrator)  # type: ignore[arg-type]
        acc = fastpath.accelerations(fastpath.to_rows(torque), self._row_params())
        cols = fastpath.to_rows(state)
        for _ in range(n_steps):
            cols = fastpath.rk4_rows(cols, acc, cfg.dt, self._rk4_scratch)
        return fastpath.from_rows(cols, *state.shape[:2])

    def _wheel_torque(self, state: np.ndarray, command: np.ndarray) -> np.ndarray:
        """The commanded wheel torques for one physics step: the (saturated) torque command itself, or
        the inner velocity loop's output for a velocity command (:mod:`sync_formation_env.velocity`)."""
        cfg = self.config
        if not self._velocity:
            return dynamics.saturate(command, cfg.torque_limit)
        return velocity_loop_torque(
            state,
            command,
            self.nominal_params,
            cfg.velocity_loop.bandwidth,
            cfg.torque_limit,  # type: ignore[arg-type]
        )

    def _integrate_with_options(self, command: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Physics steps through the options' hooks (:mod:`~sync_formation_env.options`); same integrator as the
        plain path.

        :param command: the clipped action in physical units (wheel torques, or ``(v, ω)`` commands).
        :returns: the wheel torques applied during the last physics step and the Lagrange multipliers.
        """
        cfg, p, hooks = self.config, self.params, self._hooks
        command = command if self._velocity else dynamics.saturate(command, cfg.torque_limit)
        for hook in hooks["command"]:
            command = hook(command)
        step = PhysicsStep(
            self.robot_state, p, cfg.dt, cfg.control_dt, self.lateral_velocity, np.zeros_like(self.slipping)
        )
        t0 = self.time
        for s in range(cfg.frame_skip):
            torque = self._wheel_torque(step.state, command) if self._velocity else command
            for hook in hooks["motor_torque"]:
                torque = hook(torque)
            step.time, step.torque, step.total, step.lateral_force = t0 + s * cfg.dt, torque, torque, None
            for hook in hooks["forces"]:
                hook(step)
            step.state = self._integrate(step.state, step.total, 1)
            for hook in hooks["after_physics"]:
                hook(step)
        self.robot_state = step.state
        self.lateral_velocity = step.lateral_velocity
        self.slipping = step.slipping
        v_dot, w_dot = dynamics.accelerations(step.total, p)
        lagrange = dynamics.lagrange_multipliers(step.state, step.torque, v_dot, w_dot, p)
        for hook in hooks["finish"]:
            hook(step, lagrange)
        # a copy: an option's array may be changed in place when an environment auto-resets
        return step.torque.copy(), lagrange  # type: ignore[union-attr]

    # ------------------------------------------------------------------------------------------
    def _evaluate(
        self, torque: np.ndarray, *, lagrange: np.ndarray | None = None, reset_ids: np.ndarray | None = None
    ) -> StepResult:
        with np.errstate(over="ignore", invalid="ignore"):  # non-finite states are detected and reported below
            return self._evaluate_unchecked(torque, lagrange, reset_ids)

    def _evaluate_rows(self, ids: np.ndarray, torque: np.ndarray) -> StepResult:
        """The result of a reset of environments ``ids`` alone (``torque`` ``(K, N, 2)``): the same numbers as
        the rows ``ids`` of a whole-batch evaluation, at a cost proportional to ``K``."""
        cfg = self.config
        state, steps = self.robot_state[ids], self.step_count[ids]
        params = type(self.params)(*(np.asarray(p)[ids] for p in self.params))
        t = steps * cfg.control_dt
        targets = evaluate_formation(cfg.formation, self.phi, t)
        slip_u = self.lateral_velocity[ids] if self._lateral else None
        err = compute_errors(state, targets, lateral_velocity=slip_u)
        v_dot, w_dot = dynamics.accelerations(torque, params)
        lagrange = dynamics.lagrange_multipliers(state, torque, v_dot, w_dot, params)
        frac = np.minimum(steps / cfg.max_steps, 1.0)
        obs = self._observe(state, targets, err, frac, ids, partial=True, lateral_velocity=slip_u)
        return self._result(state, steps, slip_u, obs, err, torque, lagrange, targets, t)

    def _observe(
        self,
        state: np.ndarray,
        targets: FormationTargets,
        err: FormationErrors,
        frac: np.ndarray,
        ids: np.ndarray | None,
        *,
        partial: bool,
        lateral_velocity: np.ndarray | None,
    ) -> np.ndarray:
        """The observations of the evaluated rows, through the options that change what is observed.

        :param state: true states of the evaluated rows.
        :param targets: their formation targets.
        :param err: their true errors.
        :param frac: their time fractions.
        :param ids: ``None`` after a step; the environments being reset otherwise.
        :param partial: the rows are only ``ids`` (not the whole batch).
        :param lateral_velocity: the rows' lateral velocities (``None`` when nothing moves sideways).
        """
        if not self._observing:
            return build_observation(state, targets, err, frac)
        view = ObservationView(
            state, targets, err, ids, partial, self.robot_state, self.measured_state, self._rngs, lateral_velocity
        )
        for hook in self._hooks["measure"]:
            hook(view)
        self._measured = view.measured_state
        obs = build_observation(view.seen_state, targets, view.seen_errors, frac)
        for hook in self._hooks["amend_observation"]:
            hook(view, obs)
        return obs

    def _evaluate_unchecked(
        self,
        torque: np.ndarray,
        lagrange: np.ndarray | None,
        reset_ids: np.ndarray | None,
        acc: np.ndarray | None = None,
    ) -> StepResult:
        """The result of the whole batch's current state; ``acc``: the accelerations ``(2, B·N)`` of ``torque``
        when the fast path's integrator computed them."""
        cfg = self.config
        t = self.time
        targets = self._table.targets(self.step_count) if self._table is not None else None
        if targets is None:
            targets = evaluate_formation(cfg.formation, self.phi, t)
        if self._fast_eval:
            return self._result_fast(torque, lagrange, acc, targets, t)
        slip_u = self.lateral_velocity if self._lateral else None
        err = compute_errors(self.robot_state, targets, lateral_velocity=slip_u)
        if lagrange is None:
            v_dot, w_dot = dynamics.accelerations(torque, self.params)
            lagrange = dynamics.lagrange_multipliers(self.robot_state, torque, v_dot, w_dot, self.params)
        frac = np.minimum(self.step_count / cfg.max_steps, 1.0)
        obs = self._observe(self.robot_state, targets, err, frac, reset_ids, partial=False, lateral_velocity=slip_u)
        return self._result(self.robot_state, self.step_count, slip_u, obs, err, torque, lagrange, targets, t)

    def _result_fast(
        self,
        torque: np.ndarray,
        lagrange: np.ndarray | None,
        acc: np.ndarray | None,
        targets: FormationTargets,
        t: np.ndarray,
    ) -> StepResult:
        """:meth:`_evaluate_unchecked` on the fast path (:func:`~sync_formation_env.fastpath.evaluate`); a step
        in which anything is not finite or an episode ends early goes through :meth:`_result` (same numbers)."""
        cfg, state, steps = self.config, self.robot_state, self.step_count
        if lagrange is None:
            if acc is None:
                acc = fastpath.accelerations(fastpath.to_rows(torque), self._row_params())
            lagrange = fastpath.lagrange_multipliers(state, torque, acc, self.params)
        frac = np.minimum(steps / cfg.max_steps, 1.0)
        handed = self._table.rows if self._table is not None else None
        rows = handed[1:] if handed is not None and handed[0] is targets else None
        ev = fastpath.evaluate(state, targets, torque, frac, cfg, rows)
        clean = (  # a finite sum proves every entry finite; the largest error (NaN: not finite) within the bound
            _finite_sum(state)
            and _finite_sum(ev.obs)
            and _finite_sum(ev.term_block)
            and not max(ev.error_norm.reshape(-1).tolist()) > cfg.max_position_error
        )
        if not clean:
            return self._result(state, steps, None, ev.obs, ev.errors, torque, lagrange, targets, t, ev.terms)
        B = state.shape[0]
        return StepResult(
            ev.obs, ev.terms.total, np.zeros(B, dtype=bool), steps >= cfg.max_steps, np.zeros(B, dtype=np.int64),
            ev.terms, torque, lagrange, targets, ev.errors, t,
        )  # fmt: skip

    def _result(
        self,
        state: np.ndarray,
        steps: np.ndarray,
        slip_u: np.ndarray | None,
        obs: np.ndarray,
        err: FormationErrors,
        torque: np.ndarray,
        lagrange: np.ndarray,
        targets: FormationTargets,
        t: np.ndarray,
        terms: RewardTerms | None = None,
    ) -> StepResult:
        """Reward, end of episode and the clamped observation of the environments ``state`` ``(K, N, 5)`` holds
        (``terms``: the reward terms when they are already computed)."""
        cfg = self.config
        if terms is None:
            terms = compute_reward(err, torque, cfg.reward, cfg.max_position_error)
        state_finite = _finite_per_env(state)
        if slip_u is not None:
            state_finite &= np.all(np.isfinite(slip_u), axis=1)
        obs_finite = _finite_per_env(obs)
        err_norm = np.sqrt(err.e[..., 0] * err.e[..., 0] + err.e[..., 1] * err.e[..., 1])
        reason = np.zeros(state.shape[0], dtype=np.int64)
        reason[np.any(err_norm > cfg.max_position_error, axis=1)] = _REASON_ERROR
        reason[~obs_finite] = _REASON_OBS_OVERFLOW
        reason[~state_finite] = _REASON_NONFINITE
        if not np.all(obs_finite):
            obs = np.clip(
                np.nan_to_num(obs, nan=0.0, posinf=_OBS_CLAMP, neginf=-_OBS_CLAMP), self.obs_low, self.obs_high
            )
        terms = worst_reward_where_non_finite(terms, state_finite, cfg.reward)
        terminated = reason != 0
        if cfg.reward.termination_penalty and np.any(terminated):
            pen = termination_penalty(cfg.reward, cfg.max_steps - steps, terminated)
            pen = np.repeat(pen[:, None], self.n_robots, axis=1)
            terms = terms._replace(total=terms.total + pen, termination=pen)
        truncated = (steps >= cfg.max_steps) & ~terminated
        return StepResult(obs, terms.total, terminated, truncated, reason, terms, torque, lagrange, targets, err, t)

    def global_state(self) -> np.ndarray:
        """Global state of each environment, shape ``(B, 12·N + 5)`` float32."""
        last = self.last
        frac = np.minimum(self.step_count / self.config.max_steps, 1.0)
        with np.errstate(over="ignore", invalid="ignore"):  # a diverged state: clamped below, no warning
            s = build_state(self.robot_state, last.targets, last.errors, frac)
        if not np.all(np.isfinite(s)):
            s = np.clip(
                np.nan_to_num(s, nan=0.0, posinf=_OBS_CLAMP, neginf=-_OBS_CLAMP), self.state_low, self.state_high
            )
        return s
