"""Batched environment API: ``B`` environments of ``N`` robots stepped in one call, with auto-reset.

:class:`BatchedEnv` is a thin layer over :class:`~sync_formation_env.engine.Engine` (the same physics
as the PettingZoo environment, never a second copy). Arrays carry the batch axis first: observations
``(B, N, D)``, actions ``(B, N, 2)``, rewards ``(B, N)``, episode flags ``(B,)``.

## Seeding
``reset(seed=s)`` seeds environment ``j`` exactly like ``parallel_env().reset(seed=s + j)``
(``gymnasium.utils.seeding.np_random(s + j)``); ``reset(seed=[s_0, …, s_{B−1}])`` gives each its own
seed. Each environment keeps its own generator: an automatic reset continues that environment's
stream, exactly like an unseeded ``parallel_env().reset()``. So environment ``j`` of a
``BatchedEnv`` sees, step for step, what a PettingZoo environment sees after ``reset(seed=s + j)``
when it is given the same actions and reset without a seed at every episode end.

## Auto-reset (same step)
When environment ``j`` terminates or truncates at a step, it is reset inside that ``step`` call. The
returned observation ``obs[j]`` is then the first observation of the new episode, while
``rewards[j]``, ``terminated[j]``, ``truncated[j]`` and every per-step entry of ``infos`` describe the
transition that ended the old episode (they are its *final info*). In addition:

* ``infos["reset_mask"]`` ``(B,)`` bool — the environments reset during this step (``terminated |
  truncated``). A wrapper that keeps per-environment state (e.g. a controller's integral) clears it
  where this is true.
* ``infos["final_observation"]`` ``(B, N, D)`` float32 — the last observation of the episode that
  ended; equal to ``obs`` where ``reset_mask`` is false.
* ``infos["episode"]`` — statistics of the finished episodes, valid where ``reset_mask`` is true
  (zeros elsewhere), see :data:`EPISODE_KEYS`.

## Per-step infos
Every entry of :data:`~sync_formation_env.info.INFO_KEYS` (the same keys as the PettingZoo
environment's ``info[agent]``, at reset and at every step), batched: ``(B, N, k)`` or ``(B, N)`` per
robot, ``(B,)`` for ``time`` [s] and ``termination_reason`` (int codes into
:data:`~sync_formation_env.TERMINATION_REASONS`). The arrays are not copied per step: treat them as read-only.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding

from .config import EnvConfig
from .dynamics import THETA
from .engine import Engine, StepResult
from .info import batched_infos, robot_param_arrays
from .observation import OBS_DIM
from .rendering import BATCHED_RENDER_MODES, RENDER_FPS, Renderer
from .scenarios import make_config

__all__ = ["BatchedEnv", "BatchedEnvLike", "EPISODE_KEYS", "episode_seeds"]

#: Keys of ``infos["episode"]``; each is valid where ``infos["reset_mask"]`` is true.
#:
#: * ``return`` ``(B, N)`` — each robot's undiscounted episode return;
#: * ``length`` ``(B,)`` int — steps in the episode;
#: * ``mean_position_error``, ``mean_sync_error`` ``(B, N)`` [m] — time averages of ‖e_i‖ and ‖ε_i‖
#:   over the episode's steps;
#: * ``max_position_error`` ``(B, N)`` [m] — largest ‖e_i‖ of the episode;
#: * ``final_position_error``, ``final_sync_error`` ``(B, N)`` [m] — ‖e_i‖ and ‖ε_i‖ at its last step;
#: * ``team_return`` ``(B,)`` — the robots' mean return; ``team_mean_position_error``,
#:   ``team_mean_sync_error``, ``team_final_position_error``, ``team_final_sync_error`` ``(B,)`` [m] —
#:   the robots' means of the per-robot values; ``team_max_position_error`` ``(B,)`` — their maximum;
#: * ``termination_reason`` ``(B,)`` int — why it ended (0 ``""`` = truncation at the horizon).
#:
#: After a ``"non_finite_state"`` or ``"observation_overflow"`` termination (only possible with unlimited torques) the error
#: statistics of that one episode are NaN or inf; the next episode starts from zero again.
EPISODE_KEYS = (
    "return", "length", "mean_position_error", "mean_sync_error", "max_position_error",
    "final_position_error", "final_sync_error", "team_return", "team_mean_position_error",
    "team_mean_sync_error", "team_max_position_error", "team_final_position_error",
    "team_final_sync_error", "termination_reason",
)  # fmt: skip

#: accepted ``render_mode`` values (:data:`sync_formation_env.rendering.BATCHED_RENDER_MODES` and ``None``)
RENDER_MODES = (None, *BATCHED_RENDER_MODES)


def episode_seeds(seed: int | Sequence[int] | None, num_envs: int) -> list[int | None]:
    """The per-environment seeds of ``reset(seed=seed)``: ``seed + j``, the given list, or ``None`` each.

    :raises ValueError: a list of the wrong length, or seeds that are not non-negative integers.
    """
    if seed is None:
        return [None] * num_envs
    if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
        if seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {seed}")
        return [int(seed) + j for j in range(num_envs)]
    seeds = list(seed)
    if len(seeds) != num_envs:
        raise ValueError(
            f"seed must be an int or a sequence of {num_envs} ints (one per environment), got {len(seeds)}"
        )
    for s in seeds:
        if isinstance(s, bool) or not isinstance(s, (int, np.integer)) or s < 0:
            raise ValueError(f"every per-environment seed must be a non-negative integer, got {s!r}")
    return [int(s) for s in seeds]


def _norm2(x: np.ndarray) -> np.ndarray:
    """Euclidean norm over the last axis of length 2 (``np.linalg.norm(x, axis=-1)``, written out: faster)."""
    return np.sqrt(x[..., 0] * x[..., 0] + x[..., 1] * x[..., 1])


@runtime_checkable
class BatchedEnvLike(Protocol):
    """What a batched environment (or a wrapper around one) offers; see :class:`BatchedEnv`."""

    config: EnvConfig
    num_envs: int
    n_robots: int
    observation_space: spaces.Box
    action_space: spaces.Box
    render_mode: str | None

    def reset(self, seed: int | Sequence[int] | None = None) -> tuple[np.ndarray, dict[str, Any]]: ...

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]: ...

    def render(self) -> np.ndarray | None: ...

    def close(self) -> None: ...


class BatchedEnv:
    """``B`` environments × ``N`` robots stepped in one call, per-environment auto-reset.

    The MDP of every environment is the PettingZoo environment's
    (:class:`~sync_formation_env.env.SyncFormationEnv`); see the module docstring for seeding,
    auto-reset and the ``infos`` layout.

    :param num_envs: ``B`` (>= 1).
    :param scenario: a preset name (:func:`~sync_formation_env.scenarios.scenario_names`) or an
        :class:`~sync_formation_env.config.EnvConfig`.
    :param render_mode: ``None`` or ``"rgb_array"`` (frames of one environment).
    :param render_env: index of the environment that :meth:`render` draws (``0 <= render_env < B``).
    :param render_size: frame side [px] (>= 64).
    :param episode_steps: end every episode after this many control steps (>= 1; ``None``: at the
        horizon), reported as a truncation, so a learner bootstraps its value there; the observation's
        time feature still counts toward the configured horizon. For training on the start of the task
        (where most of its error is) without changing what the policy observes.
    :param stagger_starts: cut the first episode after each :meth:`reset` of environment ``j`` after a
        number of control steps drawn uniformly from ``[1, episode_steps or max_steps]`` (a truncation,
        as above), so that the environments' episodes are out of phase from then on. Without it every
        environment starts together and a learner's short rollouts all see the same phase of the episode
        (all start-up, then all steady state). The draw comes from its own generator, seeded from the
        reset's seeds (fresh entropy when unseeded): the episodes themselves are those of an unstaggered
        environment with the same seeds.
    :param settings: any :class:`~sync_formation_env.config.EnvConfig` field as a keyword override.
    """

    metadata = {"render_modes": list(BATCHED_RENDER_MODES), "render_fps": RENDER_FPS}

    def __init__(
        self,
        num_envs: int,
        scenario: str | EnvConfig = "paper",
        *,
        render_mode: str | None = None,
        render_env: int = 0,
        render_size: int = 512,
        episode_steps: int | None = None,
        stagger_starts: bool = False,
        **settings: Any,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        if episode_steps is not None and (
            isinstance(episode_steps, bool) or not isinstance(episode_steps, (int, np.integer)) or episode_steps < 1
        ):
            raise ValueError(f"episode_steps must be an integer >= 1 or None, got {episode_steps!r}")
        if not isinstance(stagger_starts, (bool, np.bool_)):
            raise ValueError(f"stagger_starts must be True or False, got {stagger_starts!r}")
        if render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode must be one of {RENDER_MODES}, got {render_mode!r}")
        num_envs = int(num_envs)
        EnvConfig.check_keywords(settings, ("num_envs", "scenario", "render_mode", "render_env", "render_size"))
        if isinstance(render_env, bool) or not isinstance(render_env, (int, np.integer)):
            raise ValueError(f"render_env must be an integer in [0, {num_envs - 1}], got {render_env!r}")
        if not 0 <= render_env < num_envs:
            raise ValueError(f"render_env must be in [0, {num_envs - 1}], got {render_env}")
        self.config: EnvConfig = make_config(scenario, **settings)
        self.num_envs = num_envs
        self.n_robots = self.config.n_robots
        self.render_mode = render_mode
        self.render_env = int(render_env)
        self.engine = Engine(self.config, batch_size=num_envs)
        #: episodes are cut (truncated) after this many control steps; ``None``: at the horizon only
        self.episode_steps = None if episode_steps is None else min(int(episode_steps), self.config.max_steps)
        #: the first episode after each reset() is cut at a random step (``stagger_starts``)
        self.stagger_starts = bool(stagger_starts)
        # the step at which each environment's current episode is cut (a truncation); the horizon itself is
        # the engine's, so only a cut before it is applied here
        self._episode_limit = self.episode_steps or self.config.max_steps  # a whole episode's steps
        self._cut = np.full(num_envs, self._episode_limit, dtype=np.int64)
        self._cuts = self.episode_steps is not None or self.stagger_starts
        self._renderer = Renderer(self.config.formation, size=render_size) if render_mode else None
        self.observation_space = spaces.Box(self.engine.obs_low, self.engine.obs_high, (OBS_DIM,), np.float32)
        self.action_space = spaces.Box(
            np.float32(self.engine.action_low), np.float32(self.engine.action_high), (2,), np.float32
        )
        self._rngs: list[np.random.Generator | None] = [None] * num_envs
        shape = (num_envs, self.n_robots)
        self._ep_return = np.zeros(shape)
        self._ep_err_sum = np.zeros(shape)
        self._ep_sync_sum = np.zeros(shape)
        self._ep_err_max = np.zeros(shape)
        self._started = False
        self._no_episode: dict[str, np.ndarray] | None = None
        self._final_state: np.ndarray | None = None
        self._robot_params, self._param_factors, self._events = robot_param_arrays(self.engine)

    # ------------------------------------------------------------------------------------------
    def reset(self, seed: int | Sequence[int] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every environment.

        :param seed: ``s`` seeds environment ``j`` with ``s + j``; a sequence gives one seed per
            environment; ``None`` continues each environment's generator (fresh entropy the first time).
        :returns: ``obs`` ``(B, N, D)`` float32 and ``infos`` (per-step arrays as in :meth:`step`,
            without ``final_observation`` and ``episode``; ``reset_mask`` all true).
        """
        for j, s in enumerate(episode_seeds(seed, self.num_envs)):
            if s is not None or self._rngs[j] is None:
                self._rngs[j] = seeding.np_random(s)[0]
        # the engine resets in place: keep the arrays handed out with the previous step's infos intact
        self.engine.robot_state = self.engine.robot_state.copy()
        res = self.engine.reset(self._rngs)  # type: ignore[arg-type]
        self._robot_params, self._param_factors, self._events = robot_param_arrays(self.engine)
        self._clear_stats(slice(None))
        if self.stagger_starts:
            seeds = [s for s in episode_seeds(seed, self.num_envs) if s is not None]
            rng = np.random.default_rng(seeds if len(seeds) == self.num_envs else None)
            self._cut[:] = rng.integers(1, self._episode_limit + 1, size=self.num_envs)
        else:
            self._cut[:] = self._episode_limit
        self._final_state = None
        self._started = True
        infos = batched_infos(
            self.engine, res, self.engine.robot_state, self._robot_params, self._param_factors, events=self._events
        )
        infos["reset_mask"] = np.ones(self.num_envs, dtype=bool)
        return res.obs, infos

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Advance every environment by one control step; reset the ones that finished.

        :param actions: ``(B, N, 2)`` in the units of ``config.action_mode`` (clipped to the box).
        :returns: ``obs`` ``(B, N, D)`` float32, ``rewards`` ``(B, N)`` float64, ``terminated`` ``(B,)``,
            ``truncated`` ``(B,)``, ``infos`` (module docstring).
        :raises ValueError: wrong shape or non-finite actions (nothing is changed).
        :raises RuntimeError: before the first :meth:`reset`.
        """
        if not self._started:
            raise RuntimeError("call reset() before step()")
        res = self.engine.step(actions)
        if self._cuts:  # a cut before the horizon is a truncation like the horizon's
            res = res._replace(truncated=res.truncated | ((self.engine.step_count >= self._cut) & ~res.terminated))
        state = self.engine.robot_state
        done = res.terminated | res.truncated
        ids = np.flatnonzero(done)
        with np.errstate(over="ignore", invalid="ignore"):  # a diverged episode's statistics may be inf/NaN
            err_norm, sync_norm = _norm2(res.errors.e), _norm2(res.errors.sync)
            self._ep_return += res.reward
            self._ep_err_sum += err_norm
            self._ep_sync_sum += sync_norm
            np.maximum(self._ep_err_max, err_norm, out=self._ep_err_max)
            episode = self._episode_stats(res, ids, err_norm, sync_norm)
        obs = res.obs
        params, factors, events = self._robot_params, self._param_factors, self._events  # the finished episodes'
        lateral, slipping = self.engine.lateral_velocity, self.engine.slipping
        self._final_state = None
        if ids.size:
            with np.errstate(over="ignore", invalid="ignore"):  # a diverged state is clamped by global_state
                self._final_state = self.engine.global_state()
        if ids.size:
            state = state.copy()  # the reset below overwrites the finished environments' rows in place
            lateral, slipping = lateral.copy(), slipping.copy()
            self._clear_stats(ids)
            self._cut[ids] = self._episode_limit
            obs = self.engine.reset([self._rngs[j] for j in ids], env_ids=ids).obs  # type: ignore[misc]
            self._robot_params, self._param_factors, self._events = robot_param_arrays(self.engine)
        infos = batched_infos(self.engine, res, state, params, factors, lateral, slipping, events=events)
        infos["reset_mask"] = done
        infos["final_observation"] = res.obs
        infos["episode"] = episode
        return obs, res.reward, res.terminated, res.truncated, infos

    def restart(self, env_ids: Sequence[int] | np.ndarray) -> np.ndarray:
        """Start a new episode now in environments ``env_ids``, exactly as an automatic reset does.

        Each continues its own generator; the other environments are untouched. A wrapper uses it to
        keep per-environment phases aligned (e.g. a held residual whose environment ended mid-hold).

        :param env_ids: indices of the environments to restart.
        :returns: the observations of every environment ``(B, N, D)`` float32 (new ones at ``env_ids``).
        :raises ValueError: an index outside ``[0, B)``.
        :raises RuntimeError: before the first :meth:`reset`.
        """
        if not self._started:
            raise RuntimeError("call reset() before restart()")
        ids = np.unique(np.asarray(env_ids, dtype=np.int64).reshape(-1))
        if ids.size and (ids[0] < 0 or ids[-1] >= self.num_envs):
            raise ValueError(f"env_ids must be in [0, {self.num_envs - 1}], got {ids.tolist()}")
        if not ids.size:
            return self.engine.last.obs
        self.engine.robot_state = self.engine.robot_state.copy()  # keep arrays handed out in infos intact
        self._clear_stats(ids)
        self._cut[ids] = self._episode_limit
        return self.engine.reset([self._rngs[j] for j in ids], env_ids=ids).obs  # type: ignore[misc]

    # ------------------------------------------------------------------------------------------
    def _clear_stats(self, ids: slice | np.ndarray) -> None:
        for a in (self._ep_return, self._ep_err_sum, self._ep_sync_sum, self._ep_err_max):
            a[ids] = 0.0

    def _episode_stats(
        self, res: StepResult, ids: np.ndarray, err_norm: np.ndarray, sync_norm: np.ndarray
    ) -> dict[str, np.ndarray]:
        if not ids.size:  # nothing finished: the same read-only zeros every step
            if self._no_episode is None:
                self._no_episode = self._episode_stats(res, np.zeros(1, dtype=np.int64), err_norm, sync_norm)
                for v in self._no_episode.values():
                    v[...] = 0
                    v.flags.writeable = False
            return self._no_episode
        B, N = self.num_envs, self.n_robots
        out = {k: np.zeros((B, N)) for k in EPISODE_KEYS if not k.startswith("team") and k != "length"}
        out["length"] = np.zeros(B, dtype=np.int64)
        out["termination_reason"] = np.zeros(B, dtype=np.int64)
        if ids.size:
            length = np.maximum(self.engine.step_count[ids], 1)
            out["length"][ids] = length
            out["return"][ids] = self._ep_return[ids]
            out["mean_position_error"][ids] = self._ep_err_sum[ids] / length[:, None]
            out["mean_sync_error"][ids] = self._ep_sync_sum[ids] / length[:, None]
            out["max_position_error"][ids] = self._ep_err_max[ids]
            out["final_position_error"][ids] = err_norm[ids]
            out["final_sync_error"][ids] = sync_norm[ids]
            out["termination_reason"][ids] = res.reason[ids]
        for k in ("return", "mean_position_error", "mean_sync_error", "final_position_error", "final_sync_error"):
            out[f"team_{k}"] = out[k].mean(axis=1)
        out["team_max_position_error"] = out["max_position_error"].max(axis=1)
        return out

    # ------------------------------------------------------------------------------------------
    def state(self) -> np.ndarray:
        """Global state of every environment for centralised critics, ``(B, 12·N + 5)`` float32."""
        return self.engine.global_state()

    def final_state(self) -> np.ndarray:
        """Global state at the end of the last :meth:`step`, before its automatic resets, ``(B, 12·N + 5)``.

        The :meth:`state` counterpart of ``infos["final_observation"]``: a centralised critic bootstraps a
        truncated episode from it. Equal to :meth:`state` where no environment finished (and after
        :meth:`reset`); computed only at steps where some environment finished.
        """
        return self.state() if self._final_state is None else self._final_state

    def render(self) -> np.ndarray | None:
        """The ``render_env``-th environment's current frame, ``(H, W, 3)`` uint8 (``None`` without a render mode)."""
        if self._renderer is None:
            return None
        res = self.engine.last
        j = self.render_env
        return self._renderer.render(
            pose=self.engine.robot_state[j, :, : THETA + 1],
            desired=res.targets.q[j],
            centre=res.targets.centre[j],
            power=float(res.targets.power[j]),
            axes=res.targets.axes[j],
            half_axle=self.engine.params.b[j],
        )

    def close(self) -> None:
        """Nothing to release (kept for API symmetry)."""
