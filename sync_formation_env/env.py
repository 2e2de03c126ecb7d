"""PettingZoo parallel environment: a team of differential-drive robots keeping a morphing formation.

## Description
N nonholonomic wheeled mobile robots must track desired positions on a super-ellipse whose shape
changes in time (SPEC §2) while keeping the formation synchronised with their ring neighbours.
The physics is the reduced Lagrangian model of a differential-drive robot with wheel inertia,
torque saturation and RK4 integration (SPEC §1); robots never slip sideways unless the optional
friction limit (``slip``, :mod:`sync_formation_env.slip`) is set. Further optional
robustness settings: domain randomisation, actuator lag and delay, sensing noise and neighbour-message
delay/drops, external disturbances (see docs/environment.md, "Scenarios and robustness options").

## Agents
``robot_0 … robot_{N-1}``, ordered around the ring: robot i's neighbours are i−1 and i+1 (mod N).

## Action Space
``Box(-1, 1, (2,), float32)`` per robot: the wheel torques ``(τ_R, τ_L) / τ_max`` (``action_mode=
"normalised"``, the default; ``"normalized"`` is a deprecated alias; ``τ_max = torque_limit = 50 N·m``). With ``action_mode="physical"``
the action is the torque itself in N·m, ``Box(-τ_max, τ_max)`` (``τ_max`` may be ``inf``).
Out-of-range actions are **clipped** to the box; actions with NaN/inf, a wrong shape, or a missing
or unknown agent raise ``ValueError`` and leave the environment untouched.

## Observation Space
A flat float32 ``Box`` of 29 values per robot; see :mod:`sync_formation_env.observation` for the
table (also ``OBS_NAMES`` in code). ``state()`` returns the global state (``12·N + 5`` values) for
centralised critics.

## Rewards
Per robot, every step: ``r_i = −(w_pos‖e_i‖² + w_sync·½(‖ε_i‖² + ‖ε_{i−1}‖²) + w_eff·½‖τ_i/τ_ref‖²)``
with defaults ``w_pos = 1``, ``w_sync = 0.5``, ``w_eff = 0.01``, ``τ_ref = 50 N·m``
(:class:`~sync_formation_env.config.RewardWeights`). The three weighted terms are reported in
``info`` as ``reward_position``, ``reward_sync``, ``reward_effort``.

## Starting State
Robots on the initial curve at their desired positions, heading ``initial_heading`` (0), at rest.
Optional Gaussian pose noise (``init_position_noise``, ``init_heading_noise``; off by default).

## Episode End
* Truncation: after ``horizon`` seconds (paper: 10 s = 2000 steps of 5 ms), or after ``max_cycles`` steps (PettingZoo's name for it).
* Termination (all robots together): a robot's ‖e_i‖ exceeds ``max_position_error`` (10 m), the
  state becomes non-finite (it then gets the worst reward: ``reward.NON_FINITE_TERM_REWARD`` per
  weighted term, or each term's lowest value with the bounded reward), or a finite state's observation
  overflows float32. ``info[agent]["termination_reason"]`` says which: an integer code into
  :data:`~sync_formation_env.TERMINATION_REASONS` (1 ``"position_error_bound"``, 2 ``"non_finite_state"``,
  3 ``"observation_overflow"``; 0 otherwise).

## Info
``info[agent]`` holds numbers and float64 arrays in SI units, with the same keys at reset and at every
step: the table is :data:`sync_formation_env.info.INFO_KEYS` (and the Info table of docs/environment.md).

## Arguments
``scenario`` (a preset name, see :mod:`sync_formation_env.scenarios`, or an ``EnvConfig``),
``render_mode`` (``None`` or one of :data:`~sync_formation_env.rendering.RENDER_MODES`: ``"rgb_array"``, ``"human"``), ``render_size`` (pixels), and any field of
:class:`~sync_formation_env.config.EnvConfig` as a keyword override.

## Version History
* v0: initial release.
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
from typing import Any

import numpy as np
from gymnasium import logger, spaces
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv

from .config import EnvConfig
from .dynamics import THETA
from .engine import Engine, StepResult
from .info import AgentInfoBuilder, robot_param_arrays
from .observation import OBS_DIM
from .rendering import RENDER_FPS, Renderer
from .rendering import RENDER_MODES as _MODES
from .scenarios import make_config

__all__ = ["SyncFormationEnv", "RENDER_MODES"]

#: accepted ``render_mode`` values (:data:`sync_formation_env.rendering.RENDER_MODES` and ``None``)
RENDER_MODES = (None, *_MODES)


class SyncFormationEnv(ParallelEnv):
    """The parallel environment (see the module docstring for the full MDP specification)."""

    metadata = {"name": "sync_formation_v0", "render_modes": list(_MODES), "render_fps": RENDER_FPS,
                "is_parallelizable": True}  # fmt: skip

    def __init__(
        self,
        scenario: str | EnvConfig = "paper",
        render_mode: str | None = None,
        render_size: int = 512,
        max_cycles: int | None = None,
        **settings: Any,
    ) -> None:
        if render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode must be one of {RENDER_MODES}, got {render_mode!r}")
        EnvConfig.check_keywords(settings, ("scenario", "render_mode", "render_size", "max_cycles"))
        self.config: EnvConfig = _with_max_cycles(make_config(scenario, **settings), max_cycles, "horizon" in settings)
        self.render_mode = render_mode
        self.engine = Engine(self.config, batch_size=1)
        self._renderer = Renderer(self.config.formation, size=render_size)
        n = self.config.n_robots
        self.possible_agents = [f"robot_{i}" for i in range(n)]
        self.agents: list[str] = []
        self._agent_index = {a: i for i, a in enumerate(self.possible_agents)}
        self._obs_spaces = {
            a: spaces.Box(self.engine.obs_low, self.engine.obs_high, (OBS_DIM,), np.float32)
            for a in self.possible_agents
        }
        lo, hi = np.float32(self.engine.action_low), np.float32(self.engine.action_high)
        self._act_spaces = {a: spaces.Box(lo, hi, (2,), np.float32) for a in self.possible_agents}
        self.state_space = spaces.Box(self.engine.state_low, self.engine.state_high, dtype=np.float32)
        self._np_random: np.random.Generator | None = None
        self._np_random_seed: int | None = None
        self._figure: Any = None
        self._warned_no_display = False
        self._robot_params, self._param_factors, self._events = robot_param_arrays(self.engine)
        self._render_every = max(1, round(1.0 / (self.metadata["render_fps"] * self.config.control_dt)))

    # --- spaces --------------------------------------------------------------------------------
    def observation_space(self, agent: str) -> spaces.Box:
        return self._obs_spaces[self._check_agent(agent)]

    def action_space(self, agent: str) -> spaces.Box:
        return self._act_spaces[self._check_agent(agent)]

    def _check_agent(self, agent: str) -> str:
        if agent not in self._agent_index:
            raise ValueError(f"unknown agent {agent!r}; agents are robot_0 … robot_{self.config.n_robots - 1}")
        return agent

    @property
    def np_random(self) -> np.random.Generator:
        if self._np_random is None:
            self._np_random, self._np_random_seed = seeding.np_random()
        return self._np_random

    # --- API -------------------------------------------------------------------------------------
    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        """Start an episode. ``seed`` makes it reproducible; ``options`` is accepted for API compatibility
        and not used."""
        if seed is not None:
            self._np_random, self._np_random_seed = seeding.np_random(seed)
        res = self.engine.reset([self.np_random])
        self.agents = list(self.possible_agents)
        if self.render_mode == "human":
            self.render()
        self._robot_params, self._param_factors, self._events = robot_param_arrays(self.engine)
        self._infos = AgentInfoBuilder(
            self.engine, self.possible_agents, self._robot_params, self._param_factors, self._events
        )
        return self._obs_dict(res), self._info_dict(res)

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        """Advance one control step. See the module docstring for the action contract."""
        if not self.agents:
            raise RuntimeError("the episode is over (or reset() was never called): call reset() first")
        batch = self._action_array(actions)
        res = self.engine.step(batch)
        obs, infos = self._obs_dict(res), self._info_dict(res)
        rewards = dict(zip(self.agents, res.reward[0].tolist(), strict=True))
        term, trunc = bool(res.terminated[0]), bool(res.truncated[0])
        terminations = {a: term for a in self.agents}
        truncations = {a: trunc for a in self.agents}
        if term or trunc:
            self.agents = []
        if self.render_mode == "human" and (int(self.engine.step_count[0]) % self._render_every == 0 or term or trunc):
            self.render()
        return obs, rewards, terminations, truncations, infos

    def _action_array(self, actions: dict[str, Any]) -> np.ndarray:
        if not isinstance(actions, dict):
            raise ValueError(f"actions must be a dict agent -> array of shape (2,), got {type(actions).__name__}")
        missing = [a for a in self.agents if a not in actions]
        extra = [a for a in actions if a not in self.agents]
        if missing or extra:
            raise ValueError(f"actions must hold exactly the live agents; missing {missing}, unexpected {extra}")
        n = self.config.n_robots
        if len(self.agents) == n:  # fast path: one conversion and one check for the whole team
            try:
                out = np.array([actions[a] for a in self.possible_agents], dtype=np.float64)
            except (TypeError, ValueError):
                out = None
            if out is not None and out.shape == (n, 2) and math.isfinite(sum(out.reshape(-1).tolist())):
                return out[None]
        out = np.empty((1, n, 2))
        for a in self.agents:  # slow path: find the offending agent and say what is wrong
            try:
                x = np.asarray(actions[a], dtype=np.float64)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"action of {a} is not numeric: {actions[a]!r}") from exc
            if x.shape != (2,):
                raise ValueError(f"action of {a} must have shape (2,), got {x.shape}")
            if not np.all(np.isfinite(x)):
                raise ValueError(f"action of {a} must be finite, got {x.tolist()}")
            out[0, self._agent_index[a]] = x
        return out

    def state(self) -> np.ndarray:
        """Global state for centralised critics (see ``state_space``)."""
        return self.engine.global_state()[0]

    def _obs_dict(self, res: StepResult) -> dict[str, np.ndarray]:
        return {a: res.obs[0, self._agent_index[a]] for a in self.agents}

    def _info_dict(self, res: StepResult) -> dict[str, dict[str, Any]]:
        return self._infos(res, self.agents)

    # --- rendering ---------------------------------------------------------------------------------
    def render(self) -> np.ndarray | None:
        """``rgb_array``: an ``(H, W, 3)`` uint8 frame (headless). ``human``: draws it in a matplotlib window.

        Without a render mode, and in ``human`` mode without a display, nothing is drawn and a warning
        says so (Gymnasium's convention).
        """
        if self.render_mode is None:
            logger.warn(
                "render() called without a render mode: nothing is drawn; create the environment with "
                "render_mode='rgb_array' (frames as arrays) or 'human' (a matplotlib window)"
            )
            return None
        frame = self._frame()
        if self.render_mode == "rgb_array":
            return frame
        self._show(frame)
        return None

    def _frame(self) -> np.ndarray:
        res = self.engine.last
        return self._renderer.render(
            pose=self.engine.robot_state[0, :, : THETA + 1],
            desired=res.targets.q[0],
            centre=res.targets.centre[0],
            power=float(res.targets.power[0]),
            axes=res.targets.axes[0],
            half_axle=self.engine.params.b[0],
        )

    def _show(self, frame: np.ndarray) -> None:
        try:
            import matplotlib.pyplot as plt
        except ImportError as exc:  # pragma: no cover - depends on the extra
            raise ImportError("render_mode='human' needs matplotlib: pip install 'sync-formation-env[viz]'") from exc
        if not _can_show(plt):
            if not self._warned_no_display:
                logger.warn(
                    f"render_mode='human' but matplotlib's backend {plt.get_backend()!r} cannot open a window "
                    "(no display?): nothing is shown; use render_mode='rgb_array' to get the frames"
                )
                self._warned_no_display = True
            return
        if self._figure is None:
            plt.ion()
            self._figure = plt.figure("sync_formation_v0")
            self._image = self._figure.gca().imshow(frame)
            self._figure.gca().set_axis_off()
        else:
            self._image.set_data(frame)
        self._figure.canvas.draw_idle()
        plt.pause(1.0 / self.metadata["render_fps"])

    def close(self) -> None:
        if self._figure is not None:
            import matplotlib.pyplot as plt

            plt.close(self._figure)
            self._figure = None


def _can_show(plt: Any) -> bool:
    """Whether matplotlib's current backend opens windows (not ``agg``, ``pdf``, ...; a display where X11 needs one)."""
    backend = str(plt.get_backend()).lower()
    if backend in ("agg", "pdf", "ps", "svg", "pgf", "cairo", "template") or backend.startswith(
        "module://matplotlib_inline"
    ):
        return False
    needs_x = backend.startswith(("tk", "qt", "gtk", "wx"))
    return not (
        needs_x
        and sys.platform.startswith("linux")
        and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    )


def _with_max_cycles(config: EnvConfig, max_cycles: int | None, horizon_given: bool) -> EnvConfig:
    """``config`` with ``horizon = max_cycles · control_dt`` (PettingZoo's episode length in steps), or as it is."""
    if max_cycles is None:
        return config
    if isinstance(max_cycles, bool) or not isinstance(max_cycles, (int, np.integer)) or max_cycles < 1:
        raise ValueError(f"max_cycles must be an integer >= 1 (environment steps per episode), got {max_cycles!r}")
    if horizon_given:
        raise ValueError("give either max_cycles (steps) or horizon (seconds), not both")
    return dataclasses.replace(config, horizon=int(max_cycles) * config.control_dt)


def parallel_env(
    scenario: str | EnvConfig = "paper",
    render_mode: str | None = None,
    render_size: int = 512,
    max_cycles: int | None = None,
    **settings: Any,
) -> SyncFormationEnv:
    """Make the parallel environment (PettingZoo convention; the same as :class:`SyncFormationEnv`).

    :param scenario: a preset name (:func:`~sync_formation_env.scenarios.scenario_names`) or an
        :class:`~sync_formation_env.config.EnvConfig`.
    :param render_mode: ``None``, ``"rgb_array"`` (frames as arrays, headless) or ``"human"`` (a matplotlib window).
    :param render_size: frame side [px].
    :param max_cycles: episode length in environment steps (PettingZoo's name; sets ``horizon = max_cycles ·
        control_dt``; not together with ``horizon``).
    :param settings: any :class:`~sync_formation_env.config.EnvConfig` field as a keyword override,
        e.g. ``torque_limit=80.0``.
    :raises ValueError: an unknown keyword or an invalid value, naming it.
    """
    return SyncFormationEnv(
        scenario=scenario, render_mode=render_mode, render_size=render_size, max_cycles=max_cycles, **settings
    )
