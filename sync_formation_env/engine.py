"""The batched stepping engine: one implementation of the physics, formation, errors, observations
and rewards, for ``B`` environments of ``N`` robots at once (batch axis first).

The PettingZoo environment is ``B = 1``; vectorised training and evaluation use larger ``B``.
Every random draw comes from the ``numpy.random.Generator`` of the environment being reset.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from . import dynamics
from .config import EnvConfig
from .errors import FormationErrors, compute_errors
from .formation import FormationTargets, evaluate_formation
from .observation import build_observation, build_state, observation_bounds, state_bounds
from .reward import RewardTerms, compute_reward

__all__ = ["Engine", "StepResult", "TERMINATION_REASONS"]

#: ``StepResult.reason`` codes: index -> text reported in ``info["termination_reason"]``.
TERMINATION_REASONS = ("", "position_error_bound", "non_finite_state")
_REASON_ERROR, _REASON_NONFINITE = 1, 2
_OBS_CLAMP = 1e6  # non-finite observation entries (only after a non-finite termination) are clamped to ±this


def _finite_per_env(state: np.ndarray, obs: np.ndarray) -> np.ndarray:
    """``(B,)``: whether each environment's state and observations are all finite.

    Fast path: a finite sum of all entries proves that every entry is finite (a NaN or an infinity
    makes the sum non-finite); only when it is not (a non-finite entry, or a finite overflow) are
    the environments checked one by one.
    """
    if np.isfinite(np.add.reduce(state.reshape(-1))) and np.isfinite(np.add.reduce(obs.reshape(-1))):
        return np.ones(state.shape[0], dtype=bool)
    return np.all(np.isfinite(state), axis=(1, 2)) & np.all(np.isfinite(obs), axis=(1, 2))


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
        if config.action_mode == "normalized":
            self.action_low, self.action_high, self.action_scale = -1.0, 1.0, config.torque_limit
        else:
            self.action_low, self.action_high, self.action_scale = -config.torque_limit, config.torque_limit, 1.0
        self.robot_state = np.zeros((batch_size, config.n_robots, dynamics.STATE_DIM))
        self.step_count = np.zeros(batch_size, dtype=np.int64)
        self._last: StepResult | None = None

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
        zero = np.zeros((self.batch_size, self.n_robots, 2))
        torque = zero if self._last is None else self._last.torque.copy()
        torque[ids] = 0.0
        self._last = self._evaluate(torque)
        return self._last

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
        torque = dynamics.saturate(np.clip(a, self.action_low, self.action_high) * self.action_scale, cfg.torque_limit)
        with np.errstate(over="ignore", invalid="ignore"):
            self.robot_state = dynamics.integrate(
                self.robot_state,
                torque,
                self.params,
                cfg.dt,
                cfg.frame_skip,
                cfg.integrator,  # type: ignore[arg-type]
            )
        self.step_count += 1
        self._last = self._evaluate(torque)
        return self._last

    # ------------------------------------------------------------------------------------------
    def _evaluate(self, torque: np.ndarray) -> StepResult:
        with np.errstate(over="ignore", invalid="ignore"):  # non-finite states are detected and reported below
            return self._evaluate_unchecked(torque)

    def _evaluate_unchecked(self, torque: np.ndarray) -> StepResult:
        cfg = self.config
        t = self.time
        targets = evaluate_formation(cfg.formation, self.phi, t)
        err = compute_errors(self.robot_state, targets)
        v_dot, w_dot = dynamics.accelerations(torque, self.params)
        lagrange = dynamics.lagrange_multipliers(self.robot_state, torque, v_dot, w_dot, self.params)
        frac = np.minimum(self.step_count / cfg.max_steps, 1.0)
        obs = build_observation(self.robot_state, targets, err, frac)
        terms = compute_reward(err, torque, cfg.reward)

        finite = _finite_per_env(self.robot_state, obs)
        err_norm = np.sqrt(err.e[..., 0] * err.e[..., 0] + err.e[..., 1] * err.e[..., 1])
        too_far = np.any(err_norm > cfg.max_position_error, axis=1)
        reason = np.zeros(self.batch_size, dtype=np.int64)
        reason[too_far] = _REASON_ERROR
        reason[~finite] = _REASON_NONFINITE
        if not np.all(finite):
            obs = np.clip(
                np.nan_to_num(obs, nan=0.0, posinf=_OBS_CLAMP, neginf=-_OBS_CLAMP), self.obs_low, self.obs_high
            )
            terms = RewardTerms(*(np.nan_to_num(x, nan=0.0, posinf=0.0, neginf=-_OBS_CLAMP) for x in terms))
        terminated = reason != 0
        truncated = (self.step_count >= cfg.max_steps) & ~terminated
        return StepResult(obs, terms.total, terminated, truncated, reason, terms, torque, lagrange, targets, err, t)

    def global_state(self) -> np.ndarray:
        """Global state of each environment, shape ``(B, 12·N + 5)`` float32."""
        last = self.last
        frac = np.minimum(self.step_count / self.config.max_steps, 1.0)
        s = build_state(self.robot_state, last.targets, last.errors, frac)
        if not np.all(np.isfinite(s)):
            s = np.clip(
                np.nan_to_num(s, nan=0.0, posinf=_OBS_CLAMP, neginf=-_OBS_CLAMP), self.state_low, self.state_high
            )
        return s
