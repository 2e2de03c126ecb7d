"""The batched stepping engine: one implementation of the physics, formation, errors, observations
and rewards, for ``B`` environments of ``N`` robots at once (batch axis first).

The PettingZoo environment is ``B = 1``; vectorised training and evaluation use larger ``B``.
Every random draw comes from the ``numpy.random.Generator`` of the environment concerned: the one
passed to ``reset`` is kept and also feeds the draws made while stepping (measurement noise, message
drops), so ``B`` batched environments equal ``B`` separate runs bit for bit under every option.

The robustness options (:mod:`randomization`, :mod:`actuators`, :mod:`sensing`, :mod:`disturbances`,
:mod:`slip`) are wired in here; with all of them off the engine takes exactly the original path.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from . import dynamics
from .actuators import ActuatorState
from .config import EnvConfig
from .disturbances import equivalent_wheel_torque, external_wrench
from .errors import FormationErrors, compute_errors
from .formation import FormationTargets, evaluate_formation
from .observation import build_observation, build_state, observation_bounds, state_bounds
from .randomization import RANDOMIZED_FIELDS, field_scales, sample_scales
from .reward import RewardTerms, compute_reward, termination_penalty, worst_reward_where_non_finite
from .sensing import MessageChannel, broadcast_of, measure
from .slip import apply_lateral_motion, lateral_force
from .velocity import velocity_loop_torque

__all__ = ["Engine", "StepResult", "TERMINATION_REASONS", "action_box"]

#: ``StepResult.reason`` codes: index -> text reported in ``info["termination_reason"]``.
#: ``"non_finite_state"``: the physical state became NaN/inf; ``"observation_overflow"``: the state is
#: finite but an observation entry overflowed float32 (so the policy could not be shown it).
TERMINATION_REASONS = ("", "position_error_bound", "non_finite_state", "observation_overflow")
_REASON_ERROR, _REASON_NONFINITE, _REASON_OBS_OVERFLOW = 1, 2, 3
_OBS_CLAMP = 1e6  # non-finite observation entries (only after such a termination) are clamped to ±this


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
        if config.action_mode == "normalized":
            return -np.ones(2), np.ones(2), limits
        return -limits, limits, np.ones(2)
    if config.action_mode == "normalized":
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

    Arrays kept per environment (batch axis first): ``robot_state`` ``(B, N, 5)``, ``params`` (the
    actual, possibly randomised, robot parameters, each ``(B, N)``), ``param_factors`` (the drawn
    factors, each ``(B, N)``), ``lateral_velocity`` and ``slipping`` ``(B, N)`` (slip option),
    ``measured_state`` ``(B, N, 5)`` (sensing option), ``step_count`` ``(B,)``.
    """

    def __init__(self, config: EnvConfig, batch_size: int = 1) -> None:
        if isinstance(batch_size, bool) or not isinstance(batch_size, int) or batch_size < 1:
            raise ValueError(f"batch_size must be an integer >= 1, got {batch_size!r}")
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
        self.param_factors: dict[str, np.ndarray] = {name: np.ones(shape) for name in RANDOMIZED_FIELDS}
        #: lateral (skid) velocity [m/s], (B, N); stays 0 unless ``friction_coefficient`` is set
        self.lateral_velocity = np.zeros(shape)
        #: whether each robot skidded during the latest step, (B, N)
        self.slipping = np.zeros(shape, dtype=bool)
        #: the state each robot measured (equal to ``robot_state`` without measurement noise), (B, N, 5)
        self.measured_state = self.robot_state
        self._rngs: list[np.random.Generator | None] = [None] * batch_size
        self._actuator = ActuatorState(config.actuators, batch_size, config.n_robots, config.dt)
        self._channel = MessageChannel(config.sensing, batch_size, config.n_robots)
        self._perturbed = (
            config.actuators.enabled or bool(config.disturbances) or config.friction_coefficient is not None
        )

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
        if cfg.randomization.enabled:
            self._randomize(ids, rngs)
        self._actuator.reset(ids)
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
            for name, f in sample_scales(cfg.randomization, rngs[k], self.n_robots).items():
                self.param_factors[name][i] = f
        scale = field_scales({name: f[ids] for name, f in self.param_factors.items()})
        new = cfg.robot.broadcast(ids.size, self.n_robots, scale)
        for mine, fresh in zip(self.params, new, strict=True):
            mine[ids] = fresh

    def check_action(self, action: np.ndarray) -> np.ndarray:
        """Validate an action array of shape ``(B, N, 2)``; return it as float64 (not yet clipped)."""
        a = np.asarray(action, dtype=np.float64)
        expected = (self.batch_size, self.n_robots, 2)
        if a.shape != expected:
            raise ValueError(f"actions must have shape {expected}, got {a.shape}")
        if not np.all(np.isfinite(a)):
            bad = np.argwhere(~np.isfinite(a))[0]
            raise ValueError(f"actions must be finite; env {bad[0]}, robot {bad[1]} has {a[tuple(bad)]}")
        return a

    def step(self, action: np.ndarray) -> StepResult:
        """Apply one action per robot, clipped to the action box, for ``frame_skip`` physics steps.

        :param action: shape ``(B, N, 2)``, in the units of ``config.action_mode``.
        :raises ValueError: wrong shape or non-finite entries (the state is left untouched).
        """
        a = self.check_action(action)
        if self._last is None:
            raise RuntimeError("call reset() before step()")
        cfg = self.config
        command = np.clip(a, self.action_low, self.action_high) * self.action_scale
        lagrange = None
        with np.errstate(over="ignore", invalid="ignore"):
            if self._perturbed:
                torque, lagrange = self._integrate_perturbed(command)
            elif self._velocity:
                state = self.robot_state
                for _ in range(cfg.frame_skip):
                    torque = self._wheel_torque(state, command)
                    state = dynamics.integrate(state, torque, self.params, cfg.dt, 1, cfg.integrator)  # type: ignore[arg-type]
                self.robot_state = state
            else:
                torque = dynamics.saturate(command, cfg.torque_limit)
                self.robot_state = dynamics.integrate(
                    self.robot_state,
                    torque,
                    self.params,
                    cfg.dt,
                    cfg.frame_skip,
                    cfg.integrator,  # type: ignore[arg-type]
                )
        self.step_count += 1
        self._last = self._evaluate(torque, lagrange=lagrange)
        return self._last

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

    def _integrate_perturbed(self, command: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Physics steps with actuator dynamics, external pushes and/or slip; same integrator as the default path.

        :param command: the clipped action in physical units (wheel torques, or ``(v, ω)`` commands).
        :returns: the wheel torques applied during the last physics step and the Lagrange multipliers.
        """
        cfg, p = self.config, self.params
        command = self._actuator.delay(command if self._velocity else dynamics.saturate(command, cfg.torque_limit))
        state, u = self.robot_state, self.lateral_velocity
        mu = cfg.friction_coefficient
        slipping = np.zeros_like(self.slipping)
        t0 = self.time
        for s in range(cfg.frame_skip):
            torque = self._actuator.lag(self._wheel_torque(state, command) if self._velocity else command)
            total = torque
            f_lat = np.zeros_like(u)
            if cfg.disturbances:
                force, tau_z = external_wrench(cfg.disturbances, t0 + s * cfg.dt, self.n_robots, cfg.control_dt)
                c, sn = np.cos(state[..., dynamics.THETA]), np.sin(state[..., dynamics.THETA])
                f_lat = -sn * force[..., 0] + c * force[..., 1]
                total = total + equivalent_wheel_torque(c * force[..., 0] + sn * force[..., 1], tau_z, p)
            if mu is not None:
                slip = lateral_force(state, u, f_lat, p, mu, cfg.dt)
                total = total + equivalent_wheel_torque(p.m * u * state[..., dynamics.OMEGA], np.zeros_like(u), p)
                theta0 = state[..., dynamics.THETA].copy()
            state = dynamics.integrate(state, total, p, cfg.dt, 1, cfg.integrator)  # type: ignore[arg-type]
            if mu is not None:
                apply_lateral_motion(state, theta0, u, slip.u_next, cfg.dt)
                u = slip.u_next
                slipping |= slip.slipping
        self.robot_state = state
        self.lateral_velocity = u
        self.slipping = slipping
        v_dot, w_dot = dynamics.accelerations(total, p)
        lagrange = dynamics.lagrange_multipliers(state, torque, v_dot, w_dot, p)
        if mu is not None:  # λ1 at the end of the step, the instant of the no-slip λ1 = m v ω
            lagrange[..., 0] = lateral_force(state, u, f_lat, p, mu, cfg.dt).friction
        elif cfg.disturbances:
            lagrange[..., 0] -= f_lat
        # a copy: the actuator's array is zeroed in place when an environment auto-resets
        return torque.copy(), lagrange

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
        slip_u = self.lateral_velocity[ids] if cfg.friction_coefficient is not None else None
        err = compute_errors(state, targets, lateral_velocity=slip_u)
        v_dot, w_dot = dynamics.accelerations(torque, params)
        lagrange = dynamics.lagrange_multipliers(state, torque, v_dot, w_dot, params)
        frac = np.minimum(steps / cfg.max_steps, 1.0)
        sensing = cfg.sensing
        if not sensing.enabled:
            obs = build_observation(state, targets, err, frac)
        else:
            self._measure_reset(ids)
            seen_state = self.measured_state[ids]
            seen = compute_errors(seen_state, targets, lateral_velocity=slip_u) if sensing.noisy else err
            obs = build_observation(seen_state, targets, seen, frac)
            if sensing.messages_imperfect:
                self._channel.reset(ids, broadcast_of(seen))
                obs[..., 8:16] = self._channel.sync_terms(seen, ids)
        return self._result(state, steps, slip_u, obs, err, torque, lagrange, targets, t)

    def _measure_reset(self, ids: np.ndarray | None) -> None:
        """Measure the state of the reset environments ``ids`` anew (a copy; the others keep their measurement)."""
        if not self.config.sensing.noisy:
            self.measured_state = self.robot_state
            return
        measured = self.measured_state.copy()
        rngs = [self._rngs[i] for i in ids]  # type: ignore[union-attr]
        measured[ids] = measure(self.robot_state[ids], self.config.sensing, rngs)  # type: ignore[arg-type]
        self.measured_state = measured

    def _observe(self, targets: FormationTargets, err: FormationErrors, reset_ids: np.ndarray | None) -> np.ndarray:
        """Observations through the sensing model: measured own state, and neighbour terms from messages."""
        sensing = self.config.sensing
        frac = np.minimum(self.step_count / self.config.max_steps, 1.0)
        if not sensing.enabled:
            return build_observation(self.robot_state, targets, err, frac)
        if sensing.noisy and reset_ids is None:
            self.measured_state = measure(self.robot_state, sensing, self._rngs)  # type: ignore[arg-type]
        else:
            self._measure_reset(reset_ids)
        if sensing.noisy:
            slip_u = self.lateral_velocity if self.config.friction_coefficient is not None else None
            seen = compute_errors(self.measured_state, targets, lateral_velocity=slip_u)
        else:
            seen = err
        obs = build_observation(self.measured_state, targets, seen, frac)
        if sensing.messages_imperfect:
            message = broadcast_of(seen)
            if reset_ids is None:
                self._channel.transmit(message, self._rngs)  # type: ignore[arg-type]
            else:
                self._channel.reset(reset_ids, message[reset_ids])
            obs[..., 8:16] = self._channel.sync_terms(seen)
        return obs

    def _evaluate_unchecked(
        self, torque: np.ndarray, lagrange: np.ndarray | None, reset_ids: np.ndarray | None
    ) -> StepResult:
        cfg = self.config
        t = self.time
        targets = evaluate_formation(cfg.formation, self.phi, t)
        slip_u = self.lateral_velocity if cfg.friction_coefficient is not None else None
        err = compute_errors(self.robot_state, targets, lateral_velocity=slip_u)
        if lagrange is None:
            v_dot, w_dot = dynamics.accelerations(torque, self.params)
            lagrange = dynamics.lagrange_multipliers(self.robot_state, torque, v_dot, w_dot, self.params)
        obs = self._observe(targets, err, reset_ids)
        return self._result(self.robot_state, self.step_count, slip_u, obs, err, torque, lagrange, targets, t)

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
    ) -> StepResult:
        """Reward, end of episode and the clamped observation of the environments ``state`` ``(K, N, 5)`` holds."""
        cfg = self.config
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
